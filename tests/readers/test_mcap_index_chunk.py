"""The MCAP fast path's check of chunks' message indexes, on generated chunks and groups of them.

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

from safety_audit.readers._mcap_scan import _INDEX_ENTRY, ScanError, _index_group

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


def _index_chunk(
    data: bytes, entries: dict[int, npt.NDArray[np.void]], wanted: frozenset[int]
) -> dict[int, tuple[npt.NDArray[np.int64], ...]]:
    """One chunk as a group of its own: (record offsets, payload offsets, sizes, log times)."""
    rows = _index_group(data, [(0, len(data), entries)], wanted)
    assert all(not chunk.any() for chunk, *_ in rows.values())
    return {cid: (rel, payload, size, log) for cid, (_, rel, payload, size, log) in rows.items()}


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


def _group(
    rng: random.Random, damage: str | None = None
) -> tuple[bytes, list[tuple[int, int, dict[int, npt.NDArray[np.void]]]], list[dict]]:  # type: ignore[type-arg]
    """Chunks back to back (some with no message at all), their entries, and what each holds."""
    data = bytearray()
    chunks = []
    held = []
    for _ in range(rng.randint(1, 6)):
        if rng.random() < 0.2:  # a chunk of a private record only
            body = _record(0x81, bytes(rng.randint(0, 9)))
            chunks.append((len(data), len(body), {}))
            held.append({})
        else:
            body, written = _chunk(rng)
            chunks.append((len(data), len(body), _entries(written)))
            held.append(written)
        data += body
    if damage == "past":  # the last entry of a chunk points into the next chunk
        with_entries = [i for i, (_, _, e) in enumerate(chunks[:-1]) if e]
        if with_entries:
            _, length, entries = chunks[rng.choice(with_entries)]
            cid = rng.choice(sorted(entries))
            entries[cid]["offset"][-1] = length + 1
    return bytes(data), chunks, held


@pytest.mark.parametrize("seed", range(60))
def test_a_group_gives_each_chunks_rows_as_on_its_own(seed: int) -> None:
    """Several chunks checked in one pass: each chunk's rows as its own check gives them,
    chunk after chunk, with payload offsets into the whole group."""
    rng = random.Random(seed)
    data, chunks, _ = _group(rng)
    wanted = frozenset(rng.sample([1, 2, 3, 7], rng.randint(0, 4)))
    rows = _index_group(data, chunks, wanted)
    expected: dict[int, list[tuple[int, int, int, int, int]]] = {}
    for c, (start, length, entries) in enumerate(chunks):
        alone = _index_chunk(data[start : start + length], entries, wanted)
        for cid, (rel, payload, size, log) in alone.items():
            for row in zip(
                rel.tolist(), payload.tolist(), size.tolist(), log.tolist(), strict=True
            ):
                expected.setdefault(cid, []).append((c, row[0], row[1] + start, row[2], row[3]))
    assert set(rows) == set(expected)
    for cid, arrays in rows.items():
        assert list(zip(*(a.tolist() for a in arrays), strict=True)) == expected[cid]


@pytest.mark.parametrize("seed", range(30))
def test_damage_in_one_chunk_of_a_group_is_caught(seed: int) -> None:
    """An entry past its chunk (into the next one), an unlisted record, a shifted entry:
    each refused in a group exactly when that chunk on its own is refused."""
    rng = random.Random(seed)
    target: list[int] = []
    while not target:  # a group with some chunk of messages
        data, chunks, _ = _group(rng, damage="past")
        target = [i for i, (_, _, e) in enumerate(chunks) if e]
    kind = seed % 3
    entries = chunks[rng.choice(target)][2]
    cid = rng.choice(sorted(entries))
    if kind == 1 and len(entries[cid]) > 1:  # a record no entry lists
        entries[cid] = entries[cid][1:]
    elif kind == 2:  # an entry one byte off its record
        entries[cid]["offset"][0] += 1
    alone = []
    for start_, length_, entries_ in chunks:
        try:
            _index_chunk(data[start_ : start_ + length_], entries_, frozenset({1, 2, 3, 7}))
            alone.append(True)
        except ScanError:
            alone.append(False)
    if all(alone):
        _index_group(data, chunks, frozenset({1, 2, 3, 7}))
    else:
        with pytest.raises(ScanError):
            _index_group(data, chunks, frozenset({1, 2, 3, 7}))
