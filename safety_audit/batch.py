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

A recording that cannot be read is a row with its error, never the end of the batch. Each
mission runs where its worker is, and only its result comes back: the outputs are written by
the process that runs the batch, so a Dask cluster needs the recordings at the same paths but
no shared output folder. Every summary row is built from the mission's JSON result, so a
resumed batch (``--resume`` skips missions whose JSON matches the recording's SHA-256, the
profile's and the tool's version) gives the same summary as a fresh one.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import importlib
import json
import multiprocessing
import os
import threading
import time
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
from urllib.parse import quote

from safety_audit.audit import fingerprint, tool_version
from safety_audit.errors import SafetyAuditError, one_line
from safety_audit.model.occurrence import level_of_rate
from safety_audit.profile import Profile
from safety_audit.readers._decode import check_budget, max_memory
from safety_audit.reports._export import csv_cell

__all__ = [
    "FLEET_TEMPLATE",
    "BatchResult",
    "Mission",
    "MissionOutput",
    "MissionRow",
    "PrimitiveRow",
    "audit_mission",
    "discover",
    "run_batch",
]

FLEET_TEMPLATE = "fleet.html.j2"
"""The fleet page's template, in ``safety_audit/reports/templates``."""

RECORDING_SUFFIXES = (".mcap", ".bag")
"""Files a searched directory contributes (ROS 2 bag directories are found by their layout)."""

_RESERVED = frozenset({"index", "fleet", "fleet_primitives", "fleet_occurrence"})
"""Output stems of the summary, which no mission may take."""

_LEVELS = ("HIGH", "MEDIUM", "WEAK", "SERIOUS", "FATAL", "UNKNOWN")
_MISSION_LOCK = threading.Lock()
"""One mission at a time per process: matplotlib and ``warnings.catch_warnings`` are not
thread-safe, and a Dask worker may run several tasks in threads."""


# --- the missions ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Mission:
    """One recording of a batch.

    Attributes:
        path: The recording, as given or as found under a given directory.
        name: Stem of its outputs in the batch's folder (``<name>.json``, ``<name>.html``).
    """

    path: str
    name: str


def _is_bag_dir(folder: Path) -> bool:
    return (folder / "metadata.yaml").is_file() or any(folder.glob("*.db3"))


def _search(folder: Path) -> list[Path]:
    found: list[Path] = []
    try:
        entries = sorted(folder.iterdir(), key=lambda p: p.name)
    except OSError:
        return found
    for entry in entries:
        if entry.is_dir():
            found.extend([entry] if _is_bag_dir(entry) else _search(entry))
        elif entry.suffix in RECORDING_SUFFIXES:
            found.append(entry)
    return found


def _stem(path: str) -> str:
    p = Path(path)
    name = p.name if p.name else "recording"
    return name[: -len(p.suffix)] if p.suffix in RECORDING_SUFFIXES else name


def discover(paths: Iterable[Path | str]) -> list[Mission]:
    """Return the missions of a batch, in path order, each with a unique output name.

    A file is a mission, whatever it holds (one that is not a recording fails as a mission). A
    directory with ``metadata.yaml`` or rosbag2 ``.db3`` storage is a ROS 2 bag; any other
    directory is searched, depth first in name order, for ``*.mcap`` and ``*.bag`` files and bag
    directories. A path that does not exist is a mission too, which fails with its error. Two
    missions with the same stem both get the first 8 hex digits of their path's SHA-256.

    Args:
        paths: Files and directories.
    """
    found: list[str] = []
    for given in paths:
        p = Path(given)
        if p.is_dir() and not _is_bag_dir(p):
            found.extend(str(f) for f in _search(p))
        else:
            found.append(str(p))  # as Path spells it, as a single audit records it
    unique = sorted(dict.fromkeys(found))
    stems: dict[str, int] = {}
    for path in unique:
        stems[_stem(path)] = stems.get(_stem(path), 0) + 1
    missions: list[Mission] = []
    for path in unique:
        stem = _stem(path)
        if stems[stem] > 1 or stem in _RESERVED or stem.startswith("."):
            stem = f"{stem}-{hashlib.sha256(path.encode()).hexdigest()[:8]}"
        missions.append(Mission(path, stem))
    return missions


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
    from safety_audit.reports import build_report  # noqa: PLC0415
    from safety_audit.reports._html import render_html_text  # noqa: PLC0415
    from safety_audit.reports._json import dumps, report_to_dict  # noqa: PLC0415

    started = time.perf_counter()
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
        aborted: Whether the supervisor would have aborted, or None.
        abort_t_s: When, since the recording start, or None. [s]
        abort_reason: The abort's guard and numbers, or None.
        final_mode: The final mode, or None.
        worst_level: Worst skill level (``UNKNOWN`` for missing data), or None.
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
    if verdict["nothing_assessed"]:
        reason = reasons[0] if reasons else "no data"
        status, error = "unassessable", one_line(f"{mission.path}: could not be assessed: {reason}")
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
        aborted=bool(verdict["aborted"]),
        abort_t_s=verdict["abort_t_s"],
        abort_reason=verdict["abort_reason"],
        final_mode=verdict["final_mode"],
        worst_level=verdict["worst_level"],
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


