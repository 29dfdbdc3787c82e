"""The fleet database's history page and JSON (``safety-audit fleet report``).

Not the batch's fleet index (:mod:`._fleet`): this page reads the fleet database
(:func:`safety_audit.fleet.fleet_history`), every audit ever recorded, and shows per robot and
configuration the rates of fault episodes over time, the abort and Fault Mode rates, the worst
missions and the change flags with the counts behind them. Its figures are drawn with
matplotlib as the audit report's are (:func:`._figures.to_svg`: inline, deterministic SVG), and
the page is one self-contained file (template ``fleet_history.html.j2``). Robot names, paths and
profile names are untrusted text: autoescaped, and shortened where shown.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from safety_audit.fleet import ChangeTest, FleetHistory, PrimitiveHistory

__all__ = ["FLEET_HISTORY_TEMPLATE", "fleet_history_to_dict", "render_fleet_history_html"]

FLEET_HISTORY_TEMPLATE = "fleet_history.html.j2"
"""The history page's template, in ``safety_audit/reports/templates``."""

FLEET_HISTORY_SCHEMA = "safety-audit/fleet-history"
"""The JSON's ``schema`` key."""

_TEXT = 120
"""Most characters of an untrusted name drawn in a figure."""


def _test_dict(t: ChangeTest | None) -> dict[str, object] | None:
    if t is None:
        return None
    return {
        "baseline": t.baseline,
        "recent": t.recent,
        "baseline_episodes": t.baseline_episodes,
        "baseline_h": t.baseline_h,
        "baseline_rate_per_h": t.baseline_rate,
        "recent_episodes": t.recent_episodes,
        "recent_h": t.recent_h,
        "recent_rate_per_h": t.recent_rate,
        "p_value": t.p_value,
        "alpha": t.alpha,
        "flagged": t.flagged,
        "direction": t.direction,
    }


def fleet_history_to_dict(h: FleetHistory) -> dict[str, object]:
    """The history as plain values (``fleet report --format json``); no NaN."""
    return {
        "schema": FLEET_HISTORY_SCHEMA,
        "schema_version": 1,
        "database": h.database,
        "database_schema_version": h.schema_version,
        "by": h.by,
        "alpha": h.alpha,
        "recent": h.recent,
        "audits": h.audits,
        "flags": len(h.flags),
        "tests_made": h.tests_made,
        "configs": [
            {
                "label": c.label,
                "tool_version": c.tool_version,
                "profile_sha256": c.profile_sha256,
                "profile_name": c.profile_name,
                "overrides": c.overrides,
                "first_run_at": c.first_run_at,
            }
            for c in h.configs
        ],
        "robots": [
            {
                "robot": r.robot,
                "config": r.config,
                "missions": r.missions,
                "assessed": r.assessed,
                "aborted": r.aborted,
                "abort_rate": r.abort_rate,
                "fault_mode_missions": r.fault_mode_missions,
                "fault_mode_rate": r.fault_mode_rate,
                "fault_mode_entries": r.fault_mode_entries,
                "mission_h": r.mission_h,
                "unknown_h": r.unknown_h,
            }
            for r in h.robots
        ],
        "primitives": [
            {
                "robot": p.robot,
                "config": p.config,
                "skill": p.skill,
                "primitive": p.primitive,
                "missions": p.missions,
                "episodes": p.episodes,
                "assessed_h": p.hours,
                "rate_per_h": p.rate_per_h,
                "unknown_h": p.unknown_h,
                "unknown_recorded": p.unknown_recorded,
                "persistence_h": dict(p.persistence_h),
                "series": [
                    {
                        "period": s.period,
                        "missions": s.missions,
                        "episodes": s.episodes,
                        "assessed_h": s.hours,
                        "rate_per_h": s.rate_per_h,
                    }
                    for s in p.series
                ],
                "recent": _test_dict(p.recent),
            }
            for p in h.primitives
        ],
        "config_changes": [
            {
                "robot": c.robot,
                "skill": c.skill,
                "primitive": c.primitive,
                **(_test_dict(c.test) or {}),
            }
            for c in h.config_changes
        ],
        "worst": [
            {
                "robot": m.robot,
                "config": m.config,
                "path": m.path,
                "sha256": m.sha256,
                "start_utc": m.start_utc,
                "duration_s": m.duration_s,
                "aborted": m.aborted,
                "abort_reason": m.abort_reason,
                "worst_level": m.worst_level,
                "episodes": m.episodes,
                "fault_mode_entries": m.fault_mode_entries,
                "unknown_s": m.unknown_s,
            }
            for m in h.worst
        ],
    }


