"""Figures of the report, each built once as a matplotlib figure for both HTML and PDF.

A figure is a :class:`FigureSpec`: a size and a function that draws into a matplotlib
``Figure`` under constrained layout. The HTML renderer draws it into a figure of exactly that
size and serialises it to inline SVG (:func:`to_svg`); the PDF renderer draws the same function
into a page whose layout engine is confined to a rectangle of the same size, so the PDF shows
the same figure as vector graphics. Two figures are drawn: per skill, its safety state R over
the level bands above the supervisor's modes and its primitives' fault episodes, all on one
time axis; and the trajectory map.

This module imports matplotlib, so only the renderers import it, when called (STYLE habit 3).
SVG output is byte-deterministic: a fixed ``svg.hashsalt``, no date or creator metadata, text
drawn as paths (no font lookups in the browser), and element ids prefixed per figure so that
several figures can share one HTML document. Recorded text (topic names) goes through
:func:`~safety_audit.reports._text.clean` and mathtext is off, so no string changes the drawing.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import matplotlib as mpl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import blended_transform_factory

from safety_audit.errors import ReportError
from safety_audit.reports._format import fmt
from safety_audit.reports._text import FONT, clean

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from safety_audit.reports._data import FaultRow, ReportData, SkillView, TaskView

__all__ = [
    "BAND_COLOURS",
    "FIGURE_WIDTH_IN",
    "MODE_COLOURS",
    "FigureSpec",
    "figure_specs",
    "skill_figure",
    "style",
    "to_svg",
]

FIGURE_WIDTH_IN = 10.6
"""Width of every figure; the PDF's landscape A4 page holds it between its margins. [in]"""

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
    "UNKNOWN": "#444444",
}
"""Text colour of each level (and of a fault onset of that level on the map)."""

MODE_COLOURS = {
    "NORMAL": "#4caf50",
    "FAULT": "#ffb300",
    "ASSESSMENT": "#42a5f5",
    "RECONFIGURING": "#8e44ad",
    "ABORT": "#c62828",
}
"""Colour of each supervisor mode in the mode band (and in the report's tables)."""

PERSISTENCE_COLOURS = {"INTERMITTENT": "#f4b183", "PERMANENT": "#a3412f"}
"""Fill of a fault episode in the Gantt: light while intermittent, dark once permanent."""

SOURCE_HATCH = {"hardware": "", "software": "////", "unknown": "xx"}
"""Hatch of a fault episode by its source: plain hardware, striped software, crossed unknown."""

ODOMETRY_STYLE = ("#9e9e9e", 3.2)
"""Colour and width of the odometry: a broad grey path under the GNSS tracks."""

GNSS_COLOURS = ("#1565c0", "#00897b", "#6a1b9a", "#ef6c00")

THRESHOLD_COLOUR = "#1a3a6b"
S_COLOUR = "#00796b"
ABORT_COLOUR = "#c62828"
UNKNOWN_FILL = "#cfcfcf"
UNKNOWN_HATCH = "///"
PARTIAL_HATCH = ".."
TIME_LABEL = "mission time [s] (since the recording's first message)"

_SVG_START = re.compile(r"<svg\b")
_XMLNS = re.compile(r'\s+xmlns(?::xlink)?="[^"]*"')


@dataclass(frozen=True, slots=True)
class FigureSpec:
    """One figure: its size and how to draw it into a figure under constrained layout.

    Attributes:
        key: Unique name in the report (``skill-goto``, ``map``), also the SVG id prefix.
        height_in: Height. [in] (the width is :data:`FIGURE_WIDTH_IN`)
        draw: Draws the figure's axes into the given figure.
    """

    key: str
    height_in: float
    draw: Callable[[Figure], None]


@contextmanager
def style() -> Iterator[None]:
    """Apply the report's matplotlib settings for the duration of a rendering.

    Mathtext is off: recorded text is text. PDF fonts are embedded as TrueType (Type 42), whose
    text poppler and PDF readers extract word by word.
    """
    with mpl.rc_context(
        {
            "svg.hashsalt": HASH_SALT,
            "svg.fonttype": "path",
            "pdf.fonttype": 42,
            "font.family": FONT,
            "font.size": 9.0,
            "axes.titlesize": 10.0,
            "axes.labelsize": 9.5,
            "hatch.linewidth": 0.6,
            "path.simplify": False,
            "text.parse_math": False,
            "text.usetex": False,
        }
    ):
        yield


