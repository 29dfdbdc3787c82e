"""A batch's missions: finding the recordings, one mission per file, a unique output name each.

:func:`find_missions` resolves every path so that one file is one mission however it was named,
and gives each mission an output stem no other mission of the batch (nor the summary) takes.
:func:`audit_mission` is the unit of work a worker runs: one mission's JSON and HTML (the HTML
only when asked), or its one-line error.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import stat
import sys
import threading
import time
import unicodedata
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safety_audit.errors import SafetyAuditError, one_line
from safety_audit.profile import Profile
from safety_audit.readers import RECORDING_SUFFIXES, UserTypes, is_recording

_RESERVED = frozenset({"index", "fleet", "fleet_primitives", "fleet_occurrence"})
"""Output stems of the summary, which no mission may take."""

_MISSION_LOCK = threading.Lock()
"""One mission at a time per process: matplotlib and ``warnings.catch_warnings`` are not
thread-safe, and a Dask worker may run several tasks in threads."""


@dataclass(frozen=True, slots=True)
class Mission:
    """One recording of a batch.

    Attributes:
        path: The recording, resolved: an absolute path with every symlink and ``..`` followed
            (``os.path.realpath``), so that one file is one mission however it was named.
        name: Stem of its outputs in the batch's folder (``<name>.json``, ``<name>.html``),
            unique in the batch (see :func:`find_missions`).
    """

    path: str
    name: str


def _search(folder: Path, seen: set[tuple[int, int]]) -> list[Path]:
    """Recordings under ``folder``; ``seen`` holds the folders visited (a symlink loop ends)."""
    found: list[Path] = []
    try:
        st = folder.stat()
        entries = sorted(folder.iterdir(), key=lambda p: p.name)
    except OSError:
        return found
    if (st.st_dev, st.st_ino) in seen:
        return found
    seen.add((st.st_dev, st.st_ino))
    for entry in entries:
        if entry.is_dir():
            found.extend([entry] if is_recording(entry) else _search(entry, seen))
        elif is_recording(entry):
            found.append(entry)
    return found


_NAME_BYTES = 160
"""Longest stem kept whole [bytes]: with a 64-digit digest, ``.json`` and the writer's temporary
suffix, an output's name stays under the 255 bytes a file system allows."""

_DIGITS = (0, 8, 16, 64)
"""Hex digits of the resolved path's SHA-256 a name may carry, shortest first."""


_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f]")
"""Control characters (a newline, an escape sequence), which no output name carries."""


def _stem(path: str) -> str:
    name = os.path.basename(path) or "recording"
    for suffix in RECORDING_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
            break
    return _CONTROL.sub("_", name)


def _fold(name: str) -> str:
    """The key under which two names are one file on a case-insensitive, normalising system."""
    return unicodedata.normalize("NFKC", unicodedata.normalize("NFKC", name).casefold())


def _real(path: str) -> str:
    try:
        return os.path.realpath(path)
    except ValueError:  # an embedded NUL: no such file, which its audit reports
        return os.path.abspath(path)


def _entry(path: str) -> str:
    """The directory entry ``path`` names: its folder resolved, its last component kept."""
    head, tail = os.path.split(path)
    if tail in ("", ".", ".."):
        return _real(path)
    return os.path.join(_real(head or os.curdir), tail)


def _identity(path: str) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def _found(paths: Iterable[Path | str]) -> dict[str, str]:
    """Every recording the paths give, resolved, once each: {resolved path: directory entry}."""
    seen: set[tuple[int, int]] = set()
    entries: dict[str, str] = {}
    for given in paths:
        p = Path(given)
        candidates = _search(p, seen) if p.is_dir() and not is_recording(p) else [p]
        for candidate in candidates:
            text = os.fspath(candidate)
            entries.setdefault(_real(text), _entry(text))
    # The same file under two resolved names (hard links, a bind mount) is one mission too,
    # and so is a file of a ROS 2 bag given with the bag's directory.
    unique: dict[str, str] = {}
    inodes: set[tuple[int, int]] = set()
    for real in sorted(entries):
        folder = os.path.dirname(real)
        if folder in entries and folder != real and is_recording(Path(folder)):
            continue
        inode = _identity(real)
        if inode is not None:
            if inode in inodes:
                continue
            inodes.add(inode)
        unique[real] = entries[real]
    return unique


