"""Fleet-scale audits: many recordings in parallel, each mission's report, and a fleet summary.

``safety-audit batch PATHS... -o DIR`` audits every recording in a local process pool (or on a
Dask cluster with ``--scheduler``) and writes into DIR:

- ``<mission>.json`` and ``<mission>.html``: each mission's result and report, the same bytes a
  single ``safety-audit audit`` writes;
- ``fleet.csv`` (and ``fleet.parquet`` where pyarrow is installed): one row per mission, in path
  order, with its verdict, or the one-line error of a recording that could not be read;
- ``fleet_primitives.csv`` (and ``.parquet``): one row per mission and primitive: fault episodes,
  the skill's running time, episodes per hour, declared and observed occurrence;
- ``fleet_occurrence.csv`` (and ``.parquet``): each primitive over the whole fleet, its episodes
  pooled over all running time and the occurrence level that rate maps to;
- ``index.html``: the fleet page (missions that would have aborted, worst levels, faults per
  primitive per hour, observed occurrence across the fleet, trends by recording start time).

Each recording is one mission however it was named (paths are resolved), and no two missions
share an output name (see :func:`find_missions`). Every file is written atomically through
:mod:`safety_audit.outputs`, never through a planted symlink, never over an input; the workers
die with the batch process, however it ends.

A recording that cannot be read is a row with its error, never the end of the batch. Each
mission runs where its worker is, and only its result comes back: the outputs are written by
the process that runs the batch, so a Dask cluster needs the recordings at the same paths but
no shared output folder. Every summary row is built from the mission's JSON result, so a
resumed batch (``--resume`` skips missions whose JSON matches the recording's SHA-256, the
profile's and the tool's version) gives the same summary as a fresh one.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import importlib
import io
import json
import multiprocessing
import os
import re
import select
import signal
import stat
import sys
import threading
import time
import unicodedata
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from safety_audit.audit import fingerprint, tool_version
from safety_audit.errors import OutputError, SafetyAuditError, one_line
from safety_audit.model.occurrence import level_of_rate
from safety_audit.outputs import check_not_input, write_bytes
from safety_audit.profile import Profile
from safety_audit.readers import RECORDING_SUFFIXES, check_budget, is_recording, max_memory
from safety_audit.reports import csv_cell, render_fleet_html

__all__ = [
    "BatchResult",
    "Mission",
    "MissionOutput",
    "MissionRow",
    "PooledPrimitive",
    "PrimitiveRow",
    "audit_mission",
    "find_missions",
    "run_batch",
]


_RESERVED = frozenset({"index", "fleet", "fleet_primitives", "fleet_occurrence"})
"""Output stems of the summary, which no mission may take."""

_MISSION_LOCK = threading.Lock()
"""One mission at a time per process: matplotlib and ``warnings.catch_warnings`` are not
thread-safe, and a Dask worker may run several tasks in threads."""


# --- the missions ---------------------------------------------------------------------------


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
        html: The HTML report, as ``audit -o`` writes it; None on error.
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


def audit_mission(mission: Mission, profile: Profile, budget: int | None = None) -> MissionOutput:
    """Audit one mission and render its JSON result and HTML report (a batch's unit of work).

    Never raises for a bad recording: its error comes back as the output's one line.

    Args:
        mission: The mission.
        profile: The robot profile.
        budget: Memory budget for reading (None: the default). [bytes]
    """
    from safety_audit.audit import audit  # noqa: PLC0415 - workers import on first use
    from safety_audit.reports import (  # noqa: PLC0415
        build_report,
        dumps,
        render_html_text,
        report_to_dict,
    )

    started = time.perf_counter()
    if _recording_kind(mission.path) is False:
        # A FIFO or a device would block the worker, or never end: not a recording.
        return _failed(mission, f"{mission.path}: not a recording: not a regular file")
    with _MISSION_LOCK, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = audit(mission.path, profile, progress=False, max_memory_bytes=budget)
            data = build_report(result)
            json_text = dumps(report_to_dict(data))
            html = render_html_text(data).encode("ascii", "xmlcharrefreplace")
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
        mission, status, error, notes, json_text, html, time.perf_counter() - started
    )


# --- the summary ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PrimitiveRow:
    """One primitive in one mission (from the mission's ``occurrence`` and ``faults``).

    Attributes:
        mission: Mission name.
        skill: Skill.
        primitive: Primitive.
        faults: Fault records on it (promotions at /timeout included).
        episodes: Fault episodes raised (promotions not counted).
        skill_s: The skill's running time in the mission. [s]
        rate_per_h: Episodes per hour of skill time, or None where the skill never ran. [1/h]
        declared: Declared occurrence level.
        observed: Observed occurrence level, or None.
    """

    mission: str
    skill: str
    primitive: str
    faults: int
    episodes: int
    skill_s: float
    rate_per_h: float | None
    declared: str
    observed: str | None


@dataclass(frozen=True, slots=True)
class MissionRow:
    """One mission of the fleet summary.

    Attributes:
        mission: Output name.
        path: The recording.
        status: ``ok``, ``unassessable`` or ``error``.
        error: One-line error, or None.
        sha256: SHA-256 of the recording, or None where it could not be read.
        format: Recording format, or None.
        start_ns: First message, log time, or None. [ns]
        start_utc: The same as ISO 8601 UTC text, or None.
        duration_s: Recording duration, or None. [s]
        aborted: Whether the supervisor would have aborted, or None (an error, or nothing
            assessed and no abort: "no abort" on no data would read as safety).
        abort_t_s: When, since the recording start, or None. [s]
        abort_reason: The abort's guard and numbers, or None.
        final_mode: The final mode, or None (an error, or nothing assessed and no abort).
        worst_level: Worst skill level (``UNKNOWN`` for missing data, always when nothing was
            assessed: never HIGH), or None on error.
        assessable: Whether everything was assessed, or None.
        not_assessed: Why not: the first reason, and how many more; None where assessable.
        faults: Fault records, or None.
        transitions: Supervisor transitions, or None.
        onboard_disagreements: Intervals where the robot's recorded mode differs from the
            recomputed one; None where it recorded none (or on error).
        profile_sha256: SHA-256 of the profile the mission was audited with, or None.
        json: The JSON result's file name in the batch folder, or None.
        html: The HTML report's file name, or None.
        primitives: Per-primitive rows (not a column of the summary).
    """

    mission: str
    path: str
    status: str
    error: str | None
    sha256: str | None = None
    format: str | None = None
    start_ns: int | None = None
    start_utc: str | None = None
    duration_s: float | None = None
    aborted: bool | None = None
    abort_t_s: float | None = None
    abort_reason: str | None = None
    final_mode: str | None = None
    worst_level: str | None = None
    assessable: bool | None = None
    not_assessed: str | None = None
    faults: int | None = None
    transitions: int | None = None
    onboard_disagreements: int | None = None
    profile_sha256: str | None = None
    json: str | None = None
    html: str | None = None
    primitives: tuple[PrimitiveRow, ...] = field(default=(), repr=False)


_MISSION_COLUMNS = (
    ("mission", "str"),
    ("path", "str"),
    ("status", "str"),
    ("error", "str"),
    ("sha256", "str"),
    ("format", "str"),
    ("start_ns", "int"),
    ("start_utc", "str"),
    ("duration_s", "float"),
    ("aborted", "bool"),
    ("abort_t_s", "float"),
    ("abort_reason", "str"),
    ("final_mode", "str"),
    ("worst_level", "str"),
    ("assessable", "bool"),
    ("not_assessed", "str"),
    ("faults", "int"),
    ("transitions", "int"),
    ("onboard_disagreements", "int"),
    ("profile_sha256", "str"),
    ("json", "str"),
    ("html", "str"),
)
_PRIMITIVE_COLUMNS = (
    ("mission", "str"),
    ("skill", "str"),
    ("primitive", "str"),
    ("faults", "int"),
    ("episodes", "int"),
    ("skill_s", "float"),
    ("rate_per_h", "float"),
    ("declared", "str"),
    ("observed", "str"),
)
_OCCURRENCE_COLUMNS = (
    ("skill", "str"),
    ("primitive", "str"),
    ("missions", "int"),
    ("faults", "int"),
    ("episodes", "int"),
    ("skill_h", "float"),
    ("rate_per_h", "float"),
    ("declared", "str"),
    ("observed", "str"),
    ("worse_than_declared", "bool"),
)


def _utc(t_ns: int) -> str:
    seconds, nanos = divmod(t_ns, 1_000_000_000)
    stamp = datetime.fromtimestamp(seconds, UTC).replace(microsecond=nanos // 1000)
    return stamp.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _row_from_doc(mission: Mission, doc: Mapping[str, Any]) -> MissionRow:
    """The summary row of a mission, from its JSON result alone (so resuming changes nothing)."""
    rec, verdict = doc["recording"], doc["verdict"]
    per_prim: dict[tuple[str, str], int] = {}
    for f in doc["faults"]:
        key = (f["skill"], f["primitive"])
        per_prim[key] = per_prim.get(key, 0) + 1
    primitives = tuple(
        PrimitiveRow(
            mission.name,
            o["skill"],
            o["primitive"],
            per_prim.get((o["skill"], o["primitive"]), 0),
            int(o["episodes"]),
            float(o["skill_s"]),
            None if o["rate_per_h"] is None else float(o["rate_per_h"]),
            o["declared"],
            o["observed"],
        )
        for o in doc["occurrence"]["primitives"]
    )
    onboard = doc["onboard"]
    reasons = list(verdict["not_assessed"])
    why = None
    if reasons:
        why = one_line(reasons[0]) + (f" (and {len(reasons) - 1} more)" if len(reasons) > 1 else "")
    status, error = "ok", None
    aborted: bool | None = bool(verdict["aborted"])
    final_mode: str | None = verdict["final_mode"]
    worst: str | None = verdict["worst_level"]
    if verdict["nothing_assessed"]:
        reason = reasons[0] if reasons else "no data"
        status, error = "unassessable", one_line(f"{mission.path}: could not be assessed: {reason}")
        # Missing data is not safety: no level, and no "no abort" or final mode from a replay
        # on no data (a policy-driven abort, unknown_policy worst, is still shown).
        worst = "UNKNOWN"
        if not aborted:
            aborted, final_mode = None, None
    return MissionRow(
        mission=mission.name,
        path=mission.path,
        status=status,
        error=error,
        sha256=rec["sha256"],
        format=rec["format"],
        start_ns=int(rec["start_ns"]),
        start_utc=_utc(int(rec["start_ns"])),
        duration_s=float(rec["duration_s"]),
        aborted=aborted,
        abort_t_s=verdict["abort_t_s"],
        abort_reason=verdict["abort_reason"],
        final_mode=final_mode,
        worst_level=worst,
        assessable=bool(verdict["assessable"]),
        not_assessed=why,
        faults=len(doc["faults"]),
        transitions=len(doc["transitions"]),
        onboard_disagreements=len(onboard["disagreements"]) if onboard["recorded"] else None,
        profile_sha256=doc["profile"]["sha256"],
        json=f"{mission.name}.json",
        html=f"{mission.name}.html",
        primitives=primitives,
    )


@dataclass(frozen=True, slots=True)
class BatchResult:
    """What a batch did.

    Attributes:
        directory: The output folder.
        rows: One row per mission, in path order.
        resumed: Missions skipped because their outputs were up to date.
        files: The summary files written.
        parquet: Whether the Parquet copies were written (False without pyarrow).
    """

    directory: Path
    rows: tuple[MissionRow, ...]
    resumed: tuple[str, ...]
    files: tuple[Path, ...]
    parquet: bool

    @property
    def failed(self) -> tuple[MissionRow, ...]:
        """Missions that could not be read or assessed."""
        return tuple(r for r in self.rows if r.status != "ok")


# --- running --------------------------------------------------------------------------------


_PRELOAD = [
    "safety_audit.audit",
    "safety_audit.reports._html",
    "safety_audit.reports._figures",
    "safety_audit.reports._json",
]
"""What the fork server imports once, so that every worker forked from it starts warm."""


_BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""The thread pools of numpy's linear algebra: one thread each in a worker (see _workers_env)."""


@contextmanager
def _workers_env() -> Iterator[None]:
    """Start workers with one BLAS thread each, unless the user has set how many.

    The workers are the parallelism: with numpy's default of a thread per core in every worker,
    two workers on two cores oversubscribe them. Measured on 20 missions: 2 workers went from
    1.77x to 1.80-1.87x faster than 1. The fork server (or a spawned worker) takes the
    environment it starts with, so it is set only while the pool starts its processes.
    """
    saved = {name: os.environ.get(name) for name in _BLAS_THREADS}
    for name, value in saved.items():
        if value is None:
            os.environ[name] = "1"
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)


def _context() -> multiprocessing.context.BaseContext:
    # forkserver where there is one: no fork of a parent with threads, faster than spawn.
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(_PRELOAD)
    return context


_PR_SET_PDEATHSIG = 1
"""Linux ``prctl`` option: the signal a process gets when its parent dies."""

_POLL_S = 0.5
"""How often a worker without a pidfd checks that the batch still runs. [s]"""


def _die_with_parent() -> None:
    """Ask Linux to send SIGKILL to this process when its parent dies (no-op elsewhere).

    SIGKILL, not SIGTERM: a main module that turns SIGTERM into an exception (imported again
    in every worker) would have the pool's worker loop catch it and wait for more work. A
    worker has nothing to clean up: the batch process writes every output.
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes  # noqa: PLC0415 - Linux only

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass  # the lifeline thread still watches


def _lifeline(batch_pid: int) -> None:
    """End this worker as soon as the batch process ``batch_pid`` is gone (runs in a thread)."""
    pidfd_open = getattr(os, "pidfd_open", None)
    fd = None
    if pidfd_open is not None:
        try:
            fd = pidfd_open(batch_pid)
        except ProcessLookupError:
            os._exit(1)  # already gone
        except OSError:
            fd = None  # no pidfd in this kernel: poll below
    if fd is not None:
        select.select([fd], [], [])  # readable once the process has exited
        os._exit(1)
    if os.name == "nt":  # spawn: the batch is the parent, its sentinel a process handle
        parent_process = multiprocessing.parent_process()
        if parent_process is not None:
            parent_process.join()
            os._exit(1)
        return  # os.kill(pid, 0) would terminate the batch there
    parent = os.getppid()
    while True:
        time.sleep(_POLL_S)
        try:
            os.kill(batch_pid, 0)
        except ProcessLookupError:
            os._exit(1)
        except OSError:
            pass  # alive, another user's: cannot be ours, but keep going
        if os.getppid() != parent:
            os._exit(1)


def _worker_start(batch_pid: int) -> None:
    """Each worker's initializer: the worker dies with the batch, however the batch ends.

    A killed batch (SIGKILL, or SIGTERM without a handler) runs no cleanup, and its idle
    workers would wait for work forever: every worker holds the write end of the pool's call
    queue, and the fork server and the resource tracker wait for every worker's copy of their
    pipes. So each worker ends itself: Linux sends it SIGKILL when its parent (the fork server,
    or the batch under ``spawn``) dies, and a thread waits on the batch process itself (a pidfd,
    or a poll every 0.5 s where there is none) and exits the worker when it ends. Once the
    workers are gone, the fork server and the resource tracker see their pipes close and exit.
    """
    _die_with_parent()
    thread = threading.Thread(
        target=_lifeline, args=(batch_pid,), name="safety-audit-lifeline", daemon=True
    )
    thread.start()


def _stop(pool: ProcessPoolExecutor) -> None:
    """End a pool now: cancel what is queued and terminate its workers (an interrupted batch)."""
    processes = dict(getattr(pool, "_processes", None) or {})  # no public list of them
    for process in processes.values():
        with contextlib.suppress(OSError, ValueError, AttributeError):  # already gone
            process.kill()  # SIGTERM can be caught (see _die_with_parent)
    pool.shutdown(wait=False, cancel_futures=True)


def _run_local(
    missions: Sequence[Mission],
    profile: Profile,
    jobs: int,
    done: Callable[[MissionOutput], None],
    budget: int | None = None,
) -> None:
    """Run missions in a local process pool, at most ``2 * jobs`` submitted at a time.

    A worker that dies (killed, out of memory) breaks the pool: the missions it had in hand
    are reported as errors and the rest go on in a new pool. Workers die with the batch (see
    :func:`_worker_start`); an exception here (an output that cannot be written, Ctrl-C)
    terminates them before it propagates.
    """
    pending = deque(missions)
    while pending:
        with _workers_env():
            pool = ProcessPoolExecutor(
                max_workers=jobs,
                mp_context=_context(),
                initializer=_worker_start,
                initargs=(os.getpid(),),
            )
            try:
                broken, answered = _drain(pool, pending, profile, jobs, done, budget)
            except BaseException:
                _stop(pool)
                raise
            pool.shutdown(wait=True)
        if broken and not answered and pending:  # a pool that cannot even start
            mission = pending.popleft()
            done(_failed(mission, f"{mission.path}: no worker process could be started"))


def _drain(
    pool: ProcessPoolExecutor,
    pending: deque[Mission],
    profile: Profile,
    jobs: int,
    done: Callable[[MissionOutput], None],
    budget: int | None = None,
) -> tuple[bool, int]:
    """Run pending missions on ``pool`` until they are done or it breaks: (broken, answered)."""
    running: dict[Future[MissionOutput], Mission] = {}
    broken = False
    answered = 0
    while (pending and not broken) or running:
        while pending and not broken and len(running) < 2 * jobs:
            try:
                future = pool.submit(audit_mission, pending[0], profile, budget)
            except BrokenProcessPool:
                broken = True  # it goes to the next pool
                break
            running[future] = pending.popleft()
        if not running:
            break
        finished, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in sorted(finished, key=lambda f: running[f].path):
            mission = running.pop(future)
            answered += 1
            try:
                done(future.result())
            except BrokenProcessPool:
                broken = True
                done(_failed(mission, f"{mission.path}: the worker process died"))
    return broken, answered


def _run_dask(
    missions: Sequence[Mission],
    profile: Profile,
    address: str,
    done: Callable[[MissionOutput], None],
    budget: int | None = None,
) -> None:
    """Run missions on a Dask distributed cluster (the client connects to ``address``)."""
    try:
        distributed = importlib.import_module("distributed")
    except ImportError as err:
        msg = "--scheduler needs dask.distributed: pip install 'safety-audit[dask]'"
        raise SafetyAuditError(msg) from err
    try:
        client = distributed.Client(address, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        msg = f"cannot connect to the Dask scheduler at {address}: {one_line(str(err))}"
        raise SafetyAuditError(msg) from None
    # Workers run in directories of their own, maybe on other machines: every mission's path
    # is already resolved and absolute (see find_missions), so it names the same file there.
    with client:
        futures = {
            client.submit(audit_mission, m, profile, budget, pure=False): m for m in missions
        }
        for future in distributed.as_completed(list(futures), loop=client.loop):
            mission = futures[future]
            try:
                done(future.result())
            except Exception as err:  # a lost worker fails its mission only
                done(_failed(mission, f"{mission.path}: Dask task failed: {err!r}"))
            future.release()


def _regular(path: Path) -> bool:
    """Whether ``path`` is a regular file itself (not a symlink to one, not a FIFO)."""
    try:
        return stat.S_ISREG(path.lstat().st_mode)
    except OSError:
        return False


def _read_own(path: Path) -> bytes:
    """The bytes of an output the batch wrote, never read through a symlink planted there."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(fd, "rb") as fh:
        return fh.read()


def _up_to_date(mission: Mission, out: Path, profile: Profile) -> Mapping[str, Any] | None:
    """The mission's existing JSON result, if it and the report match recording and profile.

    The JSON must name this mission's own resolved path: an output with the mission's name
    written for another recording (one that had the name in an earlier batch, or another copy
    of the same bytes) is never taken for it.
    """
    json_path, html_path = out / f"{mission.name}.json", out / f"{mission.name}.html"
    if not (_regular(json_path) and _regular(html_path)):
        return None
    if not _recording_kind(mission.path):  # a FIFO would block the fingerprint
        return None
    try:
        doc = json.loads(_read_own(json_path).decode("utf-8"))
        if doc["recording"]["path"] != mission.path:
            return None
        sha, _ = fingerprint(mission.path)
        if (
            doc["recording"]["sha256"] == sha
            and doc["profile"]["sha256"] == profile.sha256
            and doc["tool_version"] == tool_version()
        ):
            return doc  # type: ignore[no-any-return]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None


def _summary_names() -> tuple[str, ...]:
    tables = ("fleet", "fleet_primitives", "fleet_occurrence")
    return (*(f"{t}.csv" for t in tables), *(f"{t}.parquet" for t in tables), "index.html")


def _refuse_inputs(out: Path, found: Mapping[str, str], missions: Sequence[Mission]) -> None:
    """Refuse a batch whose outputs would replace one of its recordings (or write into a bag).

    Raises:
        OutputError: With ``usage`` set: the output that names an input, and the input.
    """
    check_not_input([("-o", out)], [Path(real) for real in found])  # the folder itself
    # Each output against every input, in one pass (check_not_input compares every pair).
    inputs = {**{real: real for real in found}, **{entry: real for real, entry in found.items()}}
    folder = _real(os.fspath(out))
    names = [*_summary_names(), *(f"{m.name}{ext}" for m in missions for ext in (".json", ".html"))]
    for name in names:
        target = os.path.join(folder, name)
        if target in inputs:
            msg = f"-o {out}: its {name} would overwrite the input {inputs[target]}"
            raise OutputError(msg, usage=True)


def run_batch(
    paths: Iterable[Path | str],
    out_dir: Path | str,
    profile: Profile,
    *,
    jobs: int | None = None,
    resume: bool = False,
    scheduler: str | None = None,
    progress: Callable[[str], None] | None = None,
    max_memory_bytes: int | None = None,
) -> BatchResult:
    """Audit many recordings in parallel and write each mission's outputs and the summary.

    The local pool starts its workers with ``forkserver`` (``spawn`` where there is none),
    which imports the caller's main module again: a script that calls this must do so under
    ``if __name__ == "__main__":``, as with any process pool (the workers of a script that
    does not die, and every mission is reported as an error).

    Args:
        paths: Recordings and directories to search (see :func:`find_missions`).
        out_dir: Output folder; created when missing.
        profile: The robot profile for every mission.
        jobs: Local worker processes; the CPUs available when None. Ignored with
            ``scheduler``.
        resume: Skip missions whose JSON result and HTML report exist and whose JSON names
            the same recording SHA-256, profile SHA-256 and tool version.
        scheduler: Address of a Dask distributed scheduler to run on instead.
        progress: Called with one line per mission as it finishes (for stderr).
        max_memory_bytes: Each worker's memory budget for reading (``--max-memory``); None:
            the budget in force here, 1 GiB by default. [bytes]

    Raises:
        SafetyAuditError: The Dask scheduler cannot be reached.
        OSError: The output folder cannot be written.
    """
    budget = max_memory() if max_memory_bytes is None else check_budget(max_memory_bytes)
    out = Path(out_dir)
    found = _found(paths)
    missions = _missions(found)
    _refuse_inputs(out, found, missions)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f"{out}: could not create the output folder: {err.strerror or err}"
        raise OutputError(msg) from err
    rows: dict[str, MissionRow] = {}
    resumed: list[str] = []
    todo: list[Mission] = []
    for mission in missions:
        doc = _up_to_date(mission, out, profile) if resume else None
        if doc is None:
            todo.append(mission)
            continue
        resumed.append(mission.name)
        rows[mission.name] = _row_from_doc(mission, doc)
    total = len(missions)
    counter = [len(resumed)]
    if progress is not None and resumed:
        progress(f"[{len(resumed)}/{total}] up to date, skipped: {len(resumed)} mission(s)")

    def done(output: MissionOutput) -> None:
        mission = output.mission
        if output.json_text is not None and output.html is not None:
            write_bytes(out / f"{mission.name}.html", output.html)
            # A file name that is not UTF-8 (a lone surrogate in the path) is escaped as JSON
            # escapes it, not the end of the batch.
            data = output.json_text.encode("utf-8", "backslashreplace")
            write_bytes(out / f"{mission.name}.json", data)
            rows[mission.name] = _row_from_doc(mission, json.loads(output.json_text))
        else:
            rows[mission.name] = MissionRow(mission.name, mission.path, "error", output.error)
        counter[0] += 1
        if progress is not None:
            if output.status == "error":
                what = f"error: {output.error}"
            else:
                v = rows[mission.name]
                if v.aborted:
                    what = f"ABORT at {v.abort_t_s:.1f} s"
                else:
                    # "no abort" on no data would read as safety.
                    what = "no abort" if output.status == "ok" else "cannot tell"
                what += f", worst {v.worst_level}"
                what += "" if output.status == "ok" else f" ({output.status})"
            progress(f"[{counter[0]}/{total}] {mission.name}: {what} ({output.seconds:.1f} s)")
            for note in output.warnings:
                progress(f"  warning: {note}")

    # Largest first, so that no worker starts a long mission while the others run dry at the
    # end (longest-processing-time scheduling; size on disk stands for the work). The outputs
    # do not depend on the order.
    todo.sort(key=lambda m: (-_size(m.path), m.path))
    if todo:
        if scheduler is not None:
            _run_dask(todo, profile, scheduler, done, budget)
        else:
            _run_local(todo, profile, max(1, min(jobs or _cpus(), len(todo))), done, budget)
    ordered = tuple(rows[m.name] for m in missions)
    files, parquet = _write_summary(ordered, out, profile)
    return BatchResult(out, ordered, tuple(resumed), files, parquet)


def _size(path: str) -> int:
    p = Path(path)
    try:
        return (
            sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
            if p.is_dir()
            else (p.stat().st_size)
        )
    except OSError:
        return 0


def _cpus() -> int:
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity is not None else os.cpu_count() or 1


# --- the summary files ----------------------------------------------------------------------


Cell = str | int | float | bool | None


@dataclass(frozen=True, slots=True)
class _Table:
    name: str
    columns: tuple[tuple[str, str], ...]
    rows: tuple[tuple[Cell, ...], ...]


@dataclass(frozen=True, slots=True)
class PooledPrimitive:
    """One primitive over the fleet (a row of ``fleet_occurrence.csv``).

    Attributes:
        skill: Skill.
        primitive: Primitive.
        missions: Missions in which the skill ran.
        faults: Fault records on the primitive, over all missions.
        episodes: Fault episodes raised, over all missions.
        skill_h: The skill's running time over all missions. [h]
        rate_per_h: Episodes per hour of skill time, or None where the skill never ran. [1/h]
        declared: Declared occurrence level.
        observed: Occurrence level the pooled rate maps to, or None.
        worse_than_declared: Whether the observed level is worse than the declared one.
    """

    skill: str
    primitive: str
    missions: int
    faults: int
    episodes: int
    skill_h: float
    rate_per_h: float | None
    declared: str
    observed: str | None
    worse_than_declared: bool


def _pooled(rows: Sequence[MissionRow], profile: Profile) -> list[PooledPrimitive]:
    from safety_audit.domains import Occurrence  # noqa: PLC0415

    groups: dict[tuple[str, str], list[PrimitiveRow]] = {}
    for row in rows:
        for p in row.primitives:
            groups.setdefault((p.skill, p.primitive), []).append(p)
    out: list[PooledPrimitive] = []
    for (skill, prim), items in sorted(groups.items()):
        hours = sum(p.skill_s for p in items) / 3600.0
        episodes = sum(p.episodes for p in items)
        rate = episodes / hours if hours > 0 else None
        observed = (
            None if rate is None else level_of_rate(rate, profile.model.occurrence_rates_per_h)
        )
        declared = items[0].declared
        out.append(
            PooledPrimitive(
                skill,
                prim,
                sum(1 for p in items if p.skill_s > 0),
                sum(p.faults for p in items),
                episodes,
                round(hours, 6),
                None if rate is None else round(rate, 3),
                declared,
                None if observed is None else observed.name,
                observed is not None and observed > Occurrence[declared],
            )
        )
    return out


def _tables(rows: Sequence[MissionRow], pooled: Sequence[PooledPrimitive]) -> list[_Table]:
    missions = _Table(
        "fleet",
        _MISSION_COLUMNS,
        tuple(tuple(getattr(r, c) for c, _ in _MISSION_COLUMNS) for r in rows),
    )
    prims = _Table(
        "fleet_primitives",
        _PRIMITIVE_COLUMNS,
        tuple(
            tuple(getattr(p, c) for c, _ in _PRIMITIVE_COLUMNS) for r in rows for p in r.primitives
        ),
    )
    occurrence = _Table(
        "fleet_occurrence",
        _OCCURRENCE_COLUMNS,
        tuple(tuple(getattr(p, c) for c, _ in _OCCURRENCE_COLUMNS) for p in pooled),
    )
    return [missions, prims, occurrence]


def _utf8(value: Cell) -> Cell:
    """Text that UTF-8 can hold: a lone surrogate (a non-UTF-8 file name) backslash-escaped."""
    if isinstance(value, str):
        return value.encode("utf-8", "backslashreplace").decode("utf-8")
    return value


def _write_tables(tables: Sequence[_Table], out: Path) -> tuple[list[Path], bool]:
    files: list[Path] = []
    for table in tables:
        path = out / f"{table.name}.csv"
        text = io.StringIO(newline="")
        writer = csv.writer(text, lineterminator="\n")
        writer.writerow([c for c, _ in table.columns])
        writer.writerows([csv_cell(v) for v in row] for row in table.rows)
        write_bytes(path, text.getvalue().encode("utf-8", "backslashreplace"))
        files.append(path)
    try:
        pa = importlib.import_module("pyarrow")
        pq = importlib.import_module("pyarrow.parquet")
    except ImportError:
        return files, False
    types = {"float": pa.float64(), "int": pa.int64(), "str": pa.string(), "bool": pa.bool_()}
    for table in tables:
        schema = pa.schema([pa.field(c, types[k]) for c, k in table.columns])
        arrays = [
            pa.array([_utf8(row[i]) for row in table.rows], type=types[k])
            for i, (_, k) in enumerate(table.columns)
        ]
        path = out / f"{table.name}.parquet"
        sink = pa.BufferOutputStream()
        pq.write_table(pa.Table.from_arrays(arrays, schema=schema), sink)
        write_bytes(path, sink.getvalue().to_pybytes())
        files.append(path)
    return files, True


def _write_summary(
    rows: Sequence[MissionRow], out: Path, profile: Profile
) -> tuple[tuple[Path, ...], bool]:
    pooled = _pooled(rows, profile)
    files, parquet = _write_tables(_tables(rows, pooled), out)
    index = out / "index.html"
    render_fleet_html(rows, pooled, profile, index)
    return (*files, index), parquet
