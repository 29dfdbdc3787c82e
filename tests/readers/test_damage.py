"""Damaged recordings, one kind of damage each: what is kept, what is recorded, nothing allocated.

Each test writes a small Zarco recording, damages one field the way a bad disk or a killed
recorder would, and checks that the readers keep what they can, record the loss, and never trust
a length or size field further than the file reaches. The fuzzer (test_fuzz.py) looks for such
cases at random; these pin the ones found or designed while hardening the readers.
"""

from __future__ import annotations

import resource
import struct
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from mcap.writer import CompressionType

from safety_audit.errors import LogReadError
from safety_audit.readers import IntegrityKind, open_log

MCAP_MAGIC = b"\x89MCAP0\r\n"
OP_CHUNK = 0x06
OP_MESSAGE = 0x05
OP_DATA_END = 0x0F
OP_FOOTER = 0x02
OP_CHUNK_INDEX = 0x08


def _records(data: bytes) -> Iterator[tuple[int, int, int]]:
    """(opcode, record offset, body length) of an MCAP file's top-level records."""
    pos = len(MCAP_MAGIC)
    while pos + 9 <= len(data) - len(MCAP_MAGIC):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        yield opcode, pos, length
        pos += 9 + length


def _nth(data: bytes, opcode: int, n: int = 0) -> tuple[int, int]:
    found = [(pos, length) for op, pos, length in _records(data) if op == opcode]
    return found[n]


def _read(path: Path) -> tuple[list[int], list[tuple[IntegrityKind, str]], bool]:
    with open_log(path) as src:
        times = [m.log_time_ns for m in src.iter_messages()]
        issues = [(i.kind, i.detail) for i in src.integrity]
        return times, issues, bool(getattr(src, "indexed", False))


