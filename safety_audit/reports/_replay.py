"""The counterfactual replay's outputs: its JSON document, its terminal summary and its page.

:func:`safety_audit.counterfactual.counterfactual` returns a
:class:`~safety_audit.counterfactual.Counterfactual` (the baseline's and the variant's audits and
where their mode timelines differ); this module turns it into the ``safety-audit/replay`` JSON
(:func:`replay_to_dict`), the lines ``safety-audit replay`` prints (:func:`replay_text`) and one
self-contained HTML page (:func:`render_replay_html`, template ``replay.html.j2``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.outputs import write_bytes
from safety_audit.reports._data import VerdictView, build_report
from safety_audit.reports._templates import environment, stylesheet

if TYPE_CHECKING:
    from safety_audit.counterfactual import Counterfactual, RunSide, TaskComparison
    from safety_audit.supervisor.machine import Mode

__all__ = [
    "REPLAY_SCHEMA",
    "REPLAY_SCHEMA_VERSION",
    "REPLAY_TEMPLATE",
    "render_replay_html",
    "replay_text",
    "replay_to_dict",
]

REPLAY_SCHEMA = "safety-audit/replay"
"""The value of the replay JSON's ``schema`` key."""

REPLAY_SCHEMA_VERSION = 1
"""Bumped whenever a key of the replay JSON is removed or changes meaning."""

REPLAY_TEMPLATE = "replay.html.j2"
"""The replay page's template, in ``safety_audit/reports/templates``."""


def _s(t_ns: int | None, start_ns: int) -> float | None:
    return None if t_ns is None else round((t_ns - start_ns) / 1e9, 9)


def _side_dict(side: RunSide, start: int) -> dict[str, object]:
    return {
        "first_fault_t_s": _s(side.first_fault_ns, start),
        "abort_t_s": _s(side.abort_ns, start),
        "abort_reason": side.abort_reason,
        "final_mode": side.final_mode.value,
        "transitions": side.transitions,
        "outside_normal_s": round(side.fault_time_ns / 1e9, 9),
        "onboard_disagreements": side.onboard_disagreements,
        "modes": [
            {"start_t_s": _s(a, start), "end_t_s": _s(b, start), "mode": m.value}
            for a, b, m in side.modes
        ],
    }


def _verdicts(result: Counterfactual) -> tuple[VerdictView, VerdictView]:
    return build_report(result.baseline).verdict, build_report(result.variant).verdict


def _verdict_dict(v: VerdictView) -> dict[str, object]:
    return {
        "final_mode": v.final_mode,
        "aborted": v.aborted,
        "abort_task": v.abort_task,
        "abort_t_s": v.abort_t_s,
        "abort_reason": v.abort_reason,
        "worst_level": v.worst_level,
        "assessable": v.assessable,
        "not_assessed": list(v.not_assessed),
    }


def replay_to_dict(result: Counterfactual) -> dict[str, object]:
    """Return the replay's JSON document (``safety-audit/replay``) as plain values.

    Times ``*_t_s`` are seconds since the recording's first message, as in the audit's result.
    """
    base, var = result.baseline, result.variant
    start = base.signals.start_ns
    v_base, v_var = _verdicts(result)
    return {
        "schema": REPLAY_SCHEMA,
        "schema_version": REPLAY_SCHEMA_VERSION,
        "recording": {
            "path": str(base.recording.path),
            "sha256": base.recording.sha256,
            "format": base.recording.format,
            "start_ns": base.recording.start_ns,
            "end_ns": base.recording.end_ns,
        },
        "tool_version": base.tool_version,
        "changes": [
            {"path": c.path, "key": c.key, "baseline": c.baseline, "variant": c.variant}
            for c in result.changes
        ],
        "baseline": {
            "profile": {"name": base.profile.name, "sha256": base.profile.sha256},
            "faults": len(base.detection.faults),
            "verdict": _verdict_dict(v_base),
        },
        "variant": {
            "profile": {"name": var.profile.name, "sha256": var.profile.sha256},
            "faults": len(var.detection.faults),
            "verdict": _verdict_dict(v_var),
        },
        "detection_rerun": result.detection_rerun,
        "tasks": [
            {
                "task": t.task,
                "first_fault_shift_s": (
                    None
                    if t.first_fault_shift_ns is None
                    else round(t.first_fault_shift_ns / 1e9, 9)
                ),
                "differs_s": round(t.differs_ns / 1e9, 9),
                "differences": [
                    {
                        "start_t_s": _s(d.start_ns, start),
                        "end_t_s": _s(d.end_ns, start),
                        "baseline": d.baseline.value,
                        "variant": d.variant.value,
                    }
                    for d in t.differences
                ],
                "baseline": _side_dict(t.baseline, start),
                "variant": _side_dict(t.variant, start),
            }
            for t in result.tasks
        ],
    }


