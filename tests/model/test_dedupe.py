"""MODEL.md 6.2: a fault that feeds several skills counts once per skill in S, or once."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import yaml

from safety_audit.detectors._records import Detection, FaultRecord
from safety_audit.domains import FaultSource, Persistence
from safety_audit.errors import SafetyAuditWarning
from safety_audit.model.timeline import score, shared_fault_groups
from safety_audit.pipeline import audit
from safety_audit.profile import load_profile, parse_profile
from safety_audit.supervisor.machine import Mode, Supervisor, Thresholds, Update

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
    return float(timeline.tasks.to_pandas()["t"].asof(round(t_s * NS)))


def test_a_shared_fault_counts_once_per_skill_by_default() -> None:
    assert s_at(15) == 72.0  # as the paper's sum of R over the skills
    assert s_at(35) == 36.0


def test_dedupe_counts_it_once_and_leaves_each_skills_r_alone() -> None:
    assert s_at(15, dedupe_shared_faults=True) == 36.0
    assert s_at(35, dedupe_shared_faults=True) == 36.0  # F2 is b's own: it counts
    with pytest.warns(SafetyAuditWarning, match="count once in S"):
        timeline = score(Detection(faults=FAULTS), profile(dedupe_shared_faults=True), 0, 60 * NS)
    assert float(timeline.skills.to_pandas()["b"].asof(15 * NS)) == 36.0


# --- one physical fault, several records: a shared unit or a feed links them -----------------


def linked_profile(**model: object) -> Any:
    """a.p rests on a drive the unit monitor of b.q watches; b.q also feeds a.p."""
    doc: dict[str, Any] = {
        "name": "t",
        "signals": {"x": {"topic": "/x", "type": "std_msgs/msg/Float64", "fields": {"v": "data"}}},
        "resources": {"drives": {"units": ["left", "right"], "need": 2}},
        "tasks": [{"name": "t", "skills": ["a", "b"]}],
        "skills": {
            "a": {"primitives": {"p": PRIM | {"resources": ["drives"]}}},
            "b": {"primitives": {"q": PRIM | {"resources": ["drives"]}}},
        },
        "supervisor": {"zzcrit": 100},
    }
    if model:
        doc["model"] = model
    return parse_profile(yaml.safe_dump(doc))


def test_records_linked_by_a_shared_unit_are_one_fault() -> None:
    drive = replace(fault("F1", "b", "q", 10), unit="drives.right")
    stall = fault("F2", "a", "p", 12)  # GoTo's rule sees the stall two seconds later
    later = fault("F3", "a", "p", 40)  # after the drive healed at 20 s: its own fault
    faults = (drive, stall, later)
    groups = shared_fault_groups(faults, linked_profile())
    assert groups == {"F1": "F1", "F2": "F1", "F3": "F3"}
    with pytest.warns(SafetyAuditWarning, match="shared resource"):
        plain = score(Detection(faults=faults), linked_profile(), 0, 60 * NS)
    with pytest.warns(SafetyAuditWarning, match="counts once in S"):
        once = score(
            Detection(faults=faults), linked_profile(dedupe_shared_faults=True), 0, 60 * NS
        )
    # F2 (a, first in the task) counts; F1 (b) is the same fault: left out of S, not of R(b).
    assert float(plain.tasks.to_pandas()["t"].asof(15 * NS)) == 36.0 + 36.0
    assert float(once.tasks.to_pandas()["t"].asof(15 * NS)) == 36.0
    assert float(once.skills.to_pandas()["b"].asof(15 * NS)) == 36.0
    # Before a's rule sees it, b's record is the only one of the fault: it counts.
    assert float(once.tasks.to_pandas()["t"].asof(11 * NS)) == 36.0
    assert float(once.tasks.to_pandas()["t"].asof(45 * NS)) == 36.0  # F3 alone


def test_the_supervisor_counts_s_as_the_timeline_does() -> None:
    profile = linked_profile(dedupe_shared_faults=True)
    machine = Supervisor(
        Thresholds.from_params(profile.supervisor, 2), skills=("a", "b"), counted=("a", "b")
    )
    machine.process(Update(1, {"a": 60.0, "b": 48.0}, shared=48.0))
    assert machine.s == 60.0
    assert machine.mode is not Mode.ABORT  # 108 would reach ZZcrit 100; one fault does not
    machine.process(Update(2, {"a": 60.0, "b": 48.0}, shared=0.0))
    assert machine.mode is Mode.ABORT  # two faults after all: S = 108


def test_the_paper_example_under_the_mission_profile() -> None:
    """The right thruster's cut-outs are seen by Energy's drive tracking and by GoTo's rules.

    Counted once per skill (the default), S = R(goto) + R(energy) reaches ZZcrit 100 at 44 s.
    Counted once, S follows GoTo as the paper's single-skill example does, and the mission
    aborts where the paper's does: at 122 s, when the /timeout makes GoTo Fatal on its own.
    """
    sample = Path(__file__).resolve().parents[2] / "sample_logs" / "zarco_thruster_fault.mcap"
    verdicts = {}
    for once in (False, True):
        profile = load_profile("zarco_mission", {"model.dedupe_shared_faults": once})
        with pytest.warns(SafetyAuditWarning, match="shared resource"):
            result = audit(sample, profile, progress=False)
        t0 = result.recording.start_ns
        v = result.verdict
        assert v.abort_t_ns is not None
        assert v.abort_reason is not None
        verdicts[once] = (round((v.abort_t_ns - t0) / NS, 1), v.abort_reason.split(":")[0])
    assert verdicts == {False: (44.0, "ABORT_CUM"), True: (122.0, "ABORT_SINGLE")}
