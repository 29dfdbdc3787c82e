"""A plain ROS 1 bag's index read in one pass, and its messages located a group at once.

:func:`safety_audit.readers._ros1_plain.open_plain` stands in for three readers of a sound bag's
index (``ros1_index_problem``, ``open_bag1``, ``count_entries``), and ``_locate_group`` for
``_locate`` run chunk by chunk. On generated bags, sound and damaged (a byte or a 32-bit field
anywhere in a record header, an index record, a chunk info's list, or a message record's header
inside a stored chunk; the file cut anywhere), each must either step aside (None) or give
exactly what the older code gives; on sound bags they must not step aside, and what they give
is checked field for field against rosbags' own reader.
"""

from __future__ import annotations

import io
import struct
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.rosbag1 import Reader as RosbagsReader
from rosbags.rosbag1 import Writer as Ros1Writer

from safety_audit.readers import _ros1_plain, _ros1_recover, _ros1_scan
from safety_audit.readers._bounded import FormatError, header_fields
from safety_audit.readers._ros1_plain import open_plain
from safety_audit.readers._ros1_recover import BagFile, ros1_index_problem
from safety_audit.readers._ros1_scan import Bag1, Bag1Error, count_entries, iter_groups, open_bag1

from .conftest import NOETIC

ROS1_MAGIC = b"#ROSBAG V2.0\n"
SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "zarco_gps_jumps_ros1.bag"

TYPES = ("std_msgs/msg/String", "std_msgs/msg/Float64", "geometry_msgs/msg/PoseStamped")
COMPRESSIONS = {
    "none": None,
    "bz2": Ros1Writer.CompressionFormat.BZ2,
    "lz4": Ros1Writer.CompressionFormat.LZ4,
}
SETTINGS = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

PLAIN = {
    "conns": [("/a", "std_msgs/msg/String", None, None), ("/b", "std_msgs/msg/Float64", None, 1)],
    "messages": [(k % 2, 1, 5) for k in range(10)],
    "chunk": 100,
    "compression": "lz4",
}

Rows = dict[int, tuple[np.ndarray, np.ndarray]]


# --- bags -----------------------------------------------------------------------------------------


@st.composite
def bags(draw: st.DrawFn) -> dict[str, object]:
    """A bag's recipe: connections (some on one topic, some silent), messages, chunking."""
    conns = draw(
        st.lists(
            st.tuples(
                st.sampled_from(["/a", "/b", "//c//d/", "/e"]),
                st.sampled_from(TYPES),
                st.sampled_from([None, "/node"]),
                st.sampled_from([None, 1]),
            ),
            min_size=1,
            max_size=5,
            unique=True,
        )
    )
    n_conns = len(conns)
    messages = draw(
        st.lists(
            st.tuples(st.integers(0, n_conns - 1), st.integers(0, 3), st.integers(0, 40)),
            max_size=60,
        )
    )
    return {
        "conns": conns,
        "messages": messages,
        "chunk": draw(st.sampled_from([1, 64, 300, 1 << 20])),
        "compression": draw(st.sampled_from(sorted(COMPRESSIONS))),
    }


def _write(path: Path, recipe: dict[str, object]) -> Path:
    conns = recipe["conns"]
    messages = recipe["messages"]
    assert isinstance(conns, list)
    assert isinstance(messages, list)
    writer = Ros1Writer(path)
    compression = COMPRESSIONS[str(recipe["compression"])]
    if compression is not None:
        writer.set_compression(compression)
    chunk = recipe["chunk"]
    assert isinstance(chunk, int)
    writer.chunk_threshold = chunk
    with writer:
        opened = [
            writer.add_connection(topic, msgtype, typestore=NOETIC, callerid=who, latching=latch)
            for topic, msgtype, who, latch in conns
        ]
        t = 1_000_000_000
        for k, (conn, step, size) in enumerate(messages):
            t += step * 1_000  # log times in order, some repeated
            writer.write(opened[conn], t, bytes((k + j) % 256 for j in range(size)))
    return path


