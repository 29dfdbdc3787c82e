"""Message decoding: rosbags typestores built from a recording's own definitions, and JSON.

Every message type is registered from the definition text the recording carries. One
unparsable definition (a service-event schema with ``---``, say) makes only its own topic
undecodable, not the whole recording; two incompatible definitions of one type name (ROS 1 and
ROS 2 headers in one MCAP) each get their own typestore.
"""

from __future__ import annotations

import bz2
import contextlib
import contextvars
import io
import json
import re
import struct
import weakref
from collections.abc import Callable, Iterator
from functools import lru_cache
from typing import TYPE_CHECKING, Literal, Protocol, cast

import lz4.frame  # type: ignore[import-untyped]
import zstandard

try:  # the standard library's zstd (Python 3.14), or its backport (a dependency of rosbags)
    from compression import zstd as _zstd  # type: ignore[import-not-found,unused-ignore]
except ImportError:  # pragma: no cover - depends on the Python version
    from backports import zstd as _zstd  # type: ignore[no-redef,unused-ignore]
from rosbags.serde import SerdeError
from rosbags.serde.cdr import generate_deserialize_cdr
from rosbags.serde.ros1 import generate_deserialize_ros1
from rosbags.typesys import (
    Stores,
    TypesysError,
    get_types_from_idl,
    get_types_from_msg,
    get_typestore,
)
from rosbags.typesys.base import normalize_fieldname
from rosbags.typesys.store import Typestore

from safety_audit.errors import ConfigError, one_line
from safety_audit.readers._source import CAUSE_CHARS, MessageDecodeError, MissingDefinitionError
from safety_audit.readers._usertypes import MAX_FIELDS, UserTypes, field_difference, references

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict

__all__ = [
    "CHUNK_SLACK",
    "DEFAULT_MAX_MEMORY_BYTES",
    "MAX_CHUNK_BYTES",
    "MAX_DEFINITION_CHARS",
    "MAX_DEFINITION_FIELDS",
    "MIN_MAX_MEMORY_BYTES",
    "CorruptChunkError",
    "Decoder",
    "DefinitionFormat",
    "JsonMessage",
    "TypeRegistry",
    "check_budget",
    "decode_json",
    "decompress_bounded",
    "decompress_unit",
    "decompression_limit",
    "definition_problem",
    "failing_decoder",
    "limit_error",
    "max_memory",
    "memory_budget",
    "parse_size",
    "ros2_msgtype",
    "store_by_distro",
]

Decoder = Callable[[bytes], object]
DefinitionFormat = Literal["msg", "idl", "none"]

_IDL_SEPARATOR = "=" * 80 + "\n"

MAX_CHUNK_BYTES = 1 << 31
"""Largest decompressed chunk accepted (2 GiB); a larger declared size is taken as damage."""

CHUNK_SLACK = 1 << 16
"""What a chunk's stored data may exceed the decompression limit by: a chunk record's fields
and a compressed stream's own overhead over its data. [bytes]"""

_PIECE_BYTES = 1 << 20

DEFAULT_MAX_MEMORY_BYTES = 1 << 30
"""The default ``--max-memory`` budget (1 GiB): a 4-hour mission's signals take about 100 MB."""

_UNIT_SHARE = 8
"""One decompressed unit (a chunk, a message, a file in memory) may take 1/8 of the budget."""

_budget: contextvars.ContextVar[int] = contextvars.ContextVar(
    "safety_audit_max_memory", default=DEFAULT_MAX_MEMORY_BYTES
)


def max_memory() -> int:
    """Return the memory budget in force for reading recordings, in bytes."""
    return _budget.get()


