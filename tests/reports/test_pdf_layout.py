"""The PDF's layout engine: generic pages, flow and tables, knowing nothing of audits."""

from __future__ import annotations

import ast
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

import safety_audit.reports._pdf_layout as layout
from safety_audit.reports._pdf_layout import MAX_CELL_LINES, Cell, Col, Flow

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
