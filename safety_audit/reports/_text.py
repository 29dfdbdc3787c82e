r"""Recorded text made safe to draw with matplotlib, for the figures and the PDF report.

A topic name or a log string is untrusted. In HTML the template escapes it; drawn by matplotlib
it needs other care: mathtext is switched off where text is drawn (``text.parse_math``), and a
character the font lacks (a control character, a script DejaVu does not cover) would draw as a
box and warn, so it is shown as its ``\uXXXX`` escape instead. Long text is wrapped by measured
width at spaces, and a word longer than a line is broken at its identifier boundaries (between
characters only when those are not enough), so no string can run off the page.

:class:`TextLines` draws such lines on a PDF page straight through the renderer, without
ligatures and without measuring them again (the PDF report's text is most of its drawing time).

This module imports matplotlib; only the renderers import it, when called.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from functools import cache

from matplotlib import font_manager
from matplotlib.artist import Artist
from matplotlib.backend_bases import RendererBase
from matplotlib.ft2font import FT2Font, LoadFlags
from matplotlib.text import Text

__all__ = [
    "FONT",
    "MONO",
    "NO_LIGATURES",
    "TextLines",
    "clean",
    "ellipsize",
    "identifier_pieces",
    "text_width_pt",
    "wrap",
]

FONT = "DejaVu Sans"
"""The report's proportional font (ships with matplotlib, so every machine has it)."""

MONO = "DejaVu Sans Mono"
"""The report's monospaced font, for identifiers, topics and evidence."""

ELLIPSIS = "\N{HORIZONTAL ELLIPSIS}"

_SLACK = 1e-6
"""Rounding allowance of a width compared with the width it must fit. [pt]"""

NO_LIGATURES = ("-liga", "-clig")
"""Font features of the text drawn: no ligature. matplotlib embeds a ligature's glyph (the "fi"
of "profile") in a second copy of its font, and text is measured character by character."""


@cache
def _font(family: str, bold: bool) -> FT2Font:
    prop = font_manager.FontProperties(family=family, weight="bold" if bold else "normal")
    return FT2Font(font_manager.findfont(prop, fallback_to_default=True))


@cache
def _charmap(family: str) -> frozenset[int]:
    return frozenset(_font(family, False).get_charmap())


def clean(text: str, family: str = FONT) -> str:
    r"""Return ``text`` with every character the font cannot draw shown as an escape.

    Args:
        text: Any text, untrusted.
        family: The font it will be drawn in.

    Returns:
        Printable text in the font's repertoire; tabs become spaces, other control characters
        and uncovered characters become ``\xNN`` or ``\uXXXX``.
    """
    covered = _charmap(family)
    out: list[str] = []
    for ch in text.replace("\t", " "):
        if ch == "\n" or (ch.isprintable() and ord(ch) in covered):
            out.append(ch)
        else:
            out.append(ch.encode("unicode_escape").decode("ascii"))
    return "".join(out)


@cache
def _char_pt(ch: str, family: str, bold: bool) -> float:
    """Advance width of one character at 1 pt."""
    font = _font(family, bold)
    font.set_size(100.0, 72)
    font.set_text(ch, 0.0, flags=LoadFlags.NO_HINTING)
    return float(font.get_width_height()[0]) / 64.0 / 100.0


def text_width_pt(text: str, size_pt: float, family: str = FONT, *, bold: bool = False) -> float:
    """Return the width of one line of text in points, from the font's advance widths."""
    return size_pt * sum(_char_pt(ch, family, bold) for ch in text)


_BREAKS = re.compile(r"(?<=[_.])(?=[^_.])|(?<=[^/])(?=/)")
"""Where an identifier may break: after a run of ``_`` or ``.``, and before a ``/``."""


def identifier_pieces(word: str) -> list[str]:
    """Split one word at the places an identifier may break, keeping every character.

    ``p2_acceleration`` gives ``p2_``, ``acceleration``; ``/zarco/odom`` gives ``/zarco``,
    ``/odom``; ``a.b`` gives ``a.``, ``b``. The pieces joined are the word.
    """
    return [piece for piece in _BREAKS.split(word) if piece]


def _break_chars(word: str, width_pt: float, size_pt: float, family: str, bold: bool) -> list[str]:
    pieces: list[str] = []
    current = ""
    for ch in word:
        if current and text_width_pt(current + ch, size_pt, family, bold=bold) > width_pt:
            pieces.append(current)
            current = ch
        else:
            current += ch
    if current:
        pieces.append(current)
    return pieces


def _break_word(word: str, width_pt: float, size_pt: float, family: str, bold: bool) -> list[str]:
    """Break a word wider than a line: at identifier boundaries, and between characters last."""
    pieces: list[str] = []
    current = ""
    for part in identifier_pieces(word):
        if text_width_pt(current + part, size_pt, family, bold=bold) <= width_pt:
            current += part
            continue
        if current:
            pieces.append(current)
        if text_width_pt(part, size_pt, family, bold=bold) <= width_pt:
            current = part
        else:  # no identifier boundary is enough: between characters
            broken = _break_chars(part, width_pt, size_pt, family, bold)
            pieces.extend(broken[:-1])
            current = broken[-1]
    if current:
        pieces.append(current)
    return pieces


