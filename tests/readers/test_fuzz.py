"""Mutation fuzzing of the readers: a damaged file gives a result or our own error, nothing else.

Seeds: tiny Zarco recordings written here with the libraries' writers (MCAP with zstd, lz4 and
uncompressed chunks, MCAP without chunks, ROS 1 bags with uncompressed and bz2 chunks) and the
first 50 KB of the shipped sample log. Hypothesis mutates them: truncation, bit flips, byte
insertions and deletions, broken CRCs, and absurd values written into length and offset fields
(MCAP record, chunk and string lengths, ROS 1 header and data lengths, index positions) found
by a small layout scan below.

Each mutated file is opened and iterated in full, and run through ``extract_signals`` with the
Zarco profile (all files in the long run, a quarter in the default one), and must give a result
or a ``SafetyAuditError``: no other exception, no hang (a 5 s SIGALRM budget per file) and
bounded memory (the address space is capped at 1.5 GiB above what the process already maps, so
an allocation from an absurd length fails loudly, and no error or finding may mention a
``MemoryError``).

The default run tries 200 mutated files. ``SAFETY_AUDIT_FUZZ=10000 pytest -s
tests/readers/test_fuzz.py`` tries 10,000 and prints the outcome counts, time and peak RSS.
"""

from __future__ import annotations

import contextlib
import os
import random
import re
import resource
import signal
import struct
import sys
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType
from rosbags.rosbag1 import Writer as Ros1Writer

from safety_audit.errors import LogReadError, SafetyAuditError
from safety_audit.profile import load_profile
from safety_audit.readers import extract_signals, open_log

if TYPE_CHECKING:
    from conftest import Recorder

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="SIGALRM and RLIMIT_AS budgets")

EXAMPLES = int(os.environ.get("SAFETY_AUDIT_FUZZ", "200"))
LONG = "SAFETY_AUDIT_FUZZ" in os.environ
BUDGET_S = 5.0
HEADROOM_BYTES = 3 << 29  # 1.5 GiB
SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "zarco_nominal.mcap"
PROFILE = load_profile()

DEEP_SHARE = 0.25  # share of the default run's files that also go through extract_signals
ABSURD_8 = (2**64 - 1, 2**63, 2**62 + 7, 2**40, 2**32, 2**31 - 1, 0, 1, 8, 22)
ABSURD_4 = (2**32 - 1, 2**31, 2**24, 0, 1, 3, 4, 47)


@dataclass(frozen=True)
class Seed:
    """A seed file and the offsets of its interesting fields."""

    name: str
    suffix: str
    data: bytes
    lengths: tuple[tuple[int, int], ...]  # (offset, width) of length and offset fields
    crcs: tuple[int, ...]  # offsets of 4-byte CRC fields


# --- layout scans (independent of the readers under test) ---------------------------------------


def _mcap_fields(data: bytes) -> tuple[list[tuple[int, int]], list[int]]:
    lengths: list[tuple[int, int]] = []
    crcs: list[int] = []
    pos = 8
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        body = pos + 9
        lengths.append((pos + 1, 8))
        if opcode == 0x06 and body + 32 <= len(data):  # chunk
            lengths.append((body + 16, 8))  # uncompressed size
            crcs.append(body + 24)
            (name_length,) = struct.unpack_from("<I", data, body + 28)
            lengths.append((body + 28, 4))
            records = body + 32 + name_length
            lengths.append((records, 8))
            if data[body + 32 : records] == b"":  # uncompressed: the inner records too
                inner = records + 8
                while inner + 9 <= body + length:
                    (inner_length,) = struct.unpack_from("<Q", data, inner + 1)
                    lengths.append((inner + 1, 8))
                    inner += 9 + inner_length
        elif opcode in (0x03, 0x04, 0x01):  # schema, channel, header: string lengths
            lengths.append((body + 4 if opcode != 0x01 else body, 4))
        elif opcode == 0x0F:  # data end
            crcs.append(body)
        elif opcode == 0x02:  # footer
            lengths.extend([(body, 8), (body + 8, 8)])
            crcs.append(body + 16)
        elif opcode == 0x08:  # chunk index: chunk offset and length
            lengths.extend([(body + 16, 8), (body + 24, 8)])
        pos = body + length
    return lengths, crcs


_ROS1_WIDE = ("index_pos", "chunk_pos")
_ROS1_NARROW = ("size", "count", "conn_count", "chunk_count", "conn")


