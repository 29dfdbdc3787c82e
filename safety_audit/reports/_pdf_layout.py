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
    "Placed",
    "column_widths",
]

PAGE_SIZE_IN = (11.69, 8.27)
"""Landscape A4. [in]"""

CONTENT_WIDTH_IN = 10.6
"""Width of the text column, centred on the page; a figure takes all of it. [in]"""

MAX_CELL_LINES = 24
"""Lines a table cell keeps; longer text ends in an ellipsis (the JSON result has it all)."""

_MIN_FIGURE = 0.8
"""A figure shrinks to this share of its height, at least, to stay on the page of its caption
and the heading before it."""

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
_WIDEST = 0.4
"""The share of a table's width its widest column can claim by the length of its words."""
_UNBREAKABLE = 16
"""A piece of an identifier (see ``identifier_pieces``) up to this many characters is broken
between its characters only when the table has no room at all."""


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


@dataclass(frozen=True, slots=True)
class Placed:
    """Where a block landed: its kind, its text (a table's first heading), page and top.

    Attributes:
        kind: ``heading``, ``para``, ``table``, ``figure`` or ``caption``.
        text: The block's text, as given.
        page: Page number, from 1.
        top: Distance of its top from the page's top. [pt]
        bottom: Distance of its bottom from the page's top, on the page it ends on. [pt]
    """

    kind: str
    text: str
    page: int
    top: float
    bottom: float = 0.0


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
        self.placed: list[Placed] = []
        """Every heading, paragraph, table, figure and caption, with the page it starts on."""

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
        from safety_audit.reports._text import FONT, clean, ellipsize, text_width_pt  # noqa: PLC0415

        number = f"page {self._number}"
        # The footer keeps clear of the page number: a long one (a deep recording path) ends in
        # an ellipsis before it.
        room = self.width - text_width_pt(number, SMALL) - 2 * SMALL
        footer = ellipsize(clean(self._footer, FONT), room, SMALL)
        self._put(_MARGIN_X, self._height - 18.0, footer, SMALL, colour=MUTED)
        self._put(
            _MARGIN_X + self.width,
            self._height - 18.0,
            number,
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

    def keep_with_figure(self, height: float, spec: Drawing, caption: str = "") -> None:
        """Keep ``height`` points of what comes first on the page of a figure and its caption.

        Starts a new page unless the lead, the figure (shrunk as far as :meth:`figure` would
        shrink it) and its caption fit below the cursor; one figure a page.
        """
        needed = height + self._least_figure(spec, caption) + self._caption_height(caption)
        if self._has_figure or self._page is None or self._y + needed > self._bottom:
            self.new_page()

    def _least_figure(self, spec: Drawing, caption: str) -> float:
        """Return the least height [pt] a figure may shrink to, to stay with its caption.

        :data:`_MIN_FIGURE` of its height, or of what a page leaves it when it is taller.
        """
        fresh = self._bottom - _MARGIN_TOP - self._caption_height(caption) - 4.0
        return _MIN_FIGURE * min(spec.height_in * PT, fresh)

    def _log(self, kind: str, text: str) -> None:
        self.placed.append(Placed(kind, text, self._number, self._y))

    def _ended(self) -> None:
        """Note where the last block ended."""
        last = self.placed[-1]
        self.placed[-1] = Placed(last.kind, last.text, last.page, last.top, self._y)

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
        from safety_audit.reports._text import FONT, MONO, TextLines  # noqa: PLC0415

        if not text.strip():
            return  # an empty cell draws nothing, and costs nothing
        self._current().add_artist(
            TextLines(
                x,
                y,
                self._height,
                text.split("\n"),
                size,
                MONO if mono else FONT,
                bold=bold,
                colour=colour,
                align=ha,
                leading=_LEADING,
            )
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
        self._log("heading", text)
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
        self.room(size * _LEADING)
        self._log("para", text)
        self._run(_MARGIN_X + indent, lines, size, colour=colour, mono=mono, bold=bold)
        self._ended()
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

        The columns' widths come from their content, measured in the font they are drawn in
        (see :func:`column_widths`): a cell wraps at spaces, a word is broken only when it is
        wider than its column by itself, and a chip is never broken.

        Args:
            cols: The columns; a column's weight shares out the room left over when every
                column has the width of its longest line.
            rows: One sequence of cells a row, as many as ``cols``; a plain string is a
                :class:`Cell` without colours.
            empty: Written instead of the table, in muted ink, when there is no row; without
                it an empty table is its heading alone.
        """
        if not rows and empty is not None:
            self.para(empty, colour=MUTED)
            return
        size = SMALL
        step = size * _LEADING
        grid = [[c if isinstance(c, Cell) else Cell(c) for c in row] for row in rows]
        widths = column_widths(cols, grid, self.width, size)
        titles = [
            self.lines(col.title, w - 2 * _PAD, size, bold=True, max_lines=3)
            for col, w in zip(cols, widths, strict=True)
        ]
        head_height = step * max(len(t) for t in titles) + 2 * _PAD

        def header() -> None:
            self._rect(_MARGIN_X, self._y, self.width, head_height, _HEAD_BG)
            x = _MARGIN_X
            for col, w, title in zip(cols, widths, titles, strict=True):
                self._put(
                    _aligned(x, w, col),
                    self._y + _PAD,
                    "\n".join(title),
                    size,
                    bold=True,
                    ha=col.align,
                )
                x += w
            self._y += head_height

        self.room(head_height + step + 2 * _PAD)
        self._log("table", cols[0].title if cols else "")
        header()
        for k, cells in enumerate(grid):
            wrapped = [
                [self.lines(cell.text, 1e9, size, bold=True)[0]]
                if cell.bg is not None
                else self.lines(
                    cell.text,
                    w - 2 * _PAD,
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
        self._ended()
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

    def _caption_height(self, caption: str) -> float:
        if not caption:
            return 0.0
        return 4.0 + SMALL * _LEADING * len(self.lines(caption, self.width, SMALL)) + 3.0

    def figure(self, spec: Drawing, caption: str = "") -> None:
        """Draw a figure at the cursor with its caption under it, one figure a page.

        The caption is kept with its figure: when both do not fit below the cursor, the figure
        shrinks (to :data:`_MIN_FIGURE` of its height at most) or, failing that, starts a new
        page.

        Args:
            spec: The figure.
            caption: Text under the figure, small and muted; none when empty.
        """
        from matplotlib.layout_engine import ConstrainedLayoutEngine  # noqa: PLC0415
        from matplotlib.text import Text  # noqa: PLC0415

        from safety_audit.reports._text import NO_LIGATURES  # noqa: PLC0415

        below = self._caption_height(caption)
        height = spec.height_in * PT
        if (
            self._has_figure
            or self._page is None
            or self._y + self._least_figure(spec, caption) + below + 4.0 > self._bottom
        ):
            self.new_page()
        # Shrunk to fit with its caption; on a page of its own, as far as it must.
        height = min(height, self._bottom - self._y - below - 4.0)
        page = self._current()
        self._log("figure", "")
        W, H = PAGE_SIZE_IN[0] * PT, self._height  # noqa: N806
        rect = (
            _MARGIN_X / W,
            1.0 - (self._y + height) / H,
            CONTENT_WIDTH_IN * PT / W,
            height / H,
        )
        page.set_layout_engine(ConstrainedLayoutEngine(rect=rect))
        spec.draw(page)
        for text in page.findobj(Text):  # the figure's labels and legends: no ligature either
            text.set_fontfeatures(NO_LIGATURES)
        self._has_figure = True
        self._y += height + 4.0
        self._ended()
        if caption:
            self.para(caption, size=SMALL, colour=MUTED)
            last = self.placed[-1]
            self.placed[-1] = Placed("caption", last.text, last.page, last.top, last.bottom)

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


def column_widths(
    cols: Sequence[Col], rows: Sequence[Sequence[Cell]], width: float, size: float
) -> list[float]:
    """Share ``width`` points out among the columns by what their cells hold.

    The way a browser lays out an automatic table: each column has a natural width (its longest
    line unwrapped) and a minimum (its widest word, or its widest chip, which never breaks).
    When every natural width fits, each column gets it and the rest is shared by weight;
    otherwise every column gets its minimum (its heading unwrapped, when that fits) and the
    rest goes where wrapping costs most, in proportion to what it would take unwrapped. Only
    when the minimums do not fit either do words break at identifier boundaries (see
    :func:`~safety_audit.reports._text.identifier_pieces`), then pieces longer than
    :data:`_UNBREAKABLE` characters between characters, and short ones last.

    Args:
        cols: The columns.
        rows: The cells, a row each.
        width: Width of the table. [pt]
        size: Font size of the cells. [pt]

    Returns:
        The width of each column [pt], summing to ``width``.
    """
    from safety_audit.reports._text import (  # noqa: PLC0415
        FONT,
        MONO,
        clean,
        identifier_pieces,
        text_width_pt,
    )

    n = len(cols)
    natural = [0.0] * n
    least = [0.0] * n  # the widest word
    headed = [0.0] * n  # the widest word, or the heading on one line
    floor = [0.0] * n  # the widest identifier piece, or chip
    hard = [0.0] * n  # the widest identifier piece of at most _UNBREAKABLE characters, or chip
    measured: dict[tuple[str, str, bool], tuple[float, float, float]] = {}

    def measure(word: str, family: str, bold: bool) -> tuple[float, float, float]:
        """Return the widths [pt] of a word, of its widest piece and of its widest short one."""
        key = (word, family, bold)
        if key not in measured:
            pieces = [
                (p, text_width_pt(p, size, family, bold=bold)) for p in identifier_pieces(word)
            ]
            measured[key] = (
                text_width_pt(word, size, family, bold=bold),
                max((w for _, w in pieces), default=0.0),
                max((w for p, w in pieces if len(p) <= _UNBREAKABLE), default=0.0),
            )
        return measured[key]

    def take(k: int, word: str, family: str, bold: bool) -> None:
        whole, piece, short = measure(word, family, bold)
        least[k] = max(least[k], whole)
        floor[k] = max(floor[k], piece)
        hard[k] = max(hard[k], short)

    for k, col in enumerate(cols):
        family = MONO if col.mono else FONT
        title = clean(col.title)
        natural[k] = headed[k] = text_width_pt(title, size, FONT, bold=True)
        for word in title.split():  # a heading wraps like any cell, into at most three lines
            take(k, word, FONT, True)
        for row in rows:
            cell = row[k]
            if not cell.text:
                continue
            if cell.bg is not None:  # a chip: one line, never broken
                chip = text_width_pt(clean(cell.text), size, FONT, bold=True) + _CHIP
                natural[k] = max(natural[k], chip)
                least[k] = max(least[k], chip)
                floor[k] = max(floor[k], chip)
                hard[k] = max(hard[k], chip)
                continue
            text = clean(cell.text, family)
            for line in text.split("\n"):
                natural[k] = max(natural[k], text_width_pt(line, size, family, bold=cell.bold))
                for word in line.split(" "):
                    take(k, word, family, cell.bold)
    pad = 2 * _PAD
    natural = [v + pad for v in natural]
    least = [v + pad for v in least]
    headed = [max(v + pad, m) for v, m in zip(headed, least, strict=True)]
    floor = [v + pad for v in floor]
    hard = [v + pad for v in hard]
    # No column claims more than _WIDEST of the table for its words: a very long token would
    # otherwise starve every other column (it breaks at its boundaries instead).
    cap = [max(_WIDEST * width, h) for h in hard]
    natural, headed, least, floor = (
        [min(v, c) for v, c in zip(values, cap, strict=True)]
        for values in (natural, headed, least, floor)
    )
    if sum(natural) <= width:
        total = sum(c.weight for c in cols) or 1.0
        spare = width - sum(natural)
        return [v + spare * c.weight / total for v, c in zip(natural, cols, strict=True)]
    tiers = ((headed, natural), (least, headed), (floor, least), (hard, floor))
    for low, high in tiers:
        if sum(low) <= width:
            spare = width - sum(low)
            gaps = [h - lo for lo, h in zip(low, high, strict=True)]
            return [lo + spare * g / sum(gaps) for lo, g in zip(low, gaps, strict=True)]
    # Not even the short pieces fit: chips keep their width, the rest is shared by it.
    chips = [any(row[k].bg is not None and row[k].text for row in rows) for k in range(n)]
    fixed = sum(f for f, c in zip(hard, chips, strict=True) if c)
    loose = sum(f for f, c in zip(hard, chips, strict=True) if not c)
    scale = max(width - fixed, pad * n) / loose if loose else 1.0
    return [f if c else f * scale for f, c in zip(hard, chips, strict=True)]


def _aligned(x: float, w: float, col: Col) -> float:
    """Where text in the column at ``x`` [pt] of width ``w`` [pt] is anchored [pt]."""
    return x + w - _PAD if col.align == "right" else x + _PAD
