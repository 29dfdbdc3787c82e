"""Replay of the paper's fault-supervision state machine over score timelines."""

from safety_audit.supervisor.machine import (
    ADVISORY as ADVISORY,
)
from safety_audit.supervisor.machine import (
    Anomaly as Anomaly,
)
from safety_audit.supervisor.machine import (
    Guard as Guard,
)
from safety_audit.supervisor.machine import (
    Mode as Mode,
)
from safety_audit.supervisor.machine import (
    ReconfigRequest as ReconfigRequest,
)
from safety_audit.supervisor.machine import (
    ReconfigResult as ReconfigResult,
)
from safety_audit.supervisor.machine import (
    Supervisor as Supervisor,
)
from safety_audit.supervisor.machine import (
    Thresholds as Thresholds,
)
from safety_audit.supervisor.machine import (
    Transition as Transition,
)
from safety_audit.supervisor.machine import (
    Update as Update,
)
from safety_audit.supervisor.replay import Replay as Replay
from safety_audit.supervisor.replay import TaskReplay as TaskReplay
from safety_audit.supervisor.replay import replay as replay
from safety_audit.supervisor.replay import resolve_policy as resolve_policy

__all__ = [
    "ADVISORY",
    "Anomaly",
    "Guard",
    "Mode",
    "ReconfigRequest",
    "ReconfigResult",
    "Replay",
    "Supervisor",
    "TaskReplay",
    "Thresholds",
    "Transition",
    "Update",
    "replay",
    "resolve_policy",
]
