"""``decompress_into`` fills a caller's buffer exactly as ``decompress_bounded`` returns bytes.

The MCAP fast path decompresses a group's chunks in place into one buffer; whatever the chunk
(any method, any declared size, cut, padded or corrupt), it must give the same bytes as the
bounded decompression, or refuse where that refuses.
"""

from __future__ import annotations

import random

import lz4.frame  # type: ignore[import-untyped]
import numpy as np
import pytest
import zstandard
from hypothesis import given, settings
from hypothesis import strategies as st

from safety_audit.readers._decode import (
    CorruptChunkError,
    decompress_bounded,
    decompress_into,
    memory_budget,
)

_METHODS = ("zstd", "lz4", "none")


def _compress(method: str, payload: bytes, frames: int) -> bytes:
    if method == "none":
        return payload
    step = max(1, -(-len(payload) // frames))
    pieces = [payload[i : i + step] for i in range(0, len(payload), step)] or [b""]
    if method == "zstd":  # several frames in one chunk: read across them, as the library does
        return b"".join(zstandard.ZstdCompressor(level=1).compress(p) for p in pieces)
    return bytes(lz4.frame.compress(payload))


def _outcome(method: str, data: bytes, size: int) -> bytes | str:
    """What ``decompress_bounded`` gives: the bytes, or 'refused'."""
    try:
        return decompress_bounded(method, data, size)
    except CorruptChunkError:
        return "refused"


@settings(max_examples=300, deadline=None)
@given(
    method=st.sampled_from(_METHODS),
    payload=st.binary(max_size=4096) | st.builds(bytes, st.integers(0, 1 << 16)),
    frames=st.integers(1, 4),
    declared_delta=st.sampled_from([0, 0, 0, -1, 1, -7, 64]),
    damage=st.sampled_from(["none", "cut", "flip", "pad"]),
    at=st.integers(0, 1 << 20),
)
def test_into_a_buffer_is_the_bounded_decompression(
    method: str, payload: bytes, frames: int, declared_delta: int, damage: str, at: int
) -> None:
    data = _compress(method, payload, frames)
    if damage == "cut" and data:
        data = data[: at % len(data)]
    elif damage == "flip" and data:
        i = at % len(data)
        data = data[:i] + bytes([data[i] ^ 0x5A]) + data[i + 1 :]
    elif damage == "pad":
        data = data + b"\x00" * (1 + at % 9)
    size = max(0, len(payload) + declared_delta)
    assert _into(method, data, size) == _outcome(method, data, size)


def _into(method: str, data: bytes, size: int) -> bytes | str:
    """What ``decompress_into`` gives, with a guard past the byte of room it may write."""
    buffer = np.full(size + 16, 0xEE, dtype=np.uint8)
    try:
        got: bytes | str = bytes(decompress_into(method, data, buffer.data[: size + 1], size))
    except CorruptChunkError:
        got = "refused"
    assert bool((buffer[size + 1 :] == 0xEE).all())  # nothing written past the byte of room
    return got


@pytest.mark.parametrize("seed", range(8))
def test_cut_zstd_chunks_of_every_declared_size(seed: int) -> None:
    """zstd chunks cut short (every frame layout, with and without checksums and content sizes)
    declared at, under and over what they hold. A chunk that declares less than its frames
    hold gives nothing more when asked after filling the declared size, so only the byte of
    room past it tells: the bounded decompression refuses these, and so must this."""
    rng = random.Random(seed)
    for _ in range(400):
        n = rng.choice([1, 2, 8, 100, 1000, 5000, 70_000])
        if n > 1000:
            payload = bytes(n)
        else:
            payload = bytes(rng.getrandbits(8) if rng.random() < 0.3 else 0 for _ in range(n))
        frames = rng.randint(1, 3)
        step = -(-n // frames)
        data = b"".join(
            zstandard.ZstdCompressor(
                level=rng.choice([1, 3]),
                write_checksum=rng.random() < 0.3,
                write_content_size=rng.random() < 0.8,
            ).compress(payload[i : i + step])
            for i in range(0, n, step)
        )
        data = data[: rng.randrange(len(data))]
        size = max(0, n + rng.choice([0, -1, 1, -7, 64, -n // 2]))
        assert _into("zstd", data, size) == _outcome("zstd", data, size), (n, len(data), size)


def test_the_byte_of_room_is_required() -> None:
    data = zstandard.ZstdCompressor().compress(bytes(64))
    with pytest.raises(ValueError, match="room"):
        decompress_into("zstd", data, memoryview(bytearray(64)), 64)
    assert bytes(decompress_into("zstd", data, memoryview(bytearray(65)), 64)) == bytes(64)


def test_a_declared_size_over_the_budget_is_refused_before_decompressing() -> None:
    data = zstandard.ZstdCompressor().compress(bytes(4 << 20))
    buffer = np.empty(4 << 20, dtype=np.uint8)
    with memory_budget(16 << 20), pytest.raises(CorruptChunkError):
        decompress_into("zstd", data, buffer.data, len(buffer) - 1)  # an eighth: 2 MiB
