"""Standalone MCAP files, read record by record with every length checked against the file.

The ``mcap`` library parses the bodies of records (``Schema.read``, ``Channel.read``...), but
this module finds the records itself: each record's length is checked against the bytes left in
the file (or in its chunk) before anything is read or allocated, and chunks are decompressed
through :func:`~safety_audit.readers._decode.decompress_bounded`, which never trusts the size a
chunk declares. A damaged length field therefore costs a record, never gigabytes of memory.

A file with a complete, self-consistent summary (its CRC matches, every channel and schema the
chunks need is in it) is read through its chunk indexes: topics, counts and the time span come
from its statistics, and iteration only decompresses the chunks that hold the wanted topics and
times. Any other file (no summary, a summary that lacks channels or schemas, a truncated or
damaged file) is read sequentially: what comes before the damage is kept, a damaged chunk is
skipped, and the damage is recorded as an integrity issue.
"""

from __future__ import annotations

import heapq
import itertools
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, BinaryIO, NamedTuple, TypeVar

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Footer, Header, Schema, Statistics
from mcap.summary import Summary

from safety_audit.errors import one_line
from safety_audit.readers._bounded import CutError, read_at
from safety_audit.readers._crc import crc32
from safety_audit.readers._decode import (
    CHUNK_SLACK,
    MAX_CHUNK_BYTES,
    CorruptChunkError,
    Decoder,
    DefinitionFormat,
    TypeRegistry,
    cdr_decoder,
    decode_json,
    decompress_bounded,
    decompression_limit,
    failing_decoder,
    limit_error,
    ros1_decoder,
    ros2_msgtype,
)
from safety_audit.readers._source import CAUSE_CHARS, LogSource, MessageDecodeError, read_error
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, RawMessage
from safety_audit.readers._usertypes import UserTypes

__all__ = ["MCAP_MAGIC", "McapSource"]

MCAP_MAGIC = b"\x89MCAP0\r\n"

_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_FOOTER_BODY = 20  # summary start, summary offset start, summary CRC
_FOOTER_RECORD = _RECORD_HEAD.size + _FOOTER_BODY
_CRC_BLOCK = 1 << 20
_OP_MESSAGE = int(Opcode.MESSAGE)  # plain ints: compared once per record in the hot loop
_OP_CHANNEL = int(Opcode.CHANNEL)
_OP_SCHEMA = int(Opcode.SCHEMA)
_EMPTY_RUN = 1024
"""Consecutive empty records past which the data is taken as damage (zeroed or forged)."""
_ZEROED = "a record of reserved opcode 0x00: the data is zeroed or damaged"
_EMPTY = f"more than {_EMPTY_RUN} empty records in a row: the data is damaged"

_R = TypeVar("_R")


class _BadRecordError(Exception):
    """A record's fields do not fit inside it, or make no sense."""


_Message = tuple[int, int, bytes]
"""One message record as iteration needs it: channel id, log time, payload.

A plain tuple, not a named one: chunks hold thousands of messages and this is the hot path.
"""


class _Body:
    """A record body for ``mcap``'s parsers: a read past its end is an error, not a short read."""

    __slots__ = ("_data", "_pos")

    def __init__(self, data: bytes) -> None:
        self._data = data
        self._pos = 0

    def read(self, n: int) -> bytes:
        end = self._pos + n
        if n < 0 or end > len(self._data):
            raise _BadRecordError("a field runs past the end of its record")
        out = self._data[self._pos : end]
        self._pos = end
        return out


def _parse(parser: type[_R], body: bytes) -> _R:
    """Parse one record body with the ``mcap`` record class ``parser``."""
    stream = ReadDataStream(_as_io(_Body(body)))
    try:
        record: _R = parser.read(stream)  # type: ignore[attr-defined]
    except _BadRecordError:
        raise
    except Exception as err:  # bad UTF-8, struct errors...: the body is malformed
        raise _BadRecordError(one_line(err, CAUSE_CHARS)) from None
    return record


def _as_io(body: _Body) -> IO[bytes]:
    return body  # type: ignore[return-value]  # ReadDataStream only calls read()