def _ros1_record(data: bytes, pos: int, lengths: list[tuple[int, int]]) -> tuple[bytes, int]:
    """Note a record's length fields and numeric values; return its header and its end."""
    (header_length,) = struct.unpack_from("<I", data, pos)
    lengths.append((pos, 4))
    header = data[pos + 4 : pos + 4 + header_length]
    at = 0
    while at + 4 <= len(header):
        (size,) = struct.unpack_from("<I", header, at)
        lengths.append((pos + 4 + at, 4))
        name = header[at + 4 : at + 4 + size].partition(b"=")[0].decode("latin-1")
        value = pos + 4 + at + 4 + len(name) + 1
        if name in _ROS1_WIDE:
            lengths.append((value, 8))
        elif name in _ROS1_NARROW:
            lengths.append((value, 4))
        at += 4 + size
    data_at = pos + 4 + header_length
    if data_at + 4 > len(data):
        return header, len(data)
    lengths.append((data_at, 4))
    (data_length,) = struct.unpack_from("<I", data, data_at)
    return header, data_at + 4 + data_length


def _ros1_fields(data: bytes) -> list[tuple[int, int]]:
    lengths: list[tuple[int, int]] = []
    pos = 13
    while pos + 8 <= len(data):
        header, end = _ros1_record(data, pos, lengths)
        if b"op=\x05" in header and b"compression=none" in header:  # the chunk's own records
            inner = pos + 8 + len(header)
            while inner + 8 <= end:
                _, inner_end = _ros1_record(data, inner, lengths)
                if inner_end <= inner:
                    break
                inner = inner_end
        if end <= pos:
            break
        pos = end
    return lengths


_SEEDS: list[Seed] = []


def _seeds(rec: Recorder) -> list[Seed]:
    """The seed files, written once per run with the writers of conftest."""
    if _SEEDS:
        return _SEEDS
    recs = rec.zarco(0.5)

    def mcap(name: str, **options: object) -> None:
        data = rec.mcap(recs, name=f"{name}.mcap", **options).read_bytes()
        lengths, crcs = _mcap_fields(data)
        _SEEDS.append(Seed(name, ".mcap", data, tuple(lengths), tuple(crcs)))

    def ros1(
        name: str, chunk_bytes: int, compression: Ros1Writer.CompressionFormat | None = None
    ) -> None:
        data = rec.ros1(recs, f"{name}.bag", chunk_bytes, compression).read_bytes()
        _SEEDS.append(Seed(name, ".bag", data, tuple(_ros1_fields(data)), ()))

    mcap("mcap_zstd", chunk_size=1024, compression=CompressionType.ZSTD)
    mcap("mcap_lz4", chunk_size=1024, compression=CompressionType.LZ4)
    mcap("mcap_plain", chunk_size=1024, compression=CompressionType.NONE)
    mcap("mcap_unchunked", use_chunking=False)
    ros1("ros1_plain", 512)
    ros1("ros1_bz2", 1024, Ros1Writer.CompressionFormat.BZ2)
    head = SAMPLE.read_bytes()[:50_000]
    lengths, crcs = _mcap_fields(head)
    _SEEDS.append(Seed("sample_head", ".mcap", head, tuple(lengths), tuple(crcs)))
    return _SEEDS


# --- mutations ------------------------------------------------------------------------------------

OPERATIONS = ("truncate", "flip", "insert", "delete", "absurd", "absurd", "crc")


@st.composite
def mutated(draw: st.DrawFn, seeds: list[Seed]) -> tuple[Seed, bytes, list[str], bool]:
    seed = draw(st.sampled_from(seeds))
    data = bytearray(seed.data)
    done: list[str] = []
    # Positions come from a seeded generator: Hypothesis' own integers favour 0 (the magic).
    uniform = random.Random(draw(st.integers(0, 2**64 - 1)))
    for op in draw(st.lists(st.sampled_from(OPERATIONS), min_size=1, max_size=4)):
        size = len(data)
        if size == 0:
            break
        pos = uniform.randrange(size)
        if op == "truncate":
            del data[pos:]
        elif op == "flip":
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del data[pos : pos + draw(st.integers(1, 64))]
        elif op == "absurd" and seed.lengths:
            pos, width = draw(st.sampled_from(seed.lengths))
            top = 2 ** (8 * width) - 1
            near = (len(data) - 1, len(data), len(data) + 1, len(data) * 2)
            value = draw(
                st.sampled_from(ABSURD_8 if width == 8 else ABSURD_4)
                | st.sampled_from(near)
                | st.integers(0, top)
            )
            data[pos : pos + width] = min(value, top).to_bytes(width, "little")
        elif op == "crc" and seed.crcs:
            pos = draw(st.sampled_from(seed.crcs))
            width = 4
            data[pos : pos + width] = draw(st.integers(0, 2**32 - 1)).to_bytes(4, "little")
        else:
            continue
        done.append(f"{op}@{pos}")
    deep = LONG or uniform.random() < DEEP_SHARE
    return seed, bytes(data), done, deep


