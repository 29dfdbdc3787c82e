"""Figures of the HTML report: a skill's safety state over time above the supervisor's modes.

This module imports matplotlib, so only the renderer imports it, when called (STYLE habit 3).
Output is
inline SVG that is byte-deterministic: a fixed ``svg.hashsalt``, no date or creator metadata,
text drawn as paths (no font lookups in the browser), and element ids prefixed per figure so
that several figures can share one HTML document.
"""

from __future__ import annotations

import io
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING

import matplotlib as mpl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from safety_audit.errors import ReportError
from safety_audit.reports._format import fmt

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from safety_audit.reports._data import ReportData, SkillView, TaskView

__all__ = ["BAND_COLOURS", "MODE_COLOURS", "skill_figure"]

HASH_SALT = "safety-audit-report"
"""Fixed salt of matplotlib's SVG ids, so the same figure always gets the same ids."""

BAND_COLOURS = {
    "HIGH": "#dcefd6",
    "MEDIUM": "#eef3c2",
    "WEAK": "#fbeab6",
    "SERIOUS": "#f8d2ae",
    "FATAL": "#f2b8b2",
}
"""Background of each safety level's score band: pale, so the R line and the modes stand out."""

BAND_TEXT = {
    "HIGH": "#2f6b2a",
    "MEDIUM": "#5d6b14",
    "WEAK": "#7a5a00",
    "SERIOUS": "#8a4300",
    "FATAL": "#8e1b12",
}

MODE_COLOURS = {
    "NORMAL": "#4caf50",
    "FAULT": "#ffb300",
    "ASSESSMENT": "#42a5f5",
    "RECONFIGURING": "#8e44ad",
    "ABORT": "#c62828",
}
"""Colour of each supervisor mode in the mode band (and in the report's tables)."""

THRESHOLD_COLOUR = "#1a3a6b"
S_COLOUR = "#00796b"
ABORT_COLOUR = "#c62828"
UNKNOWN_HATCH = "///"
PARTIAL_HATCH = ".."

_SVG_START = re.compile(r"<svg\b")
_XMLNS = re.compile(r'\s+xmlns(?::xlink)?="[^"]*"')


def skill_figure(data: ReportData, skill: SkillView, figure_id: str) -> str:
    """Draw one skill's safety state R over the level bands, with its tasks' modes below.

    Args:
        data: The report data (bands, tasks, thresholds, transitions).
        skill: The skill to draw.
        figure_id: Prefix for every element id of the SVG, unique in the page.

    Returns:
        An ``<svg>`` element, without XML prolog or namespace declarations (inline SVG in
        HTML5 needs neither).
    """
    tasks = [t for t in data.tasks if t.name in skill.tasks]
    with mpl.rc_context(
        {
            "svg.hashsalt": HASH_SALT,
            "svg.fonttype": "path",
            "font.family": "DejaVu Sans",
            "font.size": 9.0,
            "axes.titlesize": 10.0,
            "axes.labelsize": 9.5,
            "hatch.linewidth": 0.6,
            "path.simplify": False,
        }
    ):
        fig = Figure(figsize=(11.0, 4.9 + 0.3 * max(len(tasks), 1)), layout="constrained")
        FigureCanvasAgg(fig)
        rows = max(len(tasks), 1)
        ax, band = fig.subplots(
            2,
            1,
            sharex=True,
            gridspec_kw={"height_ratios": [7.0, 0.55 + 0.45 * rows]},
        )
        duration = max(data.mission.duration_s, 1e-3)
        cumulative = _cumulative(skill, tasks)
        values = [s.score for s in skill.steps if s.score is not None]
        values += [v for task in cumulative for _, v in task.s_steps]
        top = max([120.0, *values]) * (1.04 if cumulative else 1.0)
        ax.set_xlim(0.0, duration)
        _draw_bands(ax, data, top)
        _draw_unknown(ax, skill)
        _draw_thresholds(ax, skill, tasks, top)
        _draw_score(ax, skill)
        _draw_s(ax, skill, cumulative)
        times = sorted(
            {t.t_s for t in data.transitions if t.task in skill.tasks and t.t_s <= duration}
        )
        _draw_transitions(ax, band, times, top)
        _draw_abort(ax, band, tasks, top)
        _draw_modes(band, tasks)
        ax.set_ylim(-0.025 * top, top)  # below 0, so that R = 0 shows above the axis
        ax.set_ylabel("safety state R of the skill [score]")
        band.set_xlabel("mission time [s] (since the recording's first message)")
        _legend_main(ax)
        buffer = io.StringIO()
        fig.savefig(
            buffer,
            format="svg",
            metadata={"Date": None, "Creator": None, "Format": None, "Type": None},
        )
    return _inline_svg(buffer.getvalue(), figure_id)