def _log_time(message: _Message) -> int:
    return message[1]


def _message(body: bytes) -> _Message:
    if len(body) < _MESSAGE_HEAD.size:
        raise _BadRecordError(f"a message record of {len(body)} bytes is too short")
    channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(body)
    return channel_id, log_time, body[_MESSAGE_HEAD.size :]


@dataclass(frozen=True, slots=True)
class _ChannelInfo:
    """What decoding a channel's messages needs."""

    topic: str
    msgtype: str
    message_encoding: str
    schema_encoding: str
    schema_text: str


def _channel_info(channel: Channel, schema: Schema | None) -> _ChannelInfo:
    if schema is None:
        return _ChannelInfo(channel.topic, "", channel.message_encoding, "", "")
    name = schema.name
    if schema.encoding in ("ros1msg", "ros2msg", "ros2idl"):
        name = ros2_msgtype(name)
    text = schema.data.decode("utf-8", errors="replace")
    return _ChannelInfo(channel.topic, name, channel.message_encoding, schema.encoding, text)


def _usable_summary(summary: Summary | None, data_end: int) -> bool:
    """Whether every message can be served from this summary's chunk indexes alone.

    Every chunk it indexes, with its message indexes, must lie inside the data section, so a
    reader trusting the index never seeks or reads past it.
    """
    if summary is None or summary.statistics is None:
        return False
    stats = summary.statistics
    channels = summary.channels
    if len(channels) != stats.channel_count or len(summary.schemas) != stats.schema_count:
        return False
    if any(ch.schema_id != 0 and ch.schema_id not in summary.schemas for ch in channels.values()):
        return False
    if any(cid not in channels for cid in stats.channel_message_counts):
        return False
    if len(summary.chunk_indexes) != stats.chunk_count:
        return False
    if stats.message_count and not summary.chunk_indexes:
        return False  # messages outside chunks: only a sequential read finds them
    for index in summary.chunk_indexes:
        end = index.chunk_start_offset + index.chunk_length + index.message_index_length
        if index.chunk_length <= _RECORD_HEAD.size or end > data_end:
            return False
        if index.uncompressed_size > MAX_CHUNK_BYTES:
            return False
        if any(cid not in channels for cid in index.message_index_offsets):
            return False
    return True


