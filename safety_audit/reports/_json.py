"""The versioned, machine-readable audit result (``safety-audit/result``, schema version 1).

The JSON is derived from :class:`~safety_audit.reports._data.ReportData`, the same data the
HTML report shows, so the two cannot disagree. Its shape is ``result.schema.json`` beside this
module (JSON Schema draft 2020-12). Every ``*_t_s`` is seconds since the recording's first
message (log time); an UNKNOWN score is ``null`` with level ``"UNKNOWN"``, and a skill that
never ran has ``"ran": false``, scores ``null`` and level ``"NOT_RUN"``: missing data is never
a score of 0 or a level High. When nothing was assessed the verdict's ``worst_level`` is
``"UNKNOWN"`` and ``nothing_assessed`` is true.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.reports._data import (
    Decomposition,
    FaultRow,
    ReportData,
    RunTime,
    build_report,
    run_time,
)

if TYPE_CHECKING:
    from datetime import datetime

    from safety_audit.pipeline import AuditResult

__all__ = ["SCHEMA", "SCHEMA_VERSION", "dumps", "report_to_dict", "result_to_dict", "write_json"]

SCHEMA = "safety-audit/result"
"""The value of the result's ``schema`` key."""

SCHEMA_VERSION = 1
"""Bumped whenever a key is removed or changes meaning; new keys do not bump it."""


def fault_to_dict(f: FaultRow) -> dict[str, object]:
    """One fault of the result as plain values, in the result's key order."""
    return {
        "id": f.id,
        "skill": f.skill,
        "primitive": f.primitive,
        "rule": f.rule,
        "persistence": f.persistence,
        "source": f.source,
        "chi": f.chi,
        "score": f.score,
        "level": f.level,
        "raised_t_s": f.raised_t_s,
        "cleared_t_s": f.cleared_t_s,
        "permanent_t_s": f.permanent_t_s,
        "unit": f.unit,
        "evidence": dict(f.evidence),
    }


def _worst_to_dict(d: Decomposition | None) -> dict[str, object] | None:
    """A skill's worst moment with R's factors (MODEL.md 4.2), or None when R stayed 0."""
    if d is None:
        return None
    return {
        "t_s": d.t_s,
        "score": d.score,
        "primitive": d.primitive,
        "fault": d.fault_id,
        "rule": d.rule,
        "source": d.source,
        "severity": d.severity,
        "extent": d.extent,
        "availability": d.availability,
        "persistence": d.persistence,
        "occurrence": d.occurrence,
        "upsilon": d.upsilon,
        "chi": d.chi_term,
        "psi": d.psi,
    }


def result_to_dict(
    result: AuditResult, *, run_at: datetime | RunTime | None = None
) -> dict[str, object]:
    """Return the versioned JSON result of an audit as plain Python values.

    Args:
        result: The audit result.
        run_at: When the audit ran (``audit.run_at``); defaults to ``SOURCE_DATE_EPOCH`` if
            set, else the wall clock now (:func:`~safety_audit.reports._data.run_time`).

    Returns:
        A dict of str, int, float, bool, None, lists and dicts only; no NaN.

    Raises:
        ConfigError: ``SOURCE_DATE_EPOCH`` is malformed.
    """
    return report_to_dict(build_report(result), run_at=run_at)


def write_json(
    result: AuditResult | ReportData,
    path: Path | str,
    *,
    run_at: datetime | RunTime | None = None,
) -> None:
    """Write the versioned JSON result of an audit.

    Args:
        result: The audit result, or its report data already built.
        path: Output file; overwritten.
        run_at: When the audit ran, as :func:`result_to_dict` takes it.

    Raises:
        ConfigError: ``SOURCE_DATE_EPOCH`` is malformed.
    """
    from safety_audit.outputs import write_text  # noqa: PLC0415 - atomic, never truncated

    data = result if isinstance(result, ReportData) else build_report(result)
    write_text(path, dumps(report_to_dict(data, run_at=run_at)))


