"""The fast path's byte gathering and its chunk scans (MCAP, ROS 1), one group ahead on a thread.

``gather_rows`` must be exactly ``buf[starts[:, None] + np.arange(width)]`` (values, shape and
bounds), and the scan must give the same groups with its worker thread as without, read under
the caller's memory budget (the worker runs in a copy of the caller's context), and leave no
thread behind when its reader stops early.
"""

from __future__ import annotations

import io
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import SeekingReader

from safety_audit.readers import _fast, _mcap_scan, _ros1_scan, _sqlite_scan, open_log
from safety_audit.readers._decode import decompression_limit, memory_budget
from safety_audit.readers._fastcdr import gather_rows
from safety_audit.readers._mcap_scan import scan_chunks
from safety_audit.readers._ros1_scan import iter_groups, open_bag1

from .conftest import Recorder
from .test_fast_path import ZARCO, ZARCO_TOPICS, compare, fast_topics

SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "zarco_nominal.mcap"


@settings(max_examples=300, deadline=None)
@given(
    data=st.binary(max_size=64),
    cut=st.booleans(),
    width=st.integers(0, 12),
    starts=st.lists(st.integers(0, 70), max_size=6),
)
def test_gather_rows_is_the_fancy_index(
    data: bytes, cut: bool, width: int, starts: list[int]
) -> None:
    buf = np.frombuffer(data, dtype=np.uint8)
    if cut and len(buf) > 2:
        buf = buf[1:-1]  # a view into a bigger buffer, as the group buffers are
    at = np.array(starts, dtype=np.int64)
    try:
        expected = buf[at[:, None] + np.arange(width)]
    except IndexError:
        with pytest.raises(IndexError):
            gather_rows(buf, at, width)
        return
    got = gather_rows(buf, at, width)
    assert got.dtype == np.uint8
    assert got.shape == expected.shape
    assert np.array_equal(got, expected)


def _summary(path: Path):  # type: ignore[no-untyped-def]
    with path.open("rb") as stream:
        summary = SeekingReader(stream).get_summary()
    assert summary is not None
    assert len(summary.chunk_indexes) > 2
    return summary


def _scan(path: Path, group_bytes: int) -> list[dict[int, tuple[np.ndarray, ...]]]:
    summary = _summary(path)
    wanted = frozenset(summary.channels)
    out = []
    with path.open("rb") as stream:
        for group in scan_chunks(stream, summary.chunk_indexes, wanted, group_bytes=group_bytes):
            payloads = {
                cid: (
                    np.array(
                        [
                            group.buffer[s : s + n].tobytes()
                            for s, n in zip(r.starts, r.sizes, strict=True)
                        ]
                    ),
                    r.log_ns,
                    r.chunk_offsets,
                    r.record_offsets,
                )
                for cid, r in group.rows.items()
            }
            out.append(payloads)
    return out


def _joined(groups: list[dict[int, tuple[np.ndarray, ...]]]) -> dict[int, list[np.ndarray]]:
    channels = sorted({cid for g in groups for cid in g})
    return {
        cid: [np.concatenate([g[cid][i] for g in groups if cid in g]) for i in range(4)]
        for cid in channels
    }


def test_groups_of_one_chunk_and_of_all_give_the_same_messages() -> None:
    one = _scan(SAMPLE, group_bytes=1)
    whole = _scan(SAMPLE, group_bytes=1 << 40)
    assert len(one) == len(_summary(SAMPLE).chunk_indexes)
    assert len(whole) == 1
    a, b = _joined(one), _joined(whole)
    assert a.keys() == b.keys()
    for cid in a:
        for x, y in zip(a[cid], b[cid], strict=True):
            assert np.array_equal(x, y)


def test_the_worker_decompresses_under_the_callers_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[tuple[int, str]] = []
    parse = _mcap_scan._parse_chunk

    def spy(raw: bytes, index, out=None):  # type: ignore[no-untyped-def]
        seen.append((decompression_limit(), threading.current_thread().name))
        return parse(raw, index, out)

    monkeypatch.setattr(_mcap_scan, "_parse_chunk", spy)
    with memory_budget(32 << 20):
        expected = decompression_limit()
        assert len(_scan(SAMPLE, group_bytes=1)) > 2
    assert expected < decompression_limit()  # the default budget is larger
    assert seen
    assert all(limit == expected for limit, _ in seen)
    assert all(name.startswith("mcap-chunks") for _, name in seen)


def test_a_reader_that_stops_early_leaves_no_thread() -> None:
    summary = _summary(SAMPLE)
    with SAMPLE.open("rb") as stream:
        groups = scan_chunks(stream, summary.chunk_indexes, frozenset(summary.channels), 1)
        next(groups)
        assert any(t.name.startswith("mcap-chunks") for t in threading.enumerate())
        groups.close()
    assert not any(t.name.startswith("mcap-chunks") for t in threading.enumerate())