def decompression_limit() -> int:
    """Return the most bytes one decompressed unit may take under the budget in force."""
    return max(1, _budget.get() // _UNIT_SHARE)


MIN_MAX_MEMORY_BYTES = 16 << 20
"""The smallest budget accepted (16 MiB): below it not even a real chunk would fit."""

_SIZE = re.compile(r"(\d+(?:\.\d+)?)\s*([kmgt]?)(?:i?b)?", re.IGNORECASE)
_SIZE_UNITS = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def parse_size(text: str) -> int:
    """Read a memory size: bytes, or a number with K, M, G or T (binary: ``512M``, ``2G``).

    Args:
        text: The size, as given to ``--max-memory``.

    Returns:
        The size. [bytes]

    Raises:
        ConfigError: Not a size, or a size below ``MIN_MAX_MEMORY_BYTES``.
    """
    match = _SIZE.fullmatch(text.strip())
    if match is None:
        msg = f"--max-memory: {text[:40]!r} is not a size (bytes, or a number with K, M, G or T)"
        raise ConfigError(msg)
    size = int(float(match.group(1)) * _SIZE_UNITS[match.group(2).lower()])
    check_budget(size)
    return size


def check_budget(max_bytes: object) -> int:
    """Return ``max_bytes`` if it is a usable memory budget.

    Raises:
        ConfigError: Not an integer, or below ``MIN_MAX_MEMORY_BYTES``.
    """
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int):
        msg = f"max_memory_bytes must be an integer number of bytes, got {max_bytes!r}"
        raise ConfigError(msg)
    if max_bytes < MIN_MAX_MEMORY_BYTES:
        msg = (
            f"--max-memory: {max_bytes} bytes is below the least a recording needs "
            f"({MIN_MAX_MEMORY_BYTES >> 20} MiB)"
        )
        raise ConfigError(msg)
    return max_bytes


@contextlib.contextmanager
def memory_budget(max_bytes: int | None) -> Iterator[None]:
    """Read recordings under ``max_bytes`` of memory budget (None: keep the one in force).

    The budget in force is ``DEFAULT_MAX_MEMORY_BYTES`` unless an enclosing ``memory_budget``
    set another (the command line's ``--max-memory`` does so for the whole command).

    Args:
        max_bytes: The budget. [bytes]

    Raises:
        ConfigError: ``max_bytes`` is not an integer of at least ``MIN_MAX_MEMORY_BYTES``.
    """
    if max_bytes is None:
        yield
        return
    token = _budget.set(check_budget(max_bytes))
    try:
        yield
    finally:
        _budget.reset(token)


class CorruptChunkError(Exception):
    """A chunk's data cannot be decompressed to the size its record declares."""


def limit_error(size: int, *, declared: bool) -> CorruptChunkError:
    """The error for a unit of ``size`` bytes over the decompression limit in force.

    Args:
        size: The size declared, or the size reached so far. [bytes]
        declared: Whether ``size`` is the size the file declares (else: what decompressed).
    """
    limit = decompression_limit()
    what = f"declares {size}" if declared else f"decompresses to more than {limit}"
    return CorruptChunkError(
        f"{what} bytes, over the {limit}-byte limit of one decompressed unit under the "
        f"{max_memory()}-byte memory budget (--max-memory)"
    )


def decompress_bounded(method: str, data: bytes, size: int, *, partial: bool = False) -> bytes:
    """Decompress one chunk of a recording without ever holding more than ``size`` bytes.

    The declared size comes from the file and may be damaged, so nothing is allocated from it:
    output grows piece by piece and decompression stops as soon as it exceeds ``size``. A
    declared size over :func:`decompression_limit` is refused before anything is decompressed.

    Args:
        method: ``""`` or ``"none"`` (stored), ``"zstd"``, ``"lz4"`` (frame format) or ``"bz2"``.
        data: The compressed bytes.
        size: The decompressed size the chunk declares. [bytes]
        partial: ``data`` is the start of a chunk cut short by the end of the file: return
            whatever decompresses from it instead of requiring ``size`` bytes.

    Returns:
        The decompressed bytes (exactly ``size`` of them unless ``partial``).

    Raises:
        CorruptChunkError: Unknown method, a declared size over the decompression limit, a
            corrupt stream, or output of another size than declared.
    """
    if size < 0 or size > MAX_CHUNK_BYTES:
        raise CorruptChunkError(f"declares {size} decompressed bytes, beyond any real chunk")
    if size > decompression_limit():
        raise limit_error(size, declared=True)
    out = _decompress(method, data, size, partial=partial)
    if len(out) > size or (not partial and len(out) != size):
        raise CorruptChunkError(
            f"decompresses to {'more than ' if len(out) > size else ''}{len(out)} bytes, "
            f"not the {size} its record declares"
        )
    return out


