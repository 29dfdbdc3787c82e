"""A recording cut at any byte: a clean error when nothing is left, else a prefix and a record.

Each file is cut at 40 points spread over it, at each of its first 200 bytes and, for the small
ones, at each of its last 48 bytes (footer, summary or index). Every cut copy must either

- raise ``LogReadError`` in one line naming the file, and only when the cut leaves no readable
  header (MCAP header record, ROS 1 bag header record; an sqlite file that sqlite refuses), or
- open and yield an in-order prefix of the full file's messages, never fewer for a longer cut,
  with a TRUNCATED (or UNREADABLE) integrity record for the whole file.

A cut that keeps a whole chunk must keep its messages. The real recordings are read in place
from ../shared/realdata and cut into tmp_path.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from safety_audit.errors import LogReadError
from safety_audit.profile import load_profile
from safety_audit.readers import IntegrityKind, extract_signals, open_log

REPO = Path(__file__).resolve().parents[2]
REALDATA = REPO.parent / "shared" / "realdata"
SAMPLE = REPO / "sample_logs" / "zarco_nominal.mcap"
LOSS = {IntegrityKind.TRUNCATED, IntegrityKind.UNREADABLE}

Messages = list[tuple[str, int, bytes]]


def _read(path: Path) -> tuple[Messages, set[IntegrityKind]]:
    with open_log(path) as src:
        got = [(m.topic, m.log_time_ns, m.data) for m in src.iter_messages()]
        return got, {i.kind for i in src.integrity if i.topic == ""}


def _cuts(size: int, tail: int) -> list[int]:
    spread = {size * i // 40 for i in range(1, 40)}
    return sorted(spread | set(range(min(200, size))) | set(range(max(0, size - tail), size)))


def _mcap_bounds(data: bytes) -> tuple[int, int]:
    """End of the header record, and of the first chunk or message record."""
    pos = 8
    header_end = 0
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        pos += 9 + length
        if opcode == 0x01:
            header_end = pos
        elif opcode in (0x05, 0x06):
            return header_end, pos
    raise AssertionError("no chunk or message record")


def _ros1_bounds(data: bytes) -> tuple[int, int]:
    """End of the bag header record, and of the first chunk record."""
    pos = 13
    ends: list[int] = []
    while pos + 4 <= len(data):
        (header_length,) = struct.unpack_from("<I", data, pos)
        op = data[pos + 4 : pos + 4 + header_length].split(b"op=", 1)[1][:1]
        (data_length,) = struct.unpack_from("<I", data, pos + 4 + header_length)
        pos += 8 + header_length + data_length
        ends.append(pos)
        if op == b"\x05":
            return ends[0], pos
    raise AssertionError("no chunk record")


def _check_cuts(
    tmp_path: Path, source: Path, bounds: tuple[int, int] | None, tail: int = 48
) -> dict[str, int]:
    """Cut ``source`` everywhere; return how many cuts ended in each outcome."""
    data = source.read_bytes()
    full, kinds = _read(source)
    assert full
    assert not kinds
    outcomes = {"refused": 0, "empty": 0, "prefix": 0}
    kept = 0
    cut_file = tmp_path / f"cut{source.suffix}"
    for cut in _cuts(len(data), tail):
        cut_file.write_bytes(data[:cut])
        try:
            got, kinds = _read(cut_file)
        except LogReadError as err:
            text = str(err)
            assert "\n" not in text
            assert str(cut_file) in text
            if bounds is None:  # sqlite: says the file is cut, whatever sqlite makes of it
                assert "cut short" in text or cut == 0, text
            else:
                assert cut < bounds[0], f"cut at {cut} refused: {text}"
            outcomes["refused"] += 1
            continue
        assert got == full[: len(got)], f"cut at {cut}: not a prefix of the full file"
        assert kinds & LOSS, f"cut at {cut}: no TRUNCATED or UNREADABLE record"
        assert len(got) >= kept, f"cut at {cut}: fewer messages than a shorter cut"
        kept = len(got)
        if bounds is not None and cut >= bounds[1]:
            assert got, f"cut at {cut}: a whole chunk precedes it, yet no message"
        outcomes["prefix" if got else "empty"] += 1
    return outcomes


def _realdata(relative: str) -> Path:
    path = REALDATA / relative
    if not path.exists():
        pytest.skip(f"real recording not available at {path}")
    return path


def test_sample_mcap_cut_anywhere(tmp_path: Path) -> None:
    data = SAMPLE.read_bytes()
    outcomes = _check_cuts(tmp_path, SAMPLE, _mcap_bounds(data), tail=0)
    assert outcomes["refused"] == _mcap_bounds(data)[0]  # every cut inside magic or header
    assert outcomes["prefix"] >= 38


def test_cut_sample_still_gives_frames_and_the_truncation(tmp_path: Path) -> None:
    data = SAMPLE.read_bytes()
    profile = load_profile()
    for share in (0.3, 0.7):
        cut = tmp_path / f"cut_{share}.mcap"
        cut.write_bytes(data[: int(len(data) * share)])
        signals = extract_signals(cut, profile)
        assert signals.frames
        assert any(i.kind is IntegrityKind.TRUNCATED and i.topic == "" for i in signals.integrity)


@pytest.mark.parametrize(
    "relative",
    ["mcap/solvcon/vehicle_zstd.mcap", "mcap/solvcon/vehicle_none.mcap"],
)
def test_real_mcap_cut_anywhere(tmp_path: Path, relative: str) -> None:
    path = _realdata(relative)
    outcomes = _check_cuts(tmp_path, path, _mcap_bounds(path.read_bytes()))
    assert outcomes["prefix"] >= 35


@pytest.mark.parametrize(
    ("relative", "tail"),
    [
        ("ros1/rviz_satellite/sample.bag", 48),  # one uncompressed chunk: its first part is kept
        ("ros1/plotjuggler/out.bag", 48),  # one lz4 chunk
        ("ros1/imu_tools/sparkfun_razor.bag", 0),  # two bz2 chunks
    ],
)
def test_real_ros1_bag_cut_anywhere(tmp_path: Path, relative: str, tail: int) -> None:
    path = _realdata(relative)
    outcomes = _check_cuts(tmp_path, path, _ros1_bounds(path.read_bytes()), tail)
    assert outcomes["prefix"] >= 10


def test_real_ros2_sqlite_storage_cut_anywhere(tmp_path: Path) -> None:
    """sqlite refuses a cut database unless only free pages are lost: then all is read."""
    path = _realdata("ros2/rosbag2/standalone_storage/topics_and_services.db3")
    outcomes = _check_cuts(tmp_path, path, None)
    assert outcomes["refused"] > 0
