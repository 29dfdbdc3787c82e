"""The one bounded read and the one ROS 1 record-header parser every binary reader shares."""

from __future__ import annotations

import io
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safety_audit.readers._bounded import (
    ROS1_MAGIC,
    CutError,
    FormatError,
    RecordError,
    field_int,
    header_fields,
    read_at,
)
from safety_audit.readers._ros1_scan import Bag1Error, open_bag1


class _Counting(io.BytesIO):
    """A file that remembers the largest read asked of it."""

    largest = 0

    def read(self, n: int | None = -1) -> bytes:
        self.largest = max(self.largest, -1 if n is None else n)
        return super().read(n)


@settings(max_examples=200, deadline=None)
@given(size=st.integers(0, 64), pos=st.integers(-8, 2**40), n=st.integers(-8, 2**40))
def test_read_at_reads_exactly_n_bytes_or_refuses_before_reading(
    size: int, pos: int, n: int
) -> None:
    stream = _Counting(bytes(range(size)))
    try:
        data = read_at(stream, size, pos, n)
    except CutError:
        assert stream.largest == 0  # refused before anything was read or allocated
        assert n < 0 or pos < 0 or pos + n > size
    else:
        assert data == bytes(range(size))[pos : pos + n]
        assert len(data) == n


def test_read_at_says_when_the_file_shrank() -> None:
    with pytest.raises(CutError, match="ends 6 bytes early"):
        read_at(io.BytesIO(b"abcd"), 10, 0, 10)  # told 10 bytes, holds 4


def _field(name: bytes, value: bytes) -> bytes:
    return struct.pack("<I", len(name) + 1 + len(value)) + name + b"=" + value


def test_header_fields_parse_names_and_values() -> None:
    index_pos = (42).to_bytes(8, "little")
    raw = _field(b"op", b"\x03") + _field(b"index_pos", index_pos) + _field(b"e", b"")
    fields = header_fields(raw)
    assert fields == {"op": b"\x03", "index_pos": index_pos, "e": b""}
    assert field_int(fields, "op", 1) == 3
    assert field_int(fields, "index_pos", 8) == 42
    with pytest.raises(RecordError, match="no 4-byte field 'op'"):
        field_int(fields, "op", 4)
    with pytest.raises(RecordError, match="no 1-byte field 'conn'"):
        field_int(fields, "conn", 1)


@pytest.mark.parametrize(
    ("raw", "words"),
    [
        (b"\x05\x00", "length runs past its header"),
        (struct.pack("<I", 99) + b"op=\x03", "of 99 bytes runs past"),
        (struct.pack("<I", 3) + b"abc", "has no '='"),
    ],
)
def test_a_malformed_header_is_a_record_error(raw: bytes, words: str) -> None:
    with pytest.raises(RecordError, match=words):
        header_fields(raw)


@settings(max_examples=300, deadline=None)
@given(raw=st.binary(max_size=64))
def test_any_header_bytes_parse_or_raise_a_record_error(raw: bytes) -> None:
    try:
        fields = header_fields(raw)
    except RecordError:
        return
    assert all(isinstance(k, str) and isinstance(v, bytes) for k, v in fields.items())


_names = st.text(st.characters(codec="ascii", exclude_characters="="), max_size=8)


@settings(max_examples=200, deadline=None)
@given(items=st.lists(st.tuples(_names, st.binary(max_size=16)), max_size=6))
def test_written_headers_read_back(items: list[tuple[str, bytes]]) -> None:
    raw = b"".join(_field(name.encode(), value) for name, value in items)
    assert header_fields(raw) == dict(items)


def test_the_fast_ros1_scanner_takes_a_cut_or_malformed_bag_as_its_own_error() -> None:
    """The fast path falls back to the library on ``Bag1Error``: cut and malformed are both."""
    assert issubclass(CutError, Bag1Error)
    assert issubclass(RecordError, Bag1Error)
    assert Bag1Error is FormatError
    for data in (ROS1_MAGIC, ROS1_MAGIC + struct.pack("<I", 1 << 30), ROS1_MAGIC + b"\x04\x00"):
        with pytest.raises(Bag1Error):
            open_bag1(io.BytesIO(data))
    header = struct.pack("<I", 3) + b"abc"
    malformed = ROS1_MAGIC + struct.pack("<I", len(header)) + header + struct.pack("<I", 0)
    with pytest.raises(Bag1Error, match="no '='"):
        open_bag1(io.BytesIO(malformed))