def figure_specs(data: ReportData) -> dict[str, FigureSpec]:
    """Every figure of the report: ``skill-<name>`` per skill, and ``map`` when it has tracks."""
    specs = {f"skill-{s.name}": _skill_spec(data, s, f"skill-{s.name}") for s in data.skills}
    if any(_track_points(t.east_m) for t in data.trajectory.tracks):
        specs["map"] = FigureSpec("map", 5.8, lambda fig: _draw_map(fig, data))
    return specs


def to_svg(spec: FigureSpec, prefix: str) -> str:
    """Draw a figure on its own and return it as an inline ``<svg>`` element.

    Args:
        spec: The figure.
        prefix: Prefix for every element id of the SVG, unique in the page.

    Returns:
        An ``<svg>`` element, without XML prolog or namespace declarations (inline SVG in
        HTML5 needs neither).
    """
    with style():
        fig = Figure(figsize=(FIGURE_WIDTH_IN, spec.height_in), layout="constrained")
        FigureCanvasAgg(fig)
        spec.draw(fig)
        buffer = io.StringIO()
        fig.savefig(
            buffer,
            format="svg",
            metadata={"Date": None, "Creator": None, "Format": None, "Type": None},
        )
    return _inline_svg(buffer.getvalue(), prefix)


def skill_figure(data: ReportData, skill: SkillView, figure_id: str) -> str:
    """Draw one skill's figure as inline SVG (see :func:`to_svg`)."""
    return to_svg(_skill_spec(data, skill, figure_id), figure_id)


# --- the skill figure: R over the level bands, the modes, the fault episodes -----------------


def _skill_spec(data: ReportData, skill: SkillView, key: str) -> FigureSpec:
    tasks = [t for t in data.tasks if t.name in skill.tasks]
    rows = max(len(tasks), 1)
    prims = max(len(skill.primitives), 1)
    height = 3.9 + 0.3 * rows + 0.3 * prims + 0.75
    return FigureSpec(key, height, lambda fig: _draw_skill(fig, data, skill, tasks))


def _draw_skill(fig: Figure, data: ReportData, skill: SkillView, tasks: Sequence[TaskView]) -> None:
    rows = max(len(tasks), 1)
    prims = max(len(skill.primitives), 1)
    ax, band, gantt, key = fig.subplots(
        4,
        1,
        gridspec_kw={
            "height_ratios": [6.0, 0.55 + 0.45 * rows, 0.55 + 0.45 * prims, 1.1],
        },
    )
    band.sharex(ax)
    gantt.sharex(ax)
    duration = max(data.mission.duration_s, 1e-3)
    cumulative = _cumulative(skill, tasks)
    values = [s.score for s in skill.steps if s.score is not None]
    values += [v for task in cumulative for _, v in task.s_steps]
    top = max([120.0, *values]) * (1.04 if cumulative else 1.0)
    ax.set_xlim(0.0, duration)
    _draw_bands(ax, data, top)
    _draw_unknown(ax, skill)
    if not skill.ran:
        ax.text(
            0.5,
            0.5,
            "not run: no score, no level",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=13,
            fontweight="bold",
            color="#333333",
            bbox={"facecolor": "white", "edgecolor": "#777777", "linestyle": "--"},
            zorder=6,
        )
    _draw_thresholds(ax, skill, tasks, top)
    _draw_score(ax, skill)
    _draw_s(ax, skill, cumulative)
    times = sorted({t.t_s for t in data.transitions if t.task in skill.tasks and t.t_s <= duration})
    _draw_transitions(ax, (band, gantt), times, top)
    _draw_abort(ax, (band, gantt), tasks, top)
    _draw_modes(band, tasks)
    _draw_gantt(gantt, skill, [f for f in data.faults if f.skill == skill.name], duration)
    ax.set_ylim(-0.025 * top, top)  # below 0, so that R = 0 shows above the axis
    ax.set_ylabel("safety state R of the skill [score]")
    for upper in (ax, band):
        upper.tick_params(axis="x", labelbottom=False)
    gantt.set_xlabel(TIME_LABEL)
    _legend_main(ax)
    _legend_key(key)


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
                facecolor=UNKNOWN_FILL,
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


