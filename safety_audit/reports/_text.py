r"""Recorded text made safe to draw with matplotlib, for the figures and the PDF report.

A topic name or a log string is untrusted. In HTML the template escapes it; drawn by matplotlib
it needs other care: mathtext is switched off where text is drawn (``text.parse_math``), and a
character the font lacks (a control character, a script DejaVu does not cover) would draw as a
box and warn, so it is shown as its ``\uXXXX`` escape instead. Long text is wrapped by measured
width, and a word longer than a line is broken, so no string can run off the page.

This module imports matplotlib; only the renderers import it, when called.
"""

from __future__ import annotations

from functools import cache

from matplotlib import font_manager
from matplotlib.ft2font import FT2Font, LoadFlags

__all__ = ["FONT", "MONO", "clean", "ellipsize", "text_width_pt", "wrap"]

FONT = "DejaVu Sans"
"""The report's proportional font (ships with matplotlib, so every machine has it)."""

MONO = "DejaVu Sans Mono"
"""The report's monospaced font, for identifiers, topics and evidence."""

ELLIPSIS = "\N{HORIZONTAL ELLIPSIS}"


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


def _break_word(word: str, width_pt: float, size_pt: float, family: str, bold: bool) -> list[str]:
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

    Words are split at spaces; a word wider than a line is broken between characters (a long
    topic name has no spaces). Newlines in the text are kept.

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
    for paragraph in text.split("\n"):
        current = ""
        for word in paragraph.split(" "):
            candidate = word if not current else f"{current} {word}"
            if text_width_pt(candidate, size_pt, family, bold=bold) <= width_pt:
                current = candidate
                continue
            if current:
                lines.append(current)
            pieces = _break_word(word, width_pt, size_pt, family, bold)
            lines.extend(pieces[:-1])
            current = pieces[-1] if pieces else ""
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
