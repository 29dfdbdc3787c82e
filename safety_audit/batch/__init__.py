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

The rooms: :mod:`._missions` finds the missions, names them and audits one (the workers' unit
of work); :mod:`._pool` starts and stops the local pool's workers; :mod:`._summary` builds the
rows, the pooled primitives and the summary files. This face runs the batch: the pool and Dask
drivers, resume and :func:`run_batch`, which look up ``audit_mission`` and ``_run_local`` here
when they run.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import stat
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safety_audit.batch._cluster import CONNECT_TIMEOUT_S, connect, probe
from safety_audit.batch._missions import (
    Mission,
    MissionOutput,
    _failed,
    _found,
    _missions,
    _real,
    _recording_kind,
    audit_mission,
    find_missions,
)
from safety_audit.batch._missions import _fold as _fold  # tests: the key two names clash under
from safety_audit.batch._pool import _PRELOAD as _PRELOAD  # one list: changed in place
from safety_audit.batch._pool import _context, _stop, _worker_start, _workers_env
from safety_audit.batch._summary import (
    MissionRow,
    PooledPrimitive,
    PrimitiveRow,
    _row_from_doc,
    _write_summary,
)
from safety_audit.errors import OutputError, SafetyAuditError
from safety_audit.outputs import check_not_input, write_bytes
from safety_audit.pipeline import fingerprint, tool_version
from safety_audit.profile import Profile
from safety_audit.readers import TypesArg, UserTypes, check_budget, max_memory, resolve_types
from safety_audit.reports import CiSuite, ci_error_suite, ci_suite, run_time

__all__ = [
    "CONNECT_TIMEOUT_S",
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


@dataclass(frozen=True, slots=True)
class BatchResult:
    """What a batch did.

    Attributes:
        directory: The output folder.
        rows: One row per mission, in path order.
        resumed: Missions skipped because their outputs were up to date.
        files: The summary files written.
        parquet: Whether the Parquet copies were written (False without pyarrow).
        suites: Each mission's CI test suite, in path order (``--junit``, ``--summary-md``),
            read from its JSON result as the rows are.
    """

    directory: Path
    rows: tuple[MissionRow, ...]
    resumed: tuple[str, ...]
    files: tuple[Path, ...]
    parquet: bool
    suites: tuple[CiSuite, ...] = ()

    @property
    def failed(self) -> tuple[MissionRow, ...]:
        """Missions that could not be read or assessed."""
        return tuple(r for r in self.rows if r.status != "ok")


# --- running --------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Work:
    """What every mission of a batch is audited with (sent to each worker with the mission).

    Attributes:
        profile: The robot profile (its ``types:`` already read into ``types``).
        budget: Memory budget for reading. [bytes]
        types: The message definitions given, parsed (None: none).
        html: Render each mission's HTML report.
    """

    profile: Profile
    budget: int | None
    types: UserTypes | None
    html: bool = True

    @property
    def args(
        self,
    ) -> (
        tuple[Profile, int | None]
        | tuple[Profile, int | None, UserTypes]
        | tuple[Profile, int | None, UserTypes | None, bool]
    ):
        """`audit_mission`'s arguments after the mission.

        The definitions only when given, ``html`` only when False.
        """
        if not self.html:
            return (self.profile, self.budget, self.types, False)
        if self.types is None:
            return (self.profile, self.budget)
        return (self.profile, self.budget, self.types)


def _run_local(
    missions: Sequence[Mission],
    work: _Work,
    jobs: int,
    done: Callable[[MissionOutput], None],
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
                broken, answered = _drain(pool, pending, work, jobs, done)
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
    work: _Work,
    jobs: int,
    done: Callable[[MissionOutput], None],
) -> tuple[bool, int]:
    """Run pending missions on ``pool`` until they are done or it breaks: (broken, answered)."""
    running: dict[Future[MissionOutput], Mission] = {}
    broken = False
    answered = 0
    while (pending and not broken) or running:
        while pending and not broken and len(running) < 2 * jobs:
            try:
                future = pool.submit(audit_mission, pending[0], *work.args)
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
    work: _Work,
    address: str,
    done: Callable[[MissionOutput], None],
) -> None:
    """Run missions on a Dask distributed cluster (the client connects to ``address``)."""
    probe(address)  # again: run_batch probed before reading, which takes time
    try:
        distributed = importlib.import_module("distributed")
    except ImportError as err:
        msg = "--scheduler needs dask.distributed: pip install 'safety-audit[dask]'"
        raise SafetyAuditError(msg) from err
    client = connect(distributed, address)
    # Workers run in directories of their own, maybe on other machines: every mission's path
    # is already resolved and absolute (see find_missions), so it names the same file there.
    with client:
        futures = {client.submit(audit_mission, m, *work.args, pure=False): m for m in missions}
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