def decompress_into(method: str, data: bytes, out: memoryview, size: int) -> memoryview:
    """Decompress one chunk of ``size`` declared bytes into the start of ``out``.

    `decompress_bounded` for a caller that holds the buffer already (a group of chunks read
    as one): a zstd chunk decompresses in place, with no copy of its output; the others are
    decompressed by `decompress_bounded` and copied in. ``out`` must hold at least ``size + 1``
    bytes: a zstd chunk that decompresses to more than it declares is told by the byte past
    ``size`` (asking the decompressor for more after it has filled a buffer exactly does not
    tell, when the chunk is cut short). That byte may be written; nothing past it is.

    Returns:
        ``out[:size]``, filled.

    Raises:
        CorruptChunkError: As `decompress_bounded`: unknown method, a size over the limit, a
            corrupt stream, or output of another size than ``size``.
        ValueError: ``out`` has no room for the byte past ``size``.
    """
    if len(out) <= size:
        raise ValueError(f"decompress_into needs {size + 1} bytes of room, not {len(out)}")
    if method != "zstd":
        out[:size] = decompress_bounded(method, data, size)
        return out[:size]
    if size > decompression_limit():
        raise limit_error(size, declared=True)
    reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True)
    room = out[: size + 1]
    got = 0
    try:
        while got <= size:
            filled = reader.readinto(room[got:])
            if not filled:
                break
            got += filled
    except zstandard.ZstdError as err:
        raise CorruptChunkError(f"zstd: {one_line(err, CAUSE_CHARS)}") from None
    if got != size:
        more = "more than " if got > size else ""
        shown = size if got > size else got
        msg = f"decompresses to {more}{shown} bytes, not the {size} its record declares"
        raise CorruptChunkError(msg)
    return out[:size]


def decompress_unit(method: str, data: bytes) -> bytes:
    """Decompress one unit whose size is not declared (a compressed message), within the limit.

    Args:
        method: As for :func:`decompress_bounded`.
        data: The compressed bytes.

    Returns:
        The decompressed bytes.

    Raises:
        CorruptChunkError: Unknown method, a corrupt or cut stream, or more output than
            :func:`decompression_limit` allows.
    """
    limit = decompression_limit()
    # zstd through a decompressor that knows where a frame ends: with no declared size to
    # compare with, a frame cut short must still be told from a whole one.
    if method == "zstd":
        declared = _zstd_content_size(data)
        if declared is not None and declared > limit:
            raise limit_error(declared, declared=True)  # refused before decompressing
        out = _unstream(method, data, limit, partial=False)
    else:
        out = _decompress(method, data, limit, partial=False)
    if len(out) > limit:
        raise limit_error(len(out), declared=False)
    return out


def _zstd_content_size(data: bytes) -> int | None:
    """The content size the first zstd frame of ``data`` states (None: none, or no frame)."""
    try:
        size = int(zstandard.get_frame_parameters(data).content_size)
    except zstandard.ZstdError:
        return None
    return None if size == zstandard.CONTENTSIZE_UNKNOWN else size


def _decompress(method: str, data: bytes, size: int, *, partial: bool) -> bytes:
    """At most ``size + 1`` bytes of ``data`` decompressed (one more tells it is too long)."""
    if method in ("", "none"):
        return data
    if method == "zstd":
        return _unzstd(data, size, partial=partial)
    if method in ("lz4", "bz2"):
        return _unstream(method, data, size, partial=partial)
    raise CorruptChunkError(f"unsupported compression {method!r}")


def _unzstd(data: bytes, size: int, *, partial: bool) -> bytes:
    # Pieces go into a BytesIO, whose getvalue() hands over its buffer without a copy: the
    # peak is the output once, not twice.
    out = io.BytesIO()
    total = 0
    reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True)
    try:
        while total <= size:
            piece = reader.read(min(_PIECE_BYTES, size + 1 - total))
            if not piece:
                break
            out.write(piece)
            total += len(piece)
    except zstandard.ZstdError as err:
        if not partial:
            raise CorruptChunkError(f"zstd: {one_line(err, CAUSE_CHARS)}") from None
    return out.getvalue()


def _decompressor(method: str) -> _Stream:
    if method == "lz4":
        return cast("_Stream", lz4.frame.LZ4FrameDecompressor())
    if method == "zstd":
        return cast("_Stream", _zstd.ZstdDecompressor())
    return bz2.BZ2Decompressor()


class _Stream(Protocol):
    """A one-stream decompressor (bz2's, lz4's, zstd's) with a bounded ``decompress``."""

    @property
    def eof(self) -> bool: ...
    @property
    def needs_input(self) -> bool: ...
    @property
    def unused_data(self) -> bytes: ...
    def decompress(self, data: bytes, max_length: int = -1) -> bytes: ...


