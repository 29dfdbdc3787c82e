"""Occurrence, declared and observed: episodes per hour of skill time, mapped to the four levels."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from safety_audit.detectors._records import Detection, FaultRecord, SkillRun
from safety_audit.domains import FaultSource, Occurrence, Persistence
from safety_audit.model.occurrence import level_of_rate, observed_occurrence, scoring_profile
from safety_audit.model.score import leite2018_score
from safety_audit.model.timeline import score
from safety_audit.profile import Profile, parse_profile

NS = 1_000_000_000
HOUR = 3600 * NS
BOUNDS = (0.5, 2.0, 10.0)

DOC: dict[str, Any] = {
    "name": "t",
    "signals": {"x": {"topic": "/x", "type": "std_msgs/msg/Float64", "fields": {"v": "data"}}},
    "tasks": [{"name": "t", "skills": ["s"]}],
    "skills": {
        "s": {
            "primitives": {
                "p": {
                    "severity": 6,
                    "extent": 2,
                    "occurrence": 1,
                    "chi_by_source": {"hardware": 2},
                },
                "q": {"severity": 2, "extent": 1, "occurrence": 4},
            }
        }
    },
}


def profile(**model: object) -> Profile:
    doc = dict(DOC)
    if model:
        doc["model"] = model
    return parse_profile(yaml.safe_dump(doc))


def fault(i: int, t_s: float, rule: str = "limit", primitive: str = "p") -> FaultRecord:
    return FaultRecord(
        id=f"F{i:03d}",
        skill="s",
        primitive=primitive,
        rule=rule,
        persistence=Persistence.INTERMITTENT,
        source=FaultSource.HARDWARE,
        raised_ns=round(t_s * NS),
        cleared_ns=round((t_s + 1) * NS),
    )


def runs(*spans_h: tuple[float, float]) -> tuple[SkillRun, ...]:
    return tuple(
        SkillRun("s", "t", i, round(a * HOUR), round(b * HOUR), {})
        for i, (a, b) in enumerate(spans_h)
    )


@pytest.mark.parametrize(
    ("rate", "level"),
    [
        (0.0, Occurrence.VERY_LOW),
        (0.5, Occurrence.VERY_LOW),
        (0.500001, Occurrence.LOW),
        (2.0, Occurrence.LOW),
        (2.1, Occurrence.HIGH),
        (10.0, Occurrence.HIGH),
        (10.5, Occurrence.RELATIVELY_HIGH),
        (1e6, Occurrence.RELATIVELY_HIGH),
    ],
)
def test_rates_map_to_levels_at_inclusive_upper_bounds(rate: float, level: Occurrence) -> None:
    assert level_of_rate(rate, BOUNDS) is level


@given(st.floats(0, 1e4), st.floats(0, 1e4))
def test_a_higher_rate_is_never_a_lower_level(a: float, b: float) -> None:
    lo, hi = sorted((a, b))
    assert level_of_rate(lo, BOUNDS) <= level_of_rate(hi, BOUNDS)


def test_episodes_per_hour_of_skill_time_not_of_recording_time() -> None:
    # Two runs of half an hour each, inside a 10-hour recording: one hour of skill time.
    detection = Detection(
        faults=(fault(1, 10), fault(2, 20), fault(3, 30), fault(4, 40, rule="timeout")),
        runs=runs((0.0, 0.5), (9.0, 9.5)),
    )
    (p, q) = observed_occurrence(detection, profile(), end_ns=10 * HOUR)
    assert (p.primitive, p.episodes, p.skill_hours) == ("p", 3, 1.0)  # the timeout is no episode
    assert p.rate_per_h == 3.0
    assert p.observed is Occurrence.HIGH
    assert p.declared is Occurrence.VERY_LOW
    assert p.worse_than_declared
    assert (q.episodes, q.observed, q.worse_than_declared) == (0, Occurrence.VERY_LOW, False)


def test_a_skill_that_never_ran_has_no_observed_level() -> None:
    (p, _) = observed_occurrence(Detection(faults=()), profile(), end_ns=HOUR)
    assert p.observed is None
    assert p.rate_per_h is None
    assert not p.worse_than_declared


def test_a_run_still_going_at_the_end_counts_to_the_end() -> None:
    run = SkillRun("s", "t", 0, 0, None, {})
    detection = Detection(faults=(fault(1, 5),), runs=(run,))
    (p, _) = observed_occurrence(detection, profile(), end_ns=2 * HOUR)
    assert p.skill_hours == 2.0
    assert p.observed is Occurrence.VERY_LOW  # 0.5 per hour


def test_scores_use_the_declared_level_unless_asked() -> None:
    detection = Detection(
        faults=tuple(fault(i, 60.0 * i) for i in range(1, 13)),  # 12 in one hour: Relatively high
        runs=runs((0.0, 1.0)),
    )
    declared = profile()
    observed = profile(occurrence="observed")
    assert scoring_profile(detection, declared, HOUR) is declared
    changed = scoring_profile(detection, observed, HOUR)
    assert changed.skills["s"].primitive("p").occurrence is Occurrence.RELATIVELY_HIGH
    assert changed.skills["s"].primitive("q").occurrence is Occurrence.VERY_LOW
    at = 60 * NS + 1
    by_declared = score(detection, declared, 0, HOUR).primitives.to_pandas()["s.p"].asof(at)
    by_observed = score(detection, observed, 0, HOUR).primitives.to_pandas()["s.p"].asof(at)
    assert by_declared == leite2018_score(6, 2, 2, 1, 1)  # 12 x (2 + 1) = 36
    assert by_observed == leite2018_score(6, 2, 2, 1, 4)  # 12 x (2 + 4) = 72


def test_observed_scoring_keeps_the_declared_level_where_nothing_ran() -> None:
    observed = profile(occurrence="observed")
    same = scoring_profile(Detection(faults=()), observed, HOUR)
    assert dataclasses.asdict(same.skills["s"]) == dataclasses.asdict(observed.skills["s"])
