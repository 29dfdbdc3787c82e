"""A sound ROS 1 bag is opened from our own index scan, exactly as rosbags' reader would open it.

rosbags' reader holds one Python tuple per message from its opening on (130 MB for an hour of a
mission), so a sound bag's connections, counts and time span come from
:mod:`safety_audit.readers._ros1_scan` instead, and rosbags' reader is opened only when messages
are read through it. "The library" below is the same bag opened the way it was before: through
rosbags at once (``_ros1_index`` made to refuse every bag). Both must give the same topics,
counts, time span, connections (id, topic, type, definition, md5sum, callerid, latching),
integrity findings, refusals and messages.

A bag whose index cannot be used is read as before: by scanning its records when the index is
cut or damaged, through rosbags at once when our scanner refuses what rosbags reads.
"""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag1 import Writer as Ros1Writer

from safety_audit.errors import LogReadError
from safety_audit.profile import load_profile
from safety_audit.readers import IntegrityIssue, IntegrityKind, _rosbag, extract_signals, open_log
from safety_audit.readers._rosbag import BagSource
from safety_audit.sim import simulate

from .conftest import NOETIC

ROS1_MAGIC = b"#ROSBAG V2.0\n"
OP_INDEX = b"\x04"
OP_CONNECTION = b"\x07"

Snapshot = dict[str, object] | str


def _snapshot(path: Path) -> Snapshot:
    """What opening and reading the bag gives; the one-line error when it is refused."""
    try:
        source = open_log(path)
    except LogReadError as err:
        return str(err)
    with source:
        assert isinstance(source, BagSource)
        digest = hashlib.sha256()
        count = 0
        for raw in source.iter_messages():
            digest.update(f"{raw.topic}\0{raw.msgtype}\0{raw.log_time_ns}\0".encode())
            digest.update(raw.data)
            count += 1
        return {
            "topics": dict(source.topics),
            "span": (source.start_ns, source.end_ns),
            # id, topic, type, definition, md5sum, count, (callerid, latching): all but the owner
            "connections": [tuple(c)[:7] for c in source._connections],
            "integrity": source.integrity,
            "messages": (count, digest.hexdigest()),
        }


def _library(path: Path) -> Snapshot:
    """The bag opened as before: through rosbags' reader at once."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(_rosbag, "_ros1_index", lambda file: None)
        return _snapshot(path)


def _opened_from_our_index(path: Path) -> bool:
    """Whether the bag was opened from our index scan, rosbags' reader left closed."""
    with open_log(path) as source:
        assert isinstance(source, BagSource)
        return source.ros1_index is not None and source._reader is None


def _assert_as_library(path: Path) -> Snapshot:
    ours, library = _snapshot(path), _library(path)
    assert ours == library, path
    return ours


def _issues(got: Snapshot) -> tuple[IntegrityIssue, ...]:
    assert isinstance(got, dict)
    issues = got["integrity"]
    assert isinstance(issues, tuple)
    return issues


def _ros1_files(root: Path) -> Iterator[Path]:
    for path in sorted(root.rglob("*")):
        if path.is_file():
            with path.open("rb") as stream:
                if stream.read(len(ROS1_MAGIC)) == ROS1_MAGIC:
                    yield path


# --- same as the library ------------------------------------------------------------------------


def test_every_real_ros1_recording_opens_as_the_library_opens_it(realdata: Path) -> None:
    files = list(_ros1_files(realdata))
    assert files, f"no ROS 1 bag under {realdata}"
    for path in files:
        got = _assert_as_library(path)
        if isinstance(got, dict) and not got["integrity"]:
            assert _opened_from_our_index(path), path


@pytest.mark.parametrize("compress", [False, True], ids=["plain", "lz4"])
def test_simulated_mission_opens_as_the_library_opens_it(tmp_path: Path, compress: bool) -> None:
    path = tmp_path / "nominal.bag"
    simulate("nominal", path, fmt="ros1", compress=compress)
    got = _assert_as_library(path)
    assert isinstance(got, dict)
    assert got["topics"]
    assert not got["integrity"]
    assert _opened_from_our_index(path)


