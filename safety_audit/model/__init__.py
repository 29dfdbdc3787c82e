"""The safety model of Leite, Pinto and Matos (2018): domains, scores, levels, timelines."""

from safety_audit.domains import (
    Availability as Availability,
)
from safety_audit.domains import (
    Extent as Extent,
)
from safety_audit.domains import (
    FaultSource as FaultSource,
)
from safety_audit.domains import (
    Occurrence as Occurrence,
)
from safety_audit.domains import (
    Persistence as Persistence,
)
from safety_audit.domains import (
    Severity as Severity,
)
from safety_audit.model.cause import Cause as Cause
from safety_audit.model.occurrence import ObservedOccurrence as ObservedOccurrence
from safety_audit.model.score import (
    DEFAULT_CUTPOINTS as DEFAULT_CUTPOINTS,
)
from safety_audit.model.score import (
    Level as Level,
)
from safety_audit.model.score import (
    leite2018_psi as leite2018_psi,
)
from safety_audit.model.score import (
    leite2018_score as leite2018_score,
)
from safety_audit.model.score import (
    level_of as level_of,
)
from safety_audit.model.score import (
    levels_of as levels_of,
)
from safety_audit.model.score import (
    reachable_scores as reachable_scores,
)
from safety_audit.model.timeline import ScoreTimeline as ScoreTimeline
from safety_audit.model.timeline import assessed_skills as assessed_skills
from safety_audit.model.timeline import ran_skills as ran_skills
from safety_audit.model.timeline import score as score

__all__ = [
    "DEFAULT_CUTPOINTS",
    "Availability",
    "Cause",
    "Extent",
    "FaultSource",
    "Level",
    "ObservedOccurrence",
    "Occurrence",
    "Persistence",
    "ScoreTimeline",
    "Severity",
    "assessed_skills",
    "leite2018_psi",
    "leite2018_score",
    "level_of",
    "levels_of",
    "ran_skills",
    "reachable_scores",
    "score",
]
