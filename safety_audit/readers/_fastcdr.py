"""Vectorised decoding of chosen fields from many serialised messages at once.

A :class:`MessageLayout` is compiled once per message type from the rosbags typestore that the
library path would decode it with. It walks the whole serialised message, for every message of
a batch at once, with numpy: positions are one int64 array over the batch (plus a constant
offset while no variable-length field has been met), string lengths and sequence counts are
gathered from the payload bytes, and alignment is applied exactly where rosbags' generated
deserialisers apply it (CDR alignment is relative to the end of the 4-byte encapsulation
header; ROS 1 serialisation has none). The fields a profile maps are then gathered at their
positions and converted the way the library path converts them (:func:`~._fields.leaf`).

The layout checks everything rosbags checks when it deserialises (the encapsulation header,
string lengths and terminators, UTF-8, sequence counts, reads past the payload, the size of the
rest), because a message rosbags rejects is a decode error the library path reports. It does
not try to reproduce the report: :meth:`MessageLayout.decode` returns None as soon as one
message of the batch would fail, or uses anything it does not handle, and the caller reads that
topic through the library instead. What it does return equals the library's values exactly:
floats bit for bit, integers through the same int-to-float conversion, strings decoded by the
same ``bytes.decode``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import sliding_window_view
from rosbags.typesys.store import Typestore

from safety_audit.tables import distinct

__all__ = ["Decoded", "Encoding", "MessageLayout", "gather_rows"]

Encoding = Literal["cdr", "ros1"]
_Desc = tuple[Any, Any]
"""A rosbags field descriptor: (node type, detail)."""
Int64Array = npt.NDArray[np.int64]
U8Array = npt.NDArray[np.uint8]

_NS_PER_S = 1_000_000_000
_STEP = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(-?[0-9]+)\]")
_MAX_OPS = 4096
"""Layouts longer than this (huge fixed arrays of messages) are left to the library."""
_MAX_LOOP = 64
"""Sequences of strings or messages longer than this in some message are left to the library."""
_BLOCK = 64
"""Mapped fields this close together are gathered as one block of bytes."""
_DEDUPE_MIN = 32
"""Below this many strings of one length, each is decoded on its own."""

# rosbags base type name -> (numpy kind and size, whether the value is a bool).
_BASE: dict[str, tuple[str, int]] = {
    "bool": ("u", 1),
    "byte": ("i", 1),
    "char": ("u", 1),
    "int8": ("i", 1),
    "uint8": ("u", 1),
    "int16": ("i", 2),
    "uint16": ("u", 2),
    "int32": ("i", 4),
    "uint32": ("u", 4),
    "int64": ("i", 8),
    "uint64": ("u", 8),
    "float32": ("f", 4),
    "float64": ("f", 8),
}
_INTEGER_KINDS = ("i", "u")
# rosbags' Nodetype values: BASE, NAME, ARRAY, SEQUENCE.
_BASE_NODE, _NAME_NODE, _ARRAY_NODE, _SEQUENCE_NODE = 1, 2, 3, 4
_FILLER = "structure_needs_at_least_one_member"


class UnsupportedError(Exception):
    """The type or a mapped path uses something the layout does not handle."""


# --- compiled operations ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Align:
    """Align the position to ``to`` bytes."""

    to: int


@dataclass(frozen=True, slots=True)
class _Skip:
    """Advance by ``size`` bytes."""

    size: int


@dataclass(frozen=True, slots=True)
class _Mark:
    """Remember where a mapped primitive is."""

    slot: int


@dataclass(frozen=True, slots=True)
class _String:
    """A length-prefixed string (mapped to ``slot``, or -1)."""

    slot: int


@dataclass(frozen=True, slots=True)
class _Sequence:
    """A sequence of primitives: count, data aligned to ``align`` (0: never) when not empty.

    Attributes:
        size: Element size. [B]
        align: Alignment of non-empty data, 0 for none.
        minimum: Bytes per element rosbags requires before it reads the data.
        slots: Mapped elements.
    """

    size: int
    align: int
    minimum: int
    slots: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class _Loop:
    """A sequence of strings or messages: count, then ``ops`` for each element."""

    minimum: int
    ops: tuple[_Op, ...]


_Op = _Align | _Skip | _Mark | _String | _Sequence | _Loop


@dataclass(frozen=True, slots=True)
class _Slot:
    """One primitive to gather: a mapped leaf, or a part of the header stamp.

    Attributes:
        kind: numpy kind (``i``, ``u``, ``f``), or ``s`` for a string.
        size: Bytes.
        boolean: A ``bool`` field (any non-zero byte is True).
        index: For an element of a sequence of primitives: the index (negative from the end).
    """

    kind: str
    size: int
    boolean: bool = False
    index: int | None = None


@dataclass(frozen=True, slots=True)
class Decoded:
    """The mapped fields of a batch of messages.

    Attributes:
        columns: Per requested path, float64 values or an object array of ``str``.
        stamp_ns: Header stamps (``sec * 1e9 + nanosec``) when asked for, else None.
    """

    columns: tuple[npt.NDArray[np.float64] | npt.NDArray[np.object_], ...]
    stamp_ns: Int64Array | None


def _base_name(desc: _Desc) -> str:
    detail = desc[1]
    assert isinstance(detail, tuple)
    name = detail[0]
    assert isinstance(name, str)
    return name


class _Compiler:
    """Turn a type's field definitions into operations, the way rosbags lays the bytes out."""

    def __init__(self, store: Typestore, encoding: Encoding) -> None:
        self.store = store
        self.cdr = encoding == "cdr"
        self.slots: list[_Slot] = []
        self.size = 0

    def fields(self, typename: str) -> list[tuple[str, _Desc]]:
        try:
            found = self.store.fielddefs[typename]
        except KeyError:
            raise UnsupportedError(f"type {typename!r} is not in the typestore") from None
        fields = list(found[1])
        if not self.cdr:
            fields = [f for f in fields if f[0] != _FILLER]
        if self.cdr and not fields:
            raise UnsupportedError(f"type {typename!r} has no fields")
        return fields

    # Alignment as rosbags' CDR generator sees it: before a field, and guaranteed after it.

    def align_before(self, desc: _Desc) -> int:
        node = desc[0]
        if node == _BASE_NODE:
            name = _base_name(desc)
            return 4 if name == "string" else self.base(name)[1]
        if node == _NAME_NODE:
            return self.align_before(self.fields(str(desc[1]))[0][1])
        if node == _ARRAY_NODE:
            return self.align_before(self.sub(desc))
        return 4

    def align_after(self, desc: _Desc) -> int:
        node = desc[0]
        if node == _BASE_NODE:
            name = _base_name(desc)
            return 1 if name == "string" else self.base(name)[1]
        if node == _NAME_NODE:
            return self.align_after(self.fields(str(desc[1]))[-1][1])
        if node == _ARRAY_NODE:
            return self.align_after(self.sub(desc))
        return min(4, self.align_after(self.sub(desc)))

    @staticmethod
    def sub(desc: _Desc) -> _Desc:
        detail = desc[1]
        assert isinstance(detail, tuple)
        sub = detail[0]
        assert isinstance(sub, tuple)
        return sub

    @staticmethod
    def length(desc: _Desc) -> int:
        detail = desc[1]
        assert isinstance(detail, tuple)
        return int(detail[1])

    @staticmethod
    def base(name: str) -> tuple[str, int]:
        try:
            return _BASE[name]
        except KeyError:
            raise UnsupportedError(f"base type {name!r}") from None

    def add_slot(self, slot: _Slot) -> int:
        self.slots.append(slot)
        return len(self.slots) - 1

    def emit(self, ops: list[_Op], op: _Op) -> None:
        self.size += 1
        if self.size > _MAX_OPS:
            raise UnsupportedError("message layout too long")
        if isinstance(op, _Skip) and ops and isinstance(ops[-1], _Skip):
            ops[-1] = _Skip(ops[-1].size + op.size)
            return
        ops.append(op)

    def align(self, ops: list[_Op], alignment: int) -> None:
        if self.cdr and alignment > 1:
            self.emit(ops, _Align(alignment))

    def message(self, typename: str, wanted: Mapping[tuple[str, ...], list[int]]) -> list[_Op]:
        """Operations of one message of ``typename``; ``wanted`` maps field paths to slots."""
        ops: list[_Op] = []
        fields = self.fields(typename)
        aligned = 8
        for i, (name, desc) in enumerate(fields):
            here = {key[1:]: slots for key, slots in wanted.items() if key[0] == name}
            aligned = self.field(ops, desc, here, aligned)
            if self.cdr and i + 1 < len(fields):
                before = self.align_before(fields[i + 1][1])
                if aligned < before:
                    self.align(ops, before)
                    aligned = before
        return ops

    def field(
        self,
        ops: list[_Op],
        desc: _Desc,
        wanted: Mapping[tuple[str, ...], list[int]],
        aligned: int,
    ) -> int:
        """Emit one field; return the alignment rosbags assumes after it."""
        node = desc[0]
        leaf_slots = wanted.get((), [])
        deeper = {k: v for k, v in wanted.items() if k}
        if node == _NAME_NODE:
            if leaf_slots:
                raise UnsupportedError("a mapped path ends at a message, not a value")
            ops.extend(self.message(str(desc[1]), deeper))
            return self.align_after(desc)
        if node == _BASE_NODE:
            if deeper:
                raise UnsupportedError("a mapped path goes below a primitive")
            name = _base_name(desc)
            if name == "string":
                if len(leaf_slots) > 1:
                    raise UnsupportedError("one string mapped twice")
                slot = leaf_slots[0] if leaf_slots else -1
                self.emit(ops, _String(slot))
                return 1
            kind, size = self.base(name)
            for slot in leaf_slots:
                self.emit(ops, _Mark(slot))
                self.slots[slot] = _Slot(kind, size, boolean=name == "bool")
            self.emit(ops, _Skip(size))
            return size
        sub = self.sub(desc)
        if node == _ARRAY_NODE:
            return self.array(ops, sub, self.length(desc), wanted)
        return self.sequence(ops, sub, wanted)

    def indexed(self, wanted: Mapping[tuple[str, ...], list[int]]) -> list[tuple[int, int]]:
        """(index, slot) of the mapped elements of an array or sequence of primitives."""
        out: list[tuple[int, int]] = []
        for key, slots in wanted.items():
            if len(key) != 1 or not key[0].startswith("["):
                raise UnsupportedError("a mapped path goes into an array without an index")
            index = int(key[0][1:-1])
            out.extend((index, slot) for slot in slots)
        return out

    def array(
        self,
        ops: list[_Op],
        sub: _Desc,
        length: int,
        wanted: Mapping[tuple[str, ...], list[int]],
    ) -> int:
        if sub[0] == _BASE_NODE and _base_name(sub) != "string":
            name = _base_name(sub)
            kind, size = self.base(name)
            marks = sorted(self.indexed(wanted))
            done = 0
            for index, slot in marks:
                position = index + length if index < 0 else index
                if not 0 <= position < length:
                    raise UnsupportedError("array index out of range")
                self.emit(ops, _Skip((position - done) * size))
                done = position
                self.emit(ops, _Mark(slot))
                self.slots[slot] = _Slot(kind, size, boolean=name == "bool")
            self.emit(ops, _Skip((length - done) * size))
            return size
        if wanted:
            raise UnsupportedError("a mapped path goes into an array of strings or messages")
        if sub[0] == _BASE_NODE:  # strings
            for i in range(length):
                if i:
                    self.align(ops, 4)
                self.emit(ops, _String(-1))
            return 1
        before, after = self.align_before(sub), self.align_after(sub)
        for _ in range(length):
            if before > after:
                self.align(ops, before)
            ops.extend(self.message(str(sub[1]), {}))
        return after

    def sequence(
        self,
        ops: list[_Op],
        sub: _Desc,
        wanted: Mapping[tuple[str, ...], list[int]],
    ) -> int:
        if sub[0] == _BASE_NODE and _base_name(sub) != "string":
            name = _base_name(sub)
            kind, size = self.base(name)
            marks = self.indexed(wanted)
            for index, slot in marks:
                self.slots[slot] = _Slot(kind, size, boolean=name == "bool", index=index)
            # rosbags aligns a sequence's data only when it is not empty.
            alignment = size if self.cdr and size > 4 else 0
            self.emit(ops, _Sequence(size, alignment, size, tuple(slot for _, slot in marks)))
            return min(4, size) if self.cdr else 1
        if wanted:
            raise UnsupportedError("a mapped path goes into a sequence of strings or messages")
        inner: list[_Op] = []
        if sub[0] == _BASE_NODE:  # strings
            self.align(inner, 4)
            self.emit(inner, _String(-1))
            minimum = 5 if self.cdr else 4
            after = 1
        else:
            self.align(inner, self.align_before(sub))
            inner.extend(self.message(str(sub[1]), {}))
            minimum = 1 if self.cdr else 0
            after = self.align_after(sub)
        self.emit(ops, _Loop(minimum, tuple(inner)))
        return min(4, after)


