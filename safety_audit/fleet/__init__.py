"""Fleet memory: every audit in one SQLite database, its trends, change flags and occurrence.

``audit --db FILE`` and ``batch --db FILE`` record each audit (`record_result`), read from its
JSON result alone (`record_of`): the recording's identity, the tool version and profile hash,
the overrides, the verdict, each skill's worst level, each primitive's fault episodes, time in
each persistence and UNKNOWN time. The same recording under the same profile and tool version
is one row; an audit again replaces it. ``fleet report`` reads the history (`fleet_history`):
rates per robot and primitive over time, abort and Fault Mode rates, the worst missions, and
the change flags of a documented Poisson rate test (`poisson_change`). ``fleet occurrence``
gives the occurrence level each primitive's history supports (`fleet_occurrence`), as an
overlay ``--overrides`` reads (`overlay_yaml`).

The rooms: ``_schema`` (the versions and migrations), ``_db`` (opening, checking and writing
the file), ``_rows`` (an audit's record from its result), ``_change`` (the change test),
``_history`` (the trends) and ``_occurrence`` (the overlay).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from safety_audit.fleet._change import ALPHA, ChangeTest, binomial_tails, poisson_change
from safety_audit.fleet._db import (
    LOCK_TIMEOUT_S,
    FleetDBError,
    FleetDBRefusedError,
    check_db,
    record_audits,
)
from safety_audit.fleet._history import (
    BY_CHOICES,
    Config,
    ConfigChange,
    FleetHistory,
    MissionView,
    PrimitiveHistory,
    RatePoint,
    RobotSummary,
    fleet_history,
)
from safety_audit.fleet._occurrence import (
    FleetOccurrence,
    OccurrenceRow,
    fleet_occurrence,
    overlay_yaml,
)
from safety_audit.fleet._rows import AuditRecord, record_of
from safety_audit.fleet._schema import SCHEMA_V1, SCHEMA_VERSION

__all__ = [
    "ALPHA",
    "BY_CHOICES",
    "LOCK_TIMEOUT_S",
    "SCHEMA_V1",
    "SCHEMA_VERSION",
    "AuditRecord",
    "ChangeTest",
    "Config",
    "ConfigChange",
    "FleetDBError",
    "FleetDBRefusedError",
    "FleetHistory",
    "FleetOccurrence",
    "MissionView",
    "OccurrenceRow",
    "PrimitiveHistory",
    "RatePoint",
    "RobotSummary",
    "binomial_tails",
    "check_db",
    "fleet_history",
    "fleet_occurrence",
    "overlay_yaml",
    "poisson_change",
    "record_audits",
    "record_of",
    "record_result",
]


def record_result(
    path: Path | str,
    doc: Mapping[str, Any],
    *,
    robot: str | None = None,
    overrides: Mapping[str, object] | None = None,
    timeout_s: float | None = None,
) -> AuditRecord:
    """Record one audit's JSON result in the fleet database; return what was recorded.

    Args:
        path: The database (created, or migrated, as needed).
        doc: The audit's JSON result.
        robot: The robot's name; None takes the profile's name.
        overrides: The overrides the audit ran with.
        timeout_s: How long to wait for another writer's lock (None: `LOCK_TIMEOUT_S`). [s]

    Raises:
        FleetDBError: The database is refused, stays locked, or cannot be written.
        SafetyAuditError: ``doc`` is not a result this tool reads.
    """
    record = record_of(doc, robot=robot, overrides=overrides)
    record_audits(path, [record], timeout_s=timeout_s)
    return record