def _at(t_ns: int | None, start: int) -> str:
    return "never" if t_ns is None else f"{(t_ns - start) / 1e9:.3f} s"


def _shift(t: TaskComparison) -> str:
    shift = t.first_fault_shift_ns
    if shift is None:
        return ""
    if shift == 0:
        return " (unchanged)"
    return f" ({abs(shift) / 1e9:.3f} s {'earlier' if shift < 0 else 'later'})"


def _printable(text: str) -> str:
    return "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode() for ch in text)


def replay_text(result: Counterfactual, *, limit: int = 20) -> list[str]:
    """Return the replay's summary for a terminal, one line each.

    Args:
        result: The comparison.
        limit: Mode differences listed per task; the JSON and HTML have them all.
    """
    base = result.baseline
    start = base.signals.start_ns
    listed = ", ".join(
        f"{c.path}={c.variant} (was {c.baseline if c.baseline is not None else 'default'})"
        for c in result.changes
    )
    lines = [f"{_printable(str(base.recording.path))}: replay with {_printable(listed)}"]
    for label, res in (("baseline", base), ("variant", result.variant)):
        v = res.verdict
        if v.aborted and v.abort_t_ns is not None:
            head = f"ABORT at {(v.abort_t_ns - start) / 1e9:.1f} s: {v.abort_reason}"
        else:
            head = f"no abort, final mode {v.final_mode.value}"
        lines.append(f"  {label + ':':9} {head}; {len(res.detection.faults)} fault(s)")
    how = "rerun (the change reaches detection)" if result.detection_rerun else "reused"
    lines.append(f"  detection: {how}")
    for t in result.tasks:
        a, b = t.baseline, t.variant
        lines.append(
            f"  task {_printable(t.task)}: first Fault Mode entry {_at(a.first_fault_ns, start)}"
            f" -> {_at(b.first_fault_ns, start)}{_shift(t)}"
        )
        if a.abort_ns != b.abort_ns:
            lines.append(f"    abort {_at(a.abort_ns, start)} -> {_at(b.abort_ns, start)}")
        if a.onboard_disagreements is not None:
            lines.append(
                f"    onboard supervisor: {a.onboard_disagreements} -> "
                f"{b.onboard_disagreements} disagreement(s) with the recomputed mode"
            )
        if not t.differences:
            lines.append("    mode timeline: identical")
            continue
        lines.append(
            f"    mode timeline differs for {t.differs_ns / 1e9:.3f} s in "
            f"{len(t.differences)} interval(s):"
        )
        for d in t.differences[:limit]:
            lines.append(
                f"      {(d.start_ns - start) / 1e9:9.3f} - {(d.end_ns - start) / 1e9:9.3f} s  "
                f"{d.baseline.value} -> {d.variant.value}"
            )
        if len(t.differences) > limit:
            lines.append(f"      ... and {len(t.differences) - limit} more (see the JSON)")
    return lines


@dataclass(frozen=True, slots=True)
class _Bar:
    """One mode interval drawn on the page: position and width in percent of the recording."""

    x: float
    width: float
    mode: str
    title: str


def _bars(modes: Sequence[tuple[int, int, Mode]], start: int, end: int) -> list[_Bar]:
    span = max(end - start, 1)
    return [
        _Bar(
            round(100.0 * (a - start) / span, 4),
            round(100.0 * (b - a) / span, 4),
            m.value,
            f"{m.value} {(a - start) / 1e9:.3f}-{(b - start) / 1e9:.3f} s",
        )
        for a, b, m in modes
        if b > a
    ]


def render_replay_html(result: Counterfactual, path: Path | str) -> None:
    """Write the replay as one self-contained HTML page (``replay.html.j2``).

    Every text from the recording or the command line is escaped by the template; the page
    loads nothing, and the same inputs give the same bytes.
    """
    env = environment()
    base = result.baseline
    start, end = base.signals.start_ns, base.signals.end_ns
    doc = replay_to_dict(result)
    bars = {
        t.task: (_bars(t.baseline.modes, start, end), _bars(t.variant.modes, start, end))
        for t in result.tasks
    }
    text = env.get_template(REPLAY_TEMPLATE).render(
        doc=doc, bars=bars, css=stylesheet(), duration_s=(end - start) / 1e9
    )
    write_bytes(path, text.encode("ascii", "xmlcharrefreplace"))
