"""The library path's row lists are made on its first row: a topic the fast path reads has none."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from safety_audit.readers import _extract, extract_signals

from .test_fast_path import ZARCO

SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "zarco_nominal.mcap"


def test_a_buffer_holds_no_rows_before_the_library_adds_one() -> None:
    plan = _extract._compile(ZARCO)[0]
    buf = _extract._Buffer(plan, 100_000)
    assert buf.capacity == 0
    assert buf.log_ns == []
    assert buf.stamp_ns == []
    assert all(column == [] for column in buf.columns)
    assert buf.rows().n == 0


@pytest.mark.parametrize("expected", [0, 1, 3, 100_000])
def test_the_library_path_grows_from_the_expected_count(
    monkeypatch: pytest.MonkeyPatch, expected: int
) -> None:
    """Whatever count a file declares (too few, none, far too many), the rows are the same."""
    real = _extract._Buffer.__init__

    def declared(self: _extract._Buffer, plan: _extract._Plan, _: int) -> None:
        real(self, plan, expected)

    fast = extract_signals(SAMPLE, ZARCO, progress=False)
    monkeypatch.setattr(_extract, "_INITIAL_CAPACITY", 1)
    monkeypatch.setattr(_extract._Buffer, "__init__", declared)
    slow = extract_signals(SAMPLE, ZARCO, progress=False, fast=False)
    assert fast.frames.keys() == slow.frames.keys()
    for name, frame in fast.frames.items():
        other = slow.frames[name]
        assert np.array_equal(frame.t_ns, other.t_ns)
        assert frame.columns == other.columns
        for column in frame.columns:
            a, b = frame[column], other[column]
            assert a.dtype == b.dtype
            if a.dtype == object:
                assert list(a) == list(b)
            else:
                assert np.array_equal(a, b, equal_nan=True)
