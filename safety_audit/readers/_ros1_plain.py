"""A plain ROS 1 bag's index read in one pass, for what three readers of it computed before.

Opening a sound indexed bag took three passes over its index, each record by record in Python:
:func:`~safety_audit.readers._ros1_recover.ros1_index_problem` (every length fits, so rosbags
may read it), :func:`~safety_audit.readers._ros1_scan.open_bag1` (connections and chunk infos)
and :func:`~safety_audit.readers._ros1_scan.count_entries` (each chunk's index records), and
the scanner read every chunk header and index record a fourth time to plan its reads.

:func:`open_plain` reads the bag header, the index section (connections and chunk infos, in
one read) and each chunk's record header once, and checks every chunk's index records at once
with numpy: in a plain bag each chunk info lists its connections once each, with their message
counts, and the index records after the chunk are exactly those, in that order, with those
counts, each with the 47-byte header of the bag's first index record. So every byte of them is
known before it is read, and the check is one comparison.

It accepts only a bag on which the three readers agree it is sound, and gives what they give
(the tests hold it to them on generated bags, damaged and not); on anything else it gives None
and the caller takes the three readers' path, unchanged. It keeps each chunk's place
(:class:`~safety_audit.readers._ros1_scan.ChunkPlace`), so that the scanner reads a chunk's
index records once more, in one read, and checks them against what was read here.
"""

from __future__ import annotations

import struct
from functools import partial
from typing import BinaryIO

import numpy as np
import numpy.typing as npt

from safety_audit.readers._bounded import ROS1_MAGIC, Op, field_int, header_fields
from safety_audit.readers._fastcdr import gather_rows
from safety_audit.readers._ros1_recover import chunk_problem
from safety_audit.readers._ros1_scan import (
    _HEAD_WINDOW,
    _INDEX_FIELDS,
    _INDEX_HEADER_BYTES,
    _INDEX_RECORD,
    _INDEX_SECTION_LIMIT,
    _U32,
    Bag1,
    ChunkPlace,
    Layout,
    _ChunkInfo,
    _connection,
    _File,
    _time,
)

__all__ = ["open_plain"]

_ENTRY_BYTES = 12
_BATCH_BYTES = 1 << 20  # index records checked at once [bytes]


class _NotPlainError(Exception):
    """The bag is not plain: the three readers read it."""


def open_plain(stream: BinaryIO) -> tuple[Bag1, dict[int, int]] | None:
    """A plain bag's index (with its chunks' places) and per-connection counts; else None.

    For a bag it returns, ``ros1_index_problem`` finds no problem, and ``open_bag1`` and
    ``count_entries`` give the same connections, chunk infos and counts.
    """
    try:
        return _open(_File(stream))
    except Exception:  # anything unexpected: the three readers decide, as before
        return None


class _Shapes:
    """Record headers read by slicing where they have the shape of one parsed before.

    A header whose bytes equal an earlier one's of its length everywhere but in the field
    values (each field's length, name and ``=`` alike) has that one's fields, at the same
    places: what :func:`header_fields` would give, without parsing it again.
    """

    def __init__(self) -> None:
        self._known: dict[int, tuple[list[tuple[int, int, bytes]], list[tuple[str, int, int]]]] = {}

    def fields(self, raw: bytes) -> dict[str, bytes]:
        shape = self._known.get(len(raw))
        if shape is not None:
            marks, values = shape
            if all(raw[a:b] == mark for a, b, mark in marks):
                return {name: raw[a:b] for name, a, b in values}
        fields = header_fields(raw)
        marks = []
        values = []
        at = 0
        while at < len(raw):  # header_fields parsed it: every field is whole, with its '='
            (size,) = struct.unpack_from("<I", raw, at)
            name = raw[at + 4 : at + 4 + size].partition(b"=")[0]
            value_at = at + 4 + len(name) + 1
            marks.append((at, value_at, raw[at:value_at]))
            values.append((name.decode("utf-8", "replace"), value_at, at + 4 + size))
            at += 4 + size
        self._known[len(raw)] = (marks, values)
        return fields


def _record(
    buf: bytes, at: int, base: int, size: int, op: int, limit: int, shapes: _Shapes
) -> tuple[dict[str, bytes], int, int]:
    """(fields, data start, data end) of the whole record at ``buf[at:]`` (file byte base+at).

    Checked as both older readers check it: its header fits before the file's last 8 bytes
    from it, the op is ``op``, it ends by ``limit``.
    """
    if at + 4 > len(buf):
        raise _NotPlainError
    (header_len,) = struct.unpack_from("<I", buf, at)
    if header_len > size - (base + at) - 8 or at + 8 + header_len > len(buf):
        raise _NotPlainError
    fields = shapes.fields(buf[at + 4 : at + 4 + header_len])
    (data_len,) = struct.unpack_from("<I", buf, at + 4 + header_len)
    data_at = at + 8 + header_len
    if field_int(fields, "op", 1) != op or base + data_at + data_len > limit:
        raise _NotPlainError
    return fields, data_at, data_at + data_len