THRESHOLD_LABEL = "threshold-label-"
"""The start of each threshold label's gid, numbered (an SVG id: unique in the figure)."""

_LABEL_PT = 8.5 * 1.25 + 2.0 * 1.0
"""Height of one threshold label: its font size, line spacing and box padding. [pt]"""


def spread(wanted: Sequence[float], gap: float, low: float = 0.0, high: float = 1.0) -> list[float]:
    """Place labels on one axis as near their wish as possible and at least ``gap`` apart.

    A 1-D repulsion: each label is pushed up off the one below it, then, if the top one is past
    ``high``, the stack is pushed down from there. Labels that cannot all fit between ``low``
    and ``high`` keep their gap and run below ``low`` rather than overlap.

    Args:
        wanted: Wished positions, ascending (axes fraction, say).
        gap: Least distance between two labels' positions (a label's height).
        low: Lowest position.
        high: Highest position (of a label's base).

    Returns:
        The positions, ascending, in the order of ``wanted``.
    """
    out: list[float] = []
    for w in wanted:
        out.append(max(w, out[-1] + gap) if out else max(w, low))
    if out and out[-1] > high:
        out[-1] = high
        for i in range(len(out) - 2, -1, -1):
            out[i] = min(out[i], out[i + 1] - gap)
    return out


def _threshold_value(value: float) -> str:
    """A threshold as its label shows it: whole scores as such, others to 3 places at most."""
    if float(value).is_integer():
        return fmt(value, 0)
    return f"{value:.3f}".rstrip("0").rstrip(".")


def _draw_thresholds(ax: Axes, skill: SkillView, tasks: Sequence[TaskView], top: float) -> None:
    """Draw each threshold's line, its label just above it, labels moved apart when close.

    Equal thresholds share one label (``Xcrit = Ycrit = 20``); close ones get one label each,
    spread in axes coordinates so that no two overlap (each names its value, so a label moved
    off its line still says which it is).
    """
    drawn = [(v, n) for v, n in sorted(_threshold_labels(skill, tasks).items()) if v <= top]
    low = -0.025 * top  # the axes' lower limit, as _draw_skill sets it
    fig = ax.figure
    height_in = fig.get_size_inches()[1] if isinstance(fig, Figure) else 4.0
    height_in *= ax.get_position().height
    # The axes' height before constrained layout, which only grows it here: a safe estimate.
    gap = _LABEL_PT / (72.0 * height_in)
    wanted = [(value - low) / (top - low) + 0.006 for value, _ in drawn]
    placed = zip(drawn, spread(wanted, gap, 0.0, 1.0 - gap), strict=True)
    for number, ((value, names), y) in enumerate(placed):
        ax.axhline(value, color=THRESHOLD_COLOUR, lw=1.0, ls=(0, (5, 3)), zorder=2)
        ax.text(
            0.004,
            y,
            clean(f"{' = '.join(names)} = {_threshold_value(value)}"),
            transform=ax.transAxes,
            va="bottom",
            ha="left",
            fontsize=8.5,
            color=THRESHOLD_COLOUR,
            zorder=6,
            gid=f"{THRESHOLD_LABEL}{number}",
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
            label=clean(f"S of task {task.name}"),
        )


def _draw_transitions(ax: Axes, below: Sequence[Axes], times: Sequence[float], top: float) -> None:
    for t in times:
        ax.axvline(t, color="#333333", lw=0.7, ls=":", zorder=3)
        for other in below:
            other.axvline(t, color="#222222", lw=0.7, ls=":", zorder=3)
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


