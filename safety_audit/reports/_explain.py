"""``profile explain`` as text and JSON: the paper's Table 3 per primitive, findings last.

:func:`safety_audit.supervisor.explain.explain_profile` returns the analysis (a
:class:`~safety_audit.supervisor.explain.ProfileExplanation`); :func:`format_explanation`
prints it for a terminal and :func:`explanation_to_dict` is its JSON form (integers where
scores are integral).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

from safety_audit.supervisor.explain import num, num_set, unit_coefficients

if TYPE_CHECKING:
    from safety_audit.supervisor.explain import PrimitiveTable, ProfileExplanation, ThresholdCheck

__all__ = ["explanation_to_dict", "format_explanation"]


def _value(x: float) -> int | float:
    return int(x) if float(x).is_integer() else round(float(x), 6)


def _values(xs: Iterable[float]) -> list[int | float]:
    return [_value(x) for x in xs]


def explanation_to_dict(e: ProfileExplanation) -> dict[str, object]:
    """The explanation as JSON-ready data (integers where scores are integral)."""

    def score_set(values: Sequence[float]) -> dict[str, object]:
        return {"values": _values(values), "min": _value(values[0]), "max": _value(values[-1])}

    def prim(p: PrimitiveTable) -> dict[str, object]:
        return {
            "name": p.name,
            "severity": p.severity,
            "extent": p.extent,
            "occurrence": list(p.occurrence),
            "upsilon": _value(p.upsilon),
            "formula": p.formula,
            "table3": score_set(p.table3),
            "sources": [
                {
                    "source": r.source,
                    "chi": list(r.chi),
                    "chi_from": r.chi_from,
                    "raised": r.raised,
                    "persistence": list(r.persistence),
                    **score_set(r.scores),
                }
                for r in p.sources
            ],
            "raised_by": list(p.raised_by),
            "reachable": score_set(p.reachable),
            "levels": list(p.levels),
            "unknown_worst": None if p.unknown_worst is None else _value(p.unknown_worst),
        }

    def check(c: ThresholdCheck) -> dict[str, object]:
        return {
            "key": c.key,
            "guard": c.guard,
            "value": _value(c.value),
            "resolved": _value(c.resolved),
            "first": None if c.first is None else _value(c.first),
            "acts_as": None if c.acts_as is None else _value(c.acts_as),
            "gap": None if c.gap is None else _values(c.gap),
        }

    return {
        "profile": e.profile,
        "source": e.source,
        "sha256": e.sha256,
        "cutpoints": _values(e.cutpoints),
        "coefficients": {k: _value(v) for k, v in sorted(e.coefficients.items())},
        "occurrence": e.occurrence,
        "skills": [
            {
                "name": s.name,
                "essential": s.essential,
                "active": s.active,
                "primitives": [prim(p) for p in s.primitives],
                "reachable": score_set(s.reachable),
                "levels": list(s.levels),
                "supervisor_view": _values(s.supervisor_view),
            }
            for s in e.skills
        ],
        "tasks": [
            {
                "name": t.name,
                "skills": list(t.skills),
                "counted": list(t.counted),
                "sums": score_set(t.sums),
                "r_values": _values(t.r_values),
                "threshold_mode": t.threshold_mode,
                "percent_reference": (
                    None if t.percent_reference is None else _value(t.percent_reference)
                ),
                "thresholds": [check(c) for c in t.thresholds],
            }
            for t in e.tasks
        ],
        "findings": [{"code": f.code, "path": f.path, "message": f.message} for f in e.findings],
    }


def _range(values: Sequence[float]) -> str:
    return f"{num(values[0])} ≤ w ≤ {num(values[-1])}"


def _table(rows: Sequence[Sequence[str]], indent: str) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [
        (indent + "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True))).rstrip()
        for row in rows
    ]


def _level_names(levels: Sequence[str]) -> str:
    return ", ".join(name.capitalize() for name in levels)


def format_explanation(e: ProfileExplanation) -> str:
    """The explanation as plain text, for a terminal: Table 3 first, findings last."""
    lines = [f"profile {e.profile} ({e.source})"]
    c0, c1, c2, c3 = (num(c) for c in e.cutpoints)
    lines.append(
        "score of a fault: (Severity × Extent) × [Availability + (Persistence × Occurrence)]"
    )
    lines.append(f"levels: High ≤ {c0} < Medium ≤ {c1} < Weak ≤ {c2} < Serious ≤ {c3} < Fatal")
    if not unit_coefficients(e.coefficients):
        listed = ", ".join(f"{k} {num(v)}" for k, v in sorted(e.coefficients.items()))
        lines.append(f"coefficients: {listed}")
    for skill in e.skills:
        lines.append("")
        kind = "essential" if skill.essential else "not essential"
        lines.append(f"skill {skill.name} ({kind}, active: {skill.active})")
        lines.append("  Table 3 (χ free in 0-2, Persistence 1-2):")
        rows = [["primitive", "formula", "safety state (w)", "values"]]
        rows += [[p.name, p.formula, _range(p.table3), num_set(p.table3)] for p in skill.primitives]
        lines += _table(rows, "    ")
        for p in skill.primitives:
            lines.append("")
            lines.append(f"  {p.name}, raised by" + ("" if p.raised_by else " nothing"))
            lines += [f"    {what}" for what in p.raised_by]
            rows = [["source", "χ", "from", "raised", "scores (P 1-2)"]]
            rows += [
                [
                    r.source,
                    ", ".join(str(c) for c in r.chi),
                    r.chi_from,
                    ("P " + ", ".join(str(x) for x in r.persistence) if r.raised else "no"),
                    f"{num_set(r.scores)}  {num(r.scores[0])}-{num(r.scores[-1])}",
                ]
                for r in p.sources
            ]
            lines += _table(rows, "    ")
            lines.append(
                f"    reachable: {num_set(p.reachable)}, levels {_level_names(p.levels)}"
                + (
                    f"; UNKNOWN counts as {num(p.unknown_worst)} (unknown_policy: worst)"
                    if p.unknown_worst is not None
                    else ""
                )
            )
        lines.append("")
        levels = _level_names(skill.levels)
        lines.append(f"  R({skill.name}) reachable: {num_set(skill.reachable)}, levels {levels}")
        if skill.supervisor_view != skill.reachable:
            lines.append(
                f"  R({skill.name}) as the replay sees it: {num_set(skill.supervisor_view)}"
            )
    for task in e.tasks:
        lines.append("")
        counted = " + ".join(f"R({s})" for s in task.counted) or "0"
        lines.append(f"task {task.name}: S = {counted}")
        lines.append(f"  S reachable: {num_set(task.sums)} ({_range(task.sums).replace('w', 'S')})")
        mode = task.threshold_mode
        if task.percent_reference is not None:
            mode += f", xcrit and ycrit in % of {num(task.percent_reference)}"
        lines.append(f"  supervisor ({mode}):")
        rows = [["threshold", "value", "guard", "first reachable", "acts as", "gap"]]
        for c in task.thresholds:
            value = num(c.value) if c.value == c.resolved else f"{num(c.value)} → {num(c.resolved)}"
            rows.append(
                [
                    c.key,
                    value,
                    c.guard,
                    "never" if c.first is None else num(c.first),
                    "" if c.acts_as is None else num(c.acts_as),
                    "" if c.gap is None else f"({num(c.gap[0])}, {num(c.gap[1])})",
                ]
            )
        lines += _table(rows, "    ")
    lines.append("")
    if e.findings:
        lines.append(f"findings ({len(e.findings)}):")
        lines += [f"  warning: {f.message}" for f in e.findings]
    else:
        lines.append("findings: none")
    return "\n".join(lines) + "\n"