@contextmanager
def _memory_cap(extra: int = 1 << 30) -> Iterator[None]:
    """Fail any allocation of more than ``extra`` bytes beyond what the process maps now."""
    if sys.platform != "linux":
        yield
        return
    with open("/proc/self/status") as status:
        mapped = next(int(line.split()[1]) * 1024 for line in status if line.startswith("VmSize"))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (mapped + extra, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _write(path: Path, data: bytes | bytearray) -> Path:
    path.write_bytes(bytes(data))
    return path


# --- MCAP -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("indexed", [True, False])
def test_absurd_chunk_size_is_not_allocated(rec, indexed: bool) -> None:
    """A chunk declaring 1 TiB decompressed: skipped as damaged, no terabyte requested."""
    recs = rec.zarco(1.0)
    path = rec.mcap(recs, chunk_size=2048, use_statistics=indexed)
    data = bytearray(path.read_bytes())
    pos, _ = _nth(data, OP_CHUNK, 1)
    struct.pack_into("<Q", data, pos + 9 + 16, 1 << 40)  # uncompressed_size
    if indexed:
        footer, _ = _nth(data, OP_FOOTER)
        struct.pack_into("<I", data, footer + 9 + 16, 0)  # no summary CRC: keep the index
    with _memory_cap():
        times, issues, was_indexed = _read(_write(path, data))
    assert was_indexed is indexed
    assert 0 < len(times) < len(recs)
    (kind, detail), *_ = issues
    assert kind is IntegrityKind.UNREADABLE
    assert "chunk" in detail
    assert "1099511627776" in detail


def test_absurd_record_length_in_a_complete_file_is_damage_not_truncation(rec) -> None:
    recs = rec.zarco(1.0)
    path = rec.mcap(recs, chunk_size=2048, use_statistics=False)
    data = bytearray(path.read_bytes())
    pos, _ = _nth(data, OP_CHUNK, 2)
    struct.pack_into("<Q", data, pos + 1, (1 << 62) + 5)
    with _memory_cap():
        times, issues, _ = _read(_write(path, data))
    assert times == sorted(times)
    assert 0 < len(times) < len(recs)
    ((kind, detail),) = issues
    assert kind is IntegrityKind.UNREADABLE
    assert "is damaged" in detail


def test_message_record_shorter_than_its_fixed_fields(rec) -> None:
    """A message record of 5 bytes once made the library read to the end of the file."""
    recs = rec.zarco(0.5)
    path = rec.mcap(recs, use_chunking=False, use_statistics=False)
    data = bytearray(path.read_bytes())
    pos, length = _nth(data, OP_MESSAGE, 3)
    struct.pack_into("<Q", data, pos + 1, 5)
    data[pos + 9 + 5 : pos + 9 + length] = b""  # the record really is 5 bytes now
    times, issues, _ = _read(_write(path, data))
    assert len(times) == len(recs) - 1
    ((kind, detail),) = [i for i in issues if "message record" in i[1]]
    assert kind is IntegrityKind.UNREADABLE
    assert "too short" in detail


def test_broken_summary_crc_falls_back_to_reading_in_order(rec) -> None:
    recs = rec.zarco(1.0)
    path = rec.mcap(recs, chunk_size=2048)
    data = bytearray(path.read_bytes())
    footer, _ = _nth(data, OP_FOOTER)
    data[footer + 9 + 16] ^= 0xFF
    times, issues, indexed = _read(_write(path, data))
    assert not indexed
    assert times == [r.log_ns for r in recs]
    assert issues == []


def test_chunk_index_pointing_elsewhere_skips_only_that_chunk(rec) -> None:
    recs = rec.zarco(1.0)
    path = rec.mcap(recs, chunk_size=2048)
    data = bytearray(path.read_bytes())
    index, _ = _nth(data, OP_CHUNK_INDEX, 1)
    header_end = _nth(data, 0x01)[0] + 9 + _nth(data, 0x01)[1]
    struct.pack_into("<Q", data, index + 9 + 16, header_end - 9)  # chunk_start_offset
    footer, _ = _nth(data, OP_FOOTER)
    struct.pack_into("<I", data, footer + 9 + 16, 0)
    times, issues, indexed = _read(_write(path, data))
    assert indexed
    assert 0 < len(times) < len(recs)
    assert times == sorted(times)
    ((kind, detail),) = issues
    assert kind is IntegrityKind.UNREADABLE
    assert "chunk record at byte" in detail


def test_file_cut_after_its_data_section_keeps_everything_and_says_so(rec) -> None:
    recs = rec.zarco(1.0)
    path = rec.mcap(recs, chunk_size=2048)
    data = path.read_bytes()
    pos, length = _nth(data, OP_DATA_END)
    times, issues, indexed = _read(_write(path, data[: pos + 9 + length + 20]))
    assert not indexed
    assert times == [r.log_ns for r in recs]
    ((kind, detail),) = issues
    assert kind is IntegrityKind.TRUNCATED
    assert f"all {len(recs)} messages are kept" in detail


def test_flipped_payload_byte_breaks_the_data_section_crc(rec) -> None:
    """Messages outside chunks have no CRC of their own; the data section's CRC catches it."""
    recs = rec.zarco(0.5)
    path = rec.mcap(recs, use_chunking=False, use_statistics=False, enable_data_crcs=True)
    data = bytearray(path.read_bytes())
    pos, length = _nth(data, OP_MESSAGE, 2)
    data[pos + 9 + length - 1] ^= 0x01
    times, issues, _ = _read(_write(path, data))
    assert len(times) == len(recs)
    ((kind, detail),) = issues
    assert kind is IntegrityKind.UNREADABLE
    assert "CRC" in detail


def test_messages_on_a_channel_never_defined_are_counted_not_silently_dropped(rec) -> None:
    recs = rec.zarco(0.5)
    path = rec.mcap(recs, use_chunking=False, use_statistics=False)
    data = bytearray(path.read_bytes())
    for opcode, pos, _ in _records(bytes(data)):
        if opcode == OP_MESSAGE:
            struct.pack_into("<H", data, pos + 9, 999)  # channel id
            break
    times, issues, _ = _read(_write(path, data))
    assert len(times) == len(recs) - 1
    ((kind, detail),) = issues
    assert kind is IntegrityKind.UNREADABLE
    assert "1 messages on channel id(s) 999" in detail


def test_chunk_cut_by_the_end_of_the_file_keeps_its_first_part(rec) -> None:
    """An uncompressed chunk cut in half: the complete messages of its first half are kept."""
    recs = rec.zarco(2.0)
    path = rec.mcap(recs, chunk_size=1 << 20, compression=CompressionType.NONE)
    data = path.read_bytes()
    pos, length = _nth(data, OP_CHUNK)
    times, issues, _ = _read(_write(path, data[: pos + 9 + length // 2]))
    assert 0 < len(times) < len(recs)
    assert times == [r.log_ns for r in recs[: len(times)]]
    ((kind, _),) = issues
    assert kind is IntegrityKind.TRUNCATED


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (MCAP_MAGIC[:5], "cut short: 5 bytes, the start of an MCAP file"),
        (b"#ROSBAG V2", "cut short: 10 bytes, the start of a ROS 1 bag"),
        (b"SQLite for", "cut short: 10 bytes, the start of an SQLite file"),
        (b"#", "cut short: 1 byte,"),
    ],
)
def test_file_cut_inside_its_magic(tmp_path: Path, content: bytes, words: str) -> None:
    path = _write(tmp_path / "x.rec", content)
    with pytest.raises(LogReadError, match=words):
        open_log(path)


# --- ROS 1 ---------------------------------------------------------------------------------------


def _ros1_records(data: bytes) -> Iterator[tuple[bytes, int, int, int]]:
    """(op, record offset, header length, data length) of a ROS 1 bag's top-level records."""
    pos = 13
    while pos + 8 <= len(data):
        (header_length,) = struct.unpack_from("<I", data, pos)
        header = data[pos + 4 : pos + 4 + header_length]
        (data_length,) = struct.unpack_from("<I", data, pos + 4 + header_length)
        yield header.split(b"op=", 1)[1][:1], pos, header_length, data_length
        pos += 8 + header_length + data_length


def test_ros1_absurd_header_length_in_the_index_reads_by_scanning(rec) -> None:
    recs = rec.zarco(1.0)
    path = rec.ros1(recs, chunk_bytes=2048)
    data = bytearray(path.read_bytes())
    connections = [pos for op, pos, _, _ in _ros1_records(bytes(data)) if op == b"\x07"]
    struct.pack_into("<I", data, connections[-1], 0xFFFF_FFF0)  # header length
    with _memory_cap():
        times, issues, _ = _read(_write(path, data))
    assert times == [r.log_ns for r in recs]
    ((kind, detail),) = issues
    # A length running past the end of a ROS 1 bag looks like a cut: nothing marks its end.
    assert kind is IntegrityKind.TRUNCATED
    assert "index is cut short" in detail
    assert "rosbag reindex" in detail


def test_ros1_bag_never_indexed_reads_by_scanning(rec) -> None:
    """A recorder killed before writing the index leaves index_pos at 0 (a .bag.active)."""
    recs = rec.zarco(1.0)
    path = rec.ros1(recs, chunk_bytes=2048)
    data = bytearray(path.read_bytes())
    at = data.index(b"index_pos=") + len(b"index_pos=")
    data[at : at + 8] = bytes(8)
    times, issues, _ = _read(_write(path, data))
    assert times == [r.log_ns for r in recs]
    ((kind, detail),) = issues
    assert kind is IntegrityKind.TRUNCATED
    assert "no index" in detail


def test_ros1_damaged_chunk_is_skipped_when_scanning(rec) -> None:
    from rosbags.rosbag1 import Writer  # noqa: PLC0415

    recs = rec.zarco(1.0)
    path = rec.ros1(recs, chunk_bytes=2048, compression=Writer.CompressionFormat.BZ2)
    data = bytearray(path.read_bytes())
    chunks = [(pos, hl) for op, pos, hl, _ in _ros1_records(bytes(data)) if op == b"\x05"]
    pos, header_length = chunks[1]
    data[pos + 8 + header_length + 20] ^= 0xFF  # inside the bz2 stream
    at = data.index(b"index_pos=") + len(b"index_pos=")
    data[at : at + 8] = bytes(8)
    times, issues, _ = _read(_write(path, data))
    assert 0 < len(times) < len(recs)
    kinds = sorted(kind.value for kind, _ in issues)
    # The connection records lost with the chunk are found again after the last chunk.
    assert kinds == ["truncated", "unreadable"], issues
    assert any("chunk at byte" in detail for _, detail in issues)


def test_ros1_lz4_chunk_declaring_another_size_is_not_trusted(rec) -> None:
    from rosbags.rosbag1 import Writer  # noqa: PLC0415

    recs = rec.zarco(1.0)
    path = rec.ros1(recs, chunk_bytes=2048, compression=Writer.CompressionFormat.LZ4)
    data = bytearray(path.read_bytes())
    chunks = [(pos, hl) for op, pos, hl, _ in _ros1_records(bytes(data)) if op == b"\x05"]
    pos, header_length = chunks[0]
    frame = pos + 8 + header_length
    assert data[frame : frame + 4] == b"\x04\x22\x4d\x18"
    if not data[frame + 4] & 0x08:
        pytest.skip("this lz4 writes no content size")
    struct.pack_into("<Q", data, frame + 6, 1 << 40)
    with _memory_cap():
        times, issues, _ = _read(_write(path, data))
    assert 0 < len(times) < len(recs)
    assert {kind for kind, _ in issues} == {IntegrityKind.UNREADABLE}


@pytest.mark.parametrize("fmt", ["mcap", "ros1"])
def test_damage_before_the_first_message_is_dated_by_it(rec, fmt: str) -> None:
    """Not at 0 ns (1970): a report places it where the recording starts."""
    recs = rec.zarco(1.0)
    if fmt == "mcap":
        path = rec.mcap(recs, chunk_size=2048, use_statistics=False)
        data = bytearray(path.read_bytes())
        pos, _ = _nth(data, OP_CHUNK)
        data[pos + 9 + 24] ^= 0xFF  # the first chunk's CRC
    else:
        path = rec.ros1(recs, chunk_bytes=2048)
        data = bytearray(path.read_bytes())
        chunks = [(p, hl) for op, p, hl, _ in _ros1_records(bytes(data)) if op == b"\x05"]
        size_at = data.index(b"size=", chunks[0][0]) + len(b"size=")
        struct.pack_into("<I", data, size_at, 7)  # the first chunk's declared size
        at = data.index(b"index_pos=") + len(b"index_pos=")
        data[at : at + 8] = bytes(8)  # unindexed: read by scanning, which checks the size
    with open_log(_write(path, data)) as src:
        times = [m.log_time_ns for m in src.iter_messages()]
        bad = [i for i in src.integrity if "chunk" in i.detail]
    assert 0 < len(times) < len(recs)
    first = times[0]
    assert bad
    assert all(i.start_ns == first for i in bad), bad


def test_rosbag2_with_damaged_mcap_storage_is_refused_before_rosbags_reads_it(rec) -> None:
    """rosbags' own MCAP reader trusts lengths (a damaged one asks for gigabytes)."""
    from rosbags.rosbag2 import StoragePlugin  # noqa: PLC0415

    recs = rec.zarco(1.0)
    bag = rec.ros2(recs, storage=StoragePlugin.MCAP)
    (storage,) = bag.glob("*.mcap")
    data = bytearray(storage.read_bytes())
    pos, _ = _nth(data, 0x0B)  # statistics, in the summary
    struct.pack_into("<Q", data, pos + 1, 1 << 40)
    _write(storage, data)
    with _memory_cap(), pytest.raises(LogReadError) as err:
        open_log(bag)
    text = str(err.value)
    assert "\n" not in text
    assert str(bag) in text
    assert f"MCAP storage file {storage.name} is damaged or cut" in text
    times, issues, indexed = _read(storage)  # on its own, every message is there
    assert times == [r.log_ns for r in recs]
    assert issues == []
    assert not indexed
