"""The audit's timelines as tables: CSV always, Parquet too where ``pyarrow`` is installed.

Times are seconds since the recording's first message (log time), the same numbers as the JSON
result. The step tables (``skills``, ``primitives``, ``tasks``) have one row where any of their
values changes; a row holds from ``t_s`` until ``end_t_s`` (the next row's ``t_s``, or the
recording end). Their value columns are ``<name>.<quantity>``: ``goto.R``, ``goto.level``,
``goto.line.R``, ``inspection.S``. An UNKNOWN score is an empty cell (null in Parquet) with
level ``UNKNOWN``; a skill that never ran has empty scores with level ``NOT_RUN`` (never 0 or
HIGH), and a task none of whose skills was assessed has an empty S. ``verdict`` is one row: the
verdict as the JSON result has it (``worst_level`` ``UNKNOWN`` when nothing was assessed).

Text from the recording is written as data. In the CSV files a text cell that a spreadsheet
would read as a formula (starting with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return)
is prefixed with ``'``; the Parquet files, which spreadsheets do not evaluate, keep the text
as it is.
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from safety_audit.model.score import Level, levels_of
from safety_audit.reports._data import NOT_RUN, UNKNOWN, ReportData, build_report
from safety_audit.reports._format import seconds_since

if TYPE_CHECKING:
    from safety_audit.pipeline import AuditResult

__all__ = ["PARQUET_HINT", "TABLES", "Exported", "export_tables", "safe_cell"]

TABLES = ("verdict", "skills", "primitives", "tasks", "modes", "faults", "unknown")
"""The tables written, in order; each as ``<name>.csv`` (and ``<name>.parquet``)."""

PARQUET_HINT = "Parquet needs pyarrow: pip install 'safety-audit[parquet]'"
"""What to tell a user whose export has CSV only."""

_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")
"""Leading characters that make a spreadsheet evaluate a cell (OWASP's CSV injection list)."""

Cell = float | int | str | bool | None


@dataclass(frozen=True, slots=True)
class Exported:
    """What :func:`export_tables` wrote.

    Attributes:
        directory: The output directory.
        files: Every file written, CSV then Parquet, in :data:`TABLES` order.
        parquet: Whether the Parquet files were written (False without pyarrow).
    """

    directory: Path
    files: tuple[Path, ...]
    parquet: bool


@dataclass(frozen=True, slots=True)
class _Table:
    """A table in memory: column names, their kinds, rows."""

    name: str
    columns: tuple[str, ...]
    kinds: tuple[str, ...]  # "float", "int", "str" or "bool", one per column
    rows: tuple[tuple[Cell, ...], ...]


def safe_cell(text: str) -> str:
    """Return text for a CSV cell that no spreadsheet evaluates as a formula.

    Args:
        text: Any text, possibly from the recording.

    Returns:
        The text, prefixed with ``'`` when it starts like a formula.
    """
    return "'" + text if text.startswith(_FORMULA_START) else text


def csv_cell(value: Cell) -> str:
    """One CSV cell: empty for None or NaN, true/false, a float's repr, text spreadsheet-safe."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    return safe_cell(value)


def _write_csv(table: _Table, path: Path) -> None:
    from safety_audit.outputs import write_text  # noqa: PLC0415 - atomic, never truncated

    fh = io.StringIO(newline="")
    writer = csv.writer(fh, lineterminator="\n")
    writer.writerow([safe_cell(c) for c in table.columns])
    writer.writerows([csv_cell(v) for v in row] for row in table.rows)
    write_text(path, fh.getvalue())


def _pyarrow() -> tuple[Any, Any] | None:
    """Return ``(pyarrow, pyarrow.parquet)``, or None when pyarrow is not installed."""
    try:
        return importlib.import_module("pyarrow"), importlib.import_module("pyarrow.parquet")
    except ImportError:
        return None


def _write_parquet(table: _Table, path: Path, pa: Any, pq: Any) -> None:
    types = {"float": pa.float64(), "int": pa.int64(), "str": pa.string(), "bool": pa.bool_()}
    # The tables hold None, never NaN, for a missing number: Parquet null.
    arrays = [
        pa.array([row[i] for row in table.rows], type=types[kind])
        for i, kind in enumerate(table.kinds)
    ]
    fields = [pa.field(c, types[k]) for c, k in zip(table.columns, table.kinds, strict=True)]
    from safety_audit.outputs import write_bytes  # noqa: PLC0415 - atomic, never truncated

    sink = pa.BufferOutputStream()
    pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), sink)
    write_bytes(path, sink.getvalue().to_pybytes())


def _levels(
    values: npt.NDArray[np.float64], cutpoints: tuple[float, float, float, float]
) -> list[Cell]:
    return [UNKNOWN if c < 0 else Level(int(c)).name for c in levels_of(values, cutpoints)]


def _steps(
    result: AuditResult,
    columns: Sequence[str],
    kinds: Sequence[str],
    cells: Sequence[Sequence[Cell]],
    name: str,
) -> _Table:
    """A step table on the timeline's grid: a row where any value changes."""
    scores = result.scores
    start = result.recording.start_ns
    grid = [int(t) for t in scores.t_ns]
    end = seconds_since(scores.end_ns, start)
    kept: list[tuple[float, tuple[Cell, ...]]] = []
    for i, t_ns in enumerate(grid):
        if 0 < i == len(grid) - 1 and t_ns >= scores.end_ns:
            continue  # a change point at the very end holds for no time (as in the report)
        values = tuple(col[i] for col in cells)
        if kept and kept[-1][1] == values:
            continue  # UNKNOWN is None here, so an UNKNOWN that goes on is no change
        kept.append((seconds_since(t_ns, start), values))
    rows = tuple(
        (t, kept[k + 1][0] if k + 1 < len(kept) else max(end, t), *values)
        for k, (t, values) in enumerate(kept)
    )
    return _Table(name, ("t_s", "end_t_s", *columns), ("float", "float", *kinds), rows)


def _score(value: float) -> float | None:
    return None if math.isnan(value) else value


def _skills(result: AuditResult, data: ReportData) -> _Table:
    scores = result.scores
    ran = {s.name for s in data.skills if s.ran}
    columns: list[str] = []
    kinds: list[str] = []
    cells: list[list[Cell]] = []
    rows = len(scores.t_ns)
    for name in result.profile.skill_order():
        values = np.asarray(scores.skills[name], dtype=np.float64)
        columns += [f"{name}.R", f"{name}.level", f"{name}.primitive", f"{name}.partial_unknown"]
        kinds += ["float", "str", "str", "bool"]
        if name not in ran:  # not run: no score, no level, never 0 or HIGH
            cells += [[None] * rows, [NOT_RUN] * rows, [""] * rows, [False] * rows]
            continue
        cells.append([_score(float(v)) for v in values])
        cells.append(_levels(values, scores.cutpoints))
        cells.append([str(p) for p in scores.argmax[name].tolist()])
        cells.append([bool(p) for p in np.asarray(scores.partial_unknown[name], dtype=bool)])
    return _steps(result, columns, kinds, cells, "skills")


def _primitives(result: AuditResult, data: ReportData) -> _Table:
    scores = result.scores
    ran = {s.name for s in data.skills if s.ran}
    columns: list[str] = []
    kinds: list[str] = []
    cells: list[list[Cell]] = []
    rows = len(scores.t_ns)
    for name in scores.primitives.columns:
        values = np.asarray(scores.primitives[name], dtype=np.float64)
        columns += [f"{name}.R", f"{name}.level"]
        kinds += ["float", "str"]
        if name.partition(".")[0] not in ran:
            cells += [[None] * rows, [NOT_RUN] * rows]
            continue
        cells.append([_score(float(v)) for v in values])
        cells.append(_levels(values, scores.cutpoints))
    return _steps(result, columns, kinds, cells, "primitives")


def _tasks(result: AuditResult, data: ReportData) -> _Table:
    scores = result.scores
    assessed = {t.name for t in data.tasks if t.assessed}
    rows = len(scores.t_ns)
    columns = [f"{name}.S" for name in scores.tasks.columns]
    cells: list[list[Cell]] = [
        [float(v) for v in np.asarray(scores.tasks[name], dtype=np.float64)]
        if name in assessed
        else [None] * rows  # an S of 0 on no data is no score
        for name in scores.tasks.columns
    ]
    return _steps(result, columns, ["float"] * len(columns), cells, "tasks")


def _verdict(data: ReportData) -> _Table:
    v = data.verdict
    columns = (
        ("status", "str"),
        ("worst_level", "str"),
        ("nothing_assessed", "bool"),
        ("assessable", "bool"),
        ("aborted", "bool"),
        ("final_mode", "str"),
        ("abort_task", "str"),
        ("abort_t_s", "float"),
        ("abort_reason", "str"),
        ("not_run", "str"),
        ("not_assessed", "str"),
    )
    row: tuple[Cell, ...] = (
        v.status,
        v.worst_level,
        v.nothing_assessed,
        v.assessable,
        v.aborted,
        v.final_mode,
        v.abort_task,
        v.abort_t_s,
        v.abort_reason,
        " ".join(v.not_run),
        "; ".join(v.not_assessed),
    )
    return _Table("verdict", tuple(c for c, _ in columns), tuple(k for _, k in columns), (row,))


def _modes(data: ReportData) -> _Table:
    """The modes; ``assessed`` is false where the task's replay ran on no assessed score."""
    rows = tuple(
        (t.name, m.start_t_s, m.end_t_s, m.mode, t.assessed and not data.verdict.nothing_assessed)
        for t in data.tasks
        for m in t.modes
    )
    return _Table(
        "modes",
        ("task", "start_t_s", "end_t_s", "mode", "assessed"),
        ("str", "float", "float", "str", "bool"),
        rows,
    )


def _faults(data: ReportData) -> _Table:
    columns = (
        ("id", "str"),
        ("skill", "str"),
        ("primitive", "str"),
        ("rule", "str"),
        ("persistence", "str"),
        ("source", "str"),
        ("chi", "int"),
        ("score", "float"),
        ("level", "str"),
        ("raised_t_s", "float"),
        ("cleared_t_s", "float"),
        ("permanent_t_s", "float"),
        ("unit", "str"),
        ("evidence", "str"),
    )
    rows = tuple(
        (
            f.id,
            f.skill,
            f.primitive,
            f.rule,
            f.persistence,
            f.source,
            f.chi,
            f.score,
            f.level,
            f.raised_t_s,
            f.cleared_t_s,
            f.permanent_t_s,
            f.unit,
            # One cell of JSON text, as the JSON result has it.
            json.dumps(dict(f.evidence), ensure_ascii=False, allow_nan=False),
        )
        for f in data.faults
    )
    return _Table("faults", tuple(c for c, _ in columns), tuple(k for _, k in columns), rows)


def _unknown(data: ReportData) -> _Table:
    rows = tuple((u.skill, u.primitive, u.start_t_s, u.end_t_s, u.reason) for u in data.unknown)
    return _Table(
        "unknown",
        ("skill", "primitive", "start_t_s", "end_t_s", "reason"),
        ("str", "str", "float", "float", "str"),
        rows,
    )


def export_tables(result: AuditResult, directory: Path | str) -> Exported:
    """Write the audit's timelines as CSV, and as Parquet where pyarrow is installed.

    Writes ``verdict``, ``skills``, ``primitives``, ``tasks``, ``modes``, ``faults`` and
    ``unknown``, each
    as ``<name>.csv`` and ``<name>.parquet``, overwriting them.

    Args:
        result: The audit result.
        directory: Output directory; created when missing.

    Returns:
        What was written. Without pyarrow only the CSV files are, and ``parquet`` is False
        (tell the user :data:`PARQUET_HINT`).
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    data = build_report(result)
    tables = (
        _verdict(data),
        _skills(result, data),
        _primitives(result, data),
        _tasks(result, data),
        _modes(data),
        _faults(data),
        _unknown(data),
    )
    files: list[Path] = []
    for table in tables:
        path = out / f"{table.name}.csv"
        _write_csv(table, path)
        files.append(path)
    arrow = _pyarrow()
    if arrow is not None:
        pa, pq = arrow
        for table in tables:
            path = out / f"{table.name}.parquet"
            _write_parquet(table, path, pa, pq)
            files.append(path)
    return Exported(out, tuple(files), arrow is not None)
