"""Stage two of the report, on paper: report data rendered into a paginated PDF.

The PDF has the HTML report's sections, in the same order and under the same headings, with the
same figures drawn as vector graphics: each figure's drawing function (see ``_figures``) draws
into the page itself, its constrained layout confined to a rectangle of the figure's size.
Text, tables and the verdict banner are laid out by a small flow layout over landscape A4 pages
drawn with matplotlib's PDF backend, so no dependency beyond the one the figures need.

Recorded text is untrusted here too. Nothing needs escaping in a PDF, but a string must not
break the layout: every string is cleaned (characters the font lacks become escapes, mathtext
is off) and wrapped by its measured width, a word longer than its column is broken, and a table
cell keeps at most :data:`MAX_CELL_LINES` lines.

The bytes are deterministic: no creation date, a fixed creator and producer, fonts embedded as
subset TrueType, and the timestamp shown is the one the HTML report shows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.reports._data import NOT_RUN, UNKNOWN
from safety_audit.reports._format import display, factor_label, fmt

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure

    from safety_audit.reports._data import ReportData, SkillView
    from safety_audit.reports._figures import FigureSpec

__all__ = ["MAX_CELL_LINES", "PAGE_SIZE_IN", "render_pdf"]

PAGE_SIZE_IN = (11.69, 8.27)
"""Landscape A4. [in]"""

MAX_CELL_LINES = 8
"""Lines a table cell keeps; longer text ends in an ellipsis (the JSON result has it all)."""

_PT = 72.0
_MARGIN_X = (PAGE_SIZE_IN[0] * _PT - 10.6 * _PT) / 2.0
_MARGIN_TOP = 28.0
_MARGIN_BOTTOM = 34.0
_BODY = 8.6
_SMALL = 7.6
_LEADING = 1.28
_INK = "#1d1f23"
_MUTED = "#5b6270"
_LINE = "#d5d9e0"
_HEAD_BG = "#eef0f4"
_ZEBRA = "#f6f7f9"

_BANNERS = {
    "abort": ("#fdecec", "#b3141b", "#b3141b"),
    "ok": ("#e8f5eb", "#1f7a33", "#1f7a33"),
    "unassessable": ("#fff4d6", "#c08a00", "#8a5a00"),
    "nothing": ("#ececec", "#555555", "#333333"),
}
"""Verdict banner: background, bar and headline colours, as the HTML stylesheet has them."""

MODE_TEXT = {
    "NORMAL": "#ffffff",
    "FAULT": "#222222",
    "ASSESSMENT": "#0b2540",
    "RECONFIGURING": "#ffffff",
    "ABORT": "#ffffff",
}


@dataclass(frozen=True, slots=True)
class Cell:
    """A table cell: its text and, for level and mode chips, its colours."""

    text: str
    bg: str | None = None
    fg: str | None = None
    bold: bool = False


@dataclass(frozen=True, slots=True)
class Col:
    """A table column: heading, relative width, alignment and font."""

    title: str
    weight: float
    align: str = "left"
    mono: bool = False


def _level(level: str) -> Cell:
    from safety_audit.reports._figures import BAND_COLOURS, BAND_TEXT  # noqa: PLC0415

    if level == NOT_RUN:
        return Cell("not run", "#ffffff", "#555555", True)
    return Cell(level, BAND_COLOURS.get(level, "#e6e6e6"), BAND_TEXT.get(level, "#333333"), True)


def _mode(mode: str) -> Cell:
    from safety_audit.reports._figures import MODE_COLOURS  # noqa: PLC0415

    return Cell(mode, MODE_COLOURS.get(mode, "#9e9e9e"), MODE_TEXT.get(mode, "#ffffff"), True)


class _Flow:
    """Pages filled from the top: headings, paragraphs, key-value lists, tables, figures."""

    def __init__(self, pdf: PdfPages, footer: str) -> None:
        self._pdf = pdf
        self._footer = footer
        self._page: Figure | None = None
        self._has_figure = False
        self._number = 0
        self._y = 0.0
        self.width = PAGE_SIZE_IN[0] * _PT - 2 * _MARGIN_X
        self._height = PAGE_SIZE_IN[1] * _PT

    # --- pages ---------------------------------------------------------------------------

    @property
    def _bottom(self) -> float:
        return self._height - _MARGIN_BOTTOM

    def _current(self) -> Figure:
        if self._page is None:
            self.new_page()
        assert self._page is not None
        return self._page

    def new_page(self) -> None:
        from matplotlib.figure import Figure  # noqa: PLC0415

        self.finish()
        self._page = Figure(figsize=PAGE_SIZE_IN)
        self._has_figure = False
        self._number += 1
        self._y = _MARGIN_TOP
        self._put(_MARGIN_X, self._height - 18.0, self._footer, _SMALL, colour=_MUTED)
        self._put(
            _MARGIN_X + self.width,
            self._height - 18.0,
            f"page {self._number}",
            _SMALL,
            colour=_MUTED,
            ha="right",
        )

    def finish(self) -> None:
        if self._page is not None:
            self._pdf.savefig(self._page)  # type: ignore[no-untyped-call]
            self._page = None

    def room(self, height: float) -> None:
        """Start a new page unless ``height`` points fit below the cursor."""
        if self._page is None or self._y + height > self._bottom:
            self.new_page()

    def keep_with_figure(self, height: float) -> None:
        """Start a new page unless a figure and ``height`` points in all fit on this one."""
        if self._has_figure:
            self.new_page()
        else:
            self.room(height)

    # --- drawing primitives --------------------------------------------------------------

    def _put(
        self,
        x: float,
        y: float,
        text: str,
        size: float,
        *,
        colour: str = _INK,
        bold: bool = False,
        mono: bool = False,
        ha: str = "left",
    ) -> None:
        """Draw text with its top at ``y`` points from the page top."""
        from safety_audit.reports._text import FONT, MONO  # noqa: PLC0415

        if not text.strip():
            return  # an empty cell draws nothing, and costs nothing

        page = self._current()
        page.text(
            x / (PAGE_SIZE_IN[0] * _PT),
            1.0 - y / self._height,
            text,
            fontsize=size,
            fontfamily=MONO if mono else FONT,
            fontweight="bold" if bold else "normal",
            color=colour,
            ha=ha,
            va="top",
            linespacing=_LEADING,
            parse_math=False,
        )

    def _rect(self, x: float, y: float, w: float, h: float, colour: str) -> None:
        from matplotlib.patches import Rectangle  # noqa: PLC0415

        page = self._current()
        W, H = PAGE_SIZE_IN[0] * _PT, self._height  # noqa: N806
        page.add_artist(
            Rectangle(
                (x / W, 1.0 - (y + h) / H),
                w / W,
                h / H,
                transform=page.transFigure,
                facecolor=colour,
                edgecolor="none",
                zorder=0,
            )
        )

    @staticmethod
    def lines(
        text: str,
        width: float,
        size: float,
        *,
        mono: bool = False,
        bold: bool = False,
        max_lines: int | None = None,
    ) -> list[str]:
        from safety_audit.reports._text import FONT, MONO, clean, wrap  # noqa: PLC0415

        family = MONO if mono else FONT
        return wrap(clean(text, family), width, size, family, bold=bold, max_lines=max_lines)

    # --- blocks --------------------------------------------------------------------------

    def heading(self, text: str, level: int = 2) -> None:
        size = {1: 17.0, 2: 13.5, 3: 11.0, 4: 9.8}[level]
        keep = {1: 60.0, 2: 110.0, 3: 80.0, 4: 60.0}[level]
        self.room(keep)
        self._y += 8.0 if level <= 2 else 5.0
        for line in self.lines(text, self.width, size, bold=True):
            self._put(_MARGIN_X, self._y, line, size, bold=True)
            self._y += size * _LEADING
        if level <= 2:
            self._rect(_MARGIN_X, self._y, self.width, 1.2, _LINE)
            self._y += 5.0
        else:
            self._y += 2.0

    def para(
        self,
        text: str,
        *,
        size: float = _BODY,
        colour: str = _INK,
        mono: bool = False,
        bold: bool = False,
        indent: float = 0.0,
    ) -> None:
        lines = self.lines(text, self.width - indent, size, mono=mono, bold=bold)
        step = size * _LEADING
        while lines:
            self.room(step)
            fit = max(1, int((self._bottom - self._y) // step))
            chunk, lines = lines[:fit], lines[fit:]
            self._put(
                _MARGIN_X + indent,
                self._y,
                "\n".join(chunk),
                size,
                colour=colour,
                mono=mono,
                bold=bold,
            )
            self._y += step * len(chunk)
        self._y += 3.0

    def kv(self, pairs: Sequence[tuple[str, str]], *, mono_values: bool = False) -> None:
        label_w = 118.0
        step = _BODY * _LEADING
        for label, value in pairs:
            lines = self.lines(value, self.width - label_w, _BODY, mono=mono_values)
            lines = lines[: MAX_CELL_LINES * 2]
            self.room(step * min(len(lines), 4))
            self._put(_MARGIN_X, self._y, label, _BODY, bold=True)
            while lines:
                self.room(step)
                fit = max(1, int((self._bottom - self._y) // step))
                chunk, lines = lines[:fit], lines[fit:]
                self._put(_MARGIN_X + label_w, self._y, "\n".join(chunk), _BODY, mono=mono_values)
                self._y += step * len(chunk)
        self._y += 3.0

    def table(self, cols: Sequence[Col], rows: Sequence[Sequence[Cell | str]]) -> None:
        total = sum(c.weight for c in cols)
        widths = [self.width * c.weight / total for c in cols]
        pad = 4.0
        size = _SMALL
        step = size * _LEADING

        def header() -> None:
            height = step + 2 * pad
            self._rect(_MARGIN_X, self._y, self.width, height, _HEAD_BG)
            x = _MARGIN_X
            for col, w in zip(cols, widths, strict=True):
                title = self.lines(col.title, w - 2 * pad, size, bold=True, max_lines=1)[0]
                tx = x + w - pad if col.align == "right" else x + pad
                self._put(tx, self._y + pad, title, size, bold=True, ha=col.align)
                x += w
            self._y += height

        self.room(2 * (step + 2 * pad))
        header()
        for k, row in enumerate(rows):
            cells = [c if isinstance(c, Cell) else Cell(c) for c in row]
            wrapped = [
                self.lines(
                    cell.text,
                    w - 2 * pad - (6.0 if cell.bg else 0.0),
                    size,
                    mono=col.mono,
                    bold=cell.bold,
                    max_lines=MAX_CELL_LINES,
                )
                for cell, col, w in zip(cells, cols, widths, strict=True)
            ]
            height = step * max(len(w) for w in wrapped) + 2 * pad
            if self._y + height > self._bottom:
                self.new_page()
                header()
            if k % 2:
                self._rect(_MARGIN_X, self._y, self.width, height, _ZEBRA)
            x = _MARGIN_X
            for cell, col, w, lines in zip(cells, cols, widths, wrapped, strict=True):
                if cell.bg is not None and cell.text:
                    from safety_audit.reports._text import FONT, text_width_pt  # noqa: PLC0415

                    chip = text_width_pt(lines[0], size, FONT, bold=True) + 6.0
                    cx = x + w - pad - chip if col.align == "right" else x + pad
                    self._rect(cx, self._y + pad - 1.0, chip, step + 1.0, cell.bg)
                    self._put(
                        cx + 3.0, self._y + pad, lines[0], size, colour=cell.fg or _INK, bold=True
                    )
                else:
                    tx = x + w - pad if col.align == "right" else x + pad
                    self._put(
                        tx,
                        self._y + pad,
                        "\n".join(lines),
                        size,
                        mono=col.mono,
                        bold=cell.bold,
                        colour=cell.fg or _INK,
                        ha=col.align,
                    )
                x += w
            self._y += height
            self._rect(_MARGIN_X, self._y - 0.5, self.width, 0.5, _LINE)
        self._y += 6.0

    def figure(self, spec: FigureSpec) -> None:
        """Draw a figure at the cursor, on a page of its own layout (one figure per page)."""
        from matplotlib.layout_engine import ConstrainedLayoutEngine  # noqa: PLC0415

        from safety_audit.reports._figures import FIGURE_WIDTH_IN  # noqa: PLC0415

        height = spec.height_in * _PT
        if self._has_figure or self._page is None or self._y + height > self._bottom:
            self.new_page()
        page = self._current()
        W, H = PAGE_SIZE_IN[0] * _PT, self._height  # noqa: N806
        rect = (
            _MARGIN_X / W,
            1.0 - (self._y + height) / H,
            FIGURE_WIDTH_IN * _PT / W,
            height / H,
        )
        page.set_layout_engine(ConstrainedLayoutEngine(rect=rect))
        spec.draw(page)
        self._has_figure = True
        self._y += height + 4.0

    def banner(
        self, headline: str, sub: Sequence[str], facts: Sequence[tuple[str, str]], status: str
    ) -> None:
        bg, bar, ink = _BANNERS[status]
        sub_lines = [ln for text in sub for ln in self.lines(text, self.width - 30.0, 10.0)]
        fact_lines = [
            (label, self.lines(value, self.width - 130.0, _BODY, mono=True, max_lines=2))
            for label, value in facts
        ]
        height = (
            16.0
            + 24.0
            + 12.5 * len(sub_lines)
            + sum(_BODY * _LEADING * len(v) for _, v in fact_lines)
            + 12.0
        )
        self.room(height)
        top = self._y
        self._rect(_MARGIN_X, top, self.width, height, bg)
        self._rect(_MARGIN_X, top, 9.0, height, bar)
        y = top + 12.0
        self._put(_MARGIN_X + 22.0, y, headline, 20.0, colour=ink, bold=True)
        y += 28.0
        for line in sub_lines:
            self._put(_MARGIN_X + 22.0, y, line, 10.0)
            y += 12.5
        y += 4.0
        for label, values in fact_lines:
            self._put(_MARGIN_X + 22.0, y, label, _BODY, bold=True)
            self._put(_MARGIN_X + 130.0, y, "\n".join(values), _BODY, mono=True)
            y += _BODY * _LEADING * len(values)
        self._y = top + height + 10.0


# --- the report's sections, in the HTML report's order ---------------------------------------


def _verdict(flow: _Flow, data: ReportData) -> None:
    v, p = data.verdict, data.provenance
    worst = v.worst_level
    if v.nothing_assessed:
        worst += " (nothing assessed: cannot tell)"
    elif worst == UNKNOWN:
        worst += " (missing data is not safety)"
    facts = [("Worst level", worst)]
    if v.not_run:
        facts.append(("Not run", ", ".join(v.not_run)))
    facts += [
        ("Final mode", f"{v.final_mode}, on no data" if v.nothing_assessed else v.final_mode),
        (
            "Recording",
            f"{p.recording_path} ({p.recording_format}, {fmt(data.mission.duration_s)} s)",
        ),
    ]
    if v.status == "abort":
        task = f" (task {v.abort_task})" if v.abort_task else ""
        sub = [f"The fault supervisor would have aborted the mission{task}: {v.abort_reason}"]
        flow.banner(f"ABORT at {fmt(v.abort_t_s)} s", sub, facts, "abort")
    elif v.status == "ok":
        sub = [
            "The fault supervisor would not have aborted the mission, and every skill was "
            "assessed over the whole recording."
        ]
        flow.banner("No abort", sub, facts, "ok")
    elif v.nothing_assessed:
        first = (
            "No skill could be assessed at any time: this report says nothing about the "
            "mission's safety. No score, no level and no mode below is a finding of safety:"
        )
        sub = [first, *(f"\N{BULLET} {reason}" for reason in v.not_assessed)]
        flow.banner("CANNOT TELL: NOTHING ASSESSED", sub, facts, "nothing")
    else:
        first = (
            "No abort was found in the parts that could be assessed, but missing data is "
            "not safety:"
        )
        sub = [first, *(f"\N{BULLET} {reason}" for reason in v.not_assessed)]
        flow.banner("NOT FULLY ASSESSABLE", sub, facts, "unassessable")
    if v.status == "abort" and not v.assessable:
        sub = [
            "Parts of the recording could not be assessed; there, the absence of a finding "
            "means nothing:",
            *(f"\N{BULLET} {reason}" for reason in v.not_assessed),
        ]
        flow.banner("NOT FULLY ASSESSABLE", sub, [], "unassessable")


def _integrity(flow: _Flow, data: ReportData) -> None:
    flow.heading("Data integrity")
    if data.integrity:
        flow.para(
            f"{len(data.integrity)} finding(s). Times are seconds since the recording's first "
            "message."
        )
        flow.table(
            [
                Col("Kind", 1.2),
                Col("Topic", 2.4, mono=True),
                Col("Start [s]", 0.9, "right"),
                Col("End [s]", 0.9, "right"),
                Col("Duration [s]", 1.0, "right"),
                Col("Detail", 4.0),
            ],
            [
                [
                    i.kind,
                    i.topic or "(whole file)",
                    fmt(i.start_t_s),
                    fmt(i.end_t_s),
                    fmt(i.duration_s),
                    i.detail,
                ]
                for i in data.integrity
            ],
        )
    else:
        flow.para(
            "No integrity issue: no gaps, reordering, decode errors or missing topics were found.",
            colour="#1f7a33",
            bold=True,
        )
    if data.unknown:
        flow.heading("UNKNOWN intervals", 3)
        flow.para(
            'Primitives whose inputs were missing or stale; they are never counted as "no fault".'
        )
        flow.table(
            [
                Col("Skill", 1.2),
                Col("Primitive", 1.6),
                Col("Start [s]", 0.9, "right"),
                Col("End [s]", 0.9, "right"),
                Col("Reason", 5.0),
            ],
            [
                [u.skill, u.primitive, fmt(u.start_t_s), fmt(u.end_t_s), u.reason]
                for u in data.unknown
            ],
        )


def _mission(flow: _Flow, data: ReportData) -> None:
    m = data.mission
    flow.heading("Mission")
    distance = (
        f"{fmt(m.distance_m, 1)} m, along {m.distance_source}"
        if m.distance_m is not None
        else "unknown: the recording has no position track"
    )
    flow.kv(
        [
            ("Duration", f"{fmt(m.duration_s)} s"),
            ("Distance", distance),
            ("Tasks", "; ".join(f"{t.name} ({', '.join(t.skills)})" for t in data.tasks)),
            ("Skill runs", str(len(m.runs))),
            ("Topics", str(len(m.topics))),
        ]
    )
    if m.runs:
        flow.table(
            [
                Col("Skill", 1.1),
                Col("Task", 1.1),
                Col("#", 0.4, "right"),
                Col("Start [s]", 0.9, "right"),
                Col("End [s]", 0.9, "right"),
                Col("Duration [s]", 1.0, "right"),
                Col("Result", 1.0),
                Col("Parameters", 4.2, mono=True),
            ],
            [
                [
                    r.skill,
                    r.task,
                    str(r.index),
                    fmt(r.start_t_s),
                    fmt(r.end_t_s),
                    fmt(r.end_t_s - r.start_t_s)
                    if r.end_t_s is not None
                    else "(running at the end)",
                    r.result or "(none logged)",
                    ", ".join(f"{name}={display(value)}" for name, value in r.params),
                ]
                for r in m.runs
            ],
        )
    else:
        flow.para("No skill execution was found in the mission events.", colour=_MUTED)
    if m.topics:
        flow.heading(f"Topics in the recording ({len(m.topics)})", 4)
        flow.table(
            [
                Col("Topic", 4.0, mono=True),
                Col("Type", 4.0, mono=True),
                Col("Messages", 1.0, "right"),
            ],
            [[t.topic, t.msgtype, str(t.count)] for t in m.topics],
        )


def _trajectory(flow: _Flow, data: ReportData, specs: dict[str, FigureSpec]) -> None:
    if "map" in specs:
        flow.keep_with_figure(specs["map"].height_in * 72.0 + 64.0)
    flow.heading("Trajectory")
    if "map" not in specs:
        flow.para(
            "The recording has no position track (no odometry pose and no GNSS fix the profile "
            "maps), so there is no map.",
            colour=_MUTED,
        )
        return
    flow.para(
        "The path in metres east and north: odometry and each GNSS receiver, with a marker "
        "where the supervisor's mode changed (coloured by the mode it entered) and a cross "
        f"where a fault rose (coloured by its level). {data.trajectory.note}"
    )
    flow.figure(specs["map"])
    flow.para(
        "Trajectory, east [m] against north [m], equal scales. Markers are placed on "
        f"{data.trajectory.reference} at the event's time.",
        size=_SMALL,
        colour=_MUTED,
    )


def _why(flow: _Flow, data: ReportData, s: SkillView) -> None:
    w = s.worst
    if w is None:
        return
    score = partial(fmt, places=data.score_places)
    flow.heading(f"Why R reached {score(w.score)}", 4)
    flow.para(
        f"At {fmt(w.t_s)} s, R of {s.name} is the score of fault {w.fault_id} ({w.rule}, "
        f"{w.source}) on primitive {w.primitive}:"
    )
    flow.para(
        f"R = \N{GREEK CAPITAL LETTER UPSILON} \N{MULTIPLICATION SIGN} (\N{GREEK SMALL LETTER CHI}"
        f" + \N{GREEK SMALL LETTER PSI}) = (Severity {w.severity} \N{MULTIPLICATION SIGN} Extent "
        f"{w.extent}) \N{MULTIPLICATION SIGN} (\N{GREEK SMALL LETTER CHI} {w.availability} + "
        f"Persistence {w.persistence} \N{MULTIPLICATION SIGN} Occurrence {w.occurrence}) = "
        f"{score(w.upsilon)} \N{MULTIPLICATION SIGN} ({score(w.chi_term)} + {score(w.psi)}) = "
        f"{score(w.score)}",
        mono=True,
    )
    x = "\N{MULTIPLICATION SIGN}"
    flow.table(
        [
            Col("Factor", 2.2),
            Col("Value", 1.3, "right"),
            Col("Meaning", 3.6),
            Col("Part of R", 1.6, "right"),
        ],
        [
            [
                "Severity \N{MULTIPLICATION SIGN} Extent (\N{GREEK CAPITAL LETTER UPSILON})",
                f"{w.severity} {x} {w.extent} = {score(w.upsilon)}",
                f"{factor_label('severity', w.severity)}, {factor_label('extent', w.extent)}",
                "scales both parts",
            ],
            [
                "Availability (\N{GREEK SMALL LETTER CHI})",
                score(w.chi_term),
                f"{factor_label('availability', w.availability)}: the redundancy left",
                f"\N{GREEK CAPITAL LETTER UPSILON} {x} \N{GREEK SMALL LETTER CHI} = "
                f"{score(w.from_availability)}",
            ],
            [
                "Persistence \N{MULTIPLICATION SIGN} Occurrence (\N{GREEK SMALL LETTER PSI})",
                f"{w.persistence} {x} {w.occurrence} = {score(w.psi)}",
                f"{factor_label('persistence', w.persistence)}, occurrence "
                f"{factor_label('occurrence', w.occurrence)} ({data.occurrence_scoring})",
                f"\N{GREEK CAPITAL LETTER UPSILON} {x} \N{GREEK SMALL LETTER PSI} = "
                f"{score(w.from_persistence)}",
            ],
        ],
    )


def _timelines(flow: _Flow, data: ReportData, specs: dict[str, FigureSpec]) -> None:
    if data.skills:
        first = specs[f"skill-{data.skills[0].name}"]
        flow.keep_with_figure(first.height_in * 72.0 + 110.0)
    flow.heading("Safety-state timelines")
    bands = ", ".join(b.label for b in data.bands)
    flow.para(
        "Each skill's safety state R (the worst of its primitives' scores, paper Eq. 1) over the "
        "five level bands, with the fault supervisor's mode and each primitive's fault episodes "
        "below it on the same time axis, in seconds since the recording's first message. "
        f"Level bands (score ranges, the background of the R panel): {bands}."
    )
    score = partial(fmt, places=data.score_places)
    for s in data.skills:
        # The skill's heading and summary stay on the page of its figure.
        flow.keep_with_figure(specs[f"skill-{s.name}"].height_in * 72.0 + 36.0)
        flow.heading(f"Skill {s.name}", 3)
        essential = (
            "counts in S"
            if s.essential
            else "not essential: does not count in S, can still abort alone"
        )
        summary = (
            f"Worst level {s.worst_level}    Max R {score(s.max_score)}"
            if s.ran
            else "Not run: this skill never ran in the recording; no score, no level"
        )
        flow.para(f"{summary}    {essential}    Task(s): {', '.join(s.tasks) or '(none)'}")
        flow.figure(specs[f"skill-{s.name}"])
        flow.para(
            f"R of skill {s.name} against mission time [s]; hatched: R UNKNOWN (inputs missing "
            "or stale), dotted: some primitive UNKNOWN. Dashed lines: the supervisor's "
            "thresholds (Zcrit on R; ZZcrit, Zmin, Xcrit and Ycrit on the task's cumulative S). "
            f"Where R is UNKNOWN the replay entered it by the {data.policy.unknown} policy. "
            "Below the modes, one row per primitive: its fault episodes, light while "
            "intermittent and dark once permanent, striped when the source is software, crossed "
            "when unknown; grey hatching where the primitive was UNKNOWN.",
            size=_SMALL,
            colour=_MUTED,
        )
        _why(flow, data, s)
        flow.heading(f"Timeline of R as a table ({len(s.steps)} step(s))", 4)
        flow.table(
            [
                Col("From [s]", 1.0, "right"),
                Col("To [s]", 1.0, "right"),
                Col("R", 0.8, "right"),
                Col("Level", 1.1),
                Col("Worst primitive", 2.0),
                Col("UNKNOWN", 1.3),
            ],
            [
                [
                    fmt(st.t_s),
                    fmt(st.end_t_s),
                    score(st.score),
                    _level(st.level),
                    st.primitive,
                    "yes" if st.unknown else ("some primitive" if st.partial_unknown else ""),
                ]
                for st in s.steps
            ],
        )


def _transitions(flow: _Flow, data: ReportData) -> None:
    score = partial(fmt, places=data.score_places)
    flow.heading("Supervisor transitions")
    for t in data.tasks:
        no_data = data.verdict.nothing_assessed or not t.assessed
        final = f"{t.final_mode}, on no data" if no_data else t.final_mode
        aborted = (
            f", aborted at {fmt(t.abort_t_s)} s: {t.abort_reason}"
            if t.abort_t_s is not None
            else ""
        )
        th = t.thresholds
        flow.para(
            f"Task {t.name}: final mode {final}{aborted}. S sums R over "
            f"{', '.join(t.counted) or 'no skill'}. Thresholds: Zcrit {score(th.zcrit)}, ZZcrit "
            f"{score(th.zzcrit)}, Zmin {score(th.zmin)}, Xcrit {score(th.xcrit)}, Ycrit "
            f"{score(th.ycrit)}, W {th.w}."
        )
    if data.transitions:
        flow.table(
            [
                Col("t [s]", 0.9, "right"),
                Col("Task", 1.2),
                Col("From", 1.3),
                Col("To", 1.3),
                Col("Guard", 1.7, mono=True),
                Col("S", 0.7, "right"),
                Col("max R", 0.7, "right"),
                Col("Skill", 1.1),
                Col("Fails", 0.5, "right"),
            ],
            [
                [
                    fmt(t.t_s),
                    t.task,
                    _mode(t.src),
                    _mode(t.dst),
                    t.guard,
                    score(t.s),
                    score(t.max_r),
                    t.skill,
                    str(t.fails),
                ]
                for t in data.transitions
            ],
        )
    else:
        flow.para(
            "No transition, but the replay had no assessed score: this says nothing about the "
            "mission."
            if data.verdict.nothing_assessed
            else "No transition: the supervisor stayed in NORMAL throughout.",
            colour=_MUTED,
        )
    flow.heading("Advisory measures", 3)
    flow.para(
        "The paper's decision primitive for the worst skill's level (section 3.3), where it "
        "changed. Advisory only: it never drives the supervisor (erratum E10 in docs/model.md)."
    )
    if data.advisory:
        flow.table(
            [
                Col("t [s]", 1.0, "right"),
                Col("Task", 1.5),
                Col("Worst level", 1.3),
                Col("Measure", 4.0),
            ],
            [[fmt(a.t_s), a.task, _level(a.level), a.measure] for a in data.advisory],
        )
    else:
        flow.para("No advisory measure.", colour=_MUTED)
    flow.heading("The robot's own supervisor", 3)
    if not data.onboard_recorded:
        flow.para(
            "The recording does not carry the onboard supervisor's mode (the profile's "
            "supervisor_mode signal), so its decisions cannot be compared.",
            colour=_MUTED,
        )
    elif data.onboard:
        flow.para(
            "Where the mode the robot recorded differs from the recomputed one for at least a "
            "second, with the task's S and highest R at the start. A robot that stayed NORMAL "
            "where the model enters Fault Mode has thresholds or scores other than the profile's."
        )
        flow.table(
            [
                Col("From [s]", 1.0, "right"),
                Col("To [s]", 1.0, "right"),
                Col("Task", 1.3),
                Col("Recorded", 1.6, mono=True),
                Col("Recomputed", 1.4),
                Col("S", 0.7, "right"),
                Col("max R", 0.7, "right"),
            ],
            [
                [
                    fmt(o.start_t_s),
                    fmt(o.end_t_s),
                    o.task,
                    o.recorded,
                    _mode(o.recomputed),
                    score(o.s),
                    score(o.max_r),
                ]
                for o in data.onboard
            ],
        )
    else:
        flow.para(
            "The robot's recorded mode agrees with the recomputed one throughout (to within a "
            "second).",
            colour=_MUTED,
        )


def _faults(flow: _Flow, data: ReportData) -> None:
    score = partial(fmt, places=data.score_places)
    flow.heading("Faults")
    if not data.faults:
        flow.para(
            "No fault was detected, but nothing could be assessed: the absence of a fault "
            "means nothing here."
            if data.verdict.nothing_assessed
            else "No fault was detected.",
            colour=_MUTED,
        )
        return
    flow.para(
        "Score = Severity \N{MULTIPLICATION SIGN} Extent \N{MULTIPLICATION SIGN} "
        "(\N{GREEK SMALL LETTER CHI} + Persistence \N{MULTIPLICATION SIGN} Occurrence) of each "
        "fault on its primitive. Times in seconds since the recording start."
    )
    flow.table(
        [
            Col("Id", 0.6, mono=True),
            Col("Skill", 0.9),
            Col("Primitive", 1.5),
            Col("Rule", 1.3, mono=True),
            Col("Persistence", 1.1),
            Col("Source", 0.9),
            Col("\N{GREEK SMALL LETTER CHI}", 0.3, "right"),
            Col("Score", 0.6, "right"),
            Col("Level", 0.9),
            Col("Raised [s]", 0.9, "right"),
            Col("Cleared [s]", 1.0, "right"),
            Col("Evidence", 3.4, mono=True),
        ],
        [
            [
                f.id,
                f.skill,
                f.primitive,
                f.rule,
                f.persistence,
                f.source,
                "?" if f.chi is None else str(f.chi),
                score(f.score),
                _level(f.level),
                fmt(f.raised_t_s),
                fmt(f.cleared_t_s) if f.cleared_t_s is not None else "active at end",
                "\n".join(f"{name}={display(value)}" for name, value in f.evidence),
            ]
            for f in data.faults
        ],
    )


def _occurrence(flow: _Flow, data: ReportData) -> None:
    flow.heading("Occurrence: declared versus observed")
    declared = (
        ", as the paper does; an observed level above the declared one says the profile may be "
        "optimistic"
        if data.occurrence_scoring == "declared"
        else ""
    )
    flow.para(
        "Each primitive's occurrence as the profile declares it and as this recording shows it: "
        "fault episodes per hour of its skill's running time, mapped to a level by "
        f"model.occurrence_rates_per_h. The scores use the {data.occurrence_scoring} level"
        f"{declared}. One short recording is weak evidence of a rate."
    )
    if not data.occurrence:
        flow.para("The profile declares no primitive.", colour=_MUTED)
        return
    flow.table(
        [
            Col("Skill", 1.2),
            Col("Primitive", 1.8),
            Col("Declared", 1.2),
            Col("Observed", 1.4),
            Col("Episodes", 0.8, "right"),
            Col("Skill time [s]", 1.1, "right"),
            Col("Rate [1/h]", 0.9, "right"),
            Col("Worse than declared", 1.4),
        ],
        [
            [
                o.skill,
                o.primitive,
                o.declared,
                o.observed or "(skill never ran)",
                str(o.episodes),
                fmt(o.skill_s),
                fmt(o.rate_per_h, 1),
                Cell("yes", "#fff4d6", "#8a5a00", True) if o.worse_than_declared else "no",
            ]
            for o in data.occurrence
        ],
    )


def _reconfiguration(flow: _Flow, data: ReportData) -> None:
    score = partial(fmt, places=data.score_places)
    pol = data.policy
    flow.heading("Reconfiguration requests and outcomes")
    configured = (
        f" (profile: {pol.reconfig_configured})" if pol.reconfig_configured != pol.reconfig else ""
    )
    how = ""
    if pol.reconfig == "score_drop":
        how = (
            ": success when the first requested skill's R falls below its value at the request "
            f"within {fmt(pol.settle_s)} s, otherwise failure after {fmt(pol.settle_s)} s"
        )
    elif pol.reconfig == "logged":
        how = ": outcomes read from the recording"
    exhausted = "abort the mission" if pol.abort_on_exhausted else "hold in FAULT"
    flow.para(
        f"Outcome policy: {pol.reconfig}{configured}{how}. The recording cannot tell what a "
        "reconfiguration that never happened would have done, so this policy is an assumption "
        f"of the audit. Exhausted reconfigurations {exhausted}."
    )
    if data.requests:
        flow.table(
            [
                Col("t [s]", 0.9, "right"),
                Col("Task", 1.2),
                Col("Skills (R), in priority order", 3.0),
                Col("Outcome", 1.0),
                Col("Outcome at [s]", 1.1, "right"),
                Col("Decided by", 1.2),
            ],
            [
                [
                    fmt(r.t_s),
                    r.task,
                    ", ".join(
                        f"{name} ({score(value)})"
                        for name, value in zip(r.skills, r.scores, strict=True)
                    ),
                    r.outcome,
                    fmt(r.outcome_t_s),
                    r.decided_by or "",
                ]
                for r in data.requests
            ],
        )
    else:
        flow.para("The supervisor requested no reconfiguration.", colour=_MUTED)
    if data.anomalies:
        flow.heading("Ignored events", 3)
        flow.table(
            [
                Col("t [s]", 0.9, "right"),
                Col("Task", 1.2),
                Col("Kind", 1.6, mono=True),
                Col("Detail", 5.0),
            ],
            [[fmt(a.t_s), a.task, a.kind, a.detail] for a in data.anomalies],
        )


def _pairs(items: Sequence[tuple[str, object]]) -> str:
    return ", ".join(f"{name}={display(value)}" for name, value in items)  # type: ignore[arg-type]


def _profile(flow: _Flow, data: ReportData) -> None:
    p = data.provenance
    flow.heading("Profile")
    flow.kv(
        [
            ("Name", p.profile_name),
            ("Source", p.profile_source),
            ("SHA-256", p.profile_sha256),
            ("Supervisor", _pairs(p.supervisor)),
            ("Level cut points", ", ".join(b.label for b in data.bands)),
            ("Scoring", _pairs(p.model)),
            ("Coefficients", _pairs(p.coefficients)),
        ]
    )
    flow.heading("Primitives and their static factors", 3)
    flow.para(
        "Score of a fault = Severity \N{MULTIPLICATION SIGN} Extent \N{MULTIPLICATION SIGN} "
        "(\N{GREEK SMALL LETTER CHI} + Persistence \N{MULTIPLICATION SIGN} Occurrence); "
        "\N{GREEK SMALL LETTER CHI} follows the fault's source (0 redundant, 1 eminent, "
        "2 singular) unless the redundancy left decides it."
    )
    flow.table(
        [
            Col("Skill", 1.1),
            Col("Primitive", 1.7),
            Col("Severity", 1.3, "right"),
            Col("Extent", 1.1, "right"),
            Col("Occurrence", 1.0, "right"),
            Col("\N{GREEK SMALL LETTER CHI} by source", 1.7, mono=True),
            Col("Inputs", 1.5, mono=True),
            Col("Monitors", 2.4, mono=True),
        ],
        [
            [
                f.skill,
                f.primitive,
                f"{f.severity} ({factor_label('severity', f.severity)})",
                f"{f.extent} ({factor_label('extent', f.extent)})",
                str(f.occurrence)
                + (f", scored {f.occurrence_used}" if f.occurrence_used != f.occurrence else ""),
                ", ".join(f"{src}={chi}" for src, chi in f.chi_by_source),
                ", ".join(f.inputs),
                ", ".join(f.monitors),
            ]
            for f in data.factors
        ],
    )


def _provenance(flow: _Flow, data: ReportData, stamp: str) -> None:
    p = data.provenance
    flow.heading("Provenance")
    flow.kv(
        [
            ("Tool", f"safety-audit {p.tool_version}"),
            ("Recording", p.recording_path),
            ("Format", p.recording_format),
            ("SHA-256", p.recording_sha256),
            ("Size", f"{p.recording_size_bytes} B"),
            ("Log time", f"{p.start_ns} ns to {p.end_ns} ns"),
            ("Profile", f"{p.profile_name} ({p.profile_source})"),
            ("Profile SHA-256", p.profile_sha256),
            ("Supervisor", _pairs(p.supervisor)),
            ("Level cut points", ", ".join(display(c) for c in p.cutpoints)),
            ("Coefficients", _pairs(p.coefficients)),
            (
                "Policies",
                f"reconfig={data.policy.reconfig}, unknown={data.policy.unknown}, "
                f"timeout_scope={data.policy.timeout_scope}",
            ),
            (
                "Model",
                'A. Leite, A. Pinto, A. Matos, "A Safety Monitoring Model for a Faulty Mobile '
                'Robot", Robotics 7(3), 32, 2018, doi:10.3390/robotics7030032, with the errata '
                "and decisions of docs/model.md.",
            ),
            ("Generated", stamp),
        ]
    )
    flow.para(
        "The machine-readable result (schema safety-audit/result) is the JSON the audit writes "
        "with --json; the HTML report embeds it.",
        colour=_MUTED,
    )


def render_pdf(data: ReportData, path: Path | str, *, generated_at: datetime | None = None) -> None:
    """Write the report as a paginated PDF with the HTML report's sections and figures.

    Args:
        data: The report data from :func:`~safety_audit.reports.build_report`.
        path: Output file; overwritten.
        generated_at: Timestamp shown in the report; defaults to ``SOURCE_DATE_EPOCH`` or the
            recording's end time, never the wall clock.

    Raises:
        ReportError: ``SOURCE_DATE_EPOCH`` is malformed.
    """
    # Deferred so that importing safety_audit.reports loads no matplotlib.
    from matplotlib.backends.backend_pdf import PdfPages  # noqa: PLC0415

    from safety_audit.reports._figures import figure_specs, style  # noqa: PLC0415
    from safety_audit.reports._html import resolve_generated_at  # noqa: PLC0415
    from safety_audit.reports._text import clean  # noqa: PLC0415

    stamp = resolve_generated_at(data, generated_at).strftime("%Y-%m-%dT%H:%M:%SZ")
    prov = data.provenance
    name = (
        prov.recording_path
        if len(prov.recording_path) <= 90
        else ("\N{HORIZONTAL ELLIPSIS}" + prov.recording_path[-89:])
    )
    footer = f"safety-audit {prov.tool_version} \N{EM DASH} audit of {name} \N{EM DASH} {stamp}"
    metadata = {
        "Title": clean(f"Safety audit of {prov.recording_path}"),
        "Creator": f"safety-audit {prov.tool_version}",
        "Producer": f"safety-audit {prov.tool_version}",
        "CreationDate": None,
    }
    with style():
        specs = figure_specs(data)
        from safety_audit.outputs import atomic_output  # noqa: PLC0415 - never truncated

        with atomic_output(path) as out, PdfPages(out, metadata=metadata) as pdf:
            flow = _Flow(pdf, footer)
            _verdict(flow, data)
            _integrity(flow, data)
            _mission(flow, data)
            _trajectory(flow, data, specs)
            _timelines(flow, data, specs)
            _transitions(flow, data)
            _faults(flow, data)
            _occurrence(flow, data)
            _reconfiguration(flow, data)
            _profile(flow, data)
            _provenance(flow, data, stamp)
            flow.finish()