def test_the_read_ahead_starts_on_entering_and_stays_bounded(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Entering the ``with`` block sets the worker going before any group is asked for (the
    caller builds its decoders meanwhile), and it goes no further than ``_READ_AHEAD``; once the
    caller asks for groups, no further than ``_AHEAD`` beyond the one it holds."""
    summary = _summary(SAMPLE)
    assert len(summary.chunk_indexes) > _mcap_scan._READ_AHEAD
    done: list[int] = []
    prepared = _mcap_scan._prepared

    def spy(*args):  # type: ignore[no-untyped-def]
        group = prepared(*args)
        done.append(1)
        return group

    monkeypatch.setattr(_mcap_scan, "_prepared", spy)
    with SAMPLE.open("rb") as stream:
        scan = scan_chunks(stream, summary.chunk_indexes, frozenset(summary.channels), 1)
        with scan as groups:
            deadline = time.monotonic() + 10
            while len(done) < _mcap_scan._READ_AHEAD and time.monotonic() < deadline:
                time.sleep(0.01)
            time.sleep(0.1)  # room for a worker that would go further
            assert len(done) == _mcap_scan._READ_AHEAD
            first = next(groups)
            assert first.rows
            time.sleep(0.1)  # with the first asked for, the worker keeps only _AHEAD ahead
            assert len(done) == _mcap_scan._READ_AHEAD
            for _ in range(_mcap_scan._READ_AHEAD):
                next(groups)
            time.sleep(0.1)
            assert len(done) <= _mcap_scan._READ_AHEAD + 1 + _mcap_scan._AHEAD
    assert not any(t.name.startswith("mcap-chunks") for t in threading.enumerate())


def test_a_scan_switches_threads_faster_while_it_runs_and_puts_the_interval_back() -> None:
    """The interval is the scan's while one runs (two at once: until both end), never longer
    than one set before, and the one in force before comes back at the end, at a close, and
    after an error."""
    summary = _summary(SAMPLE)
    wanted = frozenset(summary.channels)
    before = sys.getswitchinterval()
    with SAMPLE.open("rb") as a, SAMPLE.open("rb") as b:
        first = scan_chunks(a, summary.chunk_indexes, wanted, 1).start()
        assert sys.getswitchinterval() == pytest.approx(_mcap_scan._SWITCH_INTERVAL_S, rel=0.05)
        second = scan_chunks(b, summary.chunk_indexes, wanted, 1)
        list(second)  # to its end
        # The first still runs:
        assert sys.getswitchinterval() == pytest.approx(_mcap_scan._SWITCH_INTERVAL_S, rel=0.05)
        first.close()
    assert sys.getswitchinterval() == pytest.approx(before, rel=0.05)
    try:
        sys.setswitchinterval(0.0001)  # shorter than the scan's: kept
        with SAMPLE.open("rb") as stream, scan_chunks(stream, summary.chunk_indexes, wanted, 1):
            assert sys.getswitchinterval() == pytest.approx(0.0001, rel=0.05)
        assert sys.getswitchinterval() == pytest.approx(0.0001, rel=0.05)
    finally:
        sys.setswitchinterval(before)
    damaged = bytearray(SAMPLE.read_bytes())
    last = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    middle = last.chunk_start_offset + last.chunk_length // 2
    damaged[middle : middle + 16] = bytes(16)
    scan = scan_chunks(io.BytesIO(bytes(damaged)), summary.chunk_indexes, wanted, 1)  # type: ignore[arg-type]
    with pytest.raises(_mcap_scan.ScanError):
        list(scan)
    assert sys.getswitchinterval() == pytest.approx(before, rel=0.05)


def test_a_file_cut_before_the_first_chunks_leaves_nothing_running() -> None:
    """The first groups are read on entering the ``with`` block: a file cut short there fails
    at once, with no worker left behind and the switch interval put back."""
    summary = _summary(SAMPLE)
    before = sys.getswitchinterval()
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    cut = io.BytesIO(SAMPLE.read_bytes()[: first.chunk_start_offset + 10])
    scan = scan_chunks(cut, summary.chunk_indexes, frozenset(summary.channels), 1)  # type: ignore[arg-type]
    with pytest.raises(_mcap_scan.ScanError, match="past the end"), scan:
        pass
    assert not any(t.name.startswith("mcap-chunks") for t in threading.enumerate())
    assert sys.getswitchinterval() == pytest.approx(before, rel=0.05)


def test_groups_that_cannot_sit_side_by_side_are_all_read(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Under a limit that holds one group but not two, each group is read once the caller is
    done with the one before: every message still comes, as without the limit."""
    summary = _summary(SAMPLE)
    free = _scan(SAMPLE, group_bytes=1)
    largest = max(c.uncompressed_size for c in summary.chunk_indexes)
    monkeypatch.setattr(_mcap_scan, "decompression_limit", lambda: largest * 3 // 2)
    tight = _scan(SAMPLE, group_bytes=1)
    assert len(tight) == len(free) == len(summary.chunk_indexes)
    a, b = _joined(free), _joined(tight)
    assert a.keys() == b.keys()
    for cid in a:
        for x, y in zip(a[cid], b[cid], strict=True):
            assert np.array_equal(x, y)


def test_a_damaged_chunk_past_the_first_group_is_a_scan_error(tmp_path: Path) -> None:
    summary = _summary(SAMPLE)
    data = bytearray(SAMPLE.read_bytes())
    last = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    middle = last.chunk_start_offset + last.chunk_length // 2
    data[middle : middle + 16] = bytes(16)
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    with pytest.raises(_mcap_scan.ScanError):
        _scan(damaged, group_bytes=1)


def test_a_group_that_fails_leaves_no_buffer_in_its_error() -> None:
    """The error is kept in the worker's future: no frame of its traceback holds the group."""
    summary = _summary(SAMPLE)
    first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    with SAMPLE.open("rb") as stream:
        stream.seek(first.chunk_start_offset)
        raw = stream.read(first.chunk_length + first.message_index_length)
    # The message index no longer tiles the chunk: the group decompresses, then fails.
    bad = bytearray(raw)
    bad[first.chunk_length + 23 : first.chunk_length + 31] = (1 << 40).to_bytes(8, "little")
    with pytest.raises(_mcap_scan.ScanError) as caught:
        _mcap_scan._prepared([bytes(bad)], [first], first.uncompressed_size, frozenset({1}))
    err = caught.value
    assert err.__context__ is None
    assert err.__cause__ is None
    tb = err.__traceback__
    while tb is not None:
        held = [v for v in tb.tb_frame.f_locals.values() if isinstance(v, np.ndarray | memoryview)]
        assert not held, tb.tb_frame.f_code.co_name
        tb = tb.tb_next


# --- ROS 1 ---------------------------------------------------------------------------------------

BAG = SAMPLE.parent / "zarco_gps_jumps_ros1.bag"


def _scan_bag(path: Path, group_bytes: int) -> list[dict[int, tuple[np.ndarray, ...]]]:
    out = []
    with path.open("rb") as stream:
        bag = open_bag1(stream)
        wanted = frozenset(c.id for c in bag.connections)
        for group in iter_groups(stream, bag, wanted, group_bytes=group_bytes):
            out.append(
                {
                    cid: (
                        np.array(
                            [
                                group.buffer[s : s + n].tobytes()
                                for s, n in zip(starts, sizes, strict=True)
                            ]
                        ),
                        log_ns,
                    )
                    for cid, (starts, sizes, log_ns) in group.rows.items()
                }
            )
    return out


def test_ros1_groups_of_one_chunk_and_of_all_give_the_same_messages() -> None:
    one = _scan_bag(BAG, group_bytes=1)
    whole = _scan_bag(BAG, group_bytes=1 << 40)
    assert len(one) > 2
    assert len(whole) == 1
    channels = sorted({cid for g in one for cid in g})
    assert channels == sorted(whole[0])
    for cid in channels:
        for i in range(2):
            joined = np.concatenate([g[cid][i] for g in one if cid in g])
            assert np.array_equal(joined, whole[0][cid][i])


def test_ros1_chunks_read_apart_on_the_worker_are_the_chunks_read_in_place(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The worker reads with ``pread`` beside the caller's index reads; a stream of no file is
    read on the caller's thread: both give the same groups."""
    apart: list[str] = []
    read_apart = _ros1_scan._File.read_apart

    def spy(self: _ros1_scan._File, pos: int, n: int) -> bytes:
        apart.append(threading.current_thread().name)
        return read_apart(self, pos, n)

    monkeypatch.setattr(_ros1_scan._File, "read_apart", spy)
    on_file = _scan_bag(BAG, group_bytes=1)
    assert apart
    assert all(name.startswith("bag1-chunks") for name in apart)
    apart.clear()
    in_memory = io.BytesIO(BAG.read_bytes())
    in_memory.fileno = _no_fileno  # type: ignore[method-assign]
    bag = open_bag1(in_memory)
    wanted = frozenset(c.id for c in bag.connections)
    groups = list(iter_groups(in_memory, bag, wanted, group_bytes=1))
    assert not apart
    assert len(groups) == len(on_file) > 2
    for group, expected in zip(groups, on_file, strict=True):
        assert sorted(group.rows) == sorted(expected)
        for cid, (starts, sizes, log_ns) in group.rows.items():
            spans = zip(starts, sizes, strict=True)
            payloads = np.array([group.buffer[a : a + z].tobytes() for a, z in spans])
            assert np.array_equal(payloads, expected[cid][0])
            assert np.array_equal(log_ns, expected[cid][1])


def test_ros1_file_cut_under_the_worker_is_a_scan_error(tmp_path: Path) -> None:
    """A chunk past the end of a file that shrank after it was opened: the worker's Bag1Error."""
    path = tmp_path / "cut.bag"
    path.write_bytes(BAG.read_bytes())
    with path.open("rb") as stream:
        bag = open_bag1(stream)
        wanted = frozenset(c.id for c in bag.connections)
        groups = iter_groups(stream, bag, wanted, group_bytes=1)
        next(groups)
        with path.open("r+b") as cut:
            cut.truncate(bag.chunks[len(bag.chunks) // 2].pos + 64)
        with pytest.raises(_ros1_scan.Bag1Error):
            list(groups)
    assert not any(t.name.startswith("bag1-chunks") for t in threading.enumerate())


def _no_fileno() -> int:
    raise io.UnsupportedOperation("fileno")


def test_ros1_worker_decompresses_under_the_callers_budget(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: list[tuple[int, str]] = []
    decompress = _ros1_scan._decompress

    def spy(compression: str, data: bytes, size: int) -> bytes:
        seen.append((decompression_limit(), threading.current_thread().name))
        return decompress(compression, data, size)

    monkeypatch.setattr(_ros1_scan, "_decompress", spy)
    with memory_budget(32 << 20):
        expected = decompression_limit()
        assert len(_scan_bag(BAG, group_bytes=1)) > 2
    assert seen
    assert all(limit == expected for limit, _ in seen)
    assert all(name.startswith("bag1-chunks") for _, name in seen)


def test_ros1_reader_that_stops_early_leaves_no_thread() -> None:
    with BAG.open("rb") as stream:
        bag = open_bag1(stream)
        groups = iter_groups(stream, bag, frozenset(c.id for c in bag.connections), 1)
        next(groups)
        assert any(t.name.startswith("bag1-chunks") for t in threading.enumerate())
        groups.close()
    assert not any(t.name.startswith("bag1-chunks") for t in threading.enumerate())


# --- small batches decoded together ---------------------------------------------------------------


@pytest.mark.parametrize("small", [1, 7, 256, 1 << 30])
@pytest.mark.parametrize(("aside", "flush"), [(0, 1 << 20), (256 << 10, 1 << 20), (1 << 30, 1500)])
@pytest.mark.parametrize("name", [SAMPLE.name, BAG.name])
def test_small_batches_set_aside_give_the_library_rows(
    monkeypatch: pytest.MonkeyPatch, small: int, aside: int, flush: int, name: str
) -> None:
    """Groups of one chunk (batches of every size), small ones decoded together or not: few
    messages, or messages of one size up to ``aside`` bytes, decoded once more than ``flush``
    bytes are set aside."""
    path = SAMPLE.parent / name
    monkeypatch.setattr(_fast, "_SMALL_BATCH", small)
    monkeypatch.setattr(_fast, "_SET_ASIDE_BYTES", aside)
    monkeypatch.setattr(_fast, "_SMALL_BATCH_BYTES", flush)
    scan, groups = _fast.scan_chunks, _ros1_scan.iter_groups  # the ROS 1 scan loads on use
    monkeypatch.setattr(_fast, "scan_chunks", lambda s, c, w: scan(s, c, w, group_bytes=1))
    monkeypatch.setattr(_ros1_scan, "iter_groups", lambda s, b, w: groups(s, b, w, group_bytes=1))
    assert fast_topics(path, ZARCO) == ZARCO_TOPICS & {t for t, _ in _topics(path)}
    compare(path, ZARCO)


def _topics(path: Path) -> list[tuple[str, int]]:
    with open_log(path) as source:
        return [(t, n) for t, (_, n) in source.topics.items() if n]


# --- rosbag2 sqlite3 rows in batches -----------------------------------------------------------


@pytest.fixture
def bag2(rec: Recorder) -> Path:
    """An uncompressed sqlite3 bag of every Zarco topic (the shipped sample is compressed)."""
    return rec.ros2(rec.zarco(1.0))


def test_sqlite_fast_path_with_small_batches_gives_the_library_rows(
    monkeypatch: pytest.MonkeyPatch, bag2: Path
) -> None:
    monkeypatch.setattr(_sqlite_scan, "_BATCH_ROWS", 7)
    assert fast_topics(bag2, ZARCO) == ZARCO_TOPICS & {t for t, _ in _topics(bag2)}
    compare(bag2, ZARCO)
