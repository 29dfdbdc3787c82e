"""Reading a recording whole and writing it back in its own format: MCAP, ROS 2 bag, ROS 1 bag.

Each format gives its messages as `Entry` records in file order, keyed by channel (MCAP) or
connection (bags), a `Codec` per topic built from the recording's own message definitions
(rosbags' typestores), and a writer that copies everything else as it was: MCAP schemas,
channels, metadata and attachments; bag connections with their definitions, digests and QoS.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import Reader as Ros2Reader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from safety_audit.errors import LogReadError, OutputError, one_line
from safety_audit.inject._apply import Codec, Entry
from safety_audit.outputs import atomic_output
from safety_audit.readers import UserTypes, definition_problem

__all__ = ["Recording", "read_recording"]


@dataclass(slots=True)
class Recording:
    """A recording read whole.

    Attributes:
        fmt: ``mcap``, ``ros2`` or ``ros1``.
        topics: Key (channel or connection id) to topic name.
        types: Key to message type, as the recording names it.
        messages: Every message in file order.
        codecs: Key to its codec (absent: the type cannot be decoded).
        write: Writes the recording with the given messages to a path.
    """

    fmt: str
    topics: dict[int, str]
    types: dict[int, str]
    messages: list[Entry]
    codecs: dict[int, Codec] = field(default_factory=dict)
    write: Callable[[Path, Sequence[Entry]], None] = lambda _p, _m: None

    @property
    def start_ns(self) -> int:
        """The first log time in ns (0: no messages)."""
        return min((m.log_time_ns for m in self.messages), default=0)

    @property
    def end_ns(self) -> int:
        """The last log time in ns (0: no messages)."""
        return max((m.log_time_ns for m in self.messages), default=0)


def _ros2_name(name: str) -> str:
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def _codec(store: Typestore, name: str, encoding: str) -> Codec:
    """Serialise and deserialise one type with a store: CDR (ROS 2) or ROS 1."""
    if encoding == "ros1":
        return Codec(
            lambda data: store.deserialize_ros1(data, name),
            lambda msg: bytes(store.serialize_ros1(msg, name)),
        )
    return Codec(
        lambda data: store.deserialize_cdr(data, name),
        lambda msg: bytes(store.serialize_cdr(msg, name)),
    )


def _cdr_codec(text: str, fmt: str, typename: str) -> Codec | None:
    store = get_typestore(Stores.EMPTY)
    name = _ros2_name(typename)
    if definition_problem(name, text) is not None:
        return None  # too large to parse: the topic cannot be changed
    try:
        types = get_types_from_idl(text) if fmt == "idl" else get_types_from_msg(text, name)
        if definition_problem(name, text, types) is not None:
            return None
        store.register(types)
    except Exception:  # a definition rosbags cannot parse: the topic cannot be changed
        return None
    return _codec(store, name, "cdr")


def _fallback_store(types: UserTypes | None) -> Typestore:
    """Rosbags' Humble store, as the readers fall back to, with the user's definitions."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    if types is not None:
        store.register(dict(types.definitions))
    return store


def _store_codec(store: Typestore, typename: str) -> Codec | None:
    """A codec from the fallback store (None: the type is not in it)."""
    name = _ros2_name(typename)
    if name not in store.fielddefs:
        return None
    return _codec(store, name, "cdr")


def _ros1_codec(text: str, typename: str) -> Codec | None:
    store = get_typestore(Stores.EMPTY)
    name = _ros2_name(typename)
    if definition_problem(name, text) is not None:
        return None  # too large to parse
    try:
        types = get_types_from_msg(text, name)
        if definition_problem(name, text, types) is not None:
            return None
        store.register(types)
    except Exception:  # a definition rosbags cannot parse
        return None
    return _codec(store, name, "ros1")


def read_recording(path: Path, fmt: str, types: UserTypes | None = None) -> Recording:
    """Read a recording whole, in the format the readers detected.

    Args:
        path: The recording.
        fmt: ``mcap``, ``ros2`` or ``ros1``, as `safety_audit.readers.open_log` tells.
        types: The user's definitions (``--types``), for the types the recording carries no
            definition of; the recording's own always win.

    Raises:
        LogReadError: The recording cannot be read.
    """
    fallback = _fallback_store(types)
    try:
        if fmt == "mcap":
            return _read_mcap(path)
        if fmt == "ros2":
            return _read_ros2(path, fallback)
        return _read_ros1(path)
    except LogReadError:
        raise
    except Exception as err:  # the libraries raise anything on a damaged file
        raise LogReadError(one_line(f"{path}: cannot read for injection: {err}", 400)) from None


