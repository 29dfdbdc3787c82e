"""The MCAP fast path's check of a chunk's message index, on generated chunks.

Each chunk is a run of message records (after a record of a private opcode) over several
channels with its message index; the rows the check returns are compared with the records as
written, and each damage it exists to catch (an index entry under another channel, a log time
past int64 on a wanted channel, overlapping or misplaced records) must be a scan error.
"""

from __future__ import annotations

import random
import struct

import numpy as np
import numpy.typing as npt
import pytest

from safety_audit.readers._mcap_scan import _INDEX_ENTRY, ScanError, _index_chunk

_HEAD = 9


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def _chunk(
    rng: random.Random, log_times: dict[int, int] | None = None
) -> tuple[bytes, dict[int, list[tuple[int, int, int, int]]]]:
    """A chunk's records and, per channel, (record offset, payload size, log time, seq)."""
    out = bytearray(_record(0x80, b"private"))  # a record of a private opcode first
    written: dict[int, list[tuple[int, int, int, int]]] = {}
    for seq in range(rng.randint(1, 40)):
        cid = rng.choice([1, 2, 3, 7])
        log = rng.randint(0, 2**40)
        if log_times and cid in log_times:
            log = log_times[cid]
        payload = bytes(rng.randrange(256) for _ in range(rng.randint(0, 12)))
        body = struct.pack("<HIQQ", cid, seq, log, log) + payload
        written.setdefault(cid, []).append((len(out), len(payload), log, seq))
        out += _record(0x05, body)
    return bytes(out), written


def _entries(
    written: dict[int, list[tuple[int, int, int, int]]],
) -> dict[int, npt.NDArray[np.void]]:
    entries = {}
    for cid, rows in written.items():
        index = np.zeros(len(rows), dtype=_INDEX_ENTRY)
        index["offset"] = [r[0] for r in rows]
        index["log_time"] = [r[2] for r in rows]
        entries[cid] = index
    return entries


@pytest.mark.parametrize("seed", range(40))
def test_rows_are_the_records_written(seed: int) -> None:
    rng = random.Random(seed)
    data, written = _chunk(rng)
    wanted = frozenset(rng.sample([1, 2, 3, 7], rng.randint(0, 4)))
    rows = _index_chunk(data, _entries(written), wanted)
    assert set(rows) == wanted & set(written)
    for cid, (off, start, size, log_ns) in rows.items():
        expected = written[cid]
        assert off.tolist() == [r[0] for r in expected]
        assert start.tolist() == [r[0] + _HEAD + 22 for r in expected]
        assert size.tolist() == [r[1] for r in expected]
        assert log_ns.tolist() == [r[2] for r in expected]
        assert all(a.dtype == np.int64 for a in (off, start, size, log_ns))


@pytest.mark.parametrize("seed", range(20))
def test_an_entry_listed_under_another_channel_is_caught(seed: int) -> None:
    rng = random.Random(seed)
    data, written = _chunk(rng)
    while len(written) < 2:
        data, written = _chunk(rng)
    source, target = rng.sample(sorted(written), 2)
    moved = written[source].pop(rng.randrange(len(written[source])))
    written[target].append(moved)
    written[target].sort()
    written = {cid: rows for cid, rows in written.items() if rows}
    with pytest.raises(ScanError, match="another channel"):
        _index_chunk(data, _entries(written), frozenset())


@pytest.mark.parametrize("seed", range(20))
def test_a_log_time_past_int64_is_caught_on_a_wanted_channel_only(seed: int) -> None:
    rng = random.Random(seed)
    cid = rng.choice([1, 2, 3, 7])
    data, written = _chunk(rng, {cid: 2**63 + rng.randrange(1000)})
    while cid not in written:
        data, written = _chunk(rng, {cid: 2**63})
    with pytest.raises(ScanError, match="beyond int64"):
        _index_chunk(data, _entries(written), frozenset({cid}))
    others = frozenset({1, 2, 3, 7} - {cid})
    rows = _index_chunk(data, _entries(written), others)
    assert cid not in rows
    assert set(rows) == others & set(written)


def test_overlapping_and_unlisted_records_are_caught() -> None:
    rng = random.Random(5)
    data, written = _chunk(rng)
    while sum(map(len, written.values())) < 3:
        data, written = _chunk(rng)
    cid = max(written, key=lambda c: len(written[c]))
    shifted = {c: list(rows) for c, rows in written.items()}
    first = shifted[cid][0]
    shifted[cid][0] = (first[0] + 1, *first[1:])
    with pytest.raises(ScanError):
        _index_chunk(data, _entries(shifted), frozenset({cid}))
    dropped = {c: rows[1:] if c == cid else rows for c, rows in written.items()}
    with pytest.raises(ScanError, match="missing from the message index"):
        _index_chunk(data, _entries(dropped), frozenset({cid}))