def _draw_bands(ax: Axes, data: ReportData, top: float) -> None:
    side = blended_transform_factory(ax.transAxes, ax.transData)
    ticks = [0.0]
    for band in data.bands:
        high = top if band.level == "FATAL" else band.high
        ax.axhspan(band.low, high, facecolor=BAND_COLOURS[band.level], lw=0, zorder=0)
        ax.text(
            1.008,
            (band.low + min(high, top)) / 2.0,
            band.label,
            transform=side,
            va="center",
            ha="left",
            fontsize=9,
            color=BAND_TEXT[band.level],
            fontweight="bold",
        )
        ticks.append(min(band.high, top))
    ax.set_yticks(ticks)
    ax.set_yticklabels([fmt(t, 0) for t in ticks])
    ax.grid(axis="x", color="#ffffff", lw=0.8, alpha=0.7)


def _draw_unknown(ax: Axes, skill: SkillView) -> None:
    for step in skill.steps:
        if step.end_t_s <= step.t_s:
            continue
        if step.unknown:
            ax.axvspan(
                step.t_s,
                step.end_t_s,
                facecolor="#cfcfcf",
                edgecolor="#555555",
                hatch=UNKNOWN_HATCH,
                lw=0,
                zorder=1,
            )
        elif step.partial_unknown:
            ax.axvspan(
                step.t_s,
                step.end_t_s,
                facecolor="none",
                edgecolor="#777777",
                hatch=PARTIAL_HATCH,
                lw=0,
                zorder=1,
            )


def _threshold_labels(skill: SkillView, tasks: Sequence[TaskView]) -> dict[float, list[str]]:
    """Threshold value to the names drawn at it; S thresholds say so when S is not R."""
    out: dict[float, list[str]] = {}
    for task in tasks:
        th = task.thresholds
        s_is_r = task.counted == (skill.name,)
        on_s = "" if s_is_r else " on S"
        where = f" [{task.name}]" if len(tasks) > 1 else ""
        pairs = [
            ("Zcrit", th.zcrit, ""),
            ("ZZcrit", th.zzcrit, on_s),
            ("Zmin", th.zmin, on_s),
            ("Xcrit", th.xcrit, on_s),
            ("Ycrit", th.ycrit, on_s),
        ]
        for name, value, suffix in pairs:
            label = f"{name}{suffix}{where}"
            names = out.setdefault(value, [])
            if label not in names:
                names.append(label)
    return out


def _draw_thresholds(ax: Axes, skill: SkillView, tasks: Sequence[TaskView], top: float) -> None:
    side = blended_transform_factory(ax.transAxes, ax.transData)
    for value, names in sorted(_threshold_labels(skill, tasks).items()):
        if value > top:
            continue
        ax.axhline(value, color=THRESHOLD_COLOUR, lw=1.0, ls=(0, (5, 3)), zorder=2)
        ax.text(
            0.004,
            value + top * 0.006,
            f"{' = '.join(names)} = {fmt(value, 0)}",
            transform=side,
            va="bottom",
            ha="left",
            fontsize=8.5,
            color=THRESHOLD_COLOUR,
            zorder=6,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.75, "pad": 1.0},
        )


def _draw_score(ax: Axes, skill: SkillView) -> None:
    if not skill.steps:
        return
    xs = [s.t_s for s in skill.steps] + [skill.steps[-1].end_t_s]
    ys = [float("nan") if s.score is None else s.score for s in skill.steps]
    ys.append(ys[-1])
    ax.step(xs, ys, where="post", color="#111111", lw=2.2, zorder=5)


def _cumulative(skill: SkillView, tasks: Sequence[TaskView]) -> list[TaskView]:
    """Return the tasks whose S counts this skill and is not just this skill's R."""
    return [
        t for t in tasks if skill.name in t.counted and t.counted != (skill.name,) and t.s_steps
    ]


def _draw_s(ax: Axes, skill: SkillView, tasks: Sequence[TaskView]) -> None:
    """Draw each task's cumulative S (the thresholds other than Zcrit apply to it)."""
    end = skill.steps[-1].end_t_s if skill.steps else 0.0
    for task in tasks:
        xs = [t for t, _ in task.s_steps] + [end]
        ys = [s for _, s in task.s_steps]
        ys.append(ys[-1])
        ax.step(
            xs,
            ys,
            where="post",
            color=S_COLOUR,
            lw=1.6,
            ls="-.",
            zorder=4,
            label=f"S of task {task.name}",
        )


