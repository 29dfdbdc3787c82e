"""The replay's reading of the score tables: the same R, UNKNOWN spans and S as pandas gave.

The replay once resolved UNKNOWN with pandas (``ffill().fillna(0.0)`` for ``hold``,
``fillna(worst)`` for ``worst``, a max over each skill's primitives), found the UNKNOWN spans
from a boolean Series and took the shared part of S with ``reindex``. It now does all of this
with numpy; pandas is the oracle here, over random timelines of the mission profile.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import numpy.typing as npt
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safety_audit.detectors._records import Detection, FaultRecord, Unknown
from safety_audit.domains import Availability, FaultSource, Persistence
from safety_audit.model.score import leite2018_score
from safety_audit.model.timeline import ScoreTimeline, known_sum, score
from safety_audit.profile import Profile, load_profile
from safety_audit.supervisor.replay import _held, _intervals, _on_grid, _replay_scores, replay

NS = 1_000_000_000
END = 200 * NS
MISSION = load_profile("zarco_mission")


def _bits(values: npt.ArrayLike) -> bytes:
    return np.ascontiguousarray(values, dtype=np.float64).tobytes()


def _pandas_replay_scores(
    scores: ScoreTimeline, profile: Profile
) -> tuple[pd.DataFrame, pd.Series]:
    """The replay's R and UNKNOWN rows as the pandas implementation computed them."""
    prim = scores.primitives.to_pandas()
    unknown = prim.isna()
    if profile.supervisor.unknown_policy == "hold":
        filled = prim.ffill().fillna(0.0)
    else:
        worst = {
            f"{skill.name}.{p.name}": leite2018_score(
                int(p.severity),
                int(p.extent),
                int(Availability.SINGULAR),
                int(Persistence.PERMANENT),
                int(p.occurrence),
            )
            for skill in profile.skills.values()
            for p in skill.primitives
        }
        filled = prim.fillna(pd.Series(worst))
    skills = {
        name: filled[[f"{name}.{p.name}" for p in skill.primitives]]
        .max(axis=1)
        .to_numpy(dtype=np.float64)
        for name, skill in profile.skills.items()
    }
    return pd.DataFrame(skills, index=prim.index), unknown.any(axis=1)


def _pandas_intervals(mask: pd.Series, end_ns: int) -> tuple[tuple[int, int], ...]:
    out: list[tuple[int, int]] = []
    start: int | None = None
    for t, flag in zip(mask.index.tolist(), mask.tolist(), strict=True):
        if flag and start is None:
            start = int(t)
        elif not flag and start is not None:
            out.append((start, int(t)))
            start = None
    if start is not None:
        out.append((start, end_ns))
    return tuple(out)