def _run_local(
    missions: Sequence[Mission],
    profile: Profile,
    jobs: int,
    done: Callable[[MissionOutput], None],
    budget: int | None = None,
) -> None:
    """Run missions in a local process pool, at most ``2 * jobs`` submitted at a time.

    A worker that dies (killed, out of memory) breaks the pool: the missions it had in hand
    are reported as errors and the rest go on in a new pool.
    """
    pending = deque(missions)
    while pending:
        with _workers_env(), ProcessPoolExecutor(max_workers=jobs, mp_context=_context()) as pool:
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
        if broken and not answered and pending:  # a pool that cannot even start
            mission = pending.popleft()
            done(_failed(mission, f"{mission.path}: no worker process could be started"))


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
    # Workers run in directories of their own, maybe on other machines: a relative path is
    # made absolute here, so it names the same file there (and is recorded so).
    missions = [dataclasses.replace(m, path=os.path.abspath(m.path)) for m in missions]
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


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def _up_to_date(mission: Mission, out: Path, profile: Profile) -> Mapping[str, Any] | None:
    """The mission's existing JSON result, if it and the report match recording and profile."""
    json_path, html_path = out / f"{mission.name}.json", out / f"{mission.name}.html"
    if not (json_path.is_file() and html_path.is_file()):
        return None
    try:
        doc = json.loads(json_path.read_text(encoding="utf-8"))
        sha, _ = fingerprint(mission.path)
        if (
            doc["recording"]["sha256"] == sha
            and doc["profile"]["sha256"] == profile.sha256
            and doc["tool_version"] == tool_version()
            and doc["recording"]["path"] == mission.path
        ):
            return doc  # type: ignore[no-any-return]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None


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
        paths: Recordings and directories to search (see :func:`discover`).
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
    out.mkdir(parents=True, exist_ok=True)
    missions = discover(paths)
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
            _write_atomic(out / f"{mission.name}.html", output.html)
            _write_atomic(out / f"{mission.name}.json", output.json_text.encode("utf-8"))
            rows[mission.name] = _row_from_doc(mission, json.loads(output.json_text))
        else:
            rows[mission.name] = MissionRow(mission.name, mission.path, "error", output.error)
        counter[0] += 1
        if progress is not None:
            if output.status == "error":
                what = f"error: {output.error}"
            else:
                v = rows[mission.name]
                what = f"ABORT at {v.abort_t_s:.1f} s" if v.aborted else "no abort"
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
class _Pooled:
    """One primitive over the fleet."""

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