# --- MCAP -------------------------------------------------------------------------------------


def _read_mcap(path: Path) -> Recording:
    with path.open("rb") as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
        schemas: dict[int, Any] = dict(summary.schemas) if summary else {}
        channels: dict[int, Any] = dict(summary.channels) if summary else {}
        compression = ""
        if summary and summary.chunk_indexes:
            compression = summary.chunk_indexes[0].compression
        messages: list[Entry] = []
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema is not None:
                schemas.setdefault(schema.id, schema)
            channels.setdefault(channel.id, channel)
            messages.append(
                Entry(
                    message.log_time,
                    message.data,
                    message.publish_time,
                    message.sequence,
                    channel.id,
                    len(messages),
                )
            )
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        attachments = list(reader.iter_attachments())
    codecs: dict[int, Codec] = {}
    for cid, channel in channels.items():
        schema = schemas.get(channel.schema_id)
        if schema is None:
            continue
        text = schema.data.decode("utf-8", "replace")
        codec: Codec | None = None
        if channel.message_encoding == "cdr" and schema.encoding in ("ros2msg", "ros2idl"):
            codec = _cdr_codec(text, "idl" if schema.encoding == "ros2idl" else "msg", schema.name)
        elif channel.message_encoding == "ros1" and schema.encoding == "ros1msg":
            codec = _ros1_codec(text, schema.name)
        if codec is not None:
            codecs[cid] = codec

    def write(target: Path, out: Sequence[Entry]) -> None:
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}
        with atomic_output(target) as fh:
            writer = McapWriter(fh, compression=kinds.get(compression, CompressionType.NONE))
            writer.start(profile=header.profile, library=header.library)
            schema_ids = {
                sid: writer.register_schema(name=s.name, encoding=s.encoding, data=s.data)
                for sid, s in sorted(schemas.items())
            }
            channel_ids = {
                cid: writer.register_channel(
                    topic=c.topic,
                    message_encoding=c.message_encoding,
                    schema_id=schema_ids.get(c.schema_id, 0),
                    metadata=dict(c.metadata),
                )
                for cid, c in sorted(channels.items())
            }
            for item in out:
                writer.add_message(
                    channel_ids[item.key],
                    log_time=item.log_time_ns,
                    data=item.data,
                    publish_time=item.publish_time_ns,
                    sequence=item.sequence,
                )
            for a in attachments:
                writer.add_attachment(
                    create_time=a.create_time,
                    log_time=a.log_time,
                    name=a.name,
                    media_type=a.media_type,
                    data=a.data,
                )
            for name, data in metadata:
                writer.add_metadata(name, data)
            writer.finish()  # type: ignore[no-untyped-call]

    return Recording(
        "mcap",
        {cid: c.topic for cid, c in channels.items()},
        {cid: schemas[c.schema_id].name for cid, c in channels.items() if c.schema_id in schemas},
        messages,
        codecs,
        write,
    )


# --- bags -------------------------------------------------------------------------------------


@contextmanager
def _beside(target: Path) -> Iterator[Path]:
    """A path in a fresh temporary folder beside ``target``, renamed onto it when whole.

    A bag writer creates its own file or directory, which must not exist: it writes here, and
    the result replaces ``target`` only once complete (a directory ``target`` must not exist).
    """
    folder = target.parent if str(target.parent) else Path()
    if target.is_dir():
        msg = f"{target}: a directory is there already (remove it, or choose another -o)"
        raise OutputError(msg, usage=True)
    try:
        temp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder))
    except OSError as err:
        raise OutputError(f"{target}: could not write: {err.strerror or err}") from err
    try:
        inner = temp / target.name
        yield inner
        os.replace(inner, target)
    except OSError as err:
        raise OutputError(f"{target}: could not write: {err.strerror or err}") from err
    finally:
        shutil.rmtree(temp, ignore_errors=True)