class McapSource(LogSource):
    """An open MCAP file.

    Args:
        path: The file; it must start with the MCAP magic.
        types: The user's message definitions (a schema the file carries wins over them).

    Raises:
        LogReadError: Not even the MCAP header record can be read.
    """

    def __init__(self, path: Path, types: UserTypes | None = None) -> None:
        super().__init__(path, "mcap", types)
        self._file: BinaryIO = path.open("rb")
        self._size = os.fstat(self._file.fileno()).st_size
        self._channels: dict[int, _ChannelInfo] = {}
        self._by_name: dict[tuple[str, str], _ChannelInfo] = {}
        self._types = TypeRegistry(user=types)
        self._summary: Summary | None = None
        self._in_order = True
        self._data_start = 0
        self._complete = False
        self._first_ns = 0
        self._undated: list[IntegrityIssue] = []
        self._summary_damage: str | None = None
        try:
            self._data_start = self._check_header()
            self._complete = self._ends_with_magic()
            self._summary = self._read_summary()
            if self._summary is not None:
                self._load_summary(self._summary)
            else:
                self._scan()
        except BaseException:
            self._file.close()
            raise

    @property
    def type_registry(self) -> TypeRegistry:
        """The registry this source decodes with (the fast path compiles its layouts from it)."""
        return self._types

    @property
    def indexed(self) -> bool:
        """Whether the file is read through its summary and chunk indexes."""
        return self._summary is not None

    @property
    def summary(self) -> Summary | None:
        """The intact summary the file is read through; None when it is read sequentially."""
        return self._summary

    @property
    def summary_damage(self) -> str | None:
        """Why the file's footer or summary, though present, could not be used (None: fine).

        Every message is still read, sequentially; this is not an integrity finding.
        """
        return self._summary_damage

    # --- file access --------------------------------------------------------------------------

    def _read(self, pos: int, n: int) -> bytes:
        """Read ``n`` bytes at ``pos``, refusing before any allocation if the file is shorter."""
        return read_at(self._file, self._size, pos, n)

    def _head(self, pos: int, limit: int) -> tuple[int, int, int]:
        """Return (opcode, body offset, body length) of the record at ``pos``.

        Raises:
            CutError: The record head or body runs past ``limit``.
        """
        if pos + _RECORD_HEAD.size > limit:
            raise CutError(f"a record head at byte {pos} runs past byte {limit}")
        opcode, length = _RECORD_HEAD.unpack(self._read(pos, _RECORD_HEAD.size))
        body = pos + _RECORD_HEAD.size
        if length > limit - body:
            raise CutError(f"a record of {length} bytes at byte {pos} runs past byte {limit}")
        return opcode, body, length

    def _ends_with_magic(self) -> bool:
        if self._size < self._data_start + _FOOTER_RECORD + len(MCAP_MAGIC):
            return False
        return self._read(self._size - len(MCAP_MAGIC), len(MCAP_MAGIC)) == MCAP_MAGIC

    # --- opening ------------------------------------------------------------------------------

    def _check_header(self) -> int:
        """Check the header record; return where the data section starts."""
        try:
            if self._read(0, len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise _BadRecordError("no MCAP magic")
            opcode, body, length = self._head(len(MCAP_MAGIC), self._size)
            if opcode != Opcode.HEADER:
                raise read_error(self._path, "MCAP file does not start with a header record")
            _parse(Header, self._read(body, length))
        except (CutError, _BadRecordError) as err:
            raise read_error(self._path, f"MCAP header is unreadable: {err}") from None
        return body + length

    def _read_summary(self) -> Summary | None:
        """The summary, when it is intact and enough to read every message through it.

        A footer or summary that is there but damaged is remembered in ``summary_damage``.
        """
        if not self._complete:
            return None
        footer_at = self._size - len(MCAP_MAGIC) - _FOOTER_RECORD
        try:
            opcode, body, length = self._head(footer_at, self._size - len(MCAP_MAGIC))
            if opcode != Opcode.FOOTER or length != _FOOTER_BODY:
                raise _BadRecordError("no footer record before the closing magic")
            footer = _parse(Footer, self._read(body, length))
            start = footer.summary_start
            if start == 0:
                return None
            if not self._data_start <= start <= footer_at:
                raise _BadRecordError(f"the summary would start at byte {start}")
            section = self._read(start, footer_at - start)
            if footer.summary_crc != 0:
                covered = section + self._read(footer_at, _FOOTER_RECORD - 4)
                if crc32(covered) != footer.summary_crc:
                    raise _BadRecordError("the summary's CRC does not match its contents")
            summary = _summary_of(section)
        except (CutError, _BadRecordError) as err:
            self._summary_damage = str(err)
            return None
        return summary if _usable_summary(summary, start) else None

    def _remember(self, cid: int, info: _ChannelInfo) -> None:
        self._channels[cid] = info
        self._by_name.setdefault((info.topic, info.msgtype), info)

    def _load_summary(self, summary: Summary) -> None:
        stats = summary.statistics
        assert stats is not None  # guaranteed by _usable_summary
        for cid in sorted(summary.channels):
            channel = summary.channels[cid]
            self._remember(cid, _channel_info(channel, summary.schemas.get(channel.schema_id)))
        self._set_topics(stats.channel_message_counts)
        if stats.message_count:
            self._start_ns, self._end_ns = stats.message_start_time, stats.message_end_time

    def _set_topics(self, counts: dict[int, int]) -> None:
        topics: dict[str, tuple[str, int]] = {}
        for cid in sorted(self._channels):
            info = self._channels[cid]
            msgtype, count = topics.get(info.topic, (info.msgtype, 0))
            topics[info.topic] = (msgtype, count + counts.get(cid, 0))
        self._topics = topics

    def _scan(self) -> None:
        counts: dict[int, int] = {}
        first: int | None = None
        last: int | None = None
        previous = -1
        for message in self._stream(note=True):
            cid, t, _ = message
            counts[cid] = counts.get(cid, 0) + 1
            if t < previous:
                self._in_order = False
            previous = t
            first = t if first is None or t < first else first
            last = t if last is None or t > last else last
        self._set_topics(counts)
        if first is not None and last is not None:
            self._start_ns, self._end_ns = first, last

    # --- chunks -------------------------------------------------------------------------------

    def _chunk_at(self, body: int, length: int) -> list[object]:
        """Parse the chunk whose body is at ``body`` into its schemas, channels and messages.

        A chunk cut short by the end of the file (``length`` runs past it) yields the complete
        records that decompress from its first part.

        Raises:
            _BadRecordError: The chunk or its contents are malformed.
        """
        if length > decompression_limit() + CHUNK_SLACK:
            raise _BadRecordError(str(limit_error(length, declared=True)))
        partial = body + length > self._size
        chunk = _chunk_fields(self._read(body, min(length, self._size - body)), partial=partial)
        try:
            data = decompress_bounded(
                chunk.compression, chunk.data, chunk.uncompressed_size, partial=partial
            )
        except CorruptChunkError as err:
            raise _BadRecordError(str(err)) from None
        if not partial and chunk.crc != 0 and crc32(data) != chunk.crc:
            raise _BadRecordError("its CRC does not match its contents")
        return _inner_records(data, partial=partial)

    def _note_bad_chunk(self, index: ChunkIndex, why: str) -> None:
        detail = (
            f"a chunk record at byte {index.chunk_start_offset} cannot be read ({why}); "
            "its messages are skipped"
        )
        self._note(
            IntegrityIssue(
                IntegrityKind.UNREADABLE,
                "",
                index.message_start_time,
                index.message_end_time,
                detail,
            )
        )

    # --- sequential reading -------------------------------------------------------------------

    def _stream(self, *, note: bool) -> Iterator[_Message]:
        """Yield messages in file order, skipping what cannot be read."""
        schemas: dict[int, Schema] = {}
        orphans: dict[int, int] = {}
        last_ns: int | None = None  # None until a message is read: damage before it is dated
        read = 0  # by the first message, once known
        pos = self._data_start
        empty = 0
        self._undated = []
        while True:
            if pos >= self._size:
                if note:
                    self._note_damage(pos, "it ends without a footer", last_ns, read)
                break
            try:
                opcode, body, length = self._head(pos, self._size)
            except CutError as err:
                for message in self._salvage(pos, schemas, orphans):
                    if not read:
                        self._first_ns = message[1]
                    last_ns = message[1]
                    read += 1
                    yield message
                if note:
                    self._note_damage(pos, str(err), last_ns, read)
                break
            empty = empty + 1 if length == 0 else 0
            if opcode == 0 or empty > _EMPTY_RUN:
                # Zeroed data (a crash can leave the tail of a file so): the rest is not read.
                if note:
                    self._note_damage(pos, _ZEROED if opcode == 0 else _EMPTY, last_ns, read)
                break
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                if note and opcode == Opcode.DATA_END:
                    self._check_data_crc(pos, body, length, last_ns)
                    if not self._complete:
                        self._note_lost_summary(pos, last_ns, read)
                break
            inner: list[object] = []
            try:
                if opcode == Opcode.CHUNK:
                    inner = self._chunk_at(body, length)
                elif opcode == Opcode.MESSAGE:
                    inner = [_message(self._read(body, length))]
                elif opcode == Opcode.SCHEMA:
                    inner = [_parse(Schema, self._read(body, length))]
                elif opcode == Opcode.CHANNEL:
                    inner = [_parse(Channel, self._read(body, length))]
            except _BadRecordError as err:
                if note:
                    self._note_bad_record(pos, opcode, str(err), last_ns)
            for message in self._take(inner, schemas, orphans):
                if not read:
                    self._first_ns = message[1]
                last_ns = message[1]
                read += 1
                yield message
            pos = body + length
        if note and orphans:
            self._note_orphans(orphans, last_ns)
        first_ns = self._first_ns if read else 0
        for issue in self._undated:
            self._note(replace(issue, start_ns=first_ns, end_ns=first_ns))
        self._undated = []

    def _salvage(
        self, pos: int, schemas: dict[int, Schema], orphans: dict[int, int]
    ) -> Iterator[_Message]:
        """The messages of a chunk record at ``pos`` that the end of the file cuts short."""
        if self._complete or pos + _RECORD_HEAD.size > self._size:
            return
        opcode, length = _RECORD_HEAD.unpack(self._read(pos, _RECORD_HEAD.size))
        if opcode != Opcode.CHUNK:
            return
        try:
            inner = self._chunk_at(pos + _RECORD_HEAD.size, length)
        except _BadRecordError:
            return
        yield from self._take(inner, schemas, orphans)

    def _take(
        self, records: list[object], schemas: dict[int, Schema], orphans: dict[int, int]
    ) -> list[_Message]:
        """Learn schemas and channels from ``records``; return their messages of known channels."""
        out: list[_Message] = []
        known = self._channels
        for item in records:
            if type(item) is tuple:
                if item[0] in known:
                    out.append(item)
                else:
                    orphans[item[0]] = orphans.get(item[0], 0) + 1
            elif isinstance(item, Schema):
                schemas[item.id] = item
            elif isinstance(item, Channel) and item.id not in known:
                self._remember(item.id, _channel_info(item, schemas.get(item.schema_id)))
        return out

    def _note_dated(self, kind: IntegrityKind, at_ns: int | None, detail: str) -> None:
        """Note a file-wide issue at ``at_ns``; None: before the first message (dated later)."""
        issue = IntegrityIssue(kind, "", at_ns or 0, at_ns or 0, detail)
        if at_ns is None:
            self._undated.append(issue)
        else:
            self._note(issue)

    def _note_damage(self, pos: int, why: str, last_ns: int | None, read: int) -> None:
        kind = IntegrityKind.UNREADABLE if self._complete else IntegrityKind.TRUNCATED
        what = "is damaged" if self._complete else "ends early"
        detail = (
            f"the file {what} near byte {pos} of {self._size} ({why}); "
            f"{read} messages before that point are kept, the rest is lost"
        )
        self._note_dated(kind, last_ns, detail)

    def _note_lost_summary(self, pos: int, last_ns: int | None, read: int) -> None:
        detail = (
            f"the file ends early, after its data section (which ends at byte {pos} of "
            f"{self._size}): its summary is lost, but all {read} messages are kept"
        )
        self._note_dated(IntegrityKind.TRUNCATED, last_ns, detail)

    def _note_bad_record(self, pos: int, opcode: int, why: str, last_ns: int | None) -> None:
        try:
            name = Opcode(opcode).name.lower().replace("_", " ")
        except ValueError:
            name = f"opcode {opcode:#04x}"
        skipped = "its messages are" if opcode == Opcode.CHUNK else "it is"
        detail = f"a {name} record at byte {pos} cannot be read ({why}); {skipped} skipped"
        self._note_dated(IntegrityKind.UNREADABLE, last_ns, detail)

    def _note_orphans(self, orphans: dict[int, int], last_ns: int | None) -> None:
        ids = ", ".join(str(cid) for cid in sorted(orphans)[:5])
        detail = (
            f"{sum(orphans.values())} messages on channel id(s) {ids} that the file never "
            "defines (or whose definition is damaged) are skipped"
        )
        self._note_dated(IntegrityKind.UNREADABLE, last_ns, detail)

    def _check_data_crc(self, pos: int, body: int, length: int, last_ns: int | None) -> None:
        """Compare the data section with the CRC its DataEnd record holds (0: none)."""
        try:
            (expected,) = struct.unpack_from("<I", self._read(body, min(length, 4)))
        except (CutError, struct.error):
            return
        if expected == 0:
            return
        crc = 0
        for at in range(0, pos, _CRC_BLOCK):
            crc = crc32(self._read(at, min(_CRC_BLOCK, pos - at)), crc)
        if crc != expected:
            detail = (
                "the data section's CRC does not match its contents: bytes before byte "
                f"{pos} are damaged, and messages read from them may be wrong"
            )
            self._note_dated(IntegrityKind.UNREADABLE, last_ns, detail)

    def _stream_filtered(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[_Message]:
        if topics is None and start_ns is None and stop_ns is None:
            return self._stream(note=False)
        return self._filter(topics, start_ns, stop_ns)

    def _filter(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[_Message]:
        for message in self._stream(note=False):
            if topics is not None and self._channels[message[0]].topic not in topics:
                continue
            if start_ns is not None and message[1] < start_ns:
                continue
            if stop_ns is not None and message[1] >= stop_ns:
                continue
            yield message

    # --- indexed reading ----------------------------------------------------------------------

    def _indexed(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[_Message]:
        """Merge the wanted chunks' messages by log time (file order breaks ties)."""
        summary = self._summary
        assert summary is not None
        wanted = None
        if topics is not None:
            wanted = {cid for cid, info in self._channels.items() if info.topic in topics}
        tie = itertools.count()
        queue: list[tuple[int, int, int, int, ChunkIndex | _Message]] = []
        for index in summary.chunk_indexes:
            if start_ns is not None and index.message_end_time < start_ns:
                continue
            if stop_ns is not None and index.message_start_time >= stop_ns:
                continue
            offsets = index.message_index_offsets
            if wanted is not None and offsets and not wanted.intersection(offsets):
                continue
            entry = (index.message_start_time, 0, index.chunk_start_offset, next(tie), index)
            queue.append(entry)
        heapq.heapify(queue)
        schemas = dict(summary.schemas)
        orphans: dict[int, int] = {}
        while queue:
            _, _kind, offset, _, item = heapq.heappop(queue)
            if not isinstance(item, ChunkIndex):
                yield item
                continue
            for message in self._take(self._indexed_chunk(item), schemas, orphans):
                t = message[1]
                if wanted is not None and message[0] not in wanted:
                    continue
                if (start_ns is not None and t < start_ns) or (
                    stop_ns is not None and t >= stop_ns
                ):
                    continue
                heapq.heappush(queue, (t, 1, offset, next(tie), message))
        if orphans:
            self._note_orphans(orphans, self._end_ns)

    def _indexed_chunk(self, index: ChunkIndex) -> list[object]:
        at = index.chunk_start_offset
        try:
            opcode, body, length = self._head(at, at + index.chunk_length)
            if opcode != Opcode.CHUNK:
                raise _BadRecordError("the chunk index points at another kind of record")
            return self._chunk_at(body, length)
        except (CutError, _BadRecordError) as err:
            self._note_bad_chunk(index, str(err))
            return []

    # --- LogSource ----------------------------------------------------------------------------

    def _iter(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        if self._summary is not None:
            messages = self._indexed(topics, start_ns, stop_ns)
        elif self._in_order:
            messages = self._stream_filtered(topics, start_ns, stop_ns)
        else:
            selected = list(self._stream_filtered(topics, start_ns, stop_ns))
            selected.sort(key=_log_time)  # stable: file order breaks ties
            messages = iter(selected)
        channels = self._channels
        for cid, log_time, data in messages:
            info = channels[cid]
            yield RawMessage(info.topic, info.msgtype, log_time, data)

    def _make_decoder(self, key: tuple[str, str]) -> Decoder:
        info = self._by_name.get(key)
        if info is None:
            return failing_decoder(f"no channel {key[0]!r} of type {key[1]!r} in this file")
        encoding = info.message_encoding
        if encoding == "json":
            return decode_json
        fmt: DefinitionFormat
        if encoding == "cdr" and info.schema_encoding in ("ros2msg", "ros2idl"):
            fmt = "msg" if info.schema_encoding == "ros2msg" else "idl"
            make = cdr_decoder
        elif encoding == "ros1" and info.schema_encoding == "ros1msg":
            fmt, make = "msg", ros1_decoder
        else:
            schema = info.schema_encoding or "no schema"
            return failing_decoder(f"unsupported message encoding {encoding!r} ({schema})")
        try:
            store = self._types.store_for(info.msgtype, fmt, info.schema_text)
        except MessageDecodeError as err:
            self._definition_failed(key, err)
            return failing_decoder(str(err))
        self._note_conflicts(key[0], self._types.conflicts(info.msgtype, fmt, info.schema_text))
        return make(store, info.msgtype)

    def _release(self) -> None:
        self._file.close()


def _records_in(data: bytes, *, partial: bool) -> Iterator[tuple[int, bytes]]:
    """Yield (opcode, body) of the records packed in ``data``.

    Raises:
        _BadRecordError: A record runs past the end of ``data`` (unless ``partial``: then the
            incomplete last record is dropped).
    """
    pos = 0
    end = len(data)
    empty = 0
    while pos < end:
        if pos + _RECORD_HEAD.size > end:
            if partial:
                return
            raise _BadRecordError("a record head runs past the end of the chunk")
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        if opcode == 0:
            raise _BadRecordError(_ZEROED)
        empty = empty + 1 if length == 0 else 0
        if empty > _EMPTY_RUN:
            raise _BadRecordError(_EMPTY)
        body = pos + _RECORD_HEAD.size
        if length > end - body:
            if partial:
                return
            raise _BadRecordError(f"a record of {length} bytes runs past the end of the chunk")
        yield opcode, data[body : body + length]
        pos = body + length


def _inner_records(data: bytes, *, partial: bool) -> list[object]:
    """The schemas, channels and messages of a decompressed chunk, in order.

    Message records, nearly all of a chunk, are parsed inline: this loop is the hot path of
    every sequential read.

    Raises:
        _BadRecordError: A record runs past the end of ``data`` (unless ``partial``: then the
            incomplete last record is dropped) or is malformed.
    """
    out: list[object] = []
    head = _RECORD_HEAD.unpack_from
    message_head = _MESSAGE_HEAD.unpack_from
    pos = 0
    end = len(data)
    empty = 0
    while pos < end:
        body = pos + _RECORD_HEAD.size
        if body > end:
            if partial:
                break
            raise _BadRecordError("a record head runs past the end of the chunk")
        opcode, length = head(data, pos)
        pos = body + length
        if pos > end:
            if partial:
                break
            raise _BadRecordError(f"a record of {length} bytes runs past the end of the chunk")
        if length == 0:
            # Empty records (an opcode-0 run is what zeroed data looks like) are refused in
            # O(1) per run, not walked 9 bytes at a time through a chunk of zeros.
            if opcode == 0:
                raise _BadRecordError(_ZEROED)
            empty += 1
            if empty > _EMPTY_RUN:
                raise _BadRecordError(_EMPTY)
            continue
        empty = 0
        if opcode == _OP_MESSAGE:
            if length < _MESSAGE_HEAD.size:
                raise _BadRecordError(f"a message record of {length} bytes is too short")
            channel_id, _, log_time, _ = message_head(data, body)
            out.append((channel_id, log_time, data[body + _MESSAGE_HEAD.size : pos]))
        elif opcode == _OP_CHANNEL:
            out.append(_parse(Channel, data[body:pos]))
        elif opcode == _OP_SCHEMA:
            out.append(_parse(Schema, data[body:pos]))
        elif opcode == 0:
            raise _BadRecordError(_ZEROED)
    return out


class _ChunkFields(NamedTuple):
    """The fields of a chunk record."""

    uncompressed_size: int
    crc: int
    compression: str
    data: bytes


_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, CRC, compression length


def _chunk_fields(body: bytes, *, partial: bool) -> _ChunkFields:
    """Parse a chunk record body; with ``partial``, its records may be cut short.

    Raises:
        _BadRecordError: The fields do not fit in the body (even when ``partial``: nothing of
            the records is there then).
    """
    if len(body) < _CHUNK_HEAD.size:
        raise _BadRecordError("the chunk's fixed fields are cut short")
    _, _, size, crc, name_length = _CHUNK_HEAD.unpack_from(body)
    at = _CHUNK_HEAD.size + name_length
    if at + 8 > len(body):
        raise _BadRecordError("the chunk's compression name runs past its record")
    try:
        compression = body[_CHUNK_HEAD.size : at].decode("utf-8")
    except UnicodeDecodeError:
        raise _BadRecordError("the chunk's compression name is not UTF-8") from None
    (records_length,) = struct.unpack_from("<Q", body, at)
    data = body[at + 8 : at + 8 + records_length]
    if len(data) != records_length and not partial:
        raise _BadRecordError(f"the chunk's {records_length} bytes of records run past its record")
    return _ChunkFields(size, crc, compression, data)


_CHUNK_INDEX_HEAD = struct.Struct("<QQQQI")
"""A chunk index's message start and end times, chunk start and length, and the byte length
of its message index offsets."""
_INDEX_OFFSET = struct.Struct("<HQ")
_U32 = struct.Struct("<I")
_TWO_U64 = struct.Struct("<QQ")
_U64 = struct.Struct("<Q")


def _chunk_index(body: bytes) -> ChunkIndex:
    """Parse a chunk index record exactly as ``ChunkIndex.read`` through `_parse` does.

    A summary holds one per chunk (275 in a one-hour recording), and the library's parser,
    which reads field by field through a stream, took 20 ms of every audit for them. The
    same fields in the same order, with the same outcome: offsets are read in pairs until
    their declared length is reached (or passed), a later pair for a channel replaces an
    earlier one, a field past the end of the record is `_BadRecordError`, bytes after the
    last field are ignored.
    """
    size = len(body)
    if size < _CHUNK_INDEX_HEAD.size:
        raise _BadRecordError("a field runs past the end of its record")
    start_ns, end_ns, chunk_start, chunk_length, offsets_length = _CHUNK_INDEX_HEAD.unpack_from(
        body
    )
    pos = _CHUNK_INDEX_HEAD.size
    stop = pos + offsets_length
    offsets: dict[int, int] = {}
    if offsets_length % _INDEX_OFFSET.size == 0 and stop <= size:
        offsets.update(_INDEX_OFFSET.iter_unpack(body[pos:stop]))
        pos = stop
    while pos < stop:
        if pos + _INDEX_OFFSET.size > size:
            raise _BadRecordError("a field runs past the end of its record")
        channel_id, offset = _INDEX_OFFSET.unpack_from(body, pos)
        offsets[channel_id] = offset
        pos += _INDEX_OFFSET.size
    if pos + 12 > size:
        raise _BadRecordError("a field runs past the end of its record")
    (index_length,) = _U64.unpack_from(body, pos)
    (name_length,) = _U32.unpack_from(body, pos + 8)
    pos += 12
    if pos + name_length + 16 > size:
        raise _BadRecordError("a field runs past the end of its record")
    try:
        compression = str(body[pos : pos + name_length], "utf-8")
    except UnicodeDecodeError as err:
        raise _BadRecordError(one_line(err, CAUSE_CHARS)) from None
    compressed, uncompressed = _TWO_U64.unpack_from(body, pos + name_length)
    return ChunkIndex(
        message_index_offsets=offsets,
        message_index_length=index_length,
        message_start_time=start_ns,
        message_end_time=end_ns,
        chunk_start_offset=chunk_start,
        chunk_length=chunk_length,
        compression=compression,
        compressed_size=compressed,
        uncompressed_size=uncompressed,
    )


def _summary_of(section: bytes) -> Summary:
    """Parse a summary section: schemas, channels, statistics and chunk indexes."""
    summary = Summary()
    for opcode, body in _records_in(section, partial=False):
        if opcode == Opcode.SCHEMA:
            schema = _parse(Schema, body)
            summary.schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            channel = _parse(Channel, body)
            summary.channels[channel.id] = channel
        elif opcode == Opcode.STATISTICS:
            summary.statistics = _parse(Statistics, body)
        elif opcode == Opcode.CHUNK_INDEX:
            summary.chunk_indexes.append(_chunk_index(body))
    return summary
