"""The PDF's layout engine: generic pages, flow and tables, knowing nothing of audits."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

import safety_audit.reports._pdf_layout as layout
from safety_audit.reports._pdf_layout import MAX_CELL_LINES, Cell, Col, Flow

if TYPE_CHECKING:
    from matplotlib.figure import Figure

needs_poppler = pytest.mark.skipif(
    not shutil.which("pdftotext"), reason="poppler-utils (pdftotext) is not installed"
)


def test_the_engine_imports_nothing_of_the_report() -> None:
    tree = ast.parse(Path(layout.__file__).read_text(encoding="utf-8"))
    ours = {
        node.module
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("safety_audit")
    }
    ours |= {
        alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for alias in node.names
        if alias.name.startswith("safety_audit")
    }
    # Only the text measuring and wrapping: no report data, figures, or audit vocabulary.
    assert ours == {"safety_audit.reports._text"}


def render(path: Path, draw: Callable[[Flow], None]) -> str:
    from matplotlib.backends.backend_pdf import PdfPages  # noqa: PLC0415

    with PdfPages(path, metadata={"CreationDate": None}) as pdf:
        flow = Flow(pdf, "the footer")
        draw(flow)
        flow.finish()
    out = subprocess.run(
        ["pdftotext", "-layout", str(path), "-"], capture_output=True, text=True, check=True
    )
    return out.stdout


@needs_poppler
def test_a_table_without_rows_shows_its_note_instead(tmp_path: Path) -> None:
    cols = [Col("Name", 1.0), Col("Value", 1.0, "right")]

    def draw(flow: Flow) -> None:
        flow.table(cols, [], empty="Nothing to list here.")
        flow.table([Col("Heading alone", 1.0)], [])
        flow.table(cols, [["a", Cell("chip", "#ff0000", "#ffffff", True)]], empty="unused")

    text = " ".join(render(tmp_path / "t.pdf", draw).split())
    assert "Nothing to list here." in text
    assert "Name" not in text.split("Heading alone")[0]  # the empty table drew no heading
    assert "Heading alone" in text
    assert "chip" in text
    assert "unused" not in text


@needs_poppler
def test_long_cells_and_paragraphs_break_over_pages(tmp_path: Path) -> None:
    words = " ".join(f"w{i}" for i in range(4000))

    def draw(flow: Flow) -> None:
        flow.para(words)
        flow.kv([("Label", words)])
        flow.table([Col("Cell", 1.0)], [[words]] * 3)

    text = render(tmp_path / "long.pdf", draw)
    pages = text.split("\f")
    assert len([p for p in pages if p.strip()]) > 2
    assert all("the footer" in p for p in pages if p.strip())
    assert "w3999" in text  # the paragraph runs on to its end
    # A cell keeps at most MAX_CELL_LINES lines, the last ending in an ellipsis.
    table = text.rsplit("Cell", 1)[1]
    assert "\N{HORIZONTAL ELLIPSIS}" in table
    assert len([ln for ln in table.splitlines() if ln.strip()]) <= 3 * MAX_CELL_LINES + 2


class Box:
    """A figure for the engine: one empty axes, ``height_in`` inches high."""

    def __init__(self, height_in: float) -> None:
        self.height_in = height_in

    @property
    def draw(self) -> Callable[[Figure], None]:
        return lambda fig: fig.add_subplot().set_xlabel("a label")


def flow_into(path: Path, draw: Callable[[Flow], None]) -> Flow:
    from matplotlib.backends.backend_pdf import PdfPages  # noqa: PLC0415

    with PdfPages(path, metadata={"CreationDate": None}) as pdf:
        flow = Flow(pdf, "the footer")
        draw(flow)
        flow.finish()
    return flow


@pytest.mark.parametrize("lead_lines", range(0, 44, 3))
@pytest.mark.parametrize("height_in", [3.0, 5.2, 6.8, 8.5])
def test_a_caption_and_its_heading_stay_with_their_figure(
    lead_lines: int, height_in: float, tmp_path: Path
) -> None:
    # Whatever fills the page before, the heading, the figure and its caption share a page,
    # and neither the figure nor its caption runs past the page's foot.
    caption = "The caption of the figure, long enough to take two lines. " * 4
    spec = Box(height_in)

    def draw(flow: Flow) -> None:
        flow.para("\n".join(f"line {k}" for k in range(lead_lines)) or "one line")
        flow.keep_with_figure(40.0, spec, caption)
        flow.heading("The figure's heading", 3)
        flow.figure(spec, caption)
        flow.para("after the figure")

    placed = flow_into(tmp_path / "f.pdf", draw).placed
    (heading,) = [p for p in placed if p.kind == "heading"]
    (figure,) = [p for p in placed if p.kind == "figure"]
    (cap,) = [p for p in placed if p.kind == "caption"]
    assert heading.page == figure.page == cap.page
    foot = layout.PAGE_SIZE_IN[1] * layout.PT - layout._MARGIN_BOTTOM
    assert figure.bottom <= cap.top <= cap.bottom <= foot + 0.01
    # The figure shrinks only so far to stay with its caption, unless taller than a page.
    drawn = figure.bottom - figure.top - 4.0
    if height_in * layout.PT < foot - layout._MARGIN_TOP - 80.0:
        assert drawn >= layout._MIN_FIGURE * height_in * layout.PT - 0.01


def test_the_engine_keeps_the_skill_caption_on_its_figure_page(tmp_path: Path) -> None:
    # The report's own case: section heading, intro, skill heading, summary, a 5.85 in figure
    # and a three-line caption come out on one page (the caption used to start the next).
    spec = Box(5.85)
    caption = "R of skill goto against mission time [s]; hatched: R UNKNOWN. " * 5

    def draw(flow: Flow) -> None:
        flow.keep_with_figure(110.0, spec, caption)
        flow.heading("Safety-state timelines")
        flow.para("Each skill's safety state R over the five level bands. " * 6)
        flow.keep_with_figure(36.0, spec, caption)
        flow.heading("Skill goto", 3)
        flow.para("Worst level FATAL    Max R 96")
        flow.figure(spec, caption)

    placed = flow_into(tmp_path / "s.pdf", draw).placed
    assert {p.page for p in placed} == {1}, placed


@needs_poppler
def test_a_long_footer_ends_before_the_page_number(tmp_path: Path) -> None:
    """A footer too long for the line (a deep recording path) is cut with an ellipsis, clear
    of the page number, on every page."""
    from matplotlib.backends.backend_pdf import PdfPages  # noqa: PLC0415

    footer = "start of the footer " + "x" * 400 + " end of the footer"
    with PdfPages(tmp_path / "f.pdf", metadata={"CreationDate": None}) as pdf:
        flow = Flow(pdf, footer)
        flow.para("one")
        flow.new_page()
        flow.para("two")
        flow.finish()
    text = subprocess.run(
        ["pdftotext", "-layout", str(tmp_path / "f.pdf"), "-"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    pages = [p for p in text.split("\f") if p.strip()]
    assert len(pages) == 2
    for number, page in enumerate(pages, start=1):
        line = next(ln for ln in page.splitlines() if "start of the footer" in ln)
        assert "end of the footer" not in line  # cut short
        assert re.fullmatch(rf".*x\S?\s{{2,}}page {number}", line.rstrip())  # clear of it
