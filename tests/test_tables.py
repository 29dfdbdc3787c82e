"""The pipeline's tables against pandas, the library they stand in for."""

from __future__ import annotations

import math
import random

import numpy as np
import pandas as pd
import pytest

from safety_audit.tables import Table, as_numbers, distinct


def _value(rng: random.Random) -> object:
    """One value of any kind a decoded field or a user's column can hold."""
    number = rng.choice([0.0, -0.0, 1.5, -2.25e-300, 3e300, math.inf, -math.inf, math.nan])
    kinds: list[object] = [
        number,
        rng.randint(-(2**70), 2**70),
        rng.random() < 0.5,
        np.float32(rng.random()),
        np.int16(rng.randint(-300, 300)),
        None,
        f"{rng.uniform(-1e6, 1e6):.{rng.randint(0, 9)}g}",
        rng.choice(
            ["", " ", "abc", "1,5", "0x10", "1_000", "--1", "1e", "e3", "nan", "NaN", "inf"]
        ),
        rng.choice(
            ["-inf", "Infinity", "+5", ".5", "5.", "\t3\n", " 7 ", "None", "True", "\u0661"]
        ),
        rng.choice([b"1", b"2.5", b"x", b"\xff"]),
        (1.0,),
    ]
    return rng.choice(kinds)


@pytest.mark.parametrize("seed", range(40))
def test_as_numbers_is_pandas_to_numeric_with_coerce(seed: int) -> None:
    rng = random.Random(seed)
    values = [_value(rng) for _ in range(rng.randint(1, 60))]
    column = np.empty(len(values), dtype=object)
    column[:] = values
    ours = as_numbers(column)
    theirs = np.empty(len(values))
    for i, value in enumerate(values):  # one at a time: pandas refuses a whole column of tuples
        single = np.empty(1, dtype=object)
        single[0] = value
        try:
            theirs[i] = pd.to_numeric(pd.Series(single), errors="coerce").to_numpy(float)[0]
        except (TypeError, ValueError):
            theirs[i] = math.nan
    np.testing.assert_array_equal(ours, theirs, err_msg=repr(values))


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int64, np.uint8, np.bool_])
def test_as_numbers_converts_numeric_arrays_whole(dtype: type) -> None:
    values: np.ndarray = np.asarray([0, 1, 1, 0, 1], dtype=dtype)
    ours = as_numbers(values)
    assert ours.dtype == np.float64
    np.testing.assert_array_equal(ours, pd.to_numeric(pd.Series(values)).to_numpy(float))


def _table(rng: np.random.Generator, n: int) -> Table:
    t_ns = np.sort(rng.integers(-(10**12), 10**12, n))
    text = np.empty(n, dtype=object)
    text[:] = [f"s{int(v)}" for v in rng.integers(0, 5, n)]
    return Table(
        t_ns,
        {"x": rng.normal(size=n), "n": rng.integers(0, 9, n), "ok": rng.random(n) < 0.5, "s": text},
    )


@pytest.mark.parametrize("seed", range(20))
def test_a_table_slices_in_time_as_a_frame_does(seed: int) -> None:
    rng = np.random.default_rng(seed)
    table = _table(rng, int(rng.integers(0, 50)))
    frame = table.to_pandas()
    assert frame.index.name == "t_ns"
    assert list(frame.columns) == list(table.columns)
    assert [frame[c].dtype for c in frame.columns] == [table[c].dtype for c in table.columns]
    for _ in range(10):
        start, stop = sorted(int(v) for v in rng.integers(-(10**12), 10**12, 2))
        if len(table) and rng.random() < 0.5:  # an edge on a sample's own time
            start = int(table.t_ns[int(rng.integers(0, len(table)))])
        part = table.between(start, stop)
        expected = frame[(frame.index >= start) & (frame.index <= stop)]
        pd.testing.assert_frame_equal(part.to_pandas(), expected)


def test_a_frame_is_a_copy_and_a_slice_is_a_view() -> None:
    table = _table(np.random.default_rng(0), 10)
    frame = table.to_pandas()
    frame.loc[frame.index[0], "x"] = 99.0
    assert table["x"][0] != 99.0
    part = table.rows(2, 5)
    assert np.shares_memory(part["x"], table["x"])
    assert len(part) == 3
    assert part.columns == table.columns
    assert "x" in part
    assert "y" not in part
    assert table.get("y") is None
    assert list(table) == list(table.columns)


def test_a_column_of_another_length_is_refused() -> None:
    with pytest.raises(ValueError, match="column 'x' has shape"):
        Table([1, 2, 3], {"x": [1.0, 2.0]})
    with pytest.raises(ValueError, match="1-d"):
        Table([[1, 2]], {})
    assert len(Table.empty()) == 0
    assert Table.empty().to_pandas().empty


@pytest.mark.parametrize("seed", range(40))
def test_distinct_is_numpy_unique(seed: int) -> None:
    """Sorted distinct values of integer arrays of every width and sign, as ``np.unique``."""
    rng = np.random.default_rng(seed)
    dtype = [np.int64, np.int32, np.uint64, np.uint32, np.int8, np.uint8][seed % 6]
    info = np.iinfo(dtype)
    n = int(rng.integers(0, 60))
    spread = int(rng.integers(1, 10))
    values = rng.integers(0, spread, size=n).astype(dtype)
    if seed % 3 == 0 and n:  # the extremes of the type
        values[rng.integers(0, n, size=min(n, 3))] = [info.min, info.max, info.min][: min(n, 3)]
    shape = (n,) if seed % 4 else (1, n)
    got = distinct(values.reshape(shape))
    want = np.unique(values)
    assert got.dtype == want.dtype
    assert got.tolist() == want.tolist()


def test_distinct_of_nothing_and_of_one() -> None:
    assert distinct(np.zeros(0, dtype=np.int64)).tolist() == []
    assert distinct(np.array([7], dtype=np.int64)).tolist() == [7]
    assert distinct(np.array([3, 3, 3], dtype=np.int64)).tolist() == [3]