def _pooled(rows: Sequence[MissionRow], profile: Profile) -> list[_Pooled]:
    from safety_audit.domains import Occurrence  # noqa: PLC0415

    groups: dict[tuple[str, str], list[PrimitiveRow]] = {}
    for row in rows:
        for p in row.primitives:
            groups.setdefault((p.skill, p.primitive), []).append(p)
    out: list[_Pooled] = []
    for (skill, prim), items in sorted(groups.items()):
        hours = sum(p.skill_s for p in items) / 3600.0
        episodes = sum(p.episodes for p in items)
        rate = episodes / hours if hours > 0 else None
        observed = (
            None if rate is None else level_of_rate(rate, profile.model.occurrence_rates_per_h)
        )
        declared = items[0].declared
        out.append(
            _Pooled(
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


def _tables(rows: Sequence[MissionRow], pooled: Sequence[_Pooled]) -> list[_Table]:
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


def _write_tables(tables: Sequence[_Table], out: Path) -> tuple[list[Path], bool]:
    files: list[Path] = []
    for table in tables:
        path = out / f"{table.name}.csv"
        with path.open("w", encoding="utf-8", newline="") as fh:
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow([c for c, _ in table.columns])
            writer.writerows([csv_cell(v) for v in row] for row in table.rows)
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
            pa.array([row[i] for row in table.rows], type=types[k])
            for i, (_, k) in enumerate(table.columns)
        ]
        path = out / f"{table.name}.parquet"
        pq.write_table(pa.Table.from_arrays(arrays, schema=schema), str(path))
        files.append(path)
    return files, True


def _write_summary(
    rows: Sequence[MissionRow], out: Path, profile: Profile
) -> tuple[tuple[Path, ...], bool]:
    pooled = _pooled(rows, profile)
    files, parquet = _write_tables(_tables(rows, pooled), out)
    index = out / "index.html"
    _render_fleet(rows, pooled, profile, index)
    return (*files, index), parquet


# --- the fleet page -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Point:
    """A mission on the trend chart: position in the plot's units, and what it shows."""

    x: float
    y: float
    aborted: bool
    title: str


def _trend(rows: Sequence[MissionRow]) -> tuple[list[MissionRow], list[_Point], float]:
    """Missions by start time, and their episodes per hour on a 0-1000 x 0-200 plot."""
    timed = sorted(
        (r for r in rows if r.start_ns is not None and r.duration_s),
        key=lambda r: (r.start_ns or 0, r.mission),
    )
    rates = [
        sum(p.episodes for p in r.primitives) / ((r.duration_s or 1.0) / 3600.0) for r in timed
    ]
    top = max(rates, default=0.0) or 1.0
    if not timed:
        return timed, [], top
    first, last = timed[0].start_ns or 0, timed[-1].start_ns or 0
    points: list[_Point] = []
    for i, (r, rate) in enumerate(zip(timed, rates, strict=True)):
        if last > first:
            x = 1000.0 * ((r.start_ns or 0) - first) / (last - first)
        else:
            x = 1000.0 * (i + 0.5) / len(timed)
        points.append(
            _Point(
                round(x, 2),
                round(200.0 - 200.0 * rate / top, 2),
                bool(r.aborted),
                f"{r.mission} ({r.start_utc}): {rate:.1f} episodes/h"
                + (", ABORT" if r.aborted else ""),
            )
        )
    return timed, points, top


def _render_fleet(
    rows: Sequence[MissionRow], pooled: Sequence[_Pooled], profile: Profile, path: Path
) -> None:
    from importlib import resources  # noqa: PLC0415

    from safety_audit.reports._templates import environment  # noqa: PLC0415

    env = environment()
    env.filters["href"] = lambda name: quote(str(name))
    css = (resources.files("safety_audit.reports") / "static" / "report.css").read_text("utf-8")
    levels = dict.fromkeys(_LEVELS, 0)
    for r in rows:
        if r.worst_level is not None:
            levels[r.worst_level] = levels.get(r.worst_level, 0) + 1
    timed, points, top = _trend(rows)
    text = env.get_template(FLEET_TEMPLATE).render(
        rows=rows,
        aborted=[r for r in rows if r.aborted],
        failed=[r for r in rows if r.status != "ok"],
        partial=[r for r in rows if r.status == "ok" and not r.assessable],
        levels=levels,
        pooled=pooled,
        per_mission=[p for r in rows for p in r.primitives if p.episodes or p.faults],
        timed=timed,
        points=points,
        polyline=" ".join(f"{p.x},{p.y}" for p in points),
        top_rate=top,
        profile=profile,
        tool_version=tool_version(),
        css=css,
    )
    _write_atomic(path, text.encode("ascii", "xmlcharrefreplace"))