def _printable(text: str) -> str:
    """One line of printable text: whitespace runs as one space, a control as its escape."""
    flat = " ".join(text.split())
    return "".join(ch if ch.isprintable() else f"\\x{ord(ch):02x}" for ch in flat)


def _short(text: str, limit: int = _TEXT) -> str:
    from safety_audit.reports._text import clean  # noqa: PLC0415

    flat = clean(" ".join(text.split()))
    return flat if len(flat) <= limit else flat[: limit - 1] + "\N{HORIZONTAL ELLIPSIS}"


def _draw_rates(fig: Figure, items: Sequence[PrimitiveHistory], by: str) -> None:
    """One robot and configuration: each primitive's episodes per hour, per period."""
    ax = fig.add_subplot()
    periods: list[str] = []
    for p in items:
        for s in p.series:
            if s.period not in periods:
                periods.append(s.period)
    index = {name: i for i, name in enumerate(periods)}
    for p in items:
        xs = [index[s.period] for s in p.series if s.rate_per_h is not None]
        ys = [s.rate_per_h for s in p.series if s.rate_per_h is not None]
        flagged = p.recent is not None and p.recent.flagged
        label = _short(f"{p.skill}.{p.primitive}") + (" (changed)" if flagged else "")
        ax.plot(xs, ys, marker="o", ms=3.5, lw=2.2 if flagged else 1.2, label=label)
    ax.set_ylabel("episodes per assessed hour [1/h]")
    ax.set_xlabel("ISO week of the recording's start" if by == "week" else "mission, by start")
    step = max(1, math.ceil(len(periods) / 14))  # at most 14 labels, each readable
    ticks = list(range(0, len(periods), step))
    ax.set_xticks(ticks)
    tilt = len(ticks) > 1
    ax.set_xticklabels(
        [_short(periods[i], 24) for i in ticks],
        rotation=30 if tilt else 0,
        ha="right" if tilt else "center",
    )
    ax.set_ylim(bottom=0)
    ax.grid(color="#dddddd", lw=0.6)
    ax.set_axisbelow(True)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8.5)


def _figures(h: FleetHistory) -> list[tuple[str, str, str]]:
    """(robot, config, inline SVG) per robot and configuration."""
    from safety_audit.reports._figures import FigureSpec, to_svg  # noqa: PLC0415 - matplotlib

    groups: dict[tuple[str, str], list[PrimitiveHistory]] = {}
    for p in h.primitives:
        groups.setdefault((p.robot, p.config), []).append(p)
    out = []
    for i, ((robot, config), items) in enumerate(groups.items()):  # configuration order

        def draw(fig: Figure, items: Sequence[PrimitiveHistory] = items) -> None:
            _draw_rates(fig, items, h.by)

        svg = to_svg(FigureSpec(f"rates-{i}", 3.4, draw), f"rates{i}-")
        out.append((robot, config, svg))
    return out


def render_fleet_history_html(h: FleetHistory, path: Path | str) -> None:
    """Write the fleet history page (template ``fleet_history.html.j2``).

    Args:
        h: The history (:func:`safety_audit.fleet.fleet_history`).
        path: Output file; written atomically.
    """
    from safety_audit.outputs import write_bytes  # noqa: PLC0415
    from safety_audit.pipeline import tool_version  # noqa: PLC0415
    from safety_audit.reports._fleet import middle, short_path  # noqa: PLC0415
    from safety_audit.reports._templates import environment, stylesheet  # noqa: PLC0415

    env = environment()
    env.filters["short"] = lambda text, n=60: middle(_printable(str(text)), n)
    env.filters["file"] = lambda path: short_path(_printable(str(path)))
    changes = [c for c in h.config_changes if c.test.flagged]
    recent = [p for p in h.primitives if p.recent is not None and p.recent.flagged]
    text = env.get_template(FLEET_HISTORY_TEMPLATE).render(
        h=h,
        figures=_figures(h),
        changes=changes,
        recent=recent,
        tool_version=tool_version(),
        css=stylesheet(),
        database=Path(str(h.database)).name,
    )
    write_bytes(path, text.encode("ascii", "xmlcharrefreplace"))
