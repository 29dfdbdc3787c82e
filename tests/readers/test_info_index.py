"""``describe`` reads log times from the index where there is one, and scans where there is not.

One synthetic Zarco recording, with the odometry silent for a while, is written in every form:
MCAP with a summary, MCAP without one (or without message indexes), a ROS 1 bag, rosbag2 bags
with sqlite3 and MCAP storage; every form must give the same topics, counts and findings, and
say where its times came from. With the profile, a mapped topic's gaps are the audit's GAP
records exactly.
"""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from mcap.writer import IndexType
from rosbags.rosbag2 import StoragePlugin

from safety_audit.errors import LogReadError, SafetyAuditWarning
from safety_audit.profile import load_profile
from safety_audit.readers import _progress, describe, extract_signals, open_log
from safety_audit.readers._info import SCANNED
from safety_audit.readers._types import IntegrityKind

ZARCO = load_profile("zarco")
SILENT = {"odom": (3.0, 7.0)}


@pytest.fixture
def recs(rec):  # type: ignore[no-untyped-def]
    return rec.zarco(12.0, silent=SILENT)


def _forms(rec, recs) -> dict[str, tuple[Path, str]]:  # type: ignore[no-untyped-def]
    return {
        "mcap": (rec.mcap(recs), "MCAP summary and message indexes"),
        # chunk indexes but no message indexes: counted chunk by chunk, the times are not there
        "mcap-unindexed": (rec.mcap(recs, "plain.mcap", index_types=IndexType.CHUNK), SCANNED),
        "mcap-no-summary": (rec.mcap(recs, "bare.mcap", use_statistics=False), SCANNED),
        "ros1": (rec.ros1(recs, chunk_bytes=20_000), "ROS 1 bag index"),
        "ros2-sqlite3": (rec.ros2(recs, "bag_db3"), "rosbag2 metadata and sqlite timestamps"),
        "ros2-mcap": (
            rec.ros2(recs, "bag_mcap", storage=StoragePlugin.MCAP),
            "rosbag2 metadata and MCAP message indexes",
        ),
    }


def test_every_form_gives_the_same_summary(rec, recs) -> None:  # type: ignore[no-untyped-def]
    results = {}
    for form, (path, source) in _forms(rec, recs).items():
        summary = describe(path, progress=False)
        assert summary.timing_source == source, form
        results[form] = summary
    reference = results["mcap"]
    odom = next(t for t in reference.topics if t.topic == "/zarco/odom")
    assert odom.timing == "periodic"
    (gap,) = [i for i in reference.integrity if i.kind is IntegrityKind.GAP]
    assert gap.topic == "/zarco/odom"
    assert (gap.end_ns - gap.start_ns) / 1e9 == pytest.approx(4.0 + 0.02)
    for form, summary in results.items():
        assert summary.message_count == len(recs), form
        assert (summary.start_ns, summary.end_ns) == (reference.start_ns, reference.end_ns), form
        assert [(t.topic, t.count, t.gaps, t.timing) for t in summary.topics] == [
            (t.topic, t.count, t.gaps, t.timing) for t in reference.topics
        ], form
        assert [i for i in summary.integrity if i.kind is IntegrityKind.GAP] == [gap], form


def test_with_the_profile_the_gaps_are_the_audits(rec, recs) -> None:  # type: ignore[no-untyped-def]
    path = rec.mcap(recs)
    audit = [i for i in extract_signals(path, ZARCO).integrity if i.kind is IntegrityKind.GAP]
    info = [i for i in describe(path, ZARCO).integrity if i.kind is IntegrityKind.GAP]
    assert audit
    assert info == audit
    odom = next(t for t in describe(path, ZARCO).topics if t.topic == "/zarco/odom")
    assert odom.timing == "profile"
    assert odom.profile_signal == "odom"