def _records(data: bytes) -> Iterator[tuple[bytes, int, int, int, bytes]]:
    """(op, offset, header length, data length, header) of a bag's top-level records."""
    pos = len(ROS1_MAGIC)
    while pos + 8 <= len(data):
        (header_len,) = struct.unpack_from("<I", data, pos)
        header = data[pos + 4 : pos + 4 + header_len]
        if pos + 8 + header_len > len(data):
            return
        (data_len,) = struct.unpack_from("<I", data, pos + 4 + header_len)
        yield _op(header), pos, header_len, data_len, header
        pos += 8 + header_len + data_len


def _op(header: bytes) -> bytes:
    at = 0
    while at + 4 <= len(header):
        (size,) = struct.unpack_from("<I", header, at)
        name, _, value = header[at + 4 : at + 4 + size].partition(b"=")
        if name == b"op":
            return value
        at += 4 + size
    return b""


def _header_fields(data: bytes, at: int, header_len: int) -> Iterator[tuple[int, int]]:
    """(offset, size) of each field's length prefix and of each field's value in a header."""
    k = at
    while k + 4 <= at + header_len:
        (size,) = struct.unpack_from("<I", data, k)
        yield k, 4
        name = data[k + 4 : k + 4 + size].partition(b"=")[0]
        if k + 4 + len(name) + 1 < k + 4 + size:
            yield k + 4 + len(name) + 1, size - len(name) - 1
        k += 4 + size


_OPS = {b"\x02": "message", b"\x03": "bag header", b"\x04": "index", b"\x05": "chunk"}
_OPS |= {b"\x06": "chunk info", b"\x07": "connection"}


def _targets(data: bytes) -> dict[str, list[tuple[int, int]]]:
    """What the readers parse, by kind of record: each numeric field (lengths, header field
    prefixes and values, index entries, a chunk info's pairs) as (offset, size), and under
    "span" every byte span of them; message records are those inside stored chunks."""
    out: dict[str, list[tuple[int, int]]] = {"span": [(0, len(ROS1_MAGIC))]}

    def record(kind: str, pos: int, header_len: int) -> None:
        out["span"].append((pos, 8 + header_len))
        fields = out.setdefault(kind, [])
        fields.extend([(pos, 4), (pos + 4 + header_len, 4)])
        fields.extend(_header_fields(data, pos + 4, header_len))

    for op, pos, header_len, data_len, header in _records(data):
        kind = _OPS.get(op, "other")
        record(kind, pos, header_len)
        body = pos + 8 + header_len
        if op in (b"\x04", b"\x06"):  # index entries, a chunk info's (conn, count) pairs
            out["span"].append((body, data_len))
            listed = out.setdefault(f"{kind} data", [])
            listed.extend((k, 4) for k in range(body, body + data_len - 3, 4))
        elif op == b"\x05" and b"compression=none" in header:
            at = body
            while at + 8 <= body + data_len:
                (inner_len,) = struct.unpack_from("<I", data, at)
                if at + 8 + inner_len > body + data_len:
                    break
                record(_OPS.get(_op(data[at + 4 : at + 4 + inner_len]), "other"), at, inner_len)
                (inner_data,) = struct.unpack_from("<I", data, at + 4 + inner_len)
                at += 8 + inner_len + inner_data
    end = len(data)
    return {
        kind: [(a, n) for a, n in fields if n > 0 and a + n <= end]
        for kind, fields in out.items()
        if any(n > 0 and a + n <= end for a, n in fields)
    }


@st.composite
def damage(draw: st.DrawFn, data: bytes) -> bytes:
    """The bag with one byte, or one numeric field, changed where a reader parses; or cut.

    The kind of record is drawn first, so that the few index and header records are hit as
    often as the many message records.
    """
    targets = _targets(data)
    kind = draw(st.sampled_from(["cut", *sorted(targets)]))
    if kind == "cut":
        return data[: draw(st.integers(0, len(data) - 1))]
    pos, size = draw(st.sampled_from(targets[kind]))
    out = bytearray(data)
    if kind == "span" or size < 4:
        pos = draw(st.integers(pos, pos + size - 1))
        out[pos] = draw(st.integers(0, 255).filter(lambda b: b != data[pos]))
        return bytes(out)
    (old,) = struct.unpack_from("<I", data, pos)
    new = draw(st.sampled_from([0, 1, 47, 0xFFFF_FFFF, old + 1, old - 1, old + 12, old * 2]))
    struct.pack_into("<I", out, pos, new % (1 << 32))
    return bytes(out)