def test_extracting_a_simulated_mission_never_opens_rosbags_reader(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The fast path reads every mapped topic: rosbags' index is never built."""
    path = tmp_path / "nominal.bag"
    simulate("nominal", path, fmt="ros1")
    profile = load_profile()
    expected = extract_signals(path, profile, fast=False)
    opened: list[Path] = []
    original = Ros1Reader.open

    def counting_open(self: Ros1Reader) -> None:
        opened.append(Path(self.path))
        original(self)

    monkeypatch.setattr(Ros1Reader, "open", counting_open)
    got = extract_signals(path, profile)
    assert opened == []
    assert (got.start_ns, got.end_ns, dict(got.topics)) == (
        expected.start_ns,
        expected.end_ns,
        dict(expected.topics),
    )
    assert got.integrity == expected.integrity
    assert list(got.frames) == list(expected.frames)
    for name, frame in expected.frames.items():
        assert got.frames[name].to_pandas().equals(frame.to_pandas()), name


@pytest.mark.parametrize("compression", [None, "bz2", "lz4"])
def test_synthetic_bags_open_as_the_library_opens_them(rec, compression: str | None) -> None:
    formats = {"bz2": Ros1Writer.CompressionFormat.BZ2, "lz4": Ros1Writer.CompressionFormat.LZ4}
    path = rec.ros1(
        rec.zarco(2.0),
        chunk_bytes=2048,
        compression=None if compression is None else formats[compression],
    )
    _assert_as_library(path)
    assert _opened_from_our_index(path)


def test_callerid_latching_and_a_topic_on_two_connections(tmp_path: Path) -> None:
    path = tmp_path / "two.bag"
    msgtype = "std_msgs/msg/String"
    with Ros1Writer(path) as writer:
        first = writer.add_connection(
            "/chat//", msgtype, typestore=NOETIC, callerid="/talker", latching=1
        )
        second = writer.add_connection("/chat", msgtype, typestore=NOETIC, callerid="/other")
        for k, conn in enumerate([first, second, first]):
            data = NOETIC.serialize_ros1(NOETIC.types[msgtype](data=f"m{k}"), msgtype)
            writer.write(conn, 1_000 + k, bytes(data))
    got = _assert_as_library(path)
    assert isinstance(got, dict)
    assert got["topics"] == {"/chat": (msgtype, 3)}
    assert _opened_from_our_index(path)


def test_bag_with_connections_but_no_messages(tmp_path: Path) -> None:
    path = tmp_path / "silent.bag"
    with Ros1Writer(path) as writer:
        writer.add_connection("/silent", "std_msgs/msg/String", typestore=NOETIC)
    got = _assert_as_library(path)
    assert isinstance(got, dict)
    assert got["span"] == (0, 0)


# --- an index that cannot be used, or that our scanner refuses ----------------------------------


def _fields(header: bytes) -> list[tuple[bytes, bytes]]:
    out = []
    pos = 0
    while pos < len(header):
        (size,) = struct.unpack_from("<I", header, pos)
        name, _, value = header[pos + 4 : pos + 4 + size].partition(b"=")
        out.append((name, value))
        pos += 4 + size
    return out


def _header(fields: list[tuple[bytes, bytes]]) -> bytes:
    return b"".join(struct.pack("<I", len(n) + 1 + len(v)) + n + b"=" + v for n, v in fields)


def _records(data: bytes) -> Iterator[tuple[bytes, int, int, int]]:
    """(op, record offset, header length, data length) of a bag's top-level records."""
    pos = len(ROS1_MAGIC)
    while pos + 8 <= len(data):
        (header_length,) = struct.unpack_from("<I", data, pos)
        header = data[pos + 4 : pos + 4 + header_length]
        (data_length,) = struct.unpack_from("<I", data, pos + 4 + header_length)
        yield dict(_fields(header))[b"op"], pos, header_length, data_length
        pos += 8 + header_length + data_length


Edit = Callable[[list[tuple[bytes, bytes]]], list[tuple[bytes, bytes]]]


def _rewrite(data: bytes, pos: int, header: Edit, inner: Edit | None = None) -> bytes:
    """The bag with the record at ``pos`` rewritten (its data too, for a connection record)."""
    (header_length,) = struct.unpack_from("<I", data, pos)
    old_header = data[pos + 4 : pos + 4 + header_length]
    (data_length,) = struct.unpack_from("<I", data, pos + 4 + header_length)
    at = pos + 8 + header_length
    body = data[at : at + data_length]
    new_header = _header(header(_fields(old_header)))
    new_body = body if inner is None else _header(inner(_fields(body)))
    record = (
        struct.pack("<I", len(new_header))
        + new_header
        + struct.pack("<I", len(new_body))
        + new_body
    )
    return data[:pos] + record + data[at + data_length :]


def _index_connection(data: bytes) -> int:
    """Offset of the first connection record of the index section (after every chunk)."""
    return next(p for op, p, _, _ in _records(data) if op == OP_CONNECTION)


def _same(fields: list[tuple[bytes, bytes]]) -> list[tuple[bytes, bytes]]:
    return fields


def test_damaged_index_is_read_by_scanning_as_before(rec) -> None:
    recs = rec.zarco(1.0)
    path = rec.ros1(recs, chunk_bytes=2048)
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, _index_connection(bytes(data)), 0xFFFF_FFF0)  # header length
    path.write_bytes(bytes(data))
    got = _assert_as_library(path)
    assert isinstance(got, dict)
    assert got["messages"] == _snapshot(rec.ros1(recs, "sound.bag", chunk_bytes=2048))["messages"]
    (issue,) = _issues(got)
    assert issue.kind is IntegrityKind.TRUNCATED
    assert "index is cut short" in issue.detail
    with open_log(path) as source:
        assert isinstance(source, BagSource)
        assert source.ros1_index is None