def _draw_abort(ax: Axes, below: Sequence[Axes], tasks: Sequence[TaskView], top: float) -> None:
    for task in tasks:
        if task.abort_t_s is None:
            continue
        ax.axvline(task.abort_t_s, color=ABORT_COLOUR, lw=1.8, zorder=6)
        for other in below:
            other.axvline(task.abort_t_s, color=ABORT_COLOUR, lw=1.8, zorder=6)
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
    band.set_yticklabels([clean(f"mode ({t.name})") for t in tasks])
    band.tick_params(axis="y", length=0)


def _episode_parts(f: FaultRow, end_s: float) -> list[tuple[float, float, str]]:
    """(start, end, persistence) pieces of a fault episode: intermittent, then permanent."""
    stop = end_s if f.cleared_t_s is None else f.cleared_t_s
    if f.permanent_t_s is not None and f.raised_t_s < f.permanent_t_s < stop:
        return [
            (f.raised_t_s, f.permanent_t_s, "INTERMITTENT"),
            (f.permanent_t_s, stop, "PERMANENT"),
        ]
    return [(f.raised_t_s, stop, f.persistence)]


def _draw_gantt(gantt: Axes, skill: SkillView, faults: Sequence[FaultRow], end_s: float) -> None:
    """One row per primitive: its UNKNOWN intervals and its fault episodes."""
    names = list(skill.primitives) or sorted({f.primitive for f in faults})
    row_of = {name: k for k, name in enumerate(names)}
    for u in skill.unknown:
        if u.primitive in row_of and u.end_t_s > u.start_t_s:
            gantt.broken_barh(
                [(u.start_t_s, u.end_t_s - u.start_t_s)],
                (row_of[u.primitive] - 0.42, 0.84),
                facecolors=UNKNOWN_FILL,
                edgecolor="#555555",
                hatch=UNKNOWN_HATCH,
                lw=0,
                zorder=1,
            )
    # One collection per (persistence, source): a long mission's hundreds of episodes stay cheap.
    groups: dict[tuple[str, str], list[tuple[int, float, float]]] = {}
    for f in faults:
        if f.primitive not in row_of:
            continue
        for start, stop, persistence in _episode_parts(f, end_s):
            # An episode shorter than the line width still shows as a sliver.
            width = max(stop - start, end_s * 0.0015)
            groups.setdefault((persistence, f.source), []).append(
                (row_of[f.primitive], start, width)
            )
    for (persistence, source), bars in sorted(groups.items()):
        for row in sorted({r for r, _, _ in bars}):
            gantt.broken_barh(
                [(s, w) for r, s, w in bars if r == row],
                (row - 0.32, 0.64),
                facecolors=PERSISTENCE_COLOURS.get(persistence, "#888888"),
                edgecolor="#222222",
                hatch=SOURCE_HATCH.get(source, ""),
                lw=0.5,
                zorder=4,
            )
    gantt.set_ylim(max(len(names), 1) - 0.5, -0.5)
    gantt.set_yticks(range(len(names)))
    gantt.set_yticklabels([clean(f"faults: {n}") for n in names])
    gantt.tick_params(axis="y", length=0)
    gantt.grid(axis="x", color="#dddddd", lw=0.6)
    gantt.set_axisbelow(True)