def wrap(
    text: str,
    width_pt: float,
    size_pt: float,
    family: str = FONT,
    *,
    bold: bool = False,
    max_lines: int | None = None,
) -> list[str]:
    """Wrap cleaned text into lines no wider than ``width_pt``.

    Words are split at spaces; a word wider than a line is broken where an identifier may
    break (after ``_`` and ``.``, before ``/``: see :func:`identifier_pieces`), and only a piece
    still wider than the line between characters. No character is lost. Newlines are kept.

    Args:
        text: Text already passed through :func:`clean`.
        width_pt: Line width. [pt]
        size_pt: Font size. [pt]
        family: Font family.
        bold: Bold weight.
        max_lines: Keep at most this many lines, the last ending in an ellipsis.

    Returns:
        The lines (at least one, possibly empty).
    """
    lines: list[str] = []
    space = text_width_pt(" ", size_pt, family, bold=bold)
    width_pt += _SLACK  # a column as wide as its text holds it, whatever the rounding
    for paragraph in text.split("\n"):
        current, current_w = "", 0.0
        for word in paragraph.split(" "):
            word_w = text_width_pt(word, size_pt, family, bold=bold)
            if not current and word_w <= width_pt:
                current, current_w = word, word_w
                continue
            if current and current_w + space + word_w <= width_pt:
                current, current_w = f"{current} {word}", current_w + space + word_w
                continue
            if current:
                lines.append(current)
            pieces = _break_word(word, width_pt, size_pt, family, bold) if word else [""]
            lines.extend(pieces[:-1])
            current = pieces[-1]
            current_w = text_width_pt(current, size_pt, family, bold=bold)
        lines.append(current)
    if max_lines is not None and len(lines) > max_lines:
        lines = lines[:max_lines]
        lines[-1] = ellipsize(lines[-1] + ELLIPSIS, width_pt, size_pt, family, bold=bold)
    return lines


def ellipsize(
    text: str, width_pt: float, size_pt: float, family: str = FONT, *, bold: bool = False
) -> str:
    """Cut one line to ``width_pt``, ending in an ellipsis when cut."""
    if text_width_pt(text, size_pt, family, bold=bold) <= width_pt:
        return text
    body = text.removesuffix(ELLIPSIS)
    while body and text_width_pt(body + ELLIPSIS, size_pt, family, bold=bold) > width_pt:
        body = body[:-1]
    return body + ELLIPSIS


@cache
def _ascent(family: str, bold: bool) -> float:
    """Distance from a line's top to its baseline at 1 pt and 1.28 leading, as matplotlib has it.

    matplotlib centres a line's ascent and descent in its line height; with the font's typo
    metrics for both (not each line's own glyphs) every line sits on the same baseline.
    """
    font = _font(family, bold)
    os2 = font.get_sfnt_table("OS/2")
    em = float(font.units_per_EM)
    if os2 is None:  # pragma: no cover - every DejaVu face has an OS/2 table
        ascent, descent = font.ascender / em, -font.descender / em
    else:
        ascent, descent = os2["sTypoAscender"] / em, -os2["sTypoDescender"] / em
    return (_LEADING * (ascent + descent) + ascent - descent) / 2.0


_LEADING = 1.28


@cache
def _properties(family: str, bold: bool, size_pt: float) -> font_manager.FontProperties:
    return font_manager.FontProperties(
        family=family, weight="bold" if bold else "normal", size=size_pt
    )


@cache
def _features() -> Text:
    """What the PDF renderer asks a text for when it draws it: its font features."""
    return Text(fontfeatures=NO_LIGATURES)


class TextLines(Artist):
    """Lines of text drawn straight by the renderer, one under the other at a fixed pitch.

    A page of the PDF report holds a thousand lines of table cells and paragraphs, already
    cleaned, measured and wrapped; a matplotlib ``Text`` would measure each of them again (and
    a multi-line one loses its font features). This artist draws them at once, top-aligned at
    ``top_pt`` points from the top of a page ``page_height_pt`` points high, its lines
    ``leading`` times the size apart, left-aligned at ``x_pt`` or right-aligned to it.
    """

    def __init__(
        self,
        x_pt: float,
        top_pt: float,
        page_height_pt: float,
        lines: Sequence[str],
        size_pt: float,
        family: str = FONT,
        *,
        bold: bool = False,
        colour: str = "#000000",
        align: str = "left",
        leading: float = _LEADING,
    ) -> None:
        super().__init__()
        self._x = x_pt
        self._top = top_pt
        self._page = page_height_pt
        self._lines = tuple(lines)
        self._size = size_pt
        self._family = family
        self._bold = bold
        self._colour = colour
        self._right = align == "right"
        self._leading = leading

    def draw(self, renderer: RendererBase) -> None:
        """Draw the lines (the PDF renderer's units are points at the figure's dpi)."""
        if not self.get_visible():
            return
        figure = self.get_figure(root=True)
        scale = (figure.dpi if figure is not None else 72.0) / 72.0
        prop = _properties(self._family, self._bold, self._size)
        baseline = self._top + self._size * _ascent(self._family, self._bold)
        step = self._size * self._leading
        gc = renderer.new_gc()
        gc.set_foreground(self._colour)
        for k, line in enumerate(self._lines):
            if not line.strip():
                continue
            x = self._x
            if self._right:
                x -= text_width_pt(line, self._size, self._family, bold=self._bold)
            y = self._page - (baseline + k * step)
            renderer.draw_text(gc, x * scale, y * scale, line, prop, 0.0, False, _features())
        gc.restore()
        self.stale = False