def _unstream(method: str, data: bytes, size: int, *, partial: bool) -> bytes:
    """lz4 (frame), bz2 or zstd; streams (frames) one after the other are all read."""
    out = io.BytesIO()
    total = 0
    feed = data
    try:
        while True:
            decompressor = _decompressor(method)
            while total <= size and not decompressor.eof:
                piece = decompressor.decompress(
                    feed, max_length=min(_PIECE_BYTES, size + 1 - total)
                )
                feed = b""
                out.write(piece)
                total += len(piece)
                if decompressor.needs_input and not decompressor.eof:
                    break  # the stream ends before its end-of-frame mark
            if total > size or not decompressor.eof:
                break
            feed = decompressor.unused_data
            if not feed:
                break
    except (OSError, EOFError, RuntimeError, ValueError, _zstd.ZstdError) as err:
        if not partial:
            raise CorruptChunkError(f"{method}: {one_line(err, CAUSE_CHARS)}") from None
    else:
        if not partial and not decompressor.eof and total <= size:
            raise CorruptChunkError(f"{method}: the compressed stream ends early")
    return out.getvalue()


def ros2_msgtype(name: str) -> str:
    """Return a message type name in ROS 2 spelling (``pkg/Type`` becomes ``pkg/msg/Type``)."""
    parts = name.split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def store_by_distro(distro: str | None) -> Stores:
    """Pick the rosbags type store for a ROS 2 distribution name (Humble when unknown)."""
    if distro:
        for store in Stores:
            if store.value == f"ros2_{distro.strip().lower()}":
                return store
    return Stores.ROS2_HUMBLE


MAX_DEFINITION_CHARS = 1 << 20
"""The longest message definition a recording may carry for a type it is read with (1 Mi
characters; a real one, its dependencies included, is a few KiB to some tens, and rosbags parses
about 5 s a MiB)."""
MAX_DEFINITION_FIELDS = 10 * MAX_FIELDS
"""The most fields of all the types one definition defines (rosbags generates the code of a
thousand in about a second, of sixty thousand in a minute)."""


def definition_problem(msgtype: str, text: str, types: Typesdict | None = None) -> str | None:
    """Why a recording's definition is too large to parse or to generate code for, or None.

    Args:
        msgtype: The type it defines.
        text: Its text, checked before it is parsed.
        types: The types parsed from it, checked before their code is generated.
    """
    if len(text) > MAX_DEFINITION_CHARS:
        return (
            f"the definition of {msgtype!r} is {len(text)} characters long, over the "
            f"{MAX_DEFINITION_CHARS} a definition is read up to"
        )
    if types is None:
        return None
    widths = {name: len(definition[1]) for name, definition in types.items()}
    widest = max(widths, key=widths.__getitem__, default=None)
    if widest is not None and widths[widest] > MAX_FIELDS:
        return (
            f"the definition of {msgtype!r} gives {one_line(widest, CAUSE_CHARS)} "
            f"{widths[widest]} fields, over the {MAX_FIELDS} of any real message type"
        )
    total = sum(widths.values())
    if total > MAX_DEFINITION_FIELDS:
        return (
            f"the definition of {msgtype!r} defines {total} fields in {len(widths)} types, over "
            f"the {MAX_DEFINITION_FIELDS} a definition is read up to"
        )
    return None


_PARSED_CHARS = 1 << 16
"""Definitions up to this long are parsed once per process (a fleet's recordings share them)."""


def _parse_definition(msgtype: str, fmt: DefinitionFormat, text: str) -> Typesdict:
    """The types a definition text defines, as rosbags parses them (a fresh dict each call)."""
    if len(text) > _PARSED_CHARS:
        return _parse_uncached(msgtype, fmt, text)
    return dict(_parse_cached(msgtype, fmt, text))


@lru_cache(maxsize=128)
def _parse_cached(msgtype: str, fmt: DefinitionFormat, text: str) -> Typesdict:
    return _parse_uncached(msgtype, fmt, text)


def _parse_uncached(msgtype: str, fmt: DefinitionFormat, text: str) -> Typesdict:
    if fmt == "msg":
        return get_types_from_msg(text, msgtype)
    types: Typesdict = {}
    if text.startswith(_IDL_SEPARATOR + "IDL: "):
        for part in text.split(_IDL_SEPARATOR)[1:]:
            _, _, idl = part.partition("\n")
            types.update(get_types_from_idl(idl))
    else:
        types.update(get_types_from_idl(text))
    return types