def _names(reals: Sequence[str]) -> list[str]:
    """An output name per resolved path, unique (also case- and normalisation-insensitively).

    A mission keeps its stem when no other takes it; the rest carry hex digits of their resolved
    path's SHA-256 (``<stem>-<8 digits>``, more where 8 still clash). A plain name that equals
    another mission's digest name gives way and takes a digest itself, until no two names clash.
    """
    stems: list[str] = []
    levels: list[int] = []
    for real in reals:
        stem = _stem(real)
        whole = len(os.fsencode(stem)) <= _NAME_BYTES
        while len(os.fsencode(stem)) > _NAME_BYTES:
            stem = stem[:-1]
        stems.append(stem)
        levels.append(0 if whole and not stem.startswith(".") else 1)
    counts: dict[str, int] = {}
    for stem in stems:
        counts[_fold(stem)] = counts.get(_fold(stem), 0) + 1
    for i, stem in enumerate(stems):
        if counts[_fold(stem)] > 1 or _fold(stem) in _RESERVED:
            levels[i] = max(levels[i], 1)
    digests = [hashlib.sha256(os.fsencode(real)).hexdigest() for real in reals]
    while True:
        names = [
            stem if not _DIGITS[level] else f"{stem}-{digest[: _DIGITS[level]]}"
            for stem, level, digest in zip(stems, levels, digests, strict=True)
        ]
        groups: dict[str, list[int]] = {}
        for i, name in enumerate(names):
            groups.setdefault(_fold(name), []).append(i)
        clashes = [group for group in groups.values() if len(group) > 1]
        if not clashes:
            return names
        for group in clashes:
            plain = [i for i in group if levels[i] == 0]
            longer = plain or [i for i in group if levels[i] < len(_DIGITS) - 1]
            if not longer:  # the same resolved path twice: find_missions never gives one
                shown = ", ".join(reals[i] for i in group)
                msg = f"{shown}: these recordings would write the same output {names[group[0]]}"
                raise SafetyAuditError(msg)
            for i in longer:
                levels[i] += 1


def find_missions(paths: Iterable[Path | str]) -> list[Mission]:
    """Return the missions of a batch, in path order, each with a unique output name.

    A file is a mission, whatever it holds (one that is not a recording fails as a mission). A
    ROS 2 bag directory (with ``metadata.yaml``, or without it the storage files of one bag) is
    one; any other directory is searched, depth first in name order, for recordings as
    :func:`~safety_audit.readers.is_recording` tells them (``*.mcap``, ``*.bag`` and ``*.db3``
    files, bag directories; each folder once, so a symlink loop ends). A path that does not
    exist is a mission too, which fails with its error.

    Every path is resolved (``os.path.realpath``) and each file is one mission, however it was
    named: given twice, through a symlink or ``..``, found in a searched folder and given
    directly, or a hard link of another. A mission's output name is its stem (the file name
    without ``.mcap``/``.bag``/``.db3``) where that is unique in the batch, compared without case
    and Unicode normalisation (control characters in it replaced by ``_``); otherwise, and for a
    summary's own names (``index``, ``fleet``...),
    a hidden file's name or one over 160 bytes, it is ``<stem>-<hex>``, the first 8 hex digits
    (16, or all 64, if still not unique) of the resolved path's SHA-256. A stem that equals
    another mission's ``<stem>-<hex>`` name takes digits of its own, so no two missions ever
    share an output.

    Args:
        paths: Files and directories.

    Raises:
        SafetyAuditError: Two recordings would still write the same output (never expected:
            it needs a SHA-256 collision).
    """
    return _missions(_found(paths))


def _missions(found: Mapping[str, str]) -> list[Mission]:
    reals = list(found)
    return [Mission(real, name) for real, name in zip(reals, _names(reals), strict=True)]


@dataclass(frozen=True, slots=True)
class MissionOutput:
    """What auditing one mission gave, where it ran: its outputs as bytes, or its error.

    Attributes:
        mission: The mission.
        status: ``ok``, ``unassessable`` (read, but nothing in it could be scored; the outputs
            are written, as ``audit`` writes them) or ``error`` (it could not be read).
        error: The one-line error, for ``error`` and ``unassessable``.
        warnings: Warnings the audit gave, one line each.
        json_text: The JSON result, as ``audit --json`` writes it; None on error.
        html: The HTML report, as ``audit -o`` writes it; None on error, or when not asked.
        seconds: Wall time the audit took (progress only; never in an output). [s]
    """

    mission: Mission
    status: str
    error: str | None
    warnings: tuple[str, ...] = ()
    json_text: str | None = None
    html: bytes | None = None
    seconds: float = 0.0


def _recording_kind(path: str) -> bool | None:
    """Whether ``path`` is a regular file or a directory; None where it cannot be stat-ed."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    return stat.S_ISREG(mode) or stat.S_ISDIR(mode)


def _failed(mission: Mission, error: str) -> MissionOutput:
    return MissionOutput(mission, "error", one_line(error))


_PINNED = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_")
"""glibc's malloc settings that, set in the environment, fix its thresholds for the process."""

_M_TRIM_THRESHOLD = -1
"""glibc ``mallopt`` parameter: free memory at the heap's top kept above this (``malloc.h``)."""
_M_MMAP_THRESHOLD = -3
"""glibc ``mallopt`` parameter: blocks this large or larger are mapped (``malloc.h``)."""

