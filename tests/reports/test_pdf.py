"""render_pdf: the HTML report's sections as real, deterministic, vector PDF pages.

The pages are checked with poppler's own tools (pdfinfo, pdftoppm, pdftotext), not with the
library that wrote them; the tests skip where poppler-utils is not installed.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest

from safety_audit.pipeline import AuditResult, audit
from safety_audit.readers._types import IntegrityIssue, IntegrityKind
from safety_audit.reports import build_report, render_html, render_pdf
from safety_audit.reports._html import render_html_text

ROOT = Path(__file__).resolve().parents[2]
THRUSTER = ROOT / "sample_logs" / "zarco_thruster_fault.mcap"

needs_poppler = pytest.mark.skipif(
    not all(shutil.which(tool) for tool in ("pdftoppm", "pdftotext", "pdfinfo")),
    reason="poppler-utils (pdftoppm, pdftotext, pdfinfo) is not installed",
)


class Headings(HTMLParser):
    """The text of every h2 and h3 of a page, in order."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.found: list[tuple[str, str]] = []
        self._open: str | None = None
        self._text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in ("h2", "h3"):
            self._open, self._text = tag, []

    def handle_data(self, data: str) -> None:
        if self._open is not None:
            self._text.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == self._open:
            self.found.append((tag, " ".join("".join(self._text).split())))
            self._open = None


def headings(html: str, level: str) -> list[str]:
    parser = Headings()
    parser.feed(html)
    return [text for tag, text in parser.found if tag == level]


@pytest.fixture(scope="module")
def thruster() -> AuditResult:
    if not THRUSTER.is_file():
        pytest.skip(f"{THRUSTER} is not in this checkout")
    return audit(THRUSTER, progress=False)


