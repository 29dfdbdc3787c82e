"""The fleet summary: its rows, the primitives pooled over the fleet, and its files.

A row per mission comes from its JSON result; the tables go to CSV (and Parquet where pyarrow
is installed) and the fleet page to ``index.html``.

Every row is built from the mission's JSON result alone, so a resumed batch gives the same
summary as a fresh one.
"""

from __future__ import annotations

import csv
import importlib
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from safety_audit.batch._missions import Mission
from safety_audit.errors import one_line
from safety_audit.model.occurrence import level_of_rate
from safety_audit.outputs import write_bytes
from safety_audit.profile import Profile
from safety_audit.reports import csv_cell, render_fleet_html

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


def _row_from_doc(mission: Mission, doc: Mapping[str, Any], html: bool = True) -> MissionRow:
    """The summary row of a mission, from its JSON result alone (so resuming changes nothing).

    ``html``: whether its HTML report is there to link to.
    """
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
        html=f"{mission.name}.html" if html else None,
        primitives=primitives,
    )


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
