"""Bounded reads (exactly ``n`` bytes, or fail) and the ROS 1 record header parser.

A damaged length field must never make a reader allocate or read past its file: every reader
of a binary format (MCAP, ROS 1 bags) reads through :func:`read_at`, and the two ROS 1 readers
(the fast scanner and the record-by-record recovery) parse record headers with
:func:`header_fields`.
"""

from __future__ import annotations

import struct
from enum import IntEnum
from typing import BinaryIO

__all__ = [
    "ROS1_MAGIC",
    "CutError",
    "FormatError",
    "Op",
    "RecordError",
    "field_int",
    "header_fields",
    "read_at",
]

_U32 = struct.Struct("<I")

ROS1_MAGIC = b"#ROSBAG V2.0\n"
"""The first bytes of a ROS 1 bag (format 2.0)."""


class Op(IntEnum):
    """The ``op`` header field of each kind of ROS 1 record."""

    MESSAGE = 0x02
    BAG_HEADER = 0x03
    INDEX = 0x04
    CHUNK = 0x05
    CHUNK_INFO = 0x06
    CONNECTION = 0x07


class FormatError(Exception):
    """The bytes do not parse: a record cut short or malformed."""


class CutError(FormatError):
    """A record runs past the end of the file (or of the buffer that holds it)."""


class RecordError(FormatError):
    """A record is malformed."""


def read_at(stream: BinaryIO, size: int, pos: int, n: int) -> bytes:
    """Read exactly ``n`` bytes at ``pos`` of a file of ``size`` bytes.

    Args:
        stream: The open file.
        size: Its size. [bytes]
        pos: Where to read. [bytes]
        n: How many bytes. [bytes]

    Raises:
        CutError: The bytes run past ``size`` (refused before anything is read or allocated),
            or the file ends early (it shrank while it was read).
    """
    if n < 0 or pos < 0 or pos + n > size:
        raise CutError(f"{n} bytes at byte {pos} run past the end of the file")
    stream.seek(pos)
    data = stream.read(n)
    if len(data) != n:
        raise CutError(f"the file ends {n - len(data)} bytes early at byte {pos}")
    return data


def header_fields(raw: bytes) -> dict[str, bytes]:
    """Parse a ROS 1 record header: fields of ``<u32 length><name>=<value>``.

    Raises:
        RecordError: A field's length runs past the header, or a field has no ``=``.
    """
    fields: dict[str, bytes] = {}
    pos = 0
    while pos < len(raw):
        if pos + 4 > len(raw):
            raise RecordError("a header field's length runs past its header")
        (size,) = _U32.unpack_from(raw, pos)
        pos += 4
        if size > len(raw) - pos:
            raise RecordError(f"a header field of {size} bytes runs past its header")
        name, sep, value = raw[pos : pos + size].partition(b"=")
        if not sep:
            raise RecordError("a header field has no '='")
        fields[name.decode("utf-8", "replace")] = value
        pos += size
    return fields


def field_int(fields: dict[str, bytes], name: str, size: int) -> int:
    """The little-endian integer of ``size`` bytes in header field ``name``.

    Raises:
        RecordError: The field is missing or of another size.
    """
    value = fields.get(name)
    if value is None or len(value) != size:
        raise RecordError(f"no {size}-byte field {name!r}")
    return int.from_bytes(value, "little")
