"""A small flow layout over landscape A4 pages, drawn with matplotlib's PDF backend.

The layout engine of the PDF report, and nothing more: it knows pages, a cursor that moves down
them, text measured and wrapped to a width, tables that carry their heading over a page break,
a coloured banner and figures drawn into the page itself. It knows nothing of audits; the
report's sections (see ``_pdf``) decide what goes on the pages.

Every string is untrusted: it is cleaned (characters the font lacks become escapes, mathtext is
off) and wrapped by its measured width, a word longer than its column is broken, and a table
cell keeps at most :data:`MAX_CELL_LINES` lines, so no string can break the layout.

Lengths are in points from the page's top-left corner, as a reader sees the page.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure

__all__ = [
    "BODY",
    "CONTENT_WIDTH_IN",
    "INK",
    "MAX_CELL_LINES",
    "MUTED",
    "PAGE_SIZE_IN",
    "PT",
    "SMALL",
    "Cell",
    "Col",
    "Drawing",
    "Flow",
]

PAGE_SIZE_IN = (11.69, 8.27)
"""Landscape A4. [in]"""

CONTENT_WIDTH_IN = 10.6
"""Width of the text column, centred on the page; a figure takes all of it. [in]"""

MAX_CELL_LINES = 8
"""Lines a table cell keeps; longer text ends in an ellipsis (the JSON result has it all)."""

PT = 72.0
"""Points per inch. [pt/in]"""

BODY = 8.6
"""Font size of body text. [pt]"""

SMALL = 7.6
"""Font size of tables, captions and the page footer. [pt]"""

INK = "#1d1f23"
"""Colour of text."""

MUTED = "#5b6270"
"""Colour of secondary text: captions, 'nothing found' notes, the footer."""

_MARGIN_X = (PAGE_SIZE_IN[0] * PT - CONTENT_WIDTH_IN * PT) / 2.0
_MARGIN_TOP = 28.0
_MARGIN_BOTTOM = 34.0
_LEADING = 1.28
_LINE = "#d5d9e0"
_HEAD_BG = "#eef0f4"
_ZEBRA = "#f6f7f9"
_PAD = 4.0
"""Padding of a table cell. [pt]"""
_CHIP = 6.0
"""Extra width of a coloured chip beyond its text. [pt]"""


@dataclass(frozen=True, slots=True)
class Cell:
    """A table cell: its text and, for a coloured chip, its colours."""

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


class Drawing(Protocol):
    """A figure to draw into the page: its height and how to draw it."""

    @property
    def height_in(self) -> float:
        """Height [in]; the width is :data:`CONTENT_WIDTH_IN`."""

    @property
    def draw(self) -> Callable[[Figure], None]:
        """Draws the figure's axes into the given figure, under constrained layout."""


