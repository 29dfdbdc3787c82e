"""Standalone MCAP files through the ``mcap`` library.

A file with a complete, self-consistent summary is read through the indexed
(seeking) reader: topics, counts and the time span come from its statistics, and iteration
only decompresses the chunks that hold the wanted topics. Any other file (no summary, a summary
that lacks channels or schemas, a truncated or damaged file) is read sequentially record by
record: what comes before the damage is kept, a damaged chunk is skipped, and the damage is
recorded as an integrity issue.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.exceptions import EndOfFile
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.summary import Summary

from safety_audit.readers._decode import (
    Decoder,
    DefinitionFormat,
    TypeRegistry,
    cdr_decoder,
    decode_json,
    failing_decoder,
    ros1_decoder,
    ros2_msgtype,
)
from safety_audit.readers._source import LogSource, MessageDecodeError, one_line, read_error
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, RawMessage

__all__ = ["MCAP_MAGIC", "McapSource"]

MCAP_MAGIC = b"\x89MCAP0\r\n"

_RECORD_SIZE_LIMIT = 1 << 31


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


def _usable_summary(summary: Summary | None) -> bool:
    """Whether the indexed reader can serve every message from this summary alone."""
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
    if summary.chunk_indexes:
        if len(summary.chunk_indexes) != stats.chunk_count:
            return False
        for index in summary.chunk_indexes:
            if any(cid not in channels for cid in index.message_index_offsets):
                return False
    return True


class McapSource(LogSource):
    """An open MCAP file.

    Args:
        path: The file; it must start with the MCAP magic.

    Raises:
        LogReadError: Not even the MCAP header record can be read.
    """

    def __init__(self, path: Path) -> None:
        super().__init__(path, "mcap")
        self._file: BinaryIO = path.open("rb")
        self._size = os.fstat(self._file.fileno()).st_size
        self._channels: dict[int, _ChannelInfo] = {}
        self._by_name: dict[tuple[str, str], _ChannelInfo] = {}
        self._types = TypeRegistry()
        self._summary: Summary | None = None
        self._in_order = True
        try:
            self._check_header()
            self._summary = self._read_summary()
            if self._summary is not None:
                self._load_summary(self._summary)
            else:
                self._scan()
        except BaseException:
            self._file.close()
            raise

    @property
    def indexed(self) -> bool:
        """Whether the file is read through its summary and chunk indexes."""
        return self._summary is not None

    # --- opening ------------------------------------------------------------------------------

    def _check_header(self) -> None:
        self._file.seek(0)
        try:
            reader = StreamReader(self._file, record_size_limit=_RECORD_SIZE_LIMIT)
            first = next(iter(reader.records))
        except Exception as err:
            raise read_error(self._path, f"MCAP header is unreadable: {one_line(err)}") from None
        if not isinstance(first, Header):
            raise read_error(self._path, "MCAP file does not start with a header record")

    def _read_summary(self) -> Summary | None:
        try:
            self._file.seek(0)
            summary = SeekingReader(self._file, record_size_limit=_RECORD_SIZE_LIMIT).get_summary()
        except Exception:
            return None  # no usable footer: read sequentially
        return summary if _usable_summary(summary) else None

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
        for cid, message in self._stream(note=True):
            counts[cid] = counts.get(cid, 0) + 1
            t = message.log_time
            if t < previous:
                self._in_order = False
            previous = t
            first = t if first is None or t < first else first
            last = t if last is None or t > last else last
        self._set_topics(counts)
        if first is not None and last is not None:
            self._start_ns, self._end_ns = first, last

    # --- sequential reading -------------------------------------------------------------------

    def _stream(self, *, note: bool) -> Iterator[tuple[int, Message]]:
        """Yield (channel id, message) in file order, skipping what cannot be read."""
        self._file.seek(0)
        records = iter(
            StreamReader(self._file, emit_chunks=True, record_size_limit=_RECORD_SIZE_LIMIT).records
        )
        schemas: dict[int, Schema] = {}
        last_ns = 0
        read = 0
        footer = False
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as err:
                if note and not footer:
                    self._note_damage(err, last_ns, read)
                break
            inner: list[object]
            if isinstance(record, Chunk):
                try:
                    inner = list(breakup_chunk(record, validate_crc=True))
                except Exception as err:
                    if note:
                        self._note_bad_chunk(record, err)
                    continue
            else:
                inner = [record]
            for item in inner:
                if isinstance(item, Schema):
                    schemas[item.id] = item
                elif isinstance(item, Channel):
                    if item.id not in self._channels:
                        self._remember(item.id, _channel_info(item, schemas.get(item.schema_id)))
                elif isinstance(item, Message):
                    if item.channel_id in self._channels:
                        last_ns = item.log_time
                        read += 1
                        yield item.channel_id, item
                elif isinstance(item, Footer):
                    footer = True

    def _note_damage(self, err: Exception, last_ns: int, read: int) -> None:
        pos = self._file.tell()
        cut = isinstance(err, EndOfFile) or pos >= self._size
        kind = IntegrityKind.TRUNCATED if cut else IntegrityKind.UNREADABLE
        what = "ends early" if cut else "is damaged"
        detail = (
            f"the file {what} near byte {pos} of {self._size} ({one_line(err)}); "
            f"{read} messages before that point are kept, the rest is lost"
        )
        self._note(IntegrityIssue(kind, "", last_ns, last_ns, detail))

    def _note_bad_chunk(self, chunk: Chunk, err: Exception) -> None:
        detail = (
            f"a {chunk.compression or 'uncompressed'} chunk of {chunk.uncompressed_size} bytes "
            f"cannot be read ({one_line(err)}); its messages are skipped"
        )
        self._note(
            IntegrityIssue(
                IntegrityKind.UNREADABLE,
                "",
                chunk.message_start_time,
                chunk.message_end_time,
                detail,
            )
        )

    def _stream_filtered(
        self,
        topics: frozenset[str] | None,
        start_ns: int | None,
        stop_ns: int | None,
        *,
        note: bool = False,
    ) -> Iterator[tuple[int, Message]]:
        for cid, message in self._stream(note=note):
            if topics is not None and self._channels[cid].topic not in topics:
                continue
            if start_ns is not None and message.log_time < start_ns:
                continue
            if stop_ns is not None and message.log_time >= stop_ns:
                continue
            yield cid, message

    def _stream_sorted(
        self,
        topics: frozenset[str] | None,
        start_ns: int | None,
        stop_ns: int | None,
        *,
        note: bool = False,
    ) -> Iterator[tuple[int, Message]]:
        selected = list(self._stream_filtered(topics, start_ns, stop_ns, note=note))
        selected.sort(key=lambda item: item[1].log_time)  # stable: file order breaks ties
        return iter(selected)

    # --- LogSource ----------------------------------------------------------------------------

    def _raw(self, cid: int, message: Message) -> RawMessage:
        info = self._channels[cid]
        return RawMessage(info.topic, info.msgtype, message.log_time, message.data)

    def _iter(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        if self._summary is None:
            if self._in_order:
                pairs = self._stream_filtered(topics, start_ns, stop_ns)
            else:
                pairs = self._stream_sorted(topics, start_ns, stop_ns)
            for cid, message in pairs:
                yield self._raw(cid, message)
            return
        yielded = 0
        try:
            self._file.seek(0)
            reader = SeekingReader(
                self._file, validate_crcs=True, record_size_limit=_RECORD_SIZE_LIMIT
            )
            for _, channel, message in reader.iter_messages(
                topics=None if topics is None else sorted(topics),
                start_time=start_ns,
                end_time=stop_ns,
                log_time_order=True,
            ):
                raw = self._raw(channel.id, message)
                yielded += 1
                yield raw
            return
        except Exception:
            pass  # a misleading index or a damaged chunk: read the rest sequentially
        for cid, message in self._stream_sorted(topics, start_ns, stop_ns, note=True):
            if yielded:
                yielded -= 1
                continue
            yield self._raw(cid, message)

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
            return failing_decoder(str(err))
        return make(store, info.msgtype)

    def _release(self) -> None:
        self._file.close()