@st.composite
def timelines(draw: st.DrawFn) -> ScoreTimeline:
    """The mission profile's skills with random faults and UNKNOWN intervals, and policies."""
    coefficient = st.sampled_from([1.0, 1.0, 0.7, 1.3, 1 / 3])
    model = dataclasses.replace(
        MISSION.model,
        dedupe_shared_faults=draw(st.booleans()),
        coefficients={k: draw(coefficient) for k in MISSION.model.coefficients},
    )
    supervisor = dataclasses.replace(
        MISSION.supervisor, unknown_policy=draw(st.sampled_from(["hold", "worst"]))
    )
    profile = dataclasses.replace(MISSION, model=model, supervisor=supervisor)
    t = st.integers(min_value=0, max_value=END // NS)
    faults: list[FaultRecord] = []
    unknown: list[Unknown] = []
    for skill in profile.skills.values():
        for prim in skill.primitives:
            for _ in range(draw(st.integers(min_value=0, max_value=2))):
                start, stop = sorted((draw(t) * NS, draw(t) * NS))
                faults.append(
                    FaultRecord(
                        f"F{len(faults) + 1:03d}",
                        skill.name,
                        prim.name,
                        "r",
                        draw(st.sampled_from([Persistence.INTERMITTENT, Persistence.PERMANENT])),
                        draw(st.sampled_from([FaultSource.HARDWARE, FaultSource.SOFTWARE])),
                        start,
                        None if draw(st.booleans()) else max(stop, start + NS),
                    )
                )
            for _ in range(draw(st.integers(min_value=0, max_value=2))):
                start, stop = sorted((draw(t) * NS, draw(t) * NS))
                unknown.append(Unknown(skill.name, prim.name, start, max(stop, start + 1), "gap"))
    return score(Detection(faults=tuple(faults), unknown=tuple(unknown)), profile, 0, END)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(timelines())
def test_the_replay_reads_r_unknown_and_s_as_pandas_did(timeline: ScoreTimeline) -> None:
    profile = timeline.profile
    r, unknown = _replay_scores(timeline, profile)
    expect_r, expect_unknown = _pandas_replay_scores(timeline, profile)
    assert r.columns == tuple(expect_r.columns)
    np.testing.assert_array_equal(r.t_ns, expect_r.index.to_numpy())
    for name in r.columns:
        assert _bits(r[name]) == _bits(expect_r[name].to_numpy()), name
    assert unknown.tolist() == expect_unknown.tolist()
    spans = _intervals(r.t_ns, unknown, timeline.end_ns)
    assert spans == _pandas_intervals(expect_unknown, timeline.end_ns)
    skills = timeline.skills.to_pandas()
    tasks = timeline.tasks.to_pandas()
    for task in profile.tasks:
        counted = [s for s in task.skills if profile.skills[s].essential]
        summed = skills[counted].fillna(0.0).sum(axis=1)
        shared = (summed - tasks[task.name]).reindex(expect_r.index).to_numpy()
        mine = known_sum(timeline.skills, counted) - timeline.tasks[task.name]
        assert _bits(_on_grid(timeline.t_ns, mine, r.t_ns)) == _bits(shared)
    for task in replay(timeline, profile).tasks:
        assert task.unknown_intervals == spans


@pytest.mark.parametrize("seed", range(40))
def test_held_is_ffill_then_zero(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rows = int(rng.integers(0, 30))
    values = rng.integers(0, 100, size=rows) * rng.choice([1.0, 1 / 3, 0.1], size=rows)
    values[rng.random(rows) < float(rng.choice([0.0, 0.3, 0.8, 1.0]))] = np.nan
    expect = pd.Series(values).ffill().fillna(0.0).to_numpy()
    assert _bits(_held(values)) == _bits(expect)


@pytest.mark.parametrize("seed", range(40))
def test_intervals_are_the_series_loop(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rows = int(rng.integers(0, 30))
    t_ns = np.cumsum(rng.integers(1, 5, size=rows)).astype(np.int64)
    mask = rng.random(rows) < float(rng.choice([0.0, 0.3, 0.7, 1.0]))
    end = int(t_ns[-1]) + 3 if rows else 7
    expect = _pandas_intervals(pd.Series(mask, index=t_ns), end)
    assert _intervals(t_ns, mask, end) == expect


@pytest.mark.parametrize("seed", range(40))
def test_on_grid_is_reindex(seed: int) -> None:
    """The same grid gives the values; another gives them where a time is on both, else NaN."""
    rng = np.random.default_rng(seed)
    pool = np.arange(0, 40, dtype=np.int64)
    source = np.sort(rng.choice(pool, size=int(rng.integers(0, 20)), replace=False))
    target = source if seed % 4 == 0 else np.sort(rng.choice(pool, size=15, replace=False))
    values = rng.random(len(source))
    expect = pd.Series(values, index=source).reindex(target).to_numpy()
    assert _bits(_on_grid(source, values, target)) == _bits(expect)


def test_a_worst_policy_unknown_primitive_enters_at_its_maximum() -> None:
    det = Detection(faults=(), unknown=(Unknown("goto", "line", 10 * NS, 20 * NS, "no odom"),))
    supervisor = dataclasses.replace(MISSION.supervisor, unknown_policy="worst")
    profile = dataclasses.replace(MISSION, supervisor=supervisor)
    timeline = score(det, profile, 0, END)
    r, unknown = _replay_scores(timeline, profile)
    line = profile.skills["goto"].primitive("line")
    top = leite2018_score(
        int(line.severity),
        int(line.extent),
        int(Availability.SINGULAR),
        int(Persistence.PERMANENT),
        int(line.occurrence),
    )
    assert top > 0.0
    assert r["goto"].tolist() == [0.0, top, 0.0]
    assert unknown.tolist() == [False, True, False]
