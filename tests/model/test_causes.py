"""The timeline carries, for every R, the fault that gives it: R = Υ × (χ + ψ) of that fault.

MODEL.md 4.2 and 4.4: R(skill) is the max over its primitives of the max over their active
faults of Severity × Extent × (χ + Persistence × Occurrence). The timeline keeps the fault piece
that gives each R with its factors; these tests check that the carried factors reproduce R
exactly, for every segment of every gallery recording and on hand-made faults.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from safety_audit.detectors._records import Detection, FaultRecord, SkillRun
from safety_audit.domains import Availability, FaultSource, Persistence
from safety_audit.errors import SafetyAuditWarning
from safety_audit.model import Cause, Level, ScoreTimeline, leite2018_score, score
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import Profile, load_profile

ROOT = Path(__file__).resolve().parents[2]
ROWS = [
    line.split("\t")
    for line in (ROOT / "reports" / "gallery.tsv").read_text(encoding="utf-8").splitlines()
    if line.strip()
]
S = 1_000_000_000


def _check_every_segment(timeline: ScoreTimeline, detection: Detection) -> int:
    """Assert the carried cause of every R reproduces it; return how many R > 0 were checked."""
    profile = timeline.profile
    unit = all(v == 1.0 for v in profile.model.coefficients.values())
    by_id: dict[str, list[FaultRecord]] = {}
    for f in detection.faults:
        by_id.setdefault(f.id, []).append(f)
    checked = 0
    for name in timeline.skills.columns:
        causes = timeline.causes[name]
        assert len(causes) == len(timeline.t_ns)
        values = np.asarray(timeline.skills[name], dtype=np.float64)
        codes = np.asarray(timeline.level_codes[name], dtype=np.int64)
        for i, t in enumerate(timeline.t_ns.tolist()):
            r, cause = float(values[i]), causes[i]
            if math.isnan(r) or r == 0.0:
                assert cause is None, (name, t)
                continue
            assert cause is not None, (name, t, r)
            checked += 1
            # R is exactly Υ × (χ + ψ) of the carried fault, and the carried score.
            assert cause.upsilon * (cause.chi + cause.psi) == r == cause.score
            assert cause.skill == name
            assert cause.primitive == timeline.argmax[name][i]
            assert timeline.primitives[f"{name}.{cause.primitive}"][i] == r
            assert int(cause.level) == codes[i]
            # The factors are the primitive's, as scored, and the fault's state then.
            prim = profile.skills[name].primitive(cause.primitive)
            assert (cause.severity, cause.extent, cause.occurrence) == (
                prim.severity,
                prim.extent,
                prim.occurrence,
            )
            if unit:
                assert cause.upsilon == int(cause.severity) * int(cause.extent)
                assert cause.chi == int(cause.availability)
                assert cause.psi == int(cause.persistence) * int(cause.occurrence)
                assert r == leite2018_score(
                    int(cause.severity),
                    int(cause.extent),
                    int(cause.availability),
                    int(cause.persistence),
                    int(cause.occurrence),
                )
            assert cause.start_ns <= t
            assert cause.end_ns is None or t < cause.end_ns
            records = [
                f
                for f in by_id[cause.fault_id]
                if f.skill == name and f.primitive == cause.primitive
            ]
            assert records, cause.fault_id
            assert any(
                f.raised_ns <= t and (f.cleared_ns is None or t < f.cleared_ns) for f in records
            )
    for f, peak in zip(detection.faults, timeline.fault_peaks, strict=True):
        if peak is None:
            continue
        assert (peak.fault_id, peak.skill, peak.primitive) == (f.id, f.skill, f.primitive)
        assert peak.upsilon * (peak.chi + peak.psi) == peak.score
    return checked


@pytest.fixture(scope="module", params=ROWS, ids=[row[0] for row in ROWS])
def gallery(request: pytest.FixtureRequest) -> AuditResult:
    _, recording, profile, _ = request.param
    path = ROOT / recording
    if not path.exists():
        pytest.skip(f"{path} is not beside this checkout")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)  # the samples' shared faults
        return audit(path, load_profile(profile), progress=False)


def test_every_gallery_score_is_its_carried_fault(gallery: AuditResult) -> None:
    checked = _check_every_segment(gallery.scores, gallery.detection)
    faulty = sum(
        int((np.nan_to_num(gallery.scores.skills[c], nan=0.0) > 0).sum())
        for c in gallery.scores.skills
    )
    assert checked == faulty


def test_the_gallery_has_faults_to_check() -> None:
    """The samples with faults give R > 0 somewhere (so the check above is not vacuous)."""
    path = ROOT / "sample_logs" / "zarco_thruster_fault.mcap"
    if not path.is_file():
        pytest.skip(f"{path} is not in this checkout")
    result = audit(path, progress=False)
    assert _check_every_segment(result.scores, result.detection) > 10
    (worst,) = {c.score for c in result.scores.causes["goto"] if c is not None} & {96.0}
    assert worst == 96.0


# --- hand-made faults ---------------------------------------------------------------------------


def _fault(
    fid: str, prim: str, raised_s: float, cleared_s: float | None, **kw: object
) -> FaultRecord:
    return FaultRecord(
        id=fid,
        skill="goto",
        primitive=prim,
        rule=str(kw.pop("rule", "p1_distance")),
        persistence=kw.pop("persistence", Persistence.INTERMITTENT),  # type: ignore[arg-type]
        source=kw.pop("source", FaultSource.HARDWARE),  # type: ignore[arg-type]
        raised_ns=round(raised_s * S),
        cleared_ns=None if cleared_s is None else round(cleared_s * S),
        **kw,  # type: ignore[arg-type]
    )


def _run() -> SkillRun:
    return SkillRun("goto", "inspection", 0, 0, 100 * S, {}, "success")


def _score(faults: list[FaultRecord], profile: Profile | None = None) -> ScoreTimeline:
    detection = Detection(faults=tuple(faults), runs=(_run(),))
    return score(detection, profile or load_profile(), 0, 100 * S)


def _at(timeline: ScoreTimeline, t_s: float) -> Cause | None:
    row = int(np.searchsorted(timeline.t_ns, round(t_s * S), side="right")) - 1
    return timeline.causes["goto"][row]


def test_equal_scores_go_to_the_fault_raised_first() -> None:
    """Two Line faults of 36 overlap: the one raised first gives R, whatever the record order."""
    late = _fault("F001", "line", 20.0, 50.0)
    early = _fault("F002", "line", 10.0, 40.0)
    timeline = _score([late, early])
    cause = _at(timeline, 30.0)
    assert cause is not None
    assert (cause.fault_id, cause.score) == ("F002", 36.0)
    later = _at(timeline, 45.0)
    assert later is not None
    assert later.fault_id == "F001"
    assert _at(timeline, 60.0) is None


def test_the_higher_primitive_gives_r_and_ties_go_to_the_first_id() -> None:
    """AccCtrl 60 over Line 36 and Rotation 16 (the paper's thruster fault, errata E2/E3)."""
    faults = [
        _fault(f"F00{n}", p, 10.0, 40.0)
        for n, p in enumerate(("rotation", "line", "acceleration_control"), 1)
    ]
    cause = _at(_score(faults), 20.0)
    assert cause is not None
    assert (cause.primitive, cause.fault_id, cause.score) == ("acceleration_control", "F003", 60.0)
    assert (cause.upsilon, cause.chi, cause.psi) == (12.0, 2.0, 3.0)
    assert cause.level is Level.SERIOUS


def test_the_cause_follows_permanence_and_the_redundancy_left() -> None:
    """Intermittent then permanent, and χ dropping: each piece carries its own factors."""
    fault = _fault(
        "F001",
        "acceleration_control",
        10.0,
        None,
        persistence=Persistence.PERMANENT,
        permanent_ns=40 * S,
        chi_steps=((25 * S, Availability.EMINENT),),
    )
    timeline = _score([fault])
    first, second, third = _at(timeline, 15.0), _at(timeline, 30.0), _at(timeline, 50.0)
    assert first is not None
    assert second is not None
    assert third is not None
    assert (first.availability, first.persistence, first.score) == (2, 1, 60.0)
    assert (second.availability, second.persistence, second.score) == (1, 1, 48.0)
    assert (third.availability, third.persistence, third.score) == (1, 2, 84.0)
    assert (first.start_ns, first.end_ns) == (10 * S, 25 * S)
    (peak,) = timeline.fault_peaks
    assert peak is not None
    assert (peak.score, peak.start_ns) == (84.0, 40 * S)


def test_coefficients_and_observed_occurrence_are_reproduced_exactly() -> None:
    """With coefficients other than 1 the carried terms still multiply back to R bit for bit."""
    base = load_profile()
    coefficients = {
        **base.model.coefficients,
        "severity": 1.1,
        "extent": 0.9,
        "availability": 0.7,
        "persistence": 1.3,
        "occurrence": 1.7,
    }
    model = dataclasses.replace(base.model, occurrence="observed", coefficients=coefficients)
    profile = dataclasses.replace(base, model=model)
    faults = [
        _fault("F001", "line", 10.0, 20.0),
        _fault("F002", "line", 30.0, 35.0, source=FaultSource.SOFTWARE),
        _fault("F003", "rotation", 15.0, 60.0, chi_steps=((40 * S, Availability.REDUNDANT),)),
        _fault("F004", "acceleration_control", 50.0, None, persistence=Persistence.PERMANENT),
    ]
    timeline = _score(faults, profile)
    assert timeline.profile is not profile  # the observed levels were applied
    line = timeline.profile.skills["goto"].primitive("line")
    assert line.occurrence != base.skills["goto"].primitive("line").occurrence
    assert _check_every_segment(timeline, Detection(faults=tuple(faults), runs=(_run(),))) >= 5


def test_the_effective_profile_and_occurrence_are_carried() -> None:
    timeline = _score([_fault("F001", "line", 10.0, 20.0)])
    declared = load_profile()
    assert timeline.profile == declared
    line = next(o for o in timeline.occurrence if o.primitive == "line")
    assert (line.episodes, line.declared) == (
        1,
        declared.skills["goto"].primitive("line").occurrence,
    )
    assert timeline.ran == frozenset({"goto"}) == timeline.assessed