def _file_record(
    file: _File, pos: int, op: int, limit: int, shapes: _Shapes
) -> tuple[dict[str, bytes], int, int]:
    """(fields, data start, data end) of the whole record at file byte ``pos``, in file bytes."""
    window = file.read(pos, min(_HEAD_WINDOW, file.size - pos))
    if len(window) >= 4:
        (header_len,) = struct.unpack_from("<I", window, 0)
        if 8 + header_len > len(window) and header_len <= file.size - pos - 8:
            window = file.read(pos, 8 + header_len)
    fields, data_at, data_end = _record(window, 0, pos, file.size, op, limit, shapes)
    return fields, pos + data_at, pos + data_end


def _open(file: _File) -> tuple[Bag1, dict[int, int]]:
    size = file.size
    if file.read(0, len(ROS1_MAGIC)) != ROS1_MAGIC:
        raise _NotPlainError
    shapes = _Shapes()
    header, _, header_end = _file_record(file, len(ROS1_MAGIC), Op.BAG_HEADER, size, shapes)
    if header.get("encryptor"):
        raise _NotPlainError
    index_pos = field_int(header, "index_pos", 8)
    conn_count = field_int(header, "conn_count", 4)
    chunk_count = field_int(header, "chunk_count", 4)
    if not header_end <= index_pos <= size or chunk_count == 0:
        raise _NotPlainError
    if size - index_pos > _INDEX_SECTION_LIMIT:
        raise _NotPlainError
    section = file.read(index_pos, size - index_pos)
    bag = Bag1()
    at = 0
    for _ in range(conn_count):
        fields, data_at, data_end = _record(
            section, at, index_pos, size, Op.CONNECTION, size, shapes
        )
        bag.connections.append(_connection(fields, section[data_at:data_end]))
        at = data_end
    listed: list[npt.NDArray[np.uint32]] = []
    for _ in range(chunk_count):
        fields, data_at, data_end = _record(
            section, at, index_pos, size, Op.CHUNK_INFO, size, shapes
        )
        count = field_int(fields, "count", 4)
        if field_int(fields, "ver", 4) != 1 or data_end - data_at != 8 * count:
            raise _NotPlainError
        pairs = np.frombuffer(section[data_at:data_end], dtype=_U32).reshape(-1, 2)
        conns = tuple(pairs[:, 0].tolist())
        if len(set(conns)) != len(conns):
            raise _NotPlainError  # the older readers count its index records differently
        chunk_pos = field_int(fields, "chunk_pos", 8)
        if count:
            start, stop = _time(fields, "start_time"), _time(fields, "end_time") + 1
            bag.chunks.append(_ChunkInfo(chunk_pos, conns, start, stop))
        else:
            bag.chunks.append(_ChunkInfo(chunk_pos, conns))
        listed.append(pairs)
        at = data_end
    places, counts = _places(file, bag, listed, index_pos, shapes)
    bag.layout = Layout(places)
    return bag, counts


def _places(
    file: _File,
    bag: Bag1,
    listed: list[npt.NDArray[np.uint32]],
    index_pos: int,
    shapes: _Shapes,
) -> tuple[tuple[ChunkPlace, ...], dict[int, int]]:
    """Each chunk's record header checked, and its index records read and checked in batches."""
    template: npt.NDArray[np.uint8] | None = None
    slots = (0, 0)
    places: list[ChunkPlace] = []
    counts: dict[int, int] = {}
    batch: list[tuple[bytes, npt.NDArray[np.uint32]]] = []
    batch_bytes = 0
    pending: list[tuple[int, int, str, int, int, npt.NDArray[np.uint32]]] = []
    for info, pairs in zip(bag.chunks, listed, strict=True):
        fields, data_at, data_end = _file_record(file, info.pos, Op.CHUNK, index_pos, shapes)
        compression = fields["compression"].decode()
        chunk_size = field_int(fields, "size", 4)
        data_len = data_end - data_at
        head = partial(file.read, data_at)
        if chunk_problem(info.pos, compression, chunk_size, data_len, head) is not None:
            raise _NotPlainError
        entries = pairs[:, 1].tolist()
        if entries and max(entries) * _ENTRY_BYTES >= 1 << 32:
            raise _NotPlainError
        block_len = _INDEX_RECORD * len(entries) + _ENTRY_BYTES * sum(entries)
        if data_end + block_len > index_pos:
            raise _NotPlainError
        block = file.read(data_end, block_len)
        if template is None and len(pairs):
            template, slots = _template(block)
        batch.append((block, pairs))
        batch_bytes += block_len
        pending.append((data_at, data_len, compression, chunk_size, data_end, pairs))
        if batch_bytes >= _BATCH_BYTES:
            places.extend(_checked(batch, pending, template, slots, counts))
            batch, batch_bytes, pending = [], 0, []
    places.extend(_checked(batch, pending, template, slots, counts))
    return tuple(places), counts


