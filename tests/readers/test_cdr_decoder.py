"""The library path's decoders are rosbags' ``deserialize_cdr`` and ``deserialize_ros1``, exactly.

``cdr_decoder`` and ``ros1_decoder`` generate only the deserialisers a message needs (see
``_LeanStore``); what they return, and what they raise, must be what ``deserialize_cdr`` and
``deserialize_ros1`` of the same store return and raise: compared field for field on every
ROS 2 MCAP and every ROS 1 bag of ../shared/realdata (the conformance suite's included), on the
Zarco types (CDR in both byte orders), and on damaged payloads of each (cut, a byte changed, a
huge length, bytes appended, another encapsulation).
"""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.typesys.store import Typestore

from safety_audit.readers import _fast, extract_signals
from safety_audit.readers._decode import TypeRegistry, cdr_decoder, ros1_decoder, ros2_msgtype
from safety_audit.readers._fastcdr import MessageLayout

from .conftest import ZARCO, write_mcap, write_ros1, write_ros2, zarco_recs
from .test_fast_path import assert_same

_PER_CHANNEL = 5


def _same(a: object, b: object) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray)
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, float):
        assert isinstance(b, float)
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list | tuple):
        assert isinstance(b, list | tuple)
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    return a == b


def _outcome(decode: object, data: bytes) -> tuple[str, object]:
    assert callable(decode)
    try:
        return ("ok", decode(data))
    except Exception as err:
        return (type(err).__name__, str(err))


def _assert_same_outcome(
    store: Typestore, msgtype: str, data: bytes, *, encoding: str = "cdr"
) -> None:
    """Our decoder and rosbags' of ``encoding`` (``cdr``, ``ros1``) return or raise the same."""
    if encoding == "cdr":
        ours = _outcome(cdr_decoder(store, msgtype), data)
        theirs = _outcome(lambda d: store.deserialize_cdr(d, msgtype), data)
    else:
        ours = _outcome(ros1_decoder(store, msgtype), data)
        theirs = _outcome(lambda d: store.deserialize_ros1(d, msgtype), data)
    assert ours[0] == theirs[0], (msgtype, ours, theirs)
    assert _same(ours[1], theirs[1]), (msgtype, ours, theirs)


def _damaged(rng: random.Random, data: bytes, *, cdr: bool = True) -> Iterator[bytes]:
    """Cut, a bit flipped, a huge length or count, bytes appended (CDR: other encapsulations)."""
    yield data[: rng.randrange(len(data) + 1)]
    if data:
        at = rng.randrange(len(data))
        yield data[:at] + bytes([data[at] ^ (1 << rng.randrange(8))]) + data[at + 1 :]
        yield data[:at] + b"\xff\xff\xff\x7f" + data[at + 4 :]
    yield data + bytes(rng.randrange(256) for _ in range(rng.randint(1, 12)))
    if cdr:
        yield b"\x00\x00" + data[2:]
        yield b"\x00\x02" + data[2:]


def _samples(path: Path) -> list[tuple[str, str, str, bytes]]:
    """(type, format, definition, payload) of up to ``_PER_CHANNEL`` CDR messages a channel."""
    out: list[tuple[str, str, str, bytes]] = []
    seen: dict[int, int] = {}
    with path.open("rb") as stream:
        try:
            for schema, channel, message in make_reader(stream).iter_messages():
                if schema is None or channel.message_encoding != "cdr":
                    continue
                fmt = {"ros2msg": "msg", "ros2idl": "idl"}.get(schema.encoding)
                if fmt is None or seen.get(channel.id, 0) >= _PER_CHANNEL:
                    continue
                seen[channel.id] = seen.get(channel.id, 0) + 1
                text = schema.data.decode(errors="replace")
                out.append((schema.name, fmt, text, bytes(message.data)))
        except Exception:  # a damaged file of the suite: what was read before it is enough
            pass
    return out


def _check_file(path: Path, rng: random.Random) -> int:
    registry = TypeRegistry()
    checked = 0
    for msgtype, fmt, text, data in _samples(path):
        try:
            store = registry.store_for(msgtype, fmt, text)  # type: ignore[arg-type]
        except Exception:
            continue  # not a definition rosbags reads: neither decoder is made
        _assert_same_outcome(store, msgtype, data)
        for bad in _damaged(rng, data):
            _assert_same_outcome(store, msgtype, bad)
        checked += 1
    return checked


def test_realdata_mcap_payloads_decode_as_rosbags_decodes_them(realdata: Path) -> None:
    rng = random.Random(17)
    paths = sorted(realdata.glob("**/*.mcap"))
    assert paths
    assert sum(_check_file(path, rng) for path in paths) > 100


def test_zarco_payloads_in_both_byte_orders(tmp_path: Path) -> None:
    rng = random.Random(3)
    path = write_mcap(tmp_path / "z.mcap", zarco_recs(2.0))
    assert _check_file(path, rng) > 0
    registry = TypeRegistry()
    with path.open("rb") as stream:
        reader = make_reader(stream)
        for schema, _, message in reader.iter_messages():
            assert schema is not None
            store = registry.store_for(schema.name, "msg", schema.data.decode())
            decoded = store.deserialize_cdr(bytes(message.data), schema.name)
            big = bytes(store.serialize_cdr(decoded, schema.name, little_endian=False))
            _assert_same_outcome(store, schema.name, big)
            for bad in _damaged(rng, big):
                _assert_same_outcome(store, schema.name, bad)