@pytest.fixture(scope="module")
def thruster_pdf(thruster: AuditResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("pdf") / "report.pdf"
    render_pdf(build_report(thruster), out)
    return out


def pdftotext(path: Path, *args: str) -> str:
    out = subprocess.run(
        ["pdftotext", *args, str(path), "-"], capture_output=True, text=True, check=True
    )
    return out.stdout


def read_pgm(path: Path) -> tuple[int, int, bytes]:
    """Width, height and pixels of a binary greyscale PGM (what ``pdftoppm -gray`` writes)."""
    raw = path.read_bytes()
    match = re.match(rb"P5\s+(\d+)\s+(\d+)\s+(\d+)\s", raw)
    assert match is not None, path
    width, height, depth = (int(g) for g in match.groups())
    assert depth == 255
    pixels = raw[match.end() :]
    assert len(pixels) == width * height
    return width, height, pixels


@needs_poppler
def test_thruster_pdf_turns_into_real_pages(thruster_pdf: Path, tmp_path: Path) -> None:
    info = subprocess.run(
        ["pdfinfo", str(thruster_pdf)], capture_output=True, text=True, check=True
    ).stdout
    pages = int(re.search(r"^Pages:\s+(\d+)", info, re.M).group(1))  # type: ignore[union-attr]
    assert pages >= 5  # banner, map, the skill's figure, transitions, faults ... provenance
    assert re.search(r"^Page size:\s+841\.\d+ x 595\.\d+ pts \(A4\)", info, re.M), info
    subprocess.run(
        ["pdftoppm", "-gray", "-r", "30", str(thruster_pdf), str(tmp_path / "page")], check=True
    )
    rendered = sorted(tmp_path.glob("page-*.pgm"))
    assert len(rendered) == pages
    for page in rendered:
        width, height, pixels = read_pgm(page)
        assert width == 351  # landscape A4 at 30 dpi
        assert 247 <= height <= 249
        ink = sum(1 for p in pixels if p < 160)
        assert ink > 0.002 * width * height, f"{page.name} is blank"
    # The skill's figure is a page of its own kind: far more ink than a page of text.
    inks = [sum(1 for p in read_pgm(p)[2] if p < 250) for p in rendered]
    assert max(inks) > 3 * min(inks)


@needs_poppler
def test_pdf_has_the_html_sections_in_order(thruster: AuditResult, thruster_pdf: Path) -> None:
    html = render_html_text(build_report(thruster))
    sections = headings(html, "h2")
    assert sections[0] == "Data integrity"
    assert {"Trajectory", "Occurrence: declared versus observed", "Profile"} <= set(sections)
    text = " ".join(pdftotext(thruster_pdf).split())
    at = 0
    for title in sections:
        found = text.find(title, at)
        assert found >= 0, f"section {title!r} missing from the PDF (or out of order)"
        at = found + len(title)
    for title in headings(html, "h3"):
        assert title in text, title
    assert "ABORT at 122.000 s" in text
    assert "Why R reached 96" in text


@needs_poppler
def test_figures_are_vector_graphics(thruster_pdf: Path) -> None:
    raw = thruster_pdf.read_bytes()
    assert b"/Subtype /Image" not in raw  # no raster image anywhere, figures included
    text = pdftotext(thruster_pdf)
    # Axis labels are text in the PDF, not pixels.
    for label in ("mission time [s]", "east [m]", "north [m]", "safety state R of the skill"):
        assert label in text, label


def test_rendering_twice_gives_identical_bytes(
    thruster: AuditResult, thruster_pdf: Path, tmp_path: Path
) -> None:
    # Report data built anew, the HTML rendered from it first: neither changes the PDF.
    data = build_report(thruster)
    before = repr(data)
    render_html(data, tmp_path / "r.html")
    again = tmp_path / "again.pdf"
    render_pdf(data, again)
    assert repr(data) == before
    raw = again.read_bytes()
    assert raw == thruster_pdf.read_bytes()
    assert raw.startswith(b"%PDF-")
    assert b"/CreationDate" not in raw
    assert b"/Creator (safety-audit " in raw
    assert b"Matplotlib" not in raw  # fixed producer: no library version in the bytes


@needs_poppler
def test_hostile_text_neither_breaks_nor_leaves_the_page(cases: Any, tmp_path: Path) -> None:
    long_topic = "/robot/" + "x" * 300
    tricky = "$\\frac{1}{0}$ \x07bell \u4e2d\u6587 \U0001f680"
    result = cases.make_result(
        faults=cases.thruster_faults(evidence_text=cases.hostile + " " + tricky),
        integrity=[
            IntegrityIssue(
                IntegrityKind.GAP,
                long_topic,
                cases.at(1.0),
                cases.at(2.0),
                tricky,
            )
        ],
        topics={cases.hostile: ("std_msgs/msg/String", 1), long_topic: ("x", 2)},
    )
    out = tmp_path / "hostile.pdf"
    render_pdf(build_report(result), out)  # warnings are errors: no missing-glyph warning
    text = pdftotext(out)
    flat = "".join(text.split())
    assert "</script><imgsrc=xonerror=alert(1)>" in flat  # shown as text, verbatim
    assert "$\\frac{1}{0}$" in text  # no mathtext: the dollars stay
    assert "\\x07bell" in text  # what the font lacks, escaped
    assert "\\u4e2d\\u6587" in text
    # Every word lies inside the page: long names wrap instead of running off.
    bbox = pdftotext(out, "-bbox")
    pages = re.findall(r'<page width="([\d.]+)" height="([\d.]+)">(.*?)</page>', bbox, re.S)
    assert pages
    for width, height, body in pages:
        for x0, y0, x1, y1 in re.findall(
            r'<word xMin="([\d.-]+)" yMin="([\d.-]+)" xMax="([\d.-]+)" yMax="([\d.-]+)"', body
        ):
            assert float(x0) >= 0.0, x0
            assert float(x1) <= float(width), x1
            assert float(y0) >= 0.0, y0
            assert float(y1) <= float(height), y1


def test_audit_command_writes_the_pdf(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], thruster: AuditResult
) -> None:
    from safety_audit.cli import main  # noqa: PLC0415

    out = tmp_path / "report.pdf"
    assert main(["audit", str(THRUSTER), "-q", "--pdf", str(out)]) == 0
    assert out.read_bytes().startswith(b"%PDF-")
    assert f"  pdf: {out}" in capsys.readouterr().out
    assert not (tmp_path / "report.html").exists()  # only what was asked for


@needs_poppler
@pytest.mark.parametrize(
    ("case", "headline"),
    [
        ("ok_result", "No abort"),
        ("unknown_result", "NOT FULLY ASSESSABLE"),
        ("abort_result", "ABORT at 40.000 s"),
    ],
)
def test_the_first_page_leads_with_the_verdict(
    case: str, headline: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    result: AuditResult = request.getfixturevalue(case)
    data = build_report(result)
    out = tmp_path / "r.pdf"
    render_pdf(data, out)
    first = " ".join(pdftotext(out, "-f", "1", "-l", "1").split())
    assert first.startswith(headline), first[:200]
    for reason in data.verdict.not_assessed:
        assert " ".join(reason.split()) in first  # every reason, on the first page
    assert first.index(headline) < first.index("Data integrity")