def dumps(result: dict[str, object]) -> str:
    """Serialise a result dict the one way the tool writes it: indented, key order kept."""
    return json.dumps(result, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def report_to_dict(
    data: ReportData, *, run_at: datetime | RunTime | None = None
) -> dict[str, object]:
    """Return the versioned JSON result of already-built report data.

    ``audit.run_at`` is when the audit ran (``run_at``, else ``SOURCE_DATE_EPOCH``, else the
    wall clock), ``audit.run_at_source`` which of them; ``recording.start_ns``/``end_ns`` are
    the recording's own log time.

    Raises:
        ConfigError: ``SOURCE_DATE_EPOCH`` is malformed.
    """
    prov = data.provenance
    verdict = data.verdict
    run = run_time(run_at)
    return {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "tool_version": prov.tool_version,
        "audit": {"run_at": run.iso, "run_at_source": run.source},
        "recording": {
            "path": prov.recording_path,
            "sha256": prov.recording_sha256,
            "format": prov.recording_format,
            "start_ns": prov.start_ns,
            "end_ns": prov.end_ns,
            "duration_s": data.mission.duration_s,
            "size_bytes": prov.recording_size_bytes,
        },
        "profile": {
            "name": prov.profile_name,
            "sha256": prov.profile_sha256,
            "source": prov.profile_source,
            "supervisor": dict(prov.supervisor),
            "cutpoints": list(prov.cutpoints),
            "coefficients": dict(prov.coefficients),
            "model": {k: list(v) if isinstance(v, tuple) else v for k, v in prov.model},
            "primitives": [
                {
                    "skill": f.skill,
                    "primitive": f.primitive,
                    "severity": f.severity,
                    "extent": f.extent,
                    "occurrence": f.occurrence,
                    "occurrence_used": f.occurrence_used,
                    "chi_by_source": dict(f.chi_by_source),
                    "inputs": list(f.inputs),
                    "monitors": list(f.monitors),
                }
                for f in data.factors
            ],
        },
        "mission": {
            "duration_s": data.mission.duration_s,
            "distance_m": data.mission.distance_m,
            "distance_source": data.mission.distance_source or None,
        },
        "policy": {
            "reconfig": data.policy.reconfig,
            "reconfig_configured": data.policy.reconfig_configured,
            "settle_s": data.policy.settle_s,
            "unknown": data.policy.unknown,
            "abort_on_exhausted": data.policy.abort_on_exhausted,
            "threshold_mode": data.policy.threshold_mode,
            "timeout_scope": data.policy.timeout_scope,
        },
        "verdict": {
            "final_mode": verdict.final_mode,
            "aborted": verdict.aborted,
            "abort_task": verdict.abort_task,
            "abort_t_s": verdict.abort_t_s,
            "abort_reason": verdict.abort_reason,
            "worst_level": verdict.worst_level,
            "assessable": verdict.assessable,
            "not_assessed": list(verdict.not_assessed),
            "nothing_assessed": verdict.nothing_assessed,
            "not_run": list(verdict.not_run),
        },
        "integrity": [
            {
                "kind": i.kind,
                "topic": i.topic,
                "start_t_s": i.start_t_s,
                "end_t_s": i.end_t_s,
                "detail": i.detail,
                # The finding's size, for the kinds that have one (the clock findings).
                **({} if i.size is None else {"size": i.size, "unit": i.unit}),
            }
            for i in data.integrity
        ],
        "clocks": [{"signal": c.signal, "topic": c.topic, "stamp": c.stamp} for c in data.clocks],
        "runs": [
            {
                "skill": r.skill,
                "task": r.task,
                "index": r.index,
                "start_t_s": r.start_t_s,
                "end_t_s": r.end_t_s,
                "result": r.result,
                "params": dict(r.params),
            }
            for r in data.mission.runs
        ],
        "skills": [
            {
                "name": s.name,
                "ran": s.ran,
                "essential": s.essential,
                "tasks": list(s.tasks),
                "max_score": s.max_score,
                "worst_level": s.worst_level,
                "primitives": list(s.primitives),
                "worst": _worst_to_dict(s.worst),
                "timeline": [
                    {
                        "t_s": step.t_s,
                        "score": step.score,
                        "level": step.level,
                        "partial_unknown": step.partial_unknown,
                        "primitive": step.primitive,
                    }
                    for step in s.steps
                ],
            }
            for s in data.skills
        ],
        "tasks": [
            {
                "name": t.name,
                "skills": list(t.skills),
                "counted": list(t.counted),
                "assessed": t.assessed,
                "final_mode": t.final_mode,
                "abort_t_s": t.abort_t_s,
                "abort_reason": t.abort_reason,
                "thresholds": {
                    "zcrit": t.thresholds.zcrit,
                    "zzcrit": t.thresholds.zzcrit,
                    "zmin": t.thresholds.zmin,
                    "xcrit": t.thresholds.xcrit,
                    "ycrit": t.thresholds.ycrit,
                    "w": t.thresholds.w,
                },
                "modes": [
                    {"start_t_s": m.start_t_s, "end_t_s": m.end_t_s, "mode": m.mode}
                    for m in t.modes
                ],
                "unknown_intervals": [
                    {"start_t_s": a, "end_t_s": b} for a, b in t.unknown_intervals
                ],
            }
            for t in data.tasks
        ],
        "faults": [fault_to_dict(f) for f in data.faults],
        "onboard": {
            "recorded": data.onboard_recorded,
            "disagreements": [
                {
                    "task": o.task,
                    "start_t_s": o.start_t_s,
                    "end_t_s": o.end_t_s,
                    "recorded": o.recorded,
                    "recomputed": o.recomputed,
                    "S": o.s,
                    "max_R": o.max_r,
                }
                for o in data.onboard
            ],
        },
        "occurrence": {
            "scoring": data.occurrence_scoring,
            "primitives": [
                {
                    "skill": o.skill,
                    "primitive": o.primitive,
                    "declared": o.declared,
                    "observed": o.observed,
                    "episodes": o.episodes,
                    "skill_s": o.skill_s,
                    "rate_per_h": o.rate_per_h,
                    "worse_than_declared": o.worse_than_declared,
                }
                for o in data.occurrence
            ],
        },
        "unknown": [
            {
                "skill": u.skill,
                "primitive": u.primitive,
                "start_t_s": u.start_t_s,
                "end_t_s": u.end_t_s,
                "reason": u.reason,
            }
            for u in data.unknown
        ],
        "transitions": [
            {
                "task": t.task,
                "t_s": t.t_s,
                "from": t.src,
                "to": t.dst,
                "guard": t.guard,
                "S": t.s,
                "max_R": t.max_r,
                "skill": t.skill,
                "fails": t.fails,
            }
            for t in data.transitions
        ],
        "requests": [
            {
                "task": r.task,
                "t_s": r.t_s,
                "skills": list(r.skills),
                "scores": list(r.scores),
                "outcome": r.outcome,
                "outcome_t_s": r.outcome_t_s,
                "decided_by": r.decided_by,
            }
            for r in data.requests
        ],
        "outcomes": [
            {
                "task": o.task,
                "t_s": o.t_s,
                "success": o.success,
                "decided_by": o.decided_by,
                "request": o.request_seq,
            }
            for o in data.outcomes
        ],
        "anomalies": [
            {"task": a.task, "t_s": a.t_s, "kind": a.kind, "detail": a.detail}
            for a in data.anomalies
        ],
        "advisory": [
            {"task": a.task, "t_s": a.t_s, "level": a.level, "measure": a.measure}
            for a in data.advisory
        ],
    }