def _template(block: bytes) -> tuple[npt.NDArray[np.uint8], tuple[int, int]]:
    """The bag's first index record's first 55 bytes (op 4, ver 1), and its conn and count slots.

    Its header must be exactly ``op``, ``ver``, ``conn`` and ``count``, each once and of its
    size, in any order: the one layout the older readers read every index record by.
    """
    (header_len,) = struct.unpack_from("<I", block, 0)
    if header_len != _INDEX_HEADER_BYTES or len(block) < _INDEX_RECORD:
        raise _NotPlainError
    where: dict[str, int] = {}
    at = 4
    while at < 4 + _INDEX_HEADER_BYTES:
        (size,) = struct.unpack_from("<I", block, at)
        name, sep, value = block[at + 4 : at + 4 + size].partition(b"=")
        key = name.decode()
        if not sep or key in where or _INDEX_FIELDS.get(key) != len(value):
            raise _NotPlainError
        where[key] = at + 4 + len(name) + 1
        at += 4 + size
    template = np.frombuffer(block[:_INDEX_RECORD], dtype=np.uint8).copy()
    template[where["op"]] = Op.INDEX
    template[where["ver"] : where["ver"] + 4] = np.frombuffer(struct.pack("<I", 1), np.uint8)
    return template, (where["conn"], where["count"])


def _checked(
    batch: list[tuple[bytes, npt.NDArray[np.uint32]]],
    pending: list[tuple[int, int, str, int, int, npt.NDArray[np.uint32]]],
    template: npt.NDArray[np.uint8] | None,
    slots: tuple[int, int],
    counts: dict[int, int],
) -> list[ChunkPlace]:
    """The batch's chunk places, once every index record in it is the one its chunk info lists.

    Each record's first 55 bytes must be the template with the listed connection, the listed
    count and 12 bytes per entry: so the older readers read it as listed.
    """
    pairs = [p for _, p in batch if len(p)]
    if not pairs:
        return [ChunkPlace(*p[:5], b"", ()) for p in pending]
    assert template is not None
    listed = np.concatenate(pairs).astype(np.int64)
    conns, entries = listed[:, 0], listed[:, 1]
    sizes = _INDEX_RECORD + _ENTRY_BYTES * entries
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))  # in the joined blocks
    data = b"".join(block for block, _ in batch)
    rows = gather_rows(np.frombuffer(data, dtype=np.uint8), starts, _INDEX_RECORD)
    expected = np.empty_like(rows)
    expected[:] = template
    conn_at, count_at = slots
    expected[:, conn_at : conn_at + 4] = _le32(conns)
    expected[:, count_at : count_at + 4] = _le32(entries)
    expected[:, _INDEX_RECORD - 4 :] = _le32(entries * _ENTRY_BYTES)
    if not np.array_equal(rows, expected):
        raise _NotPlainError
    heads = expected.tobytes()
    for conn, count in zip(conns.tolist(), entries.tolist(), strict=True):
        counts[conn] = counts.get(conn, 0) + count
    places: list[ChunkPlace] = []
    record = 0
    base = 0
    listed_conns, listed_entries, listed_starts = conns.tolist(), entries.tolist(), starts.tolist()
    for (block, chunk_pairs), chunk in zip(batch, pending, strict=True):
        n = len(chunk_pairs)
        own = zip(
            listed_conns[record : record + n],
            listed_entries[record : record + n],
            [at - base for at in listed_starts[record : record + n]],
            strict=True,
        )
        places.append(
            ChunkPlace(
                *chunk[:5],
                heads[record * _INDEX_RECORD : (record + n) * _INDEX_RECORD],
                tuple(own),
            )
        )
        record += n
        base += len(block)
    return places


def _le32(values: npt.NDArray[np.int64]) -> npt.NDArray[np.uint8]:
    """Each value as its 4 little-endian bytes, one row each."""
    return values.astype("<u4").view(np.uint8).reshape(-1, 4)
