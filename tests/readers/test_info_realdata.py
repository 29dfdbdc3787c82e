"""``info`` on every real recording and shipped sample: no bogus finding, and the index is true.

Each recording ``batch`` would find under ``../shared/realdata`` and ``sample_logs`` is described
without a profile: no GAP finding shorter than ``MIN_GAP_S``, at most one per topic, no rate
above ``MAX_RATE_HZ``, none at all on the samples; and where the log times came from the
recording's index, they are exactly the times reading every message gives.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from safety_audit.batch import find_missions
from safety_audit.errors import LogReadError, SafetyAuditWarning
from safety_audit.readers import describe, open_log
from safety_audit.readers._gaps import MAX_RATE_HZ, MIN_GAP_S
from safety_audit.readers._info import SCANNED, _scan
from safety_audit.readers._summary import indexed_times
from safety_audit.readers._types import IntegrityKind

ROOT = Path(__file__).resolve().parents[2]
REALDATA = ROOT.parent / "shared" / "realdata"
SAMPLES = ROOT / "sample_logs"
NS = 1_000_000_000


def _recordings() -> list[str]:
    roots = [p for p in (REALDATA, SAMPLES) if p.is_dir()]
    return sorted(m.path for m in find_missions(roots))


RECORDINGS = _recordings()
IDS = [
    str(Path(p).relative_to(ROOT.parent)) if ROOT.parent in Path(p).parents else p
    for p in RECORDINGS
]


def _describe(path: str):  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)
        try:
            return describe(path, progress=False)
        except LogReadError:
            return None


@pytest.mark.parametrize("path", RECORDINGS, ids=IDS)
def test_no_bogus_finding(path: str) -> None:
    summary = _describe(path)
    if summary is None:
        return  # refused in one line: the reader tests hold what it says
    for topic in summary.topics:
        assert topic.rate_hz is None or 0 < topic.rate_hz <= MAX_RATE_HZ, topic
    gaps = [i for i in summary.integrity if i.kind is IntegrityKind.GAP]
    for gap in gaps:
        assert gap.end_ns - gap.start_ns >= MIN_GAP_S * NS, gap
    per_topic = [g.topic for g in gaps]
    assert len(per_topic) == len(set(per_topic)), per_topic
    if Path(path).is_relative_to(SAMPLES):
        assert gaps == [], gaps  # the samples hold no silence (the event topic is an event)


@pytest.mark.parametrize("path", RECORDINGS, ids=IDS)
def test_index_times_are_the_messages_times(path: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)
        try:
            source = open_log(path)
        except LogReadError:
            return
        with source:
            indexed = indexed_times(source)
            if indexed is None:
                return
            scanned = _scan(source, False)
    assert set(indexed.times) == set(scanned)
    for topic, times in scanned.items():
        np.testing.assert_array_equal(indexed.times[topic], times, err_msg=topic)


def test_the_big_formats_are_read_from_their_index() -> None:
    if not REALDATA.is_dir():
        pytest.skip("real recordings not available")
    for relative in (
        "ros1/plotjuggler/tilt_laser.bag",
        "mcap/evo/nav2_turtlebot.mcap",
        "ros2/rosbag2/wbag_mcap_split",
        "ros2/rosbag2/wbag_sqlite3_split",
    ):
        summary = _describe(str(REALDATA / relative))
        assert summary is not None
        assert summary.timing_source != SCANNED, relative


def test_tilt_laser_has_no_flood() -> None:
    """1,434 findings before ("silent for 0.099 s (expected period 0.001 s)"): its publishers
    send pairs of messages within a millisecond every 100 ms, and its longest silence is 0.68 s."""
    path = REALDATA / "ros1" / "plotjuggler" / "tilt_laser.bag"
    if not path.is_file():
        pytest.skip("real recordings not available")
    summary = _describe(str(path))
    assert summary is not None
    assert len(summary.integrity) <= 20
    assert [i for i in summary.integrity if i.kind is IntegrityKind.GAP] == []
    assert max(t.max_gap_s for t in summary.topics) < MIN_GAP_S