def _up_to_date(
    mission: Mission, out: Path, profile: Profile, html: bool = True
) -> Mapping[str, Any] | None:
    """The mission's existing JSON result, if it and the report match recording and profile.

    The JSON must name this mission's own resolved path: an output with the mission's name
    written for another recording (one that had the name in an earlier batch, or another copy
    of the same bytes) is never taken for it. With ``html`` the HTML report must be there too
    (a batch without HTML wrote none).
    """
    json_path, html_path = out / f"{mission.name}.json", out / f"{mission.name}.html"
    if not (_regular(json_path) and (_regular(html_path) or not html)):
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
    types: TypesArg = None,
    on_result: Callable[[Mapping[str, Any]], None] | None = None,
    html: bool = True,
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
        types: Message definitions for the types recordings carry none of (``--types``),
            with the profile's ``types:``: read here once and sent to the workers parsed (a
            Dask worker need not see the files). With them, ``resume`` audits every mission
            again: a result does not record the definitions it was decoded with.
        on_result: Called here, in the driver, with each mission's JSON result as it is
            written (and each resumed mission's): ``--db`` records them, one writer for the
            whole batch, however many workers ran the audits.
        html: Write each mission's HTML report (``<mission>.html``). False (an injection
            campaign's copies): none is written, and neither the fleet page, the rows nor
            the CI suites link to one; ``resume`` then needs only the JSON result.

    Raises:
        ConfigError: The Dask scheduler cannot be reached within `CONNECT_TIMEOUT_S`, or
            ``SOURCE_DATE_EPOCH`` is malformed.
        SafetyAuditError: dask.distributed is not installed.
        OSError: The output folder cannot be written.
    """
    budget = max_memory() if max_memory_bytes is None else check_budget(max_memory_bytes)
    if scheduler is not None:
        probe(scheduler)  # before anything is read or written: a wrong address fails at once
    user = resolve_types(profile.types, types)
    if profile.types:  # read here; the workers get them parsed
        profile = dataclasses.replace(profile, types=())
    work = _Work(profile, budget, user, html)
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
    suites: dict[str, CiSuite] = {}
    when = run_time().iso
    resumed: list[str] = []
    todo: list[Mission] = []
    for mission in missions:
        doc = _up_to_date(mission, out, profile, html) if resume and user is None else None
        if doc is None:
            todo.append(mission)
            continue
        resumed.append(mission.name)
        page = out / f"{mission.name}.html"
        linked = _regular(page)  # one an earlier batch wrote is still there to link to
        rows[mission.name] = _row_from_doc(mission, doc, linked)
        suites[mission.name] = ci_suite(doc, name=mission.name, html=str(page) if linked else None)
        if on_result is not None:
            on_result(doc)
    total = len(missions)
    counter = [len(resumed)]
    if progress is not None and resumed:
        progress(f"[{len(resumed)}/{total}] up to date, skipped: {len(resumed)} mission(s)")

    def done(output: MissionOutput) -> None:
        mission = output.mission
        if output.json_text is not None and (output.html is not None or not html):
            page = out / f"{mission.name}.html"
            if output.html is not None:
                write_bytes(page, output.html)
            elif _regular(page):  # an earlier batch's report of it: stale now
                try:
                    page.unlink()
                except OSError as err:
                    msg = f"{page}: could not remove the stale report: {err.strerror or err}"
                    raise OutputError(msg) from err
            # A file name that is not UTF-8 (a lone surrogate in the path) is escaped as JSON
            # escapes it, not the end of the batch.
            data = output.json_text.encode("utf-8", "backslashreplace")
            write_bytes(out / f"{mission.name}.json", data)
            doc = json.loads(output.json_text)
            linked = output.html is not None
            rows[mission.name] = _row_from_doc(mission, doc, linked)
            suites[mission.name] = ci_suite(
                doc, name=mission.name, html=str(page) if linked else None
            )
            if on_result is not None:
                on_result(doc)
        else:
            rows[mission.name] = MissionRow(mission.name, mission.path, "error", output.error)
            error = output.error or "not assessed"
            suites[mission.name] = ci_error_suite(mission.name, mission.path, error, run_at=when)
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
            _run_dask(todo, work, scheduler, done)
        else:
            _run_local(todo, work, max(1, min(jobs or _cpus(), len(todo))), done)
    ordered = tuple(rows[m.name] for m in missions)
    files, parquet = _write_summary(ordered, out, profile)
    ci = tuple(suites[m.name] for m in missions)
    return BatchResult(out, ordered, tuple(resumed), files, parquet, ci)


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