def test_index_rosbags_cannot_open_is_read_by_scanning_as_before(rec) -> None:
    """A latching flag that is not a number: rosbags refuses the index, the records are read."""
    recs = rec.zarco(1.0)
    path = rec.ros1(recs, chunk_bytes=2048)
    data = path.read_bytes()
    path.write_bytes(
        _rewrite(data, _index_connection(data), _same, lambda f: [*f, (b"latching", b"x")])
    )
    (issue,) = _issues(_assert_as_library(path))
    assert issue.kind is IntegrityKind.UNREADABLE
    assert "cannot open the ROS 1 bag" in issue.detail
    assert "ValueError" in issue.detail


def test_index_our_scanner_refuses_is_opened_through_rosbags_as_before(rec) -> None:
    """A 5-byte connection id rosbags reads by its first 4 bytes: rosbags opens the bag."""
    recs = rec.zarco(1.0)
    path = rec.ros1(recs, chunk_bytes=2048)
    sound = _snapshot(path)
    data = path.read_bytes()
    path.write_bytes(
        _rewrite(
            data,
            _index_connection(data),
            lambda f: [(n, v + b"\0" if n == b"conn" else v) for n, v in f],
        )
    )
    assert _assert_as_library(path) == sound
    with open_log(path) as source:
        assert isinstance(source, BagSource)
        assert source.ros1_index is None
        assert source._reader is not None  # opened at once, as before


def test_index_records_of_another_layout_are_left_to_rosbags(rec) -> None:
    """rosbags reads every index record at the first one's offsets: a reordered one is not ours."""
    path = rec.ros1(rec.zarco(1.0), chunk_bytes=2048)
    data = path.read_bytes()
    second = [p for op, p, _, _ in _records(data) if op == OP_INDEX][1]
    reordered = _rewrite(data, second, lambda f: sorted(f, key=lambda item: item[0] == b"conn"))
    assert len(reordered) == len(data)
    path.write_bytes(reordered)
    _assert_as_library(path)
    with open_log(path) as source:
        assert isinstance(source, BagSource)
        assert source.ros1_index is None
