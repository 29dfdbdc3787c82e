"""MODEL.md 6.2: a fault that feeds several skills counts once per skill in S, or once."""

from __future__ import annotations

from typing import Any

import pytest
import yaml

from safety_audit.detectors._records import Detection, FaultRecord
from safety_audit.domains import FaultSource, Persistence
from safety_audit.errors import SafetyAuditWarning
from safety_audit.model.timeline import score
from safety_audit.profile import parse_profile

NS = 1_000_000_000
PRIM = {"severity": 6, "extent": 2, "occurrence": 1, "chi_by_source": {"hardware": 2}}


def profile(**model: object) -> Any:
    doc: dict[str, Any] = {
        "name": "t",
        "signals": {"x": {"topic": "/x", "type": "std_msgs/msg/Float64", "fields": {"v": "data"}}},
        "tasks": [{"name": "t", "skills": ["a", "b"]}],
        "skills": {"a": {"primitives": {"p": PRIM}}, "b": {"primitives": {"q": PRIM}}},
        "supervisor": {"zzcrit": 100},
    }
    if model:
        doc["model"] = model
    return parse_profile(yaml.safe_dump(doc))


def fault(fid: str, skill: str, primitive: str, t_s: float) -> FaultRecord:
    return FaultRecord(
        fid,
        skill,
        primitive,
        "r",
        Persistence.INTERMITTENT,
        FaultSource.HARDWARE,
        round(t_s * NS),
        round((t_s + 10) * NS),
    )


# One physical fault F1 seen by both skills (12 x (2 + 1) = 36 each), and F2 by b alone later.
FAULTS = (
    fault("F1", "a", "p", 10),
    fault("F1", "b", "q", 10),
    fault("F2", "b", "q", 30),
)


def s_at(t_s: float, **model: object) -> float:
    with pytest.warns(SafetyAuditWarning, match="feed several skills"):
        timeline = score(Detection(faults=FAULTS), profile(**model), 0, 60 * NS)
    return float(timeline.tasks["t"].asof(round(t_s * NS)))


def test_a_shared_fault_counts_once_per_skill_by_default() -> None:
    assert s_at(15) == 72.0  # as the paper's sum of R over the skills
    assert s_at(35) == 36.0


def test_dedupe_counts_it_once_and_leaves_each_skills_r_alone() -> None:
    assert s_at(15, dedupe_shared_faults=True) == 36.0
    assert s_at(35, dedupe_shared_faults=True) == 36.0  # F2 is b's own: it counts
    with pytest.warns(SafetyAuditWarning, match="count once in S"):
        timeline = score(Detection(faults=FAULTS), profile(dedupe_shared_faults=True), 0, 60 * NS)
    assert float(timeline.skills["b"].asof(15 * NS)) == 36.0