class TypeRegistry:
    """Typestores for one recording, keyed by type name and definition text.

    A definition the recording carries wins. The user's definitions (``--types``, a
    profile's ``types:``) serve the types it does not carry, before the fallback store (the
    robot's own installation knows its types better than a guess of its distribution); a user
    definition whose fields differ from the recording's is kept as a conflict
    (:meth:`conflicts`), for the integrity record.

    Args:
        fallback: Store for types whose definition the recording does not carry (ROS 2 sqlite
            bags written before Iron); None to treat them as undecodable.
        user: The user's definitions, or None.
    """

    def __init__(self, fallback: Stores | None = None, user: UserTypes | None = None) -> None:
        self._shared = get_typestore(Stores.EMPTY)
        self._fallback_id = fallback
        self._fallback: Typestore | None = None
        self._user = user if user is not None and user.definitions else None
        self._user_store: Typestore | None = None
        self._cache: dict[tuple[str, DefinitionFormat, str], Typestore | MessageDecodeError] = {}
        self._conflicts: dict[tuple[str, DefinitionFormat, str], tuple[str, ...]] = {}

    def conflicts(self, msgtype: str, fmt: DefinitionFormat, text: str) -> tuple[str, ...]:
        """How the user's definitions differ from the recording's one of ``msgtype`` (built).

        One line per type (``msgtype`` or a type it uses) whose fields differ; empty when
        none does, or when the recording carries no definition.
        """
        return self._conflicts.get((msgtype, fmt, text), ())

    def store_for(self, msgtype: str, fmt: DefinitionFormat, text: str) -> Typestore:
        """Return a typestore that knows ``msgtype``.

        Raises:
            MessageDecodeError: The definition is missing or cannot be parsed.
        """
        key = (msgtype, fmt, text)
        found = self._cache.get(key)
        if found is None:
            found = self._build(msgtype, fmt, text)
            self._cache[key] = found
        if isinstance(found, MessageDecodeError):
            raise type(found)(str(found))
        return found

    def _fallback_store(self) -> Typestore | None:
        if self._fallback is None and self._fallback_id is not None:
            self._fallback = get_typestore(self._fallback_id)
        return self._fallback

    def _differences(self, types: Typesdict) -> tuple[str, ...]:
        """The user's definitions whose fields differ from the recording's (the recording's win)."""
        assert self._user is not None
        out: list[str] = []
        for name in sorted(types):
            given = self._user.definitions.get(name)
            if given is None:
                continue
            file = self._user.file_of(name)
            differs = field_difference(types[name], given, first="the recording", second=file)
            if differs is not None:
                out.append(f"{name}: the recording's definition is used; {differs}")
        return tuple(out)

    def _without_definition(self, msgtype: str) -> Typestore | MessageDecodeError:
        """A store for a type the recording does not define: the user's, or the fallback."""
        store = self._fallback_store()
        if self._user is not None:
            found = self._from_user(msgtype, store)
            if isinstance(found, str):
                return MissingDefinitionError(found)
            if found is not None:
                return found
        if store is not None and msgtype in store.fielddefs:
            return store
        where = f" nor in the {self._fallback_id.value} type store" if self._fallback_id else ""
        given = " nor in the definitions given" if self._user is not None else ""
        return MissingDefinitionError(
            f"no definition of {msgtype!r} in the recording{where}{given}; give its .msg or "
            ".idl file with --types DIR (or the profile's types:)"
        )

    def _from_user(self, msgtype: str, fallback: Typestore | None) -> Typestore | str | None:
        """A store of ``msgtype`` with every type it uses, the user's first (None: none is theirs).

        Each type resolves to the user's definition, else to the fallback store's, the same way
        for every type, so the types of one registry never disagree.
        """
        assert self._user is not None
        given = self._user.definitions
        base = fallback.fielddefs if fallback is not None else {}
        store = self._user_store
        have = store.fielddefs if store is not None else get_typestore(Stores.EMPTY).fielddefs
        closure: dict[str, object] = {}
        todo = [msgtype]
        theirs = False
        while todo:
            name = todo.pop()
            if name in closure:
                continue
            if name in given:
                definition = given[name]
                theirs = True
            elif name in base:
                definition = base[name]
            elif name in have:
                continue  # builtin_interfaces, already in every store
            elif name == msgtype:
                return None
            else:
                user = next((n for n, d in closure.items() if name in set(references(d))), msgtype)
                return (
                    f"the definition of {user!r} ({self._user.file_of(user) or 'given'}) uses "
                    f"{name!r}, defined neither in the definitions given nor in the "
                    f"{self._fallback_id.value if self._fallback_id else 'recording'}"
                )
            closure[name] = definition
            todo.extend(references(definition))
        if not theirs:
            return None
        if store is None:
            store = self._user_store = get_typestore(Stores.EMPTY)
        fresh = {k: v for k, v in closure.items() if k not in store.fielddefs}
        try:
            if fresh:
                store.register(cast("Typesdict", fresh))
        except Exception as err:
            return (
                f"cannot register the given definition of {msgtype!r}: {one_line(err, CAUSE_CHARS)}"
            )
        return store

    def _build(
        self, msgtype: str, fmt: DefinitionFormat, text: str
    ) -> Typestore | MessageDecodeError:
        if fmt == "none" or not text.strip():
            return self._without_definition(msgtype)
        found = self._build_recorded(msgtype, fmt, text)
        return MessageDecodeError(found) if isinstance(found, str) else found

    def _build_recorded(self, msgtype: str, fmt: DefinitionFormat, text: str) -> Typestore | str:
        too_large = definition_problem(msgtype, text)
        if too_large is not None:
            return too_large
        try:
            # rosbags raises assorted exceptions on malformed definition text.
            types = _parse_definition(msgtype, fmt, text)
        except Exception as err:
            return f"cannot parse the definition of {msgtype!r}: {one_line(err, CAUSE_CHARS)}"
        if msgtype not in types:
            return f"the stored definition does not define {msgtype!r}"
        too_large = definition_problem(msgtype, text, types)
        if too_large is not None:
            return too_large
        if self._user is not None:
            self._conflicts[(msgtype, fmt, text)] = self._differences(types)
        try:
            self._shared.register(types)
        except TypesysError:
            own = get_typestore(Stores.EMPTY)
            try:
                own.register(types)
            except Exception as err:
                return (
                    f"cannot register the definition of {msgtype!r}: {one_line(err, CAUSE_CHARS)}"
                )
            return own
        except Exception as err:
            return f"cannot register the definition of {msgtype!r}: {one_line(err, CAUSE_CHARS)}"
        return self._shared