class Flow:
    """Pages filled from the top: headings, paragraphs, key-value lists, tables, figures.

    Args:
        pdf: The open PDF every finished page is saved into.
        footer: Text at the foot of every page, beside its number.
    """

    def __init__(self, pdf: PdfPages, footer: str) -> None:
        self._pdf = pdf
        self._footer = footer
        self._page: Figure | None = None
        self._has_figure = False
        self._number = 0
        self._y = 0.0
        self.width = PAGE_SIZE_IN[0] * PT - 2 * _MARGIN_X
        self._height = PAGE_SIZE_IN[1] * PT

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
        """Finish the page being filled and start the next, with its footer."""
        from matplotlib.figure import Figure  # noqa: PLC0415

        self.finish()
        self._page = Figure(figsize=PAGE_SIZE_IN)
        self._has_figure = False
        self._number += 1
        self._y = _MARGIN_TOP
        self._put(_MARGIN_X, self._height - 18.0, self._footer, SMALL, colour=MUTED)
        self._put(
            _MARGIN_X + self.width,
            self._height - 18.0,
            f"page {self._number}",
            SMALL,
            colour=MUTED,
            ha="right",
        )

    def finish(self) -> None:
        """Save the page being filled, if any, into the PDF."""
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
        colour: str = INK,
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
            x / (PAGE_SIZE_IN[0] * PT),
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
        W, H = PAGE_SIZE_IN[0] * PT, self._height  # noqa: N806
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

    def _run(
        self,
        x: float,
        lines: list[str],
        size: float,
        *,
        colour: str = INK,
        bold: bool = False,
        mono: bool = False,
    ) -> None:
        """Draw lines at the cursor, one under the other, breaking the page where it is full."""
        step = size * _LEADING
        while lines:
            self.room(step)
            fit = max(1, int((self._bottom - self._y) // step))
            chunk, lines = lines[:fit], lines[fit:]
            self._put(x, self._y, "\n".join(chunk), size, colour=colour, mono=mono, bold=bold)
            self._y += step * len(chunk)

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
        """Clean ``text`` and wrap it to ``width`` points at ``size`` points.

        Returns:
            The lines, at most ``max_lines`` of them when given (the last ends in an ellipsis).
        """
        from safety_audit.reports._text import FONT, MONO, clean, wrap  # noqa: PLC0415

        family = MONO if mono else FONT
        return wrap(clean(text, family), width, size, family, bold=bold, max_lines=max_lines)

    # --- blocks --------------------------------------------------------------------------

    def heading(self, text: str, level: int = 2) -> None:
        """A heading of ``level`` 1 to 4, kept on one page with what follows it."""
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
        size: float = BODY,
        colour: str = INK,
        mono: bool = False,
        bold: bool = False,
        indent: float = 0.0,
    ) -> None:
        """A paragraph, wrapped to the column less ``indent`` points, over pages if it must."""
        lines = self.lines(text, self.width - indent, size, mono=mono, bold=bold)
        self._run(_MARGIN_X + indent, lines, size, colour=colour, mono=mono, bold=bold)
        self._y += 3.0

    def kv(self, pairs: Sequence[tuple[str, str]], *, mono_values: bool = False) -> None:
        """Labels in bold and their values beside them, each value at most 16 lines."""
        label_w = 118.0
        step = BODY * _LEADING
        for label, value in pairs:
            lines = self.lines(value, self.width - label_w, BODY, mono=mono_values)
            lines = lines[: MAX_CELL_LINES * 2]
            self.room(step * min(len(lines), 4))
            self._put(_MARGIN_X, self._y, label, BODY, bold=True)
            self._run(_MARGIN_X + label_w, lines, BODY, mono=mono_values)
        self._y += 3.0

    def table(
        self,
        cols: Sequence[Col],
        rows: Sequence[Sequence[Cell | str]],
        *,
        empty: str | None = None,
    ) -> None:
        """A table with a shaded heading row, repeated on every page the table runs onto.

        Args:
            cols: The columns, their widths shared out of the column's by weight.
            rows: One sequence of cells a row, as many as ``cols``; a plain string is a
                :class:`Cell` without colours.
            empty: Written instead of the table, in muted ink, when there is no row; without
                it an empty table is its heading alone.
        """
        if not rows and empty is not None:
            self.para(empty, colour=MUTED)
            return
        total = sum(c.weight for c in cols)
        widths = [self.width * c.weight / total for c in cols]
        size = SMALL
        step = size * _LEADING

        def header() -> None:
            height = step + 2 * _PAD
            self._rect(_MARGIN_X, self._y, self.width, height, _HEAD_BG)
            x = _MARGIN_X
            for col, w in zip(cols, widths, strict=True):
                title = self.lines(col.title, w - 2 * _PAD, size, bold=True, max_lines=1)[0]
                self._put(_aligned(x, w, col), self._y + _PAD, title, size, bold=True, ha=col.align)
                x += w
            self._y += height

        self.room(2 * (step + 2 * _PAD))
        header()
        for k, row in enumerate(rows):
            cells = [c if isinstance(c, Cell) else Cell(c) for c in row]
            wrapped = [
                self.lines(
                    cell.text,
                    w - 2 * _PAD - (_CHIP if cell.bg else 0.0),
                    size,
                    mono=col.mono,
                    bold=cell.bold,
                    max_lines=MAX_CELL_LINES,
                )
                for cell, col, w in zip(cells, cols, widths, strict=True)
            ]
            height = step * max(len(w) for w in wrapped) + 2 * _PAD
            if self._y + height > self._bottom:
                self.new_page()
                header()
            if k % 2:
                self._rect(_MARGIN_X, self._y, self.width, height, _ZEBRA)
            x = _MARGIN_X
            for cell, col, w, lines in zip(cells, cols, widths, wrapped, strict=True):
                if cell.bg is not None and cell.text:
                    self._chip(x, w, col, lines[0], cell.bg, cell.fg or INK, size, step)
                else:
                    self._put(
                        _aligned(x, w, col),
                        self._y + _PAD,
                        "\n".join(lines),
                        size,
                        mono=col.mono,
                        bold=cell.bold,
                        colour=cell.fg or INK,
                        ha=col.align,
                    )
                x += w
            self._y += height
            self._rect(_MARGIN_X, self._y - 0.5, self.width, 0.5, _LINE)
        self._y += 6.0

    def _chip(
        self, x: float, w: float, col: Col, text: str, bg: str, fg: str, size: float, step: float
    ) -> None:
        """One line of bold text on a coloured chip, in the cell at ``x`` of width ``w``."""
        from safety_audit.reports._text import FONT, text_width_pt  # noqa: PLC0415

        chip = text_width_pt(text, size, FONT, bold=True) + _CHIP
        cx = x + w - _PAD - chip if col.align == "right" else x + _PAD
        self._rect(cx, self._y + _PAD - 1.0, chip, step + 1.0, bg)
        self._put(cx + _CHIP / 2, self._y + _PAD, text, size, colour=fg, bold=True)

    def figure(self, spec: Drawing) -> None:
        """Draw a figure at the cursor, on a page of its own layout (one figure per page)."""
        from matplotlib.layout_engine import ConstrainedLayoutEngine  # noqa: PLC0415

        height = spec.height_in * PT
        if self._has_figure or self._page is None or self._y + height > self._bottom:
            self.new_page()
        page = self._current()
        W, H = PAGE_SIZE_IN[0] * PT, self._height  # noqa: N806
        rect = (
            _MARGIN_X / W,
            1.0 - (self._y + height) / H,
            CONTENT_WIDTH_IN * PT / W,
            height / H,
        )
        page.set_layout_engine(ConstrainedLayoutEngine(rect=rect))
        spec.draw(page)
        self._has_figure = True
        self._y += height + 4.0

    def banner(
        self,
        headline: str,
        sub: Sequence[str],
        facts: Sequence[tuple[str, str]],
        colours: tuple[str, str, str],
    ) -> None:
        """A shaded box with a bar on its left: a headline, lines under it, labelled facts.

        Args:
            headline: The large bold line.
            sub: Paragraphs under the headline.
            facts: Labels and their values, each value at most two lines.
            colours: Background, bar and headline colours.
        """
        bg, bar, ink = colours
        sub_lines = [ln for text in sub for ln in self.lines(text, self.width - 30.0, 10.0)]
        fact_lines = [
            (label, self.lines(value, self.width - 130.0, BODY, mono=True, max_lines=2))
            for label, value in facts
        ]
        height = (
            16.0
            + 24.0
            + 12.5 * len(sub_lines)
            + sum(BODY * _LEADING * len(v) for _, v in fact_lines)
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
            self._put(_MARGIN_X + 22.0, y, label, BODY, bold=True)
            self._put(_MARGIN_X + 130.0, y, "\n".join(values), BODY, mono=True)
            y += BODY * _LEADING * len(values)
        self._y = top + height + 10.0


def _aligned(x: float, w: float, col: Col) -> float:
    """Where text in the column at ``x`` [pt] of width ``w`` [pt] is anchored [pt]."""
    return x + w - _PAD if col.align == "right" else x + _PAD