def test_a_scan_draws_a_progress_bar(
    rec,
    recs,
    monkeypatch: pytest.MonkeyPatch,  # type: ignore[no-untyped-def]
) -> None:
    path = rec.mcap(recs, "bare.mcap", use_statistics=False)
    monkeypatch.setattr(_progress, "_DELAY_S", 0.0)
    monkeypatch.setattr(_progress, "_INTERVAL_S", 0.0)
    stream = io.StringIO()
    monkeypatch.setattr(_progress.sys, "stderr", stream)
    assert describe(path, progress=True).timing_source == SCANNED
    drawn = stream.getvalue()
    assert "reading 'bare.mcap' [" in drawn
    assert drawn.endswith("\r")  # erased at the end
    stream.truncate(0)
    describe(path, progress=None)  # not a terminal: nothing
    assert stream.getvalue() == ""
    describe(rec.mcap(recs), progress=True)  # read from its index: nothing to show
    assert stream.getvalue() == ""


def test_open_log_refuses_a_folder_of_mcap_recordings_but_reads_a_bag(
    rec,
    tmp_path: Path,  # type: ignore[no-untyped-def]
) -> None:
    """A folder is one bag only as is_recording tells it (or with one MCAP file, as before)."""
    recs = rec.zarco(1.0)
    folder = tmp_path / "two"
    folder.mkdir()
    rec.mcap(recs, "two/a.mcap")
    rec.mcap(recs, "two/b.mcap")
    with pytest.raises(LogReadError, match=r": a folder of 2 MCAP recordings, not one bag"):
        open_log(folder)
    (tmp_path / "lone").mkdir()
    rec.mcap(recs, "lone/talker.mcap")  # one recording either way: read as before
    (tmp_path / "splits").mkdir()
    rec.mcap(recs, "splits/run_0.mcap")
    rec.mcap(recs, "splits/run_1.mcap")  # named as one bag's splits: one bag
    for bag, count in ((tmp_path / "lone", len(recs)), (tmp_path / "splits", 2 * len(recs))):
        with pytest.warns(SafetyAuditWarning, match="metadata.yaml is missing"):
            source = open_log(bag)
        with source:
            assert sum(1 for _ in source.iter_messages()) == count


@pytest.mark.parametrize("seed", range(40))
def test_a_damaged_message_index_is_never_believed(rec, seed: int) -> None:  # type: ignore[no-untyped-def]
    """Message indexes lie outside the summary's CRC: bytes flipped in them are checked.

    What the checks cannot see (a time changed inside its chunk's span, an offset) is taken as
    written: at most the flipped times differ from the messages' own.
    """
    import numpy as np  # noqa: PLC0415
    from mcap.reader import make_reader  # noqa: PLC0415

    from safety_audit.readers._info import _scan  # noqa: PLC0415
    from safety_audit.readers._summary import indexed_times  # noqa: PLC0415

    path = rec.mcap(rec.zarco(6.0), chunk_size=4096)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    spans = [
        (c.chunk_start_offset + c.chunk_length, c.message_index_length)
        for c in summary.chunk_indexes
    ]
    rng = np.random.default_rng(seed)
    data = bytearray(path.read_bytes())
    flips = int(rng.integers(1, 6))
    for _ in range(flips):
        start, length = spans[int(rng.integers(len(spans)))]
        at = start + int(rng.integers(length))
        data[at] = (data[at] + int(rng.integers(1, 256))) % 256
    path.write_bytes(bytes(data))
    with open_log(path) as source:
        indexed = indexed_times(source)
        scanned = _scan(source, False)
    if indexed is not None:
        assert set(indexed.times) == set(scanned)
        differ = 0
        for topic, times in scanned.items():
            got = indexed.times[topic]
            assert len(got) == len(times)
            assert bool(np.all(np.diff(got) >= 0))
            differ += int(np.count_nonzero(~np.isin(got, times)))
        assert differ <= flips  # each flipped byte changes one time at most
    describe(path, progress=False)  # never raises