# --- budgets -----------------------------------------------------------------------------------


class _HangError(BaseException):
    """The read took longer than its budget (a BaseException, so no reader swallows it)."""


@contextlib.contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    def fire(signum: int, frame: FrameType | None) -> None:
        raise _HangError(f"no result within {seconds} s")

    previous = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _mapped_bytes() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmSize in /proc/self/status")


@pytest.fixture(scope="module")
def capped_memory() -> Iterator[None]:
    """Cap the address space while fuzzing: an allocation from an absurd length fails loudly."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = _mapped_bytes() + HEADROOM_BYTES
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


OUTCOMES: Counter[str] = Counter()


@pytest.fixture(scope="module")
def report() -> Iterator[None]:
    started = time.perf_counter()
    yield
    if LONG:
        elapsed = time.perf_counter() - started
        peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        files = sum(OUTCOMES.values())
        print(
            f"\nfuzz: {files} mutated files in {elapsed:.1f} s ({1000 * elapsed / files:.1f} ms "
            f"each), peak RSS {peak_mib:.0f} MiB"
        )
        for outcome, count in sorted(OUTCOMES.items()):
            print(f"  {count:6d}  {outcome}")


def _exercise(path: Path, *, deep: bool) -> tuple[str, list[str]]:
    """Read ``path`` as the audit does; return the outcome and every text the readers wrote.

    Every file is opened and iterated in full; ``deep`` ones also go through
    ``extract_signals``, which decodes every mapped message (building the recording's
    typestores costs about 0.1 s per file, so the default run decodes only a share).
    """
    try:
        with open_log(path) as src:
            texts = []
            if deep:
                signals = extract_signals(src, PROFILE)
                texts = [i.detail for i in signals.integrity]
            read = sum(1 for _ in src.iter_messages())
            texts += [i.detail for i in src.integrity]
            damaged = any(i.topic == "" for i in src.integrity)
    except LogReadError as err:
        return "refused", [str(err)]
    except SafetyAuditError as err:
        return f"error:{type(err).__name__}", [str(err)]
    if damaged:
        return "read, damage recorded", texts
    return ("read" if read else "read, empty"), texts


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None if LONG else settings.default.database,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,  # rec: the seeds are written once, then reused
    ],
)
@given(data=st.data())
def test_mutated_files_give_a_result_or_our_error(
    data: st.DataObject,
    rec: Recorder,
    capped_memory: None,
    report: None,
) -> None:
    seed, content, done, deep = data.draw(mutated(_seeds(rec)))
    path = rec.root / f"fuzzed{seed.suffix}"
    path.write_bytes(content)
    try:
        with _time_limit(BUDGET_S):
            outcome, texts = _exercise(path, deep=deep)
    except _HangError:
        keep = path.with_name(f"hang-{seed.name}{seed.suffix}")
        keep.write_bytes(content)
        pytest.fail(f"{seed.name} {done}: no result within {BUDGET_S} s (kept as {keep})")
    except MemoryError:
        keep = path.with_name(f"memory-{seed.name}{seed.suffix}")
        keep.write_bytes(content)
        pytest.fail(f"{seed.name} {done}: an allocation beyond the memory cap (kept as {keep})")
    except Exception:
        keep = path.with_name(f"crash-{seed.name}{seed.suffix}")
        keep.write_bytes(content)
        raise
    assert not [t for t in texts if "MemoryError" in t], (seed.name, done, texts)
    if outcome == "refused":
        assert "\n" not in texts[0], texts[0]
        assert str(path) in texts[0], texts[0]
    if outcome == "refused" and LONG:
        why = re.sub(r"\d+", "N", texts[0].split(": ", 1)[-1])[:70]
        outcome = f"refused: {why}"
    OUTCOMES[f"{seed.name}: {outcome}"] += 1


def test_seeds_read_cleanly(rec: Recorder) -> None:
    """The unmutated seeds: every message, and no finding but the sample head's truncation."""
    for seed in _seeds(rec):
        path = rec.root / f"seed-{seed.name}{seed.suffix}"
        path.write_bytes(seed.data)
        with open_log(path) as src:
            assert sum(1 for _ in src.iter_messages()) > 0
            kinds = {i.kind.value for i in src.integrity}
        assert kinds == ({"truncated"} if seed.name == "sample_head" else set()), seed.name
        assert len(seed.lengths) > 5, seed.name