# --- what the older code and rosbags give --------------------------------------------------------


def _plain_as_before(path: Path) -> tuple[Bag1, dict[int, int]] | None:
    """open_plain's answer, checked against the three readers it stands in for."""
    with path.open("rb") as stream:
        plain = open_plain(stream)
        if plain is None:
            return None
        assert ros1_index_problem(BagFile(stream)) is None
        bag = open_bag1(stream)
        counts = count_entries(stream, bag)
    got, got_counts = plain
    assert got.connections == bag.connections
    assert got.chunks == bag.chunks
    assert got_counts == counts
    assert got.layout is not None
    assert len(got.layout.places) == len(got.chunks)
    return plain


def _scan(path: Path, bag: Bag1, *, at_once: bool) -> Rows | str:
    """Each connection's (payloads, log times) as the scanner finds them; or its refusal."""
    rows: dict[int, tuple[list[bytes], list[np.ndarray]]] = {}
    with pytest.MonkeyPatch.context() as patch:
        if not at_once:
            patch.setattr(_ros1_scan, "_locate_group", lambda *args: None)
        try:
            with path.open("rb") as stream:
                wanted = frozenset(c.id for c in bag.connections)
                for group in iter_groups(stream, bag, wanted, group_bytes=256):
                    for cid, (starts, sizes, log_ns) in group.rows.items():
                        payloads, times = rows.setdefault(cid, ([], []))
                        payloads.extend(
                            group.buffer[a : a + n].tobytes()
                            for a, n in zip(starts.tolist(), sizes.tolist(), strict=True)
                        )
                        times.append(log_ns)
        except Bag1Error:
            return "refused"
    return {
        cid: (np.array(payloads, dtype=object), np.concatenate(times))
        for cid, (payloads, times) in rows.items()
    }


def _same_rows(a: Rows | str, b: Rows | str) -> None:
    if isinstance(a, str) or isinstance(b, str):
        assert a == b
        return
    assert sorted(a) == sorted(b)
    for cid in a:
        assert list(a[cid][0]) == list(b[cid][0]), cid
        assert np.array_equal(a[cid][1], b[cid][1]), cid


def _rosbags(path: Path) -> dict[str, object]:
    """What rosbags' reader reads of the bag: connections, counts, chunk infos, messages."""
    with RosbagsReader(path) as reader:
        connections = [
            (
                c.id,
                c.topic,
                c.msgtype,
                c.msgdef.data,
                c.digest,
                c.msgcount,
                c.ext.callerid,  # type: ignore[union-attr]
                c.ext.latching,  # type: ignore[union-attr]
            )
            for c in reader.connections
        ]
        chunks = [
            (c.pos, c.start_time, c.end_time, tuple(c.connection_counts))
            for c in reader.chunk_infos
        ]
        messages: dict[int, list[tuple[int, bytes]]] = {}
        for conn in reader.connections:
            messages[conn.id] = [
                (t, bytes(data)) for _, t, data in reader.messages(connections=[conn])
            ]
    return {"connections": connections, "chunks": chunks, "messages": messages}


# --- sound bags -----------------------------------------------------------------------------------