_MISSION_MMAP_BYTES = 16 << 20
"""Largest block malloc takes from the heap (and reuses) during a mission, the rest mapped
fresh; twice this stays in the heap when freed. A group of MCAP chunks is decoded from one
buffer of 8 MiB and more (``readers._mcap_scan``): below that, every group is mapped and
page-faulted anew (Dask's batch of 100 one-hour missions took 1.20x the local pool's time at
4 MiB). [bytes]"""

_GLIBC_BYTES = 128 << 10
"""glibc's default for either threshold, the mmap threshold's when it is fixed. [bytes]"""


@functools.cache
def _libc() -> Any:
    """The C library where it is glibc on Linux (``mallopt``, ``malloc_trim``), else None."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes  # noqa: PLC0415 - Linux only
    import platform  # noqa: PLC0415

    if platform.libc_ver()[0] != "glibc":
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        mallopt = libc.mallopt
        libc.malloc_trim.argtypes = [ctypes.c_size_t]
    except (OSError, AttributeError):
        return None
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    return libc


@contextmanager
def _mission_heap() -> Iterator[None]:
    """Let malloc reuse the mission's arrays where the worker's environment pinned it not to.

    A Dask worker's nanny starts it with ``MALLOC_TRIM_THRESHOLD_=65536``, which fixes glibc's
    thresholds: every block over 128 KiB is mapped fresh and unmapped when freed, so each
    temporary numpy array of an audit is page-faulted anew (20 times the page faults, 1.5
    times the CPU of a mission: Dask was 1.5x slower than the local pool). During the mission
    the thresholds are those glibc would have reached by itself; after it they are set back
    to the environment's and the free memory is given back to the system (what the setting is
    for). Nothing is changed where the environment pins nothing, or off glibc.
    """
    given = {name: os.environ.get(name) for name in _PINNED}
    libc = _libc() if any(v is not None for v in given.values()) else None
    if libc is None:
        yield
        return
    libc.mallopt(_M_MMAP_THRESHOLD, _MISSION_MMAP_BYTES)
    libc.mallopt(_M_TRIM_THRESHOLD, 2 * _MISSION_MMAP_BYTES)
    try:
        yield
    finally:
        libc.mallopt(_M_MMAP_THRESHOLD, _given_bytes(given["MALLOC_MMAP_THRESHOLD_"], _GLIBC_BYTES))
        libc.mallopt(_M_TRIM_THRESHOLD, _given_bytes(given["MALLOC_TRIM_THRESHOLD_"], _GLIBC_BYTES))
        libc.malloc_trim(0)


def _given_bytes(text: str | None, default: int) -> int:
    """A threshold from the environment as glibc reads it [bytes], or ``default``."""
    try:
        value = int(text) if text is not None else default
    except ValueError:
        return default
    return value if 0 <= value < 1 << 31 else default


def audit_mission(
    mission: Mission,
    profile: Profile,
    budget: int | None = None,
    types: UserTypes | None = None,
    html: bool = True,
) -> MissionOutput:
    """Audit one mission and render its JSON result and HTML report (a batch's unit of work).

    Never raises for a bad recording: its error comes back as the output's one line.

    Args:
        mission: The mission.
        profile: The robot profile.
        budget: Memory budget for reading (None: the default). [bytes]
        types: The message definitions given (``--types``), parsed.
        html: Render the HTML report (most of a short mission's time); False: the output's
            ``html`` is None.
    """
    from safety_audit.pipeline import audit  # noqa: PLC0415 - workers import on first use
    from safety_audit.reports import (  # noqa: PLC0415
        build_report,
        dumps,
        render_html_text,
        report_to_dict,
        run_time,
    )

    started = time.perf_counter()
    if _recording_kind(mission.path) is False:
        # A FIFO or a device would block the worker, or never end: not a recording.
        return _failed(mission, f"{mission.path}: not a recording: not a regular file")
    with _MISSION_LOCK, _mission_heap(), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            run_at = run_time()  # when this mission's audit ran: SOURCE_DATE_EPOCH or the clock
            result = audit(
                mission.path, profile, progress=False, max_memory_bytes=budget, types=types
            )
            data = build_report(result)
            json_text = dumps(report_to_dict(data, run_at=run_at))
            page = (
                render_html_text(data, generated_at=run_at).encode("ascii", "xmlcharrefreplace")
                if html
                else None
            )
        except SafetyAuditError as err:
            return _failed(mission, str(err))
        except OSError as err:
            return _failed(mission, f"{err.filename or mission.path}: {err.strerror or err}")
        except Exception as err:  # one bad mission never ends the batch
            return _failed(mission, f"{mission.path}: {type(err).__name__}: {err}")
        notes = tuple(dict.fromkeys(one_line(str(w.message)) for w in caught))
    verdict = result.verdict
    status, error = "ok", None
    if verdict.nothing_assessed:
        reason = verdict.not_assessed[0] if verdict.not_assessed else "no data"
        status, error = "unassessable", one_line(f"{mission.path}: could not be assessed: {reason}")
    return MissionOutput(
        mission, status, error, notes, json_text, page, time.perf_counter() - started
    )