def _legend_main(ax: Axes) -> None:
    handles = [
        Line2D([], [], color="#111111", lw=2.2, label="R, safety state of the skill"),
        Patch(facecolor=UNKNOWN_FILL, edgecolor="#555555", hatch=UNKNOWN_HATCH, label="UNKNOWN"),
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


def _legend_key(key: Axes) -> None:
    """The colour keys of the mode band and the fault rows: one legend, a row for each."""
    key.set_axis_off()
    modes = [
        Patch(facecolor=colour, edgecolor="none", label=f"mode {mode.capitalize()}")
        for mode, colour in MODE_COLOURS.items()
    ]
    edge = "#222222"
    episodes = [
        Patch(facecolor=PERSISTENCE_COLOURS["INTERMITTENT"], edgecolor=edge, label="intermittent"),
        Patch(facecolor=PERSISTENCE_COLOURS["PERMANENT"], edgecolor=edge, label="permanent"),
        Patch(facecolor="white", edgecolor=edge, label="hardware"),
        Patch(facecolor="white", edgecolor=edge, hatch=SOURCE_HATCH["software"], label="software"),
        Patch(
            facecolor="white", edgecolor=edge, hatch=SOURCE_HATCH["unknown"], label="unknown source"
        ),
    ]
    # Legends fill column by column: interleaved, the modes make the first row.
    handles = [h for pair in zip(modes, episodes, strict=True) for h in pair]
    key.legend(
        handles=handles,
        title="supervisor mode (first row); fault episode: persistence by fill, source by hatch",
        loc="upper left",
        bbox_to_anchor=(0.0, 1.0),
        ncol=len(modes),
        frameon=False,
        fontsize=8.5,
        title_fontsize=8.5,
        alignment="left",
        borderaxespad=0.0,
    )


# --- the trajectory map ----------------------------------------------------------------------


def _track_points(values: Sequence[float]) -> int:
    return sum(1 for v in values if not math.isnan(v))


def _draw_map(fig: Figure, data: ReportData) -> None:
    ax = fig.subplots(1, 1)
    view = data.trajectory
    gnss = 0
    for track in view.tracks:
        if not _track_points(track.east_m):
            continue
        label = clean(f"{track.signal} ({track.kind}, {track.topic})")
        if len(label) > 60:
            label = label[:59] + "\N{HORIZONTAL ELLIPSIS}"
        if track.kind == "odometry":
            colour, lw = ODOMETRY_STYLE
            ls: str | tuple[int, tuple[int, int]] = "-"
            zorder = 2
        else:
            colour = GNSS_COLOURS[gnss % len(GNSS_COLOURS)]
            ls = (0, (4, 2)) if gnss % 2 else "-"
            lw = 1.0
            zorder = 3
            gnss += 1
        ax.plot(track.east_m, track.north_m, color=colour, ls=ls, lw=lw, zorder=zorder, label=label)
    ref = next((t for t in view.tracks if t.signal == view.reference), None)
    if ref is not None:
        points = [
            (e, n)
            for e, n in zip(ref.east_m, ref.north_m, strict=True)
            if not (math.isnan(e) or math.isnan(n))
        ]
        if points:
            ax.plot(
                *points[0],
                marker="o",
                ms=9,
                mfc="white",
                mec="#111111",
                mew=1.6,
                ls="none",
                zorder=6,
                label="start",
            )
            ax.plot(
                *points[-1],
                marker="s",
                ms=8,
                mfc="#111111",
                mec="#111111",
                ls="none",
                zorder=6,
                label="end",
            )
    modes = [m for m in view.markers if m.kind == "mode"]
    for mode, colour in MODE_COLOURS.items():
        these = [m for m in modes if m.label == mode]
        if these:
            ax.scatter(
                [m.east_m for m in these],
                [m.north_m for m in these],
                s=46,
                c=colour,
                edgecolors="#111111",
                linewidths=0.7,
                zorder=7,
                label=f"entered {mode.capitalize()}",
            )
    faults = [m for m in view.markers if m.kind == "fault"]
    if faults:
        ax.scatter(
            [m.east_m for m in faults],
            [m.north_m for m in faults],
            s=60,
            marker="x",
            c=[BAND_TEXT.get(m.colour_key, "#444444") for m in faults],
            linewidths=1.8,
            zorder=8,
            label="fault raised (colour: its level)",
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.grid(color="#dddddd", lw=0.6)
    ax.set_axisbelow(True)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8.5)


def _inline_svg(svg: str, prefix: str) -> str:
    """Turn a matplotlib SVG document into an element safe to inline in one HTML page."""
    start = _SVG_START.search(svg)
    if start is None:  # pragma: no cover - matplotlib always writes an <svg> root
        msg = "matplotlib produced no <svg> element; check the matplotlib installation"
        raise ReportError(msg)
    # matplotlib repeats each text drawn as paths in a comment, escaped (no "--", "<" or ">").
    body = _XMLNS.sub("", svg[start.start() :])
    body = body.replace(' id="', f' id="{prefix}')
    body = body.replace("url(#", f"url(#{prefix}")
    body = body.replace('xlink:href="#', f'xlink:href="#{prefix}')
    return body.strip() + "\n"
