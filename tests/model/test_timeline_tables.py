"""The score timeline's tables: numpy columns on one grid, the same bits as the pandas frames.

The timeline once held pandas DataFrames and summed S with ``fillna(0.0).sum(axis=1)``; it now
holds `Table`s and sums with numpy. These check, over random timelines, that every number is
the one pandas gives (pandas is the oracle here, the library no longer imports it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safety_audit.detectors._records import Detection, FaultRecord, Unknown
from safety_audit.domains import FaultSource, Persistence
from safety_audit.model.timeline import ScoreTimeline, known_sum, score
from safety_audit.profile import Profile, parse_profile
from safety_audit.tables import Table

NS = 1_000_000_000
END = 100 * NS
COEFFICIENTS = ("severity", "extent", "availability", "persistence", "occurrence")


def _bits(values: npt.ArrayLike) -> bytes:
    return np.ascontiguousarray(values, dtype=np.float64).tobytes()


def _pandas_sum(table: Table, names: list[str]) -> npt.NDArray[np.float64]:
    """S as the timeline summed it with pandas."""
    frame = pd.DataFrame(
        {name: table[name] for name in table.columns},
        index=pd.Index(table.t_ns, name="t_ns"),
    )
    summed: npt.NDArray[np.float64] = frame[names].fillna(0.0).sum(axis=1).to_numpy()
    return summed


def _column(rng: np.random.Generator, rows: int, nan: float) -> npt.NDArray[np.float64]:
    kind = int(rng.integers(0, 3))
    if kind == 0:  # scores of the paper: small integers
        values = rng.integers(0, 121, size=rows).astype(np.float64)
    elif kind == 1:  # coefficients other than 1: products of inexact factors
        values = rng.integers(0, 121, size=rows) * rng.choice([0.1, 1 / 3, 1.1 * 0.7, 1.7], rows)
    else:  # any magnitude, where the order of the additions shows in the last bit
        values = rng.random(rows) * 10.0 ** rng.integers(-8, 9, size=rows)
    values[rng.random(rows) < nan] = np.nan
    return values


@pytest.mark.parametrize("rows", [1, 2, 3, 7, 8, 9, 64, 1000])
@pytest.mark.parametrize("columns", [1, 2, 7, 8, 9, 16, 33])
def test_known_sum_is_the_pandas_sum_to_the_bit(rows: int, columns: int) -> None:
    """One row and 8+ columns is the case pandas adds pairwise: a plain loop differs there."""
    rng = np.random.default_rng(rows * 100 + columns)
    for _ in range(20):
        names = [f"s{i}" for i in range(columns)]
        table = Table(
            np.arange(rows, dtype=np.int64) * NS,
            {name: _column(rng, rows, nan=float(rng.choice([0.0, 0.2, 1.0]))) for name in names},
        )
        for chosen in (names, list(rng.permutation(names)[: max(1, columns // 2)])):
            before = {name: table[name].copy() for name in table.columns}
            assert _bits(known_sum(table, chosen)) == _bits(_pandas_sum(table, chosen))
            for name in table.columns:  # the NaN it counts as 0 stay NaN in the table
                assert _bits(table[name]) == _bits(before[name])


PRIMITIVE = {"severity": 6, "extent": 2, "occurrence": 1, "chi_by_source": {"hardware": 2}}


def _profile(
    skills: list[tuple[str, int, bool]],
    *,
    coefficients: dict[str, float],
    dedupe: bool,
    primitives: dict[str, dict[str, Any]] | None = None,
) -> Profile:
    """Skills (name, how many primitives, essential) in two tasks; ``primitives`` by skill."""
    names = [name for name, _, _ in skills]
    doc: dict[str, Any] = {
        "name": "t",
        "signals": {"x": {"topic": "/x", "type": "std_msgs/msg/Float64", "fields": {"v": "data"}}},
        "tasks": [{"name": "all", "skills": names}, {"name": "some", "skills": names[::2]}],
        "skills": {
            name: {
                "essential": essential,
                "primitives": {
                    f"p{k}": (primitives or {}).get(name, PRIMITIVE) for k in range(count)
                },
            }
            for name, count, essential in skills
        },
        "model": {"coefficients": coefficients, "dedupe_shared_faults": dedupe},
    }
    return parse_profile(yaml.safe_dump(doc))


@st.composite
def timelines(draw: st.DrawFn) -> ScoreTimeline:
    """Random skills, faults and UNKNOWN intervals; one grid row when nothing changes."""
    count = draw(st.integers(min_value=1, max_value=12))
    skills = [
        (f"k{i:02d}", draw(st.integers(min_value=1, max_value=3)), draw(st.booleans()))
        for i in range(count)
    ]
    unit = draw(st.booleans())
    factor = st.sampled_from([0.7, 0.9, 1.1, 1.3, 1.7, 1 / 3])
    coefficients = {k: 1.0 if unit else draw(factor) for k in COEFFICIENTS}
    profile = _profile(skills, coefficients=coefficients, dedupe=draw(st.booleans()))
    steady = draw(st.booleans())  # faults from the start, never cleared: a one-row grid
    t = st.integers(min_value=0, max_value=END // NS)
    faults: list[FaultRecord] = []
    unknown: list[Unknown] = []
    for name, primitives, _ in skills:
        for k in range(primitives):
            for _ in range(draw(st.integers(min_value=0, max_value=2))):
                start, stop = sorted((draw(t) * NS, draw(t) * NS))
                permanent = draw(st.booleans())
                faults.append(
                    FaultRecord(
                        f"F{len(faults) + 1:03d}",
                        name,
                        f"p{k}",
                        "r",
                        Persistence.PERMANENT if permanent else Persistence.INTERMITTENT,
                        draw(st.sampled_from([FaultSource.HARDWARE, FaultSource.SOFTWARE])),
                        0 if steady else start,
                        None if steady or draw(st.booleans()) else max(stop, start + NS),
                    )
                )
            if not steady and draw(st.booleans()):
                start, stop = sorted((draw(t) * NS, draw(t) * NS))
                unknown.append(Unknown(name, f"p{k}", start, max(stop, start + NS), "gap"))
    return score(Detection(faults=tuple(faults), unknown=tuple(unknown)), profile, 0, END)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(timelines())
def test_the_tables_are_the_frames_the_timeline_held(timeline: ScoreTimeline) -> None:
    profile = timeline.profile
    order = profile.skill_order()
    grid = timeline.t_ns
    assert grid.dtype == np.int64
    assert bool(np.all(np.diff(grid) > 0))
    expected = {
        "primitives": (
            tuple(f"{s}.{p.name}" for s in order for p in profile.skills[s].primitives),
            np.float64,
        ),
        "skills": (order, np.float64),
        "argmax": (order, np.object_),
        "partial_unknown": (order, np.bool_),
        "tasks": (tuple(t.name for t in profile.tasks), np.float64),
        "level_codes": (order, np.int8),
    }
    for attribute, (columns, dtype) in expected.items():
        table = getattr(timeline, attribute)
        assert isinstance(table, Table), attribute
        assert table.t_ns is grid, attribute
        assert table.columns == columns, attribute
        for name in columns:
            assert table[name].dtype == dtype, (attribute, name)
            assert table[name].shape == grid.shape, (attribute, name)
    for name in order:
        r = timeline.skills[name]
        known = ~np.isnan(r)
        assert (timeline.argmax[name][~known] == "").all()
        assert (timeline.level_codes[name][~known] == -1).all()
        assert (timeline.level_codes[name][known] >= 0).all()
    if not profile.model.dedupe_shared_faults:
        for task in profile.tasks:
            counted = [s for s in task.skills if profile.skills[s].essential]
            expect = _pandas_sum(timeline.skills, counted) if counted else np.zeros(len(grid))
            assert _bits(timeline.tasks[task.name]) == _bits(expect), task.name


def test_a_one_row_timeline_of_many_skills_sums_as_pandas_did() -> None:
    """Nine essential skills, inexact scores, nothing changing: S is pandas' pairwise sum."""
    skills = [(f"k{i}", 1, True) for i in range(9)]
    coefficients = dict(zip(COEFFICIENTS, (1.1, 0.9, 0.7, 1.3, 1 / 3), strict=True))
    primitives = {
        name: PRIMITIVE | {"severity": (2, 6)[i % 2], "extent": 1 + i % 2, "occurrence": 1 + i % 4}
        for i, (name, _, _) in enumerate(skills)
    }
    profile = _profile(skills, coefficients=coefficients, dedupe=False, primitives=primitives)
    faults = tuple(
        FaultRecord(
            f"F{i:03d}",
            name,
            "p0",
            "r",
            Persistence.PERMANENT if i % 2 else Persistence.INTERMITTENT,
            FaultSource.HARDWARE if i % 3 else FaultSource.SOFTWARE,
            0,
            None,
        )
        for i, (name, _, _) in enumerate(skills)
    )
    timeline = score(Detection(faults=faults), profile, 0, END)
    assert len(timeline.t_ns) == 1
    names = list(profile.skill_order())
    assert _bits(timeline.tasks["all"]) == _bits(_pandas_sum(timeline.skills, names))


def test_levels_is_a_copy_on_the_same_grid() -> None:
    profile = _profile([("a", 2, True)], coefficients={}, dedupe=False)
    fault = FaultRecord(
        "F001", "a", "p1", "r", Persistence.INTERMITTENT, FaultSource.HARDWARE, 10 * NS, 20 * NS
    )
    timeline = score(Detection(faults=(fault,)), profile, 0, END)
    levels = timeline.levels()
    assert isinstance(levels, Table)
    assert levels.columns == timeline.level_codes.columns == ("a",)
    np.testing.assert_array_equal(levels.t_ns, timeline.t_ns)
    np.testing.assert_array_equal(levels["a"], timeline.level_codes["a"])
    assert levels["a"].dtype == np.int8
    levels["a"][:] = 4
    levels.t_ns[:] = 0
    assert timeline.level_codes["a"].tolist() == [0, 2, 0]
    assert timeline.t_ns.tolist() == [0, 10 * NS, 20 * NS]