class _LeanMsgdef:
    """What rosbags' generated deserialisers read of a type's ``Msgdef``, made on demand."""

    __slots__ = ("_be", "_le", "_ros1", "_store", "cls", "fields")

    def __init__(self, store: _LeanStore, msgtype: str) -> None:
        self._store = store
        self.fields = [
            (normalize_fieldname(name), desc) for name, desc in store.fielddefs[msgtype][1]
        ]
        self.cls = store.types[msgtype]
        self._le: Callable[..., tuple[object, int]] | None = None
        self._be: Callable[..., tuple[object, int]] | None = None
        self._ros1: Callable[..., tuple[object, int]] | None = None

    @property
    def deserialize_cdr_le(self) -> Callable[..., tuple[object, int]]:
        if self._le is None:
            self._le = generate_deserialize_cdr(self.fields, self._store, "le")  # type: ignore[arg-type]
        return self._le

    @property
    def deserialize_cdr_be(self) -> Callable[..., tuple[object, int]]:
        if self._be is None:
            self._be = generate_deserialize_cdr(self.fields, self._store, "be")  # type: ignore[arg-type]
        return self._be

    @property
    def deserialize_ros1(self) -> Callable[..., tuple[object, int]]:
        if self._ros1 is None:
            self._ros1 = generate_deserialize_ros1(self.fields, self._store)  # type: ignore[arg-type]
        return self._ros1


