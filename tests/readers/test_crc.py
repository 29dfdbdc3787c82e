"""The readers' CRC-32 is zlib's: every size, alignment, buffer type and running value."""

from __future__ import annotations

import random
import zlib

import numpy as np
import pytest

from safety_audit.readers._crc import crc32


@pytest.mark.parametrize("seed", range(30))
def test_crc32_is_zlibs(seed: int) -> None:
    """Random bytes of sizes around the vector widths (0 to 4 KiB, and megabytes), read
    through bytes, bytearray, memoryview slices at every offset and numpy buffers, alone and
    as a running CRC over pieces (as the data section's is taken, a block at a time)."""
    rng = random.Random(seed)
    size = rng.choice([0, 1, 3, 7, 8, 15, 16, 31, 63, 64, 65, 255, 4096, rng.randrange(1 << 21)])
    data = rng.randbytes(size + 64)
    start = rng.randrange(64)
    piece = memoryview(data)[start : start + size]
    want = zlib.crc32(piece)
    assert crc32(piece) == want
    assert crc32(bytes(piece)) == want
    assert crc32(bytearray(piece)) == want
    assert crc32(np.frombuffer(data, dtype=np.uint8)[start : start + size].data) == want
    running = rng.getrandbits(32)
    assert crc32(piece, running) == zlib.crc32(piece, running)
    cuts = sorted(rng.randrange(size + 1) for _ in range(3))
    value = 0
    for a, b in zip([0, *cuts], [*cuts, size], strict=True):
        value = crc32(piece[a:b], value)
    assert value == want


def test_crc32_of_known_values() -> None:
    """The IEEE CRC-32 check value, and MCAP's convention that nothing has CRC 0."""
    assert crc32(b"123456789") == 0xCBF43926
    assert crc32(b"") == 0