def _split(path: str) -> tuple[str, ...]:
    return tuple(name or f"[{index}]" for name, index in _STEP.findall(path))


def _has_field(store: Typestore, typename: str, name: str) -> str | None:
    """The type of field ``name`` of ``typename`` if it is a message, '' if a value, else None."""
    found = store.fielddefs.get(typename)
    if found is None:
        return None
    for field_name, desc in found[1]:
        if field_name == name:
            return str(desc[1]) if desc[0] == _NAME_NODE else ""
    return None


def _stamp_paths(store: Typestore, msgtype: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Paths of the header stamp's seconds and nanoseconds, as ``header_stamp_ns`` finds them."""
    header = _has_field(store, msgtype, "header")
    prefix: tuple[str, ...]
    if header and _has_field(store, header, "stamp"):
        prefix = ("header", "stamp")
        stamp = _has_field(store, header, "stamp")
    else:
        prefix = ("stamp",)
        stamp = _has_field(store, msgtype, "stamp")
    if not stamp:
        raise UnsupportedError("no header stamp")
    if _has_field(store, stamp, "sec") is None:
        raise UnsupportedError("stamp without sec")
    nanos = "nanosec" if _has_field(store, stamp, "nanosec") is not None else "nsec"
    if _has_field(store, stamp, nanos) is None:
        raise UnsupportedError("stamp without nanoseconds")
    return (*prefix, "sec"), (*prefix, nanos)


@dataclass(frozen=True, slots=True)
class _Walk:
    """Positions a walk over one batch found (relative to each message's origin)."""

    marks: dict[int, tuple[Int64Array | None, int]]
    sequences: dict[int, tuple[Int64Array, Int64Array]]
    strings: list[tuple[int, Int64Array, Int64Array, Int64Array]]
    """(slot or -1, message indices within the batch, absolute content start, length)."""


class _RejectedError(Exception):
    """A message of the batch would not deserialise with rosbags (or uses the unsupported)."""


class MessageLayout:
    """The compiled walk of one message type, and where the mapped fields are in it.

    Use :meth:`compile`; it returns None for what the layout cannot handle.
    """

    def __init__(
        self,
        encoding: Encoding,
        ops: list[_Op],
        slots: list[_Slot],
        columns: list[int],
        stamp: tuple[int, int] | None,
        max_sequence: int,
    ) -> None:
        self._cdr = encoding == "cdr"
        self._ops = ops
        self._slots = slots
        self._columns = columns
        self._stamp = stamp
        self._max_sequence = max_sequence

    @classmethod
    def compile(
        cls,
        store: Typestore,
        msgtype: str,
        paths: Sequence[str],
        *,
        stamp: bool,
        encoding: Encoding,
    ) -> MessageLayout | None:
        """Compile the walk of ``msgtype`` that gathers ``paths`` (and the header stamp).

        Args:
            store: The typestore the library path would decode these messages with.
            msgtype: The message type.
            paths: Mapped field paths (``pose.pose.position.x``, ``data[0]``).
            stamp: Also gather the header stamp, as ``header_stamp_ns`` reads it.
            encoding: ``cdr`` (ROS 2) or ``ros1``.

        Returns:
            The layout, or None when the type or a path is not handled.
        """
        compiler = _Compiler(store, encoding)
        wanted: dict[tuple[str, ...], list[int]] = {}
        columns: list[int] = []
        try:
            for path in paths:
                steps = _split(path)
                if not steps or steps[0].startswith("["):
                    return None
                if any(s.startswith("[") for s in steps[:-1]):
                    return None  # only the last step may index
                if steps in wanted:
                    columns.append(wanted[steps][0])  # the same field under two names
                    continue
                slot = compiler.add_slot(_Slot("s", 0))
                wanted[steps] = [slot]
                columns.append(slot)
            stamp_slots: tuple[int, int] | None = None
            if stamp:
                sec_path, nanos_path = _stamp_paths(store, msgtype)
                sec = compiler.add_slot(_Slot("s", 0))
                nanos = compiler.add_slot(_Slot("s", 0))
                wanted.setdefault(sec_path, []).append(sec)
                wanted.setdefault(nanos_path, []).append(nanos)
                stamp_slots = (sec, nanos)
            ops = compiler.message(msgtype, wanted)
        except UnsupportedError:
            return None
        slots = compiler.slots
        if stamp_slots is not None and any(
            slots[s].kind not in _INTEGER_KINDS or slots[s].size > 4 or slots[s].index is not None
            for s in stamp_slots
        ):
            return None
        if not _all_found(ops, len(slots)):
            return None  # a path names a field the type does not have
        return cls(encoding, ops, slots, columns, stamp_slots, int(store.max_sequence_length))

    @property
    def stamps(self) -> bool:
        """Whether :meth:`decode` gives the header stamps."""
        return self._stamp is not None

    def decode(self, buf: U8Array, starts: Int64Array, sizes: Int64Array) -> Decoded | None:
        """Decode the mapped fields of messages ``buf[starts[i] : starts[i] + sizes[i]]``.

        Returns:
            The fields, or None when any message would not deserialise (or is not handled).
        """
        with np.errstate(all="ignore"):
            try:
                return self._decode(buf, starts, sizes)
            except _RejectedError:
                return None

    def _decode(self, buf: U8Array, starts: Int64Array, sizes: Int64Array) -> Decoded:
        n = len(starts)
        if not self._cdr:
            walk = self._walk(buf, starts, sizes, little=True)
            return self._gather(buf, n, [(np.arange(n), starts, walk, True)])
        if n and (int(sizes.min()) < 4 or int(starts.max()) + 2 > len(buf)):
            raise _RejectedError
        head0 = buf[starts]
        head1 = buf[starts + 1]
        if bool((head0 != 0).any()) or bool((head1 > 1).any()):
            raise _RejectedError
        parts = []
        for little in (True, False):
            which = np.flatnonzero(head1 == (1 if little else 0))
            if which.size == 0:
                continue
            origin = starts[which] + 4
            avail = sizes[which] - 4
            walk = self._walk(buf, origin, avail, little=little)
            parts.append((which, origin, walk, little))
        return self._gather(buf, n, parts)

    # --- the walk ---------------------------------------------------------------------------

    def _walk(self, buf: U8Array, origin: Int64Array, avail: Int64Array, *, little: bool) -> _Walk:
        walk = _Walk({}, {}, [])
        index = np.arange(len(origin))
        rel, k, _ = self._run(self._ops, buf, origin, avail, index, None, 0, 1 << 30, little, walk)
        end = (rel + k) if rel is not None else np.full(len(origin), k, dtype=np.int64)
        if self._cdr:
            if bool((end > avail).any()) or bool((avail - end > 3).any()):
                raise _RejectedError
        elif bool((end != avail).any()):
            raise _RejectedError
        return walk

    def _run(
        self,
        ops: Sequence[_Op],
        buf: U8Array,
        origin: Int64Array,
        avail: Int64Array,
        index: Int64Array,
        rel: Int64Array | None,
        k: int,
        ra: int,
        little: bool,
        walk: _Walk,
    ) -> tuple[Int64Array | None, int, int]:
        u32 = np.dtype("<u4" if little else ">u4")
        for op in ops:
            if isinstance(op, _Skip):
                k += op.size
            elif isinstance(op, _Align):
                a = op.to
                if ra >= a:
                    k = (k + a - 1) & -a
                else:
                    assert rel is not None
                    rel = (rel + (k + a - 1)) & -a
                    k, ra = 0, a
            elif isinstance(op, _Mark):
                walk.marks[op.slot] = (rel, k)
            elif isinstance(op, _String):
                pos = _pos(rel, k, len(origin))
                length = _read_u32(buf, origin, pos, avail, u32)
                end = pos + 4 + length
                if bool((end > avail).any()):
                    raise _RejectedError
                if self._cdr:
                    if bool((length < 1).any()) or bool((buf[origin + end - 1] != 0).any()):
                        raise _RejectedError
                    content = length - 1
                else:
                    content = length
                walk.strings.append((op.slot, index, origin + pos + 4, content))
                rel, k, ra = end, 0, 1
            elif isinstance(op, _Sequence):
                pos = _pos(rel, k, len(origin))
                count = self._count(buf, origin, pos, avail, u32, op.minimum)
                pos = pos + 4
                if op.align:
                    aligned = (pos + op.align - 1) & -op.align
                    pos = np.where(count > 0, aligned, pos)
                for slot in op.slots:
                    walk.sequences[slot] = (pos, count)
                rel, k, ra = pos + count * op.size, 0, 1
            else:
                pos = _pos(rel, k, len(origin))
                count = self._count(buf, origin, pos, avail, u32, op.minimum)
                pos = pos + 4
                longest = int(count.max()) if len(count) else 0
                if longest > _MAX_LOOP:
                    raise _RejectedError
                for j in range(longest):
                    active = np.flatnonzero(count > j)
                    sub_rel, sub_k, _ = self._run(
                        op.ops,
                        buf,
                        origin[active],
                        avail[active],
                        index[active],
                        pos[active],
                        0,
                        1,
                        little,
                        walk,
                    )
                    assert sub_rel is not None
                    ends = sub_rel + sub_k
                    if bool((ends > avail[active]).any()):
                        raise _RejectedError
                    pos = pos.copy()
                    pos[active] = ends
                rel, k, ra = pos, 0, 1
        return rel, k, ra

    def _count(
        self,
        buf: U8Array,
        origin: Int64Array,
        pos: Int64Array,
        avail: Int64Array,
        u32: np.dtype[np.uint32],
        minimum: int,
    ) -> Int64Array:
        """A sequence's element count, checked as rosbags' ``check_sequence`` checks it."""
        count = _read_u32(buf, origin, pos, avail, u32)
        if bool((pos + 4 + count * minimum > avail).any()) or bool(
            (count > self._max_sequence).any()
        ):
            raise _RejectedError
        return count

    # --- gathering ----------------------------------------------------------------------------

    def _gather(
        self,
        buf: U8Array,
        n: int,
        parts: list[tuple[Int64Array, Int64Array, _Walk, bool]],
    ) -> Decoded:
        values: dict[int, np.ndarray] = {}
        texts: dict[int, npt.NDArray[np.object_]] = {}
        for slot in range(len(self._slots)):
            if self._slots[slot].kind == "s":
                texts[slot] = np.empty(n, dtype=object)
        whole = len(parts) == 1
        for which, origin, walk, little in parts:
            found = self._marked(buf, origin, walk, little)
            for slot, (data, count) in walk.sequences.items():
                spec = self._slots[slot]
                assert spec.index is not None
                element = spec.index + count if spec.index < 0 else np.full_like(count, spec.index)
                if bool((element < 0).any()) or bool((element >= count).any()):
                    raise _RejectedError  # the library reports an IndexError for these
                found[slot] = _take(buf, origin + data + element * spec.size, spec, little)
            for slot, taken in found.items():
                if whole:
                    values[slot] = taken
                else:
                    spec = self._slots[slot]
                    values.setdefault(slot, np.empty(n, dtype=_dtype(spec, True)))
                    values[slot][which] = taken
            _strings(buf, walk.strings, texts, which)
        columns: list[npt.NDArray[np.float64] | npt.NDArray[np.object_]] = []
        for slot in self._columns:
            if slot in texts:
                columns.append(texts[slot])
            else:
                columns.append(_as_float(values[slot], self._slots[slot]))
        stamp_ns: Int64Array | None = None
        if self._stamp is not None:
            sec, nanos = (values[s].astype(np.int64) for s in self._stamp)
            stamp_ns = sec * _NS_PER_S + nanos
        return Decoded(tuple(columns), stamp_ns)

    def _marked(
        self, buf: U8Array, origin: Int64Array, walk: _Walk, little: bool
    ) -> dict[int, npt.NDArray[Any]]:
        """Gather the marked primitives; neighbours (same base, close offsets) in one block."""
        groups: dict[int, tuple[Int64Array | None, list[tuple[int, int]]]] = {}
        for slot, (rel, k) in walk.marks.items():
            key = 0 if rel is None else id(rel)  # marks sharing a base share its array
            groups.setdefault(key, (rel, []))[1].append((k, slot))
        out: dict[int, npt.NDArray[Any]] = {}
        for rel, items in groups.values():
            items.sort()
            base = origin if rel is None else origin + rel
            i = 0
            while i < len(items):
                first = items[i][0]
                end = first
                j = i
                while j < len(items):
                    stop = items[j][0] + self._slots[items[j][1]].size
                    if stop - first > _BLOCK:
                        break
                    end = max(end, stop)
                    j += 1
                rows = np.ascontiguousarray(gather_rows(buf, base + first, end - first))
                block = items[i:j]
                # The block's bytes viewed as one record per message, a field per mark: the
                # values are read in place, not copied out field by field.
                record = np.dtype(
                    {
                        "names": [f"s{slot}" for _, slot in block],
                        "formats": [_dtype(self._slots[slot], little) for _, slot in block],
                        "offsets": [k - first for k, _ in block],
                        "itemsize": end - first,
                    }
                )
                records = rows.view(record).reshape(-1)
                for _, slot in block:
                    out[slot] = records[f"s{slot}"]
                i = j
        return out


def _all_found(ops: Sequence[_Op], count: int) -> bool:
    """Whether every slot is reached by some operation (each path named an existing field)."""
    seen: set[int] = set()

    def visit(items: Sequence[_Op]) -> None:
        for op in items:
            if isinstance(op, _Mark | _String):
                seen.add(op.slot)
            elif isinstance(op, _Sequence):
                seen.update(op.slots)
            elif isinstance(op, _Loop):
                visit(op.ops)

    visit(ops)
    return all(s in seen for s in range(count))


def gather_rows(buf: U8Array, starts: Int64Array, width: int) -> U8Array:
    """The rows ``buf[s : s + width]`` for every ``s`` of ``starts``, as one (n, width) array.

    Gathered as one element per start from a view of ``buf`` as overlapping ``width``-byte
    elements, one byte apart (a copy of ``width`` bytes per start, and no index array of
    ``n * width``), with the bounds of ``buf[starts[:, None] + np.arange(width)]``: an
    ``IndexError`` when a row would run past the buffer.
    """
    if width <= 0 or width > len(buf):
        rows: U8Array = buf[starts[:, None] + np.arange(width)]
        return rows
    if not buf.flags.c_contiguous:
        window: U8Array = sliding_window_view(buf, width)[starts]
        return window
    elements = np.ndarray(
        shape=(len(buf) - width + 1,),
        dtype=np.dtype((np.void, width)),
        buffer=buf,
        strides=(1,),
    )
    gathered: U8Array = elements[starts].view(np.uint8).reshape(len(starts), width)
    return gathered


def _pos(rel: Int64Array | None, k: int, n: int) -> Int64Array:
    if rel is None:
        return np.full(n, k, dtype=np.int64)
    return rel + k


def _read_u32(
    buf: U8Array, origin: Int64Array, pos: Int64Array, avail: Int64Array, dtype: np.dtype[np.uint32]
) -> Int64Array:
    """The uint32 at each message's ``pos``, after checking it lies inside the message."""
    if bool((pos + 4 > avail).any()):
        raise _RejectedError
    at = origin + pos
    raw = gather_rows(buf, at, 4)
    return np.ascontiguousarray(raw).view(dtype).reshape(-1).astype(np.int64)


def _dtype(spec: _Slot, little: bool) -> np.dtype[np.generic]:
    order = "<" if little else ">"
    if spec.size == 1:
        return np.dtype(f"{spec.kind}1")
    return np.dtype(f"{order}{spec.kind}{spec.size}")


def _take(buf: U8Array, pos: Int64Array, spec: _Slot, little: bool) -> np.ndarray:
    raw = gather_rows(buf, pos, spec.size)
    return np.ascontiguousarray(raw).view(_dtype(spec, little)).reshape(-1)


def _as_float(values: npt.NDArray[Any], spec: _Slot) -> npt.NDArray[np.float64]:
    numbers: npt.NDArray[Any] = (values != 0) if spec.boolean else values
    return np.asarray(numbers, dtype=np.float64)


def _strings(
    buf: U8Array,
    strings: list[tuple[int, Int64Array, Int64Array, Int64Array]],
    texts: dict[int, npt.NDArray[np.object_]],
    which: Int64Array,
) -> None:
    """Check every string decodes as UTF-8 (as rosbags decodes it); fill the mapped ones.

    Strings of one length are compared as fixed-width byte rows, so a frame id repeated in
    every message is decoded once.
    """
    for slot, index, start, length in strings:
        target = texts.get(slot) if slot >= 0 else None
        if len(start) == 0:
            continue
        single = bool((length == length[0]).all())  # one length: no sort, no selection
        for size in [int(length[0])] if single else distinct(length).tolist():
            chosen = np.arange(len(length)) if single else np.flatnonzero(length == size)
            if size == 0:
                if target is not None:
                    target[which[index[chosen]]] = ""
                continue
            rows = gather_rows(buf, start[chosen], size)
            if target is None and int(rows.max()) < 0x80:
                continue  # ASCII: valid UTF-8, and nobody needs the text
            if len(chosen) < _DEDUPE_MIN:
                decoded = [_utf8(row.tobytes()) for row in rows]
                if target is not None:
                    target[which[index[chosen]]] = decoded
                continue
            keys = np.ascontiguousarray(rows).view(np.dtype((np.void, size))).reshape(-1)
            keyed, inverse = np.unique(keys, return_inverse=True)
            words = np.empty(len(keyed), dtype=object)
            words[:] = [_utf8(bytes(d.tobytes())) for d in keyed]
            if target is not None:
                target[which[index[chosen]]] = words[inverse.reshape(-1)]


def _utf8(data: bytes) -> str:
    try:
        return data.decode()
    except UnicodeDecodeError:
        raise _RejectedError from None
