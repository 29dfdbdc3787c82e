"""simulate tells its progress: steps simulated, then messages written, each rising to its end."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from safety_audit import sim
from safety_audit.readers import Progress


@pytest.mark.parametrize("fmt", ["mcap", "ros1"])
def test_progress_rises_through_both_stages(tmp_path: Path, fmt: sim.Format) -> None:
    calls: list[tuple[str, int, int]] = []
    out = tmp_path / ("x.mcap" if fmt == "mcap" else "x.bag")
    result = sim.simulate("battery_sag", out, fmt=fmt, progress=lambda *c: calls.append(c))
    stages = [c[0] for c in calls]
    assert stages == sorted(stages, key=["simulating", "writing"].index)  # in order, once each
    assert set(stages) == {"simulating", "writing"}
    for stage in ("simulating", "writing"):
        done = [d for s, d, _ in calls if s == stage]
        totals = {t for s, _, t in calls if s == stage}
        assert len(totals) == 1
        assert done == sorted(done)
        assert done[0] == 0
        assert all(0 <= d <= next(iter(totals)) for d in done)
    written = [(d, t) for s, d, t in calls if s == "writing"]
    assert written[-1][0] == written[-1][1] == sum(result.message_counts.values())
    # The recording is the one written without a progress callback.
    plain = tmp_path / ("y.mcap" if fmt == "mcap" else "y.bag")
    sim.simulate("battery_sag", plain, fmt=fmt)
    assert out.read_bytes() == plain.read_bytes()


def test_the_bar_draws_on_a_terminal_and_is_erased() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Tty()
    with Progress(10, "writing x", stream=stream) as bar:
        bar._next = 0.0  # draw now, not after the first half second
        bar.advance(5)
        assert "writing x [" in stream.getvalue()
    assert stream.getvalue().endswith("\r")