@SETTINGS
@given(recipe=bags())
def test_generated_bags_are_read_in_one_pass_as_rosbags_reads_them(
    recipe: dict[str, object],
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp) / "gen.bag", recipe)
        plain = _plain_as_before(path)
        library = _rosbags(path)
        if not library["chunks"]:
            assert plain is None  # no chunk: the three readers read it, as before
            return
        assert plain is not None
        bag, counts = plain
        assert [
            (
                c.id,
                c.topic,
                c.msgtype,
                c.definition,
                c.md5sum,
                counts.get(c.id, 0),
                c.callerid,
                c.latching,
            )
            for c in bag.connections
        ] == library["connections"]
        assert [(c.pos, c.start_ns, c.stop_ns, c.connections) for c in bag.chunks] == library[
            "chunks"
        ]
        at_once = _scan(path, bag, at_once=True)
        _same_rows(at_once, _scan(path, bag, at_once=False))
        assert not isinstance(at_once, str)
        messages = library["messages"]
        assert isinstance(messages, dict)
        for cid, expected in messages.items():
            payloads, times = at_once.get(cid, (np.array([], dtype=object), np.array([])))
            assert list(zip(times.tolist(), payloads, strict=True)) == expected, cid


def test_the_sample_bag_is_plain_and_located_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """The shipped sample takes the one-pass index and the group-at-once locating."""
    plain = _plain_as_before(SAMPLE)
    assert plain is not None
    located = _ros1_scan._locate_group
    answers: list[bool] = []

    def spy(*args: object) -> object:
        found = located(*args)  # type: ignore[arg-type]
        answers.append(found is not None)
        return found

    monkeypatch.setattr(_ros1_scan, "_locate_group", spy)
    with SAMPLE.open("rb") as stream:
        bag = plain[0]
        assert list(iter_groups(stream, bag, frozenset(c.id for c in bag.connections)))
    assert answers
    assert all(answers)


def test_every_real_ros1_bag_is_plain_or_refused_by_the_older_readers(realdata: Path) -> None:
    seen = 0
    for path in sorted(realdata.rglob("*.bag")):
        with path.open("rb") as stream:
            if stream.read(len(ROS1_MAGIC)) != ROS1_MAGIC:
                continue
        seen += 1
        plain = _plain_as_before(path)
        if plain is None:
            continue
        _same_rows(_scan(path, plain[0], at_once=True), _scan(path, plain[0], at_once=False))
    assert seen


# --- damaged bags ---------------------------------------------------------------------------------


@settings(SETTINGS, max_examples=300)
@given(recipe=bags(), data=st.data())
def test_damaged_bags_are_plain_only_where_the_older_readers_agree(
    recipe: dict[str, object], data: st.DataObject
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp) / "gen.bag", recipe)
        sound = path.read_bytes()
        path.write_bytes(data.draw(damage(sound)))
        plain = _plain_as_before(path)
        if plain is None:
            return
        bag = plain[0]
        _same_rows(_scan(path, bag, at_once=True), _scan(path, bag, at_once=False))
        with path.open("rb") as stream:
            older = open_bag1(stream)
        _same_rows(_scan(path, bag, at_once=True), _scan(path, older, at_once=False))


@pytest.mark.parametrize(
    ("compression", "kinds"),
    [
        ("none", ("bag header", "chunk", "chunk info", "chunk info data", "index")),
        ("lz4", ("chunk", "chunk info")),
        ("none", ("message",)),
    ],
)
def test_every_field_changed_is_plain_only_where_the_older_readers_agree(
    tmp_path: Path, compression: str, kinds: tuple[str, ...]
) -> None:
    """Each numeric field of these records, set in turn to each of a few values."""
    recipe = {
        "conns": [("/a", TYPES[0], None, 1), ("/b", TYPES[1], "/n", None)],
        "messages": [(k % 2, k % 3, 4) for k in range(12)],
        "chunk": 200,
        "compression": compression,
    }
    path = _write(tmp_path / "sound.bag", recipe)
    sound = path.read_bytes()
    targets = _targets(sound)
    cases = 0
    for kind in kinds:
        for pos, size in targets[kind]:
            values = [0, 1, 0xFFFF_FFFF, -1, 1] if size >= 4 else [0, 3, 0x42]
            for value in values:
                out = bytearray(sound)
                if size >= 4:
                    (old,) = struct.unpack_from("<I", sound, pos)
                    new = old + value if value in (-1, 1) else value
                    struct.pack_into("<I", out, pos, new % (1 << 32))
                else:
                    out[pos] = value
                if out == sound:
                    continue
                path.write_bytes(bytes(out))
                cases += 1
                plain = _plain_as_before(path)
                if plain is not None:
                    bag = plain[0]
                    _same_rows(_scan(path, bag, at_once=True), _scan(path, bag, at_once=False))
    assert cases > 50