def test_a_store_shares_its_deserialisers_between_decoders(tmp_path: Path) -> None:
    path = write_mcap(tmp_path / "z.mcap", zarco_recs(0.5))
    registry = TypeRegistry()
    with path.open("rb") as stream:
        schema, _, message = next(iter(make_reader(stream).iter_messages()))
    assert schema is not None
    store = registry.store_for(schema.name, "msg", schema.data.decode())
    first, second = cdr_decoder(store, schema.name), cdr_decoder(store, schema.name)
    assert _same(first(bytes(message.data)), second(bytes(message.data)))
    assert not store.cache  # rosbags' own Msgdef (every serialiser) was never built


@pytest.mark.parametrize("fmt", ["mcap", "ros2"])
def test_the_spot_check_still_catches_a_fast_decoder_that_disagrees(
    tmp_path: Path, fmt: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A fast decoding off by one in a field: the library path's rows, as if never fast."""
    recs = zarco_recs(3.0)
    path = (
        write_mcap(tmp_path / "z.mcap", recs)
        if fmt == "mcap"
        else write_ros2(tmp_path / "bag", recs)
    )
    slow = extract_signals(path, ZARCO, fast=False, progress=False)
    assert_same(extract_signals(path, ZARCO, progress=False), slow)
    decode = MessageLayout.decode
    rejected: list[str] = []

    def off_by_one(self: MessageLayout, buf: Any, starts: Any, sizes: Any) -> Any:
        decoded = decode(self, buf, starts, sizes)
        if decoded is not None and decoded.columns and decoded.columns[0].dtype == np.float64:
            decoded.columns[0][-1] += 1.0  # the batch's last row: the one the check samples
        return decoded

    finish = _fast._Topic.finish

    def spy(self: Any, source: Any) -> Any:
        rows = finish(self, source)
        if rows is None:
            rejected.append(self.topic)
        return rows

    monkeypatch.setattr(MessageLayout, "decode", off_by_one)
    monkeypatch.setattr(_fast._Topic, "finish", spy)
    assert_same(extract_signals(path, ZARCO, progress=False), slow)
    assert rejected  # each topic with a float column fell back to the library


# --- ROS 1: the same lean store, rosbags' deserialize_ros1 --------------------------------------


def _check_bag(path: Path, rng: random.Random) -> int:
    registry = TypeRegistry()
    checked = 0
    seen: dict[int, int] = {}
    with Ros1Reader(path) as reader:
        for conn, _, data in reader.messages():
            if seen.get(conn.id, 0) >= _PER_CHANNEL:
                continue
            seen[conn.id] = seen.get(conn.id, 0) + 1
            msgtype = ros2_msgtype(conn.msgtype)
            try:
                store = registry.store_for(msgtype, "msg", conn.msgdef.data)
            except Exception:
                continue  # not a definition rosbags reads: neither decoder is made
            _assert_same_outcome(store, msgtype, data, encoding="ros1")
            for bad in _damaged(rng, data, cdr=False):
                _assert_same_outcome(store, msgtype, bad, encoding="ros1")
            checked += 1
    return checked


def test_realdata_ros1_payloads_decode_as_rosbags_decodes_them(realdata: Path) -> None:
    rng = random.Random(23)
    paths = sorted((realdata / "ros1").glob("**/*.bag"))
    assert paths
    checked = 0
    for path in paths:
        try:
            checked += _check_bag(path, rng)
        except Exception as err:  # a bag rosbags cannot open: neither path reads it
            if "rosbags" not in type(err).__module__:
                raise
    assert checked > 50


def test_zarco_ros1_payloads_decode_as_rosbags_decodes_them(tmp_path: Path) -> None:
    path = write_ros1(tmp_path / "z.bag", zarco_recs(2.0))
    assert _check_bag(path, random.Random(5)) > 0


def test_the_ros1_decoder_never_builds_the_whole_msgdef(tmp_path: Path) -> None:
    path = write_ros1(tmp_path / "z.bag", zarco_recs(0.5))
    registry = TypeRegistry()
    with Ros1Reader(path) as reader:
        conn, _, data = next(iter(reader.messages()))
    msgtype = ros2_msgtype(conn.msgtype)
    store = registry.store_for(msgtype, "msg", conn.msgdef.data)
    first, second = ros1_decoder(store, msgtype), ros1_decoder(store, msgtype)
    assert _same(first(data), second(data))
    assert _same(first(data), store.deserialize_ros1(data, msgtype))
    assert store.cache
    fresh = TypeRegistry().store_for(msgtype, "msg", conn.msgdef.data)
    ros1_decoder(fresh, msgtype)(data)
    assert not fresh.cache  # rosbags' own Msgdef (every serialiser) was never built
