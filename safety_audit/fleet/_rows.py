"""One audit as the fleet database records it, read from the audit's JSON result alone.

The JSON result (``safety-audit/result``, ``reports/result.schema.json``) already carries what a
row needs: the recording's identity, the profile's hash, the verdict, each skill's worst level,
each primitive's episodes and running time, the faults with their persistence and times, the
supervisor's modes and the UNKNOWN intervals. Nothing is scored again here: counts and times
are read, and intervals are only merged (an interval counted once however many records cover
it).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from safety_audit.errors import SafetyAuditError

__all__ = [
    "FAULT_MODE",
    "PROMOTIONS",
    "AuditRecord",
    "PersistenceRecord",
    "PrimitiveRecord",
    "SkillRecord",
    "record_of",
]

FAULT_MODE = "FAULT"
"""The supervisor's Fault Mode, as the JSON result names it."""

PROMOTIONS = frozenset({"timeout"})
"""Rules that make an existing fault permanent rather than raise a new episode (the model's)."""

ROBOT_CHARS = 200
"""Most characters of a robot's name (an option or a profile's name: untrusted text)."""


@dataclass(frozen=True, slots=True)
class SkillRecord:
    """One skill of one audit.

    Attributes:
        skill: Skill name.
        ran: Whether it ran.
        worst_level: Its worst level (``UNKNOWN``, ``NOT_RUN`` as the result says them).
        max_score: Its largest R, or None (UNKNOWN or never ran).
    """

    skill: str
    ran: bool
    worst_level: str
    max_score: float | None


@dataclass(frozen=True, slots=True)
class PrimitiveRecord:
    """One primitive of one audit.

    Attributes:
        skill: Skill.
        primitive: Primitive.
        episodes: Fault episodes raised (promotions not counted), as the result counts them.
        faults: Fault records on it (promotions included).
        skill_s: The skill's running time. [s]
        declared: Declared occurrence level.
        observed: The recording's observed occurrence level, or None.
        unknown_s: Time the primitive was UNKNOWN (its intervals merged). [s]
    """

    skill: str
    primitive: str
    episodes: int
    faults: int
    skill_s: float
    declared: str
    observed: str | None
    unknown_s: float


@dataclass(frozen=True, slots=True)
class PersistenceRecord:
    """A primitive's faults of one persistence in one audit.

    Attributes:
        skill: Skill.
        primitive: Primitive.
        persistence: ``INTERMITTENT`` or ``PERMANENT``, as the fault records say.
        episodes: Records of that persistence that raised an episode (promotions not counted).
        time_s: Time a fault of that persistence was active (intervals merged; one never
            cleared runs to the recording's end). [s]
    """

    skill: str
    primitive: str
    persistence: str
    episodes: int
    time_s: float


@dataclass(frozen=True, slots=True)
class AuditRecord:
    """One audit, as one row of ``audits`` and its rows in the other tables.

    Attributes:
        recording_sha256: The recording's SHA-256.
        profile_sha256: The profile's SHA-256 (overrides included).
        tool_version: The safety-audit version that audited it.
        robot: The robot or vehicle (``--robot``, else the profile's name).
        path: The recording's path.
        format: Its format.
        start_ns: Its first message, log time. [ns]
        end_ns: Its last message, log time. [ns]
        duration_s: Its duration. [s]
        size_bytes: Its size. [bytes]
        profile_name: The profile's name.
        overrides: The overrides given (key path to value), as JSON text.
        run_at: When the audit ran (ISO 8601).
        final_mode: The final mode, or None (nothing assessed and no abort).
        aborted: Whether the supervisor would have aborted, or None (nothing assessed and no
            abort: "no abort" on no data would read as safety).
        abort_t_s: When, since the recording's start, or None. [s]
        abort_reason: The abort's guard and numbers, or None.
        worst_level: The worst level (``UNKNOWN`` when nothing was assessed, never HIGH).
        assessable: Whether everything was assessed.
        nothing_assessed: Whether nothing was.
        fault_mode_entries: Transitions into Fault Mode, over every task.
        fault_mode_s: Time in Fault Mode, summed over the tasks. [s]
        unknown_s: Time any primitive was UNKNOWN (all intervals merged). [s]
        skills: Per skill.
        primitives: Per primitive.
        persistence: Per primitive and persistence that occurred.
    """

    recording_sha256: str
    profile_sha256: str
    tool_version: str
    robot: str
    path: str
    format: str | None
    start_ns: int | None
    end_ns: int | None
    duration_s: float | None
    size_bytes: int | None
    profile_name: str | None
    overrides: str
    run_at: str | None
    final_mode: str | None
    aborted: bool | None
    abort_t_s: float | None
    abort_reason: str | None
    worst_level: str
    assessable: bool
    nothing_assessed: bool
    fault_mode_entries: int
    fault_mode_s: float
    unknown_s: float
    skills: tuple[SkillRecord, ...]
    primitives: tuple[PrimitiveRecord, ...]
    persistence: tuple[PersistenceRecord, ...]


def merged_length(intervals: Iterable[tuple[float, float]]) -> float:
    """Total length of the union of ``[start, end]`` intervals (an empty or reversed one adds 0).

    [s]
    """
    total, reach = 0.0, None
    for a, b in sorted((a, b) for a, b in intervals if b > a):
        if reach is None or a > reach:
            total += b - a
            reach = b
        elif b > reach:
            total += b - reach
            reach = b
    return total