def test_a_message_header_of_another_layout_is_located_chunk_by_chunk(tmp_path: Path) -> None:
    """A stored chunk whose message records put ``time`` before ``conn``: valid, not at once."""
    recipe = {
        "conns": [("/a", TYPES[0], None, None)],
        "messages": [(0, 1, 5)] * 8,
        "chunk": 100,
        "compression": "none",
    }
    path = _write(tmp_path / "swap.bag", recipe)
    data = bytearray(path.read_bytes())
    chunks = [(p, h, n) for op, p, h, n, _ in _records(bytes(data)) if op == b"\x05"]
    assert len(chunks) > 1
    pos, header_len, data_len = chunks[-1]
    at = pos + 8 + header_len
    while at < pos + 8 + header_len + data_len:
        (inner_len,) = struct.unpack_from("<I", data, at)
        header = bytes(data[at + 4 : at + 4 + inner_len])
        fields = []
        k = 0
        while k < len(header):
            (size,) = struct.unpack_from("<I", header, k)
            fields.append(header[k : k + 4 + size])
            k += 4 + size
        if _op(header) == b"\x02":
            fields.sort(key=lambda f: not f[4:].startswith(b"time="))
            data[at + 4 : at + 4 + inner_len] = b"".join(fields)
        (inner_data,) = struct.unpack_from("<I", data, at + 4 + inner_len)
        at += 8 + inner_len + inner_data
    path.write_bytes(bytes(data))
    plain = _plain_as_before(path)
    assert plain is not None
    at_once = _scan(path, plain[0], at_once=True)
    assert not isinstance(at_once, str)
    _same_rows(at_once, _scan(path, plain[0], at_once=False))
    messages = _rosbags(path)["messages"]
    assert isinstance(messages, dict)
    assert [(t, p) for t, p in zip(at_once[0][1].tolist(), at_once[0][0], strict=True)] == (
        messages[0]
    )


def test_an_index_record_changed_after_opening_is_refused(tmp_path: Path) -> None:
    recipe = {
        "conns": [("/a", TYPES[0], None, None), ("/b", TYPES[1], None, None)],
        "messages": [(k % 2, 1, 3) for k in range(20)],
        "chunk": 64,
        "compression": "none",
    }
    path = _write(tmp_path / "changed.bag", recipe)
    plain = _plain_as_before(path)
    assert plain is not None
    bag = plain[0]
    assert bag.layout is not None
    place = bag.layout.places[-1]
    _, _, at = place.records[0]
    with path.open("r+b") as stream:
        stream.seek(place.block_at + at + 4 + 4 + 3 + 1)  # into the first field after op
        stream.write(b"\xff")
    assert _scan(path, bag, at_once=True) == "refused"