class _LeanStore:
    """A typestore's deserialisers alone, generated per type as a message needs them.

    ``Typestore.deserialize_cdr`` and ``deserialize_ros1`` build a type's whole ``Msgdef`` on
    first use: seventeen generated functions (CDR and ROS 1 sizes, serialisers both ways,
    conversions), each for the type and every type it nests, where decoding needs one; that
    was a fifth of a 1-hour MCAP audit's decoding thread, and 0.06 s of a 1-hour ROS 1 bag's
    (the fast path's spot-check decodes a few messages of every type). The deserialisers
    generated here are rosbags' own (``generate_deserialize_cdr``, ``generate_deserialize_ros1``:
    the same code for the same fields), and :meth:`deserialize` and :meth:`deserialize_ros1`
    are ``Typestore.deserialize_cdr`` and ``deserialize_ros1`` step for step, their errors
    included (tests/readers/test_cdr_decoder.py compares them).
    """

    def __init__(self, store: Typestore) -> None:
        self.fielddefs = store.fielddefs
        self.types = store.types
        self.max_sequence_length = store.max_sequence_length
        self._defs: dict[str, _LeanMsgdef] = {}

    def get_msgdef(self, msgtype: str) -> _LeanMsgdef:
        found = self._defs.get(msgtype)
        if found is None:
            found = self._defs[msgtype] = _LeanMsgdef(self, msgtype)
        return found

    def deserialize_ros1(self, rawdata: bytes | memoryview, typename: str) -> object:
        msgdef = self.get_msgdef(typename)
        try:
            message, pos = msgdef.deserialize_ros1(rawdata, 0, msgdef.cls, self)
        except (struct.error, UnicodeDecodeError, ValueError) as exc:
            msg = f"Could not deserialize {typename!r}: {exc}"
            raise SerdeError(msg) from exc
        if pos != len(rawdata):
            msg = f"ROS1 message size mismatch for {typename!r}."
            raise SerdeError(msg)
        return message

    def deserialize(self, rawdata: bytes | memoryview, typename: str) -> object:
        if len(rawdata) < 4 or bytes(rawdata[:2]) not in {b"\x00\x00", b"\x00\x01"}:
            msg = "Invalid or unsupported CDR encapsulation."
            raise SerdeError(msg)
        little_endian = bool(rawdata[1])
        msgdef = self.get_msgdef(typename)
        func = msgdef.deserialize_cdr_le if little_endian else msgdef.deserialize_cdr_be
        try:
            message, pos = func(rawdata[4:], 0, msgdef.cls, self)
        except (struct.error, UnicodeDecodeError, ValueError) as exc:
            msg = f"Could not deserialize {typename!r}: {exc}"
            raise SerdeError(msg) from exc
        if pos + 4 + 3 < len(rawdata):
            msg = f"CDR message size mismatch for {typename!r}."
            raise SerdeError(msg)
        return message


_LEAN_STORES: weakref.WeakKeyDictionary[Typestore, _LeanStore] = weakref.WeakKeyDictionary()


def _lean(store: Typestore) -> _LeanStore:
    """The store's deserialisers, shared by every decoder made from it."""
    lean = _LEAN_STORES.get(store)
    if lean is None:
        lean = _LEAN_STORES[store] = _LeanStore(store)
    return lean


def cdr_decoder(store: Typestore, msgtype: str) -> Decoder:
    """Return a decoder of CDR payloads (ROS 2): ``store.deserialize_cdr``, generating less.

    The deserialisers of one store are shared by every decoder made from it (see
    :class:`_LeanStore`).
    """
    deserialize = _lean(store).deserialize

    def decode(data: bytes) -> object:
        return deserialize(data, msgtype)

    return decode


def ros1_decoder(store: Typestore, msgtype: str) -> Decoder:
    """Return a decoder of ROS 1 payloads: ``store.deserialize_ros1``, generating less."""
    deserialize = _lean(store).deserialize_ros1

    def decode(data: bytes) -> object:
        return deserialize(data, msgtype)

    return decode


def failing_decoder(reason: str) -> Decoder:
    """Return a decoder that always fails with ``reason``."""

    def decode(data: bytes) -> object:
        raise MessageDecodeError(reason)

    return decode


class JsonMessage:
    """Attribute access over one decoded JSON object (``msg.pose.position.x``).

    Args:
        fields: The JSON object's members.
    """

    __slots__ = ("_fields",)

    def __init__(self, fields: dict[str, object]) -> None:
        self._fields = fields

    def __getattr__(self, name: str) -> object:
        try:
            return self._fields[name]
        except KeyError:
            raise AttributeError(name) from None

    def __repr__(self) -> str:
        return f"JsonMessage({self._fields!r})"


def decode_json(data: bytes) -> object:
    """Decode a JSON payload; objects become ``JsonMessage``, arrays stay lists."""
    return json.loads(data, object_hook=JsonMessage)