def _text(value: object, limit: int = ROBOT_CHARS) -> str:
    text = " ".join(str(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _overrides_text(overrides: Mapping[str, object] | None) -> str:
    try:
        return json.dumps(dict(overrides or {}), sort_keys=True, ensure_ascii=False)
    except (TypeError, ValueError):  # a value JSON cannot hold: its text
        return json.dumps({k: repr(v) for k, v in (overrides or {}).items()}, sort_keys=True)


def record_of(
    doc: Mapping[str, Any],
    *,
    robot: str | None = None,
    overrides: Mapping[str, object] | None = None,
) -> AuditRecord:
    """The fleet database's record of one audit, from its JSON result.

    Args:
        doc: The audit's JSON result (``report_to_dict``, or a batch mission's JSON).
        robot: The robot's name; None takes the profile's name.
        overrides: The overrides the audit ran with (``--set``, ``--overrides``).

    Raises:
        SafetyAuditError: The document is not a result this tool reads (a key missing).
    """
    try:
        return _record(doc, robot, overrides)
    except (KeyError, TypeError, ValueError) as err:
        msg = f"not an audit result this safety-audit reads: {type(err).__name__}: {err}"
        raise SafetyAuditError(msg) from None


def _record(
    doc: Mapping[str, Any], robot: str | None, overrides: Mapping[str, object] | None
) -> AuditRecord:
    rec, verdict, prof = doc["recording"], doc["verdict"], doc["profile"]
    duration = float(rec["duration_s"]) if rec.get("duration_s") is not None else None
    end_s = duration or 0.0
    faults: Sequence[Mapping[str, Any]] = doc["faults"]
    unknown: Sequence[Mapping[str, Any]] = doc["unknown"]
    records: dict[tuple[str, str], int] = {}
    for f in faults:
        key = (f["skill"], f["primitive"])
        records[key] = records.get(key, 0) + 1
    unknown_by: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for u in unknown:
        span = (float(u["start_t_s"]), float(u["end_t_s"]))
        unknown_by.setdefault((u["skill"], u["primitive"]), []).append(span)
    primitives = tuple(
        PrimitiveRecord(
            skill=o["skill"],
            primitive=o["primitive"],
            episodes=int(o["episodes"]),
            faults=records.get((o["skill"], o["primitive"]), 0),
            skill_s=float(o["skill_s"]),
            declared=str(o["declared"]),
            observed=None if o["observed"] is None else str(o["observed"]),
            unknown_s=merged_length(unknown_by.get((o["skill"], o["primitive"]), [])),
        )
        for o in doc["occurrence"]["primitives"]
    )
    persistence = _persistence(faults, end_s)
    fault_mode_s = sum(
        merged_length(
            (float(m["start_t_s"]), float(end_s if m["end_t_s"] is None else m["end_t_s"]))
            for m in t["modes"]
            if m["mode"] == FAULT_MODE
        )
        for t in doc["tasks"]
    )
    aborted: bool | None = bool(verdict["aborted"])
    final_mode: str | None = verdict["final_mode"]
    worst = str(verdict["worst_level"])
    if verdict["nothing_assessed"]:
        worst = "UNKNOWN"  # missing data is not safety
        if not aborted:
            aborted, final_mode = None, None
    return AuditRecord(
        recording_sha256=str(rec["sha256"]),
        profile_sha256=str(prof["sha256"]),
        tool_version=str(doc["tool_version"]),
        robot=_text(robot if robot else prof.get("name") or "unnamed"),
        path=str(rec["path"]),
        format=rec.get("format"),
        start_ns=None if rec.get("start_ns") is None else int(rec["start_ns"]),
        end_ns=None if rec.get("end_ns") is None else int(rec["end_ns"]),
        duration_s=duration,
        size_bytes=None if rec.get("size_bytes") is None else int(rec["size_bytes"]),
        profile_name=prof.get("name"),
        overrides=_overrides_text(overrides),
        run_at=doc.get("audit", {}).get("run_at"),
        final_mode=final_mode,
        aborted=aborted,
        abort_t_s=verdict["abort_t_s"],
        abort_reason=verdict["abort_reason"],
        worst_level=worst,
        assessable=bool(verdict["assessable"]),
        nothing_assessed=bool(verdict["nothing_assessed"]),
        fault_mode_entries=sum(1 for t in doc["transitions"] if t["to"] == FAULT_MODE),
        fault_mode_s=fault_mode_s,
        unknown_s=merged_length((float(u["start_t_s"]), float(u["end_t_s"])) for u in unknown),
        skills=tuple(
            SkillRecord(
                s["name"],
                bool(s["ran"]),
                str(s["worst_level"]),
                None if s["max_score"] is None else float(s["max_score"]),
            )
            for s in doc["skills"]
        ),
        primitives=primitives,
        persistence=persistence,
    )


def _persistence(
    faults: Sequence[Mapping[str, Any]], end_s: float
) -> tuple[PersistenceRecord, ...]:
    """Per primitive and persistence: episodes raised and the time a fault of it was active."""
    episodes: dict[tuple[str, str, str], int] = {}
    spans: dict[tuple[str, str, str], list[tuple[float, float]]] = {}
    for f in faults:
        key = (f["skill"], f["primitive"], str(f["persistence"]))
        if f["rule"] not in PROMOTIONS:
            episodes[key] = episodes.get(key, 0) + 1
        start = f["raised_t_s"]
        stop = f["cleared_t_s"] if f["cleared_t_s"] is not None else end_s
        if start is not None:
            spans.setdefault(key, []).append((float(start), float(stop)))
    keys = sorted(set(episodes) | set(spans))
    return tuple(
        PersistenceRecord(
            s, p, k, episodes.get((s, p, k), 0), merged_length(spans.get((s, p, k), []))
        )
        for s, p, k in keys
    )