def test_a_stored_chunk_cut_under_the_worker_is_refused(tmp_path: Path) -> None:
    recipe = {
        "conns": [("/a", TYPES[0], None, None)],
        "messages": [(0, 1, 30)] * 40,
        "chunk": 64,
        "compression": "none",
    }
    path = _write(tmp_path / "cut.bag", recipe)
    plain = _plain_as_before(path)
    assert plain is not None
    bag = plain[0]
    with path.open("rb") as stream:
        groups = iter_groups(stream, bag, frozenset({0}), group_bytes=1)
        next(groups)
        with path.open("r+b") as cut:
            cut.truncate(bag.chunks[len(bag.chunks) // 2].pos + 64)
        with pytest.raises(Bag1Error):
            list(groups)


def test_a_chunk_over_the_decompression_limit_is_left_to_the_older_readers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    recipe = {
        "conns": [("/a", TYPES[0], None, None)],
        "messages": [(0, 1, 30)] * 20,
        "chunk": 300,
        "compression": "none",
    }
    path = _write(tmp_path / "big.bag", recipe)
    assert _plain_as_before(path) is not None
    for module in (_ros1_recover, _ros1_scan):  # the plain reader checks through the former
        monkeypatch.setattr(module, "decompression_limit", lambda: 200)
    with path.open("rb") as stream:
        assert open_plain(stream) is None
        assert ros1_index_problem(BagFile(stream)) is not None


def test_an_encrypted_bag_is_left_to_the_older_readers(tmp_path: Path) -> None:
    """The bag header grows an ``encryptor`` field (into its padding): not plain, refused."""
    path = _write(tmp_path / "enc.bag", {**PLAIN, "compression": "none"})
    data = path.read_bytes()
    pos = len(ROS1_MAGIC)
    (header_len,) = struct.unpack_from("<I", data, pos)
    (pad_len,) = struct.unpack_from("<I", data, pos + 4 + header_len)
    field = b"encryptor=rosbag/AesCbcEncryptor"
    extra = struct.pack("<I", len(field)) + field
    assert pad_len > len(extra)
    header = data[pos + 4 : pos + 4 + header_len] + extra
    record = (
        struct.pack("<I", len(header))
        + header
        + struct.pack("<I", pad_len - len(extra))
        + b" " * (pad_len - len(extra))
    )
    end = pos + 8 + header_len + pad_len
    assert len(record) == end - pos
    path.write_bytes(data[:pos] + record + data[end:])
    with path.open("rb") as stream:
        assert open_plain(stream) is None
        with pytest.raises(Bag1Error, match="encrypted"):
            open_bag1(stream)


_NAMES = st.sampled_from([b"op", b"conn", b"time", b"count", b"ver", b"x"])


@st.composite
def _headers(draw: st.DrawFn) -> bytes:
    """A record header: fields of a few names (repeated at times), values of a few sizes."""
    fields = draw(st.lists(st.tuples(_NAMES, st.binary(max_size=9)), max_size=5))
    raw = b"".join(struct.pack("<I", len(n) + 1 + len(v)) + n + b"=" + v for n, v in fields)
    if raw and draw(st.booleans()):  # now and then one byte changed: a length, a name, an '='
        at = draw(st.integers(0, len(raw) - 1))
        raw = raw[:at] + bytes([draw(st.integers(0, 255))]) + raw[at + 1 :]
    return raw


@SETTINGS
@given(headers=st.lists(_headers(), max_size=8))
def test_headers_read_by_shape_are_the_headers_parsed(headers: list[bytes]) -> None:
    shapes = _ros1_plain._Shapes()
    for raw in headers:
        try:
            expected: dict[str, bytes] | str = header_fields(raw)
        except FormatError:
            expected = "refused"
        try:
            got: dict[str, bytes] | str = shapes.fields(raw)
        except FormatError:
            got = "refused"
        assert got == expected
        assert list(got) == list(expected)


def test_stored_chunks_read_straight_into_the_buffer_are_the_chunks_read_in_place(
    tmp_path: Path,
) -> None:
    """Stored chunks go into the group's buffer with ``preadv`` on the worker; a stream of no
    file is read on the caller's thread: the same groups."""
    recipe = {**PLAIN, "compression": "none", "chunk": 64}
    path = _write(tmp_path / "stored.bag", recipe)
    plain = _plain_as_before(path)
    assert plain is not None
    bag = plain[0]
    wanted = frozenset(c.id for c in bag.connections)
    with path.open("rb") as stream:
        on_file = list(iter_groups(stream, bag, wanted, group_bytes=100))
    in_memory = io.BytesIO(path.read_bytes())

    def no_fileno() -> int:
        raise io.UnsupportedOperation("fileno")

    in_memory.fileno = no_fileno  # type: ignore[method-assign]
    in_place = list(iter_groups(in_memory, bag, wanted, group_bytes=100))
    assert len(on_file) == len(in_place) > 2
    for a, b in zip(on_file, in_place, strict=True):
        assert np.array_equal(a.buffer, b.buffer)
        assert sorted(a.rows) == sorted(b.rows)
        for cid, rows in a.rows.items():
            for x, y in zip(rows, b.rows[cid], strict=True):
                assert np.array_equal(x, y)