def _draw_transitions(ax: Axes, band: Axes, times: Sequence[float], top: float) -> None:
    for t in times:
        ax.axvline(t, color="#333333", lw=0.7, ls=":", zorder=3)
        band.axvline(t, color="#222222", lw=0.7, ls=":", zorder=3)
    if times:
        ax.plot(
            list(times),
            [top] * len(times),
            ls="none",
            marker="v",
            ms=7,
            color="#333333",
            clip_on=False,
            zorder=7,
        )


def _draw_abort(ax: Axes, band: Axes, tasks: Sequence[TaskView], top: float) -> None:
    for task in tasks:
        if task.abort_t_s is None:
            continue
        ax.axvline(task.abort_t_s, color=ABORT_COLOUR, lw=1.8, zorder=6)
        band.axvline(task.abort_t_s, color=ABORT_COLOUR, lw=1.8, zorder=6)
        late = task.abort_t_s > ax.get_xlim()[1] / 2.0
        ax.text(
            task.abort_t_s,
            top * 0.965,
            f" ABORT at {fmt(task.abort_t_s)} s ",
            va="top",
            ha="right" if late else "left",
            fontsize=9,
            fontweight="bold",
            color="white",
            zorder=8,
            bbox={"facecolor": ABORT_COLOUR, "edgecolor": "none", "pad": 2.0},
        )


def _draw_modes(band: Axes, tasks: Sequence[TaskView]) -> None:
    for row, task in enumerate(tasks):
        for m in task.modes:
            if m.end_t_s > m.start_t_s:
                band.broken_barh(
                    [(m.start_t_s, m.end_t_s - m.start_t_s)],
                    (row - 0.4, 0.8),
                    facecolors=MODE_COLOURS[m.mode],
                    edgecolor="none",
                )
    rows = max(len(tasks), 1)
    band.set_ylim(rows - 0.5, -0.5)
    band.set_yticks(range(len(tasks)))
    band.set_yticklabels([f"mode ({t.name})" for t in tasks])
    band.tick_params(axis="y", length=0)
    handles = [
        Patch(facecolor=colour, edgecolor="none", label=mode.capitalize())
        for mode, colour in MODE_COLOURS.items()
    ]
    band.legend(
        handles=handles,
        title="supervisor mode",
        loc="upper left",
        bbox_to_anchor=(0.0, -0.75 if rows == 1 else -0.45),
        ncol=len(handles),
        frameon=False,
        fontsize=9,
        title_fontsize=9,
        alignment="left",
    )


def _legend_main(ax: Axes) -> None:
    handles = [
        Line2D([], [], color="#111111", lw=2.2, label="R, safety state of the skill"),
        Patch(facecolor="#cfcfcf", edgecolor="#555555", hatch=UNKNOWN_HATCH, label="R UNKNOWN"),
        Patch(
            facecolor="white",
            edgecolor="#777777",
            hatch=PARTIAL_HATCH,
            label="some primitive UNKNOWN",
        ),
        Line2D([], [], color=THRESHOLD_COLOUR, lw=1.0, ls=(0, (5, 3)), label="threshold"),
        Line2D([], [], color="#333333", lw=0.7, ls=":", marker="v", ms=6, label="mode transition"),
    ]
    handles += [h for h in ax.get_lines() if not str(h.get_label()).startswith("_")]
    ax.legend(
        handles=handles,
        loc="lower left",
        bbox_to_anchor=(0.0, 1.0),
        ncol=len(handles) if len(handles) <= 5 else (len(handles) + 1) // 2,
        frameon=False,
        fontsize=8.5,
        borderaxespad=0.3,
    )


def _inline_svg(svg: str, prefix: str) -> str:
    """Turn a matplotlib SVG document into an element safe to inline in one HTML page."""
    start = _SVG_START.search(svg)
    if start is None:  # pragma: no cover - matplotlib always writes an <svg> root
        msg = "matplotlib produced no <svg> element; check the matplotlib installation"
        raise ReportError(msg)
    body = _XMLNS.sub("", svg[start.start() :])
    body = body.replace(' id="', f' id="{prefix}')
    body = body.replace("url(#", f"url(#{prefix}")
    body = body.replace('xlink:href="#', f'xlink:href="#{prefix}')
    return body.strip() + "\n"
