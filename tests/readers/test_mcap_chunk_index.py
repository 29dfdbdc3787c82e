"""The summary's chunk indexes, parsed by hand, are what ``mcap``'s ``ChunkIndex.read`` gives.

Every chunk index of the real recordings and of the MCAP conformance suite, then generated
records and every kind of damage to them (cut at each byte, offsets of a length that is not a
whole number of pairs or runs past the record, a channel listed twice, a name that is not
UTF-8, bytes after the last field): the same record, or `_BadRecordError` from both.
"""

from __future__ import annotations

import random
import struct
from pathlib import Path

import pytest
from mcap.data_stream import RecordBuilder
from mcap.records import ChunkIndex

from safety_audit.readers._mcap import _BadRecordError, _chunk_index, _parse

REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"
SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
_MAGIC = b"\x89MCAP0\r\n"
_OP_CHUNK_INDEX = 0x08


def _chunk_index_bodies(path: Path) -> list[bytes]:
    """The bodies of the file's top-level chunk index records (the summary's)."""
    data = path.read_bytes()
    if not data.startswith(_MAGIC):
        return []
    out = []
    pos = len(_MAGIC)
    while pos + 9 <= len(data):
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = data[pos + 9 : pos + 9 + length]
        if opcode == _OP_CHUNK_INDEX:
            out.append(body)
        pos += 9 + length
    return out


def _outcome(parse: object, body: bytes) -> ChunkIndex | str:
    try:
        return parse(body)  # type: ignore[operator,no-any-return]
    except _BadRecordError:
        return "refused"


def _library(body: bytes) -> ChunkIndex | str:
    return _outcome(lambda b: _parse(ChunkIndex, b), body)


def _ours(body: bytes) -> ChunkIndex | str:
    return _outcome(_chunk_index, body)


def _files() -> list[Path]:
    found = sorted(REALDATA.glob("**/*.mcap")) + sorted(SAMPLES.glob("*.mcap"))
    return [p for p in found if p.is_file()]


def test_every_real_chunk_index_is_the_librarys() -> None:
    files = _files()
    if not any(REALDATA.glob("**/*.mcap")):
        pytest.skip(f"no recordings at {REALDATA}")
    seen = 0
    for path in files:
        for body in _chunk_index_bodies(path):
            assert _ours(body) == _library(body), path
            seen += 1
    assert seen > 250  # 284: the suite's chunked files, the recordings and the samples


def _record(rng: random.Random) -> bytes:
    index = ChunkIndex(
        message_start_time=rng.getrandbits(64),
        message_end_time=rng.getrandbits(64),
        chunk_start_offset=rng.getrandbits(rng.choice([8, 40, 64])),
        chunk_length=rng.getrandbits(rng.choice([8, 40, 64])),
        message_index_offsets={
            rng.getrandbits(16): rng.getrandbits(64) for _ in range(rng.randint(0, 12))
        },
        message_index_length=rng.getrandbits(64),
        compression=rng.choice(["", "zstd", "lz4", "né", "x" * rng.randint(0, 40)]),
        compressed_size=rng.getrandbits(64),
        uncompressed_size=rng.getrandbits(64),
    )
    builder = RecordBuilder()
    index.write(builder)
    return builder.end()[9:]  # the body, after opcode and length


@pytest.mark.parametrize("seed", range(40))
def test_generated_and_damaged_chunk_indexes_are_the_librarys(seed: int) -> None:
    rng = random.Random(seed)
    body = _record(rng)
    assert _ours(body) == _library(body) != "refused"
    variants = [body[:cut] for cut in range(len(body))]  # cut at every byte
    (offsets_length,) = struct.unpack_from("<I", body, 32)
    for declared in (offsets_length + 1, offsets_length + 5, offsets_length - 3, 1 << 31, 7):
        if declared >= 0:
            variants.append(body[:32] + struct.pack("<I", declared) + body[36:])
    if offsets_length >= 10:  # a channel listed twice: the later pair wins
        pair = body[36:38] + struct.pack("<Q", rng.getrandbits(64))  # its id, another offset
        longer = struct.pack("<I", offsets_length + 10)
        variants.append(
            body[:32] + longer + body[36 : 36 + offsets_length] + pair + body[36 + offsets_length :]
        )
    name_at = 36 + offsets_length + 8
    (name_length,) = struct.unpack_from("<I", body, name_at)
    if name_length:
        variants.append(body[: name_at + 4] + b"\xff" + body[name_at + 5 :])  # not UTF-8
    variants.append(body + bytes(rng.randint(1, 9)))  # bytes after the last field
    for variant in variants:
        assert _ours(variant) == _library(variant)