def _read_ros2(path: Path, fallback: Typestore) -> Recording:
    with Ros2Reader(path) as reader:
        connections = {c.id: c for c in reader.connections}
        messages = [
            Entry(t, bytes(data), t, 0, conn.id, i)
            for i, (conn, t, data) in enumerate(reader.messages())
        ]
        mode, comp = reader.compression_mode, reader.compression_format
    mcap_storage = any(p.suffix == ".mcap" for p in Path(path).iterdir())
    codecs: dict[int, Codec] = {}
    exts: dict[int, Any] = {cid: c.ext for cid, c in connections.items()}
    for cid, conn in connections.items():
        fmt = "idl" if conn.msgdef.format.name == "IDL" else "msg"
        if exts[cid].serialization_format != "cdr":
            continue
        if conn.msgdef.data:
            codec = _cdr_codec(conn.msgdef.data, fmt, conn.msgtype)
        else:  # an older bag carries no definitions: the readers' fallback store
            codec = _store_codec(fallback, conn.msgtype)
        if codec is not None:
            codecs[cid] = codec

    def write(target: Path, out: Sequence[Entry]) -> None:
        plugin = StoragePlugin.MCAP if mcap_storage else StoragePlugin.SQLITE3
        with _beside(target) as inner:
            bag = Ros2Writer(inner, version=9, storage_plugin=plugin)
            if mode and comp:
                bag.set_compression(CompressionMode[mode.upper()], CompressionFormat[comp.upper()])
            with bag as writer:
                added = {
                    cid: writer.add_connection(
                        c.topic,
                        c.msgtype,
                        **_definition(c.topic, c.msgtype, c.msgdef.data, c.digest, fallback),
                        serialization_format=exts[cid].serialization_format,
                        offered_qos_profiles=exts[cid].offered_qos_profiles,
                    )
                    for cid, c in sorted(connections.items())
                }
                for item in out:
                    writer.write(added[item.key], item.log_time_ns, item.data)

    return Recording(
        "ros2",
        {cid: c.topic for cid, c in connections.items()},
        {cid: c.msgtype for cid, c in connections.items()},
        messages,
        codecs,
        write,
    )


def _definition(
    topic: str, msgtype: str, msgdef: str, digest: str, fallback: Typestore
) -> dict[str, Any]:
    """How a ROS 2 connection's definition is written: as recorded, else from the fallback.

    A bag older than recorded definitions (rosbag2 before Iron) carries none; the writer then
    takes the definition of the user's ``--types`` or rosbags' Humble store, as the readers
    decode it.

    Raises:
        LogReadError: Neither the bag, the user nor the store has the type's definition.
    """
    if msgdef and digest:
        return {"msgdef": msgdef, "rihs01": digest}
    if msgtype not in fallback.fielddefs:
        msg = (
            f"topic {topic}: the bag records no definition of {msgtype}, and neither --types "
            "nor rosbags has one"
        )
        raise LogReadError(one_line(msg, 400))
    return {"typestore": fallback}


def _read_ros1(path: Path) -> Recording:
    with Ros1Reader(path) as reader:
        connections = {c.id: c for c in reader.connections}
        messages = [
            Entry(t, bytes(data), t, 0, conn.id, i)
            for i, (conn, t, data) in enumerate(reader.messages())
        ]
        compressors = {
            getattr(chunk.decompressor, "__module__", "") or "" for chunk in reader.chunks.values()
        }
    lz4 = any("lz4" in c for c in compressors)
    bz2 = any("bz2" in c for c in compressors)
    codecs: dict[int, Codec] = {}
    for cid, conn in connections.items():
        if conn.msgdef.data:
            codec = _ros1_codec(conn.msgdef.data, conn.msgtype)
            if codec is not None:
                codecs[cid] = codec

    def write(target: Path, out: Sequence[Entry]) -> None:
        with _beside(target) as inner:
            bag = Ros1Writer(inner)
            if lz4 or bz2:
                formats = Ros1Writer.CompressionFormat
                bag.set_compression(formats.LZ4 if lz4 else formats.BZ2)
            with bag as writer:
                _write_ros1(writer, connections, out)

    return Recording(
        "ros1",
        {cid: c.topic for cid, c in connections.items()},
        {cid: c.msgtype for cid, c in connections.items()},
        messages,
        codecs,
        write,
    )


def _write_ros1(writer: Any, connections: dict[int, Any], out: Sequence[Entry]) -> None:
    added = {
        cid: writer.add_connection(
            c.topic,
            c.msgtype,
            msgdef=c.msgdef.data or None,
            md5sum=c.digest or None,
            callerid=c.ext.callerid,
            latching=c.ext.latching,
        )
        for cid, c in sorted(connections.items())
    }
    for item in out:
        writer.write(added[item.key], item.log_time_ns, item.data)
