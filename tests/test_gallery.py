"""The gallery in reports/ shows what the tool says today about the shipped samples."""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import pytest

from safety_audit.cli import main
from safety_audit.reports import gallery_entry, render_index

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = sorted((ROOT / "sample_logs").glob("*.mcap"))
ROWS = [
    line.split("\t")
    for line in (ROOT / "reports" / "gallery.tsv").read_text(encoding="utf-8").splitlines()
    if line.strip()
]
GALLERY = [(row[0], row[1], row[2]) for row in ROWS]
"""(report name, recording relative to the repository root, profile) per gallery report."""


def test_every_sample_has_a_gallery_report() -> None:
    assert SAMPLES
    listed = {(recording, profile) for _, recording, profile in GALLERY}
    for sample in SAMPLES:
        assert (f"sample_logs/{sample.name}", "zarco") in listed, sample.name
    for name, _, _ in GALLERY:
        assert (ROOT / "reports" / f"{name}.html").is_file(), name
        assert (ROOT / "reports" / f"{name}.json").is_file(), name
        assert (ROOT / "reports" / f"{name}.pdf").is_file(), name
    assert {p for _, _, p in GALLERY} >= {"zarco", "zarco_mission", "husky"}
    assert all(len(row) == 4 and row[3].strip() for row in ROWS), "name, recording, profile, what"


class Links(HTMLParser):
    """Every href of a page, and its text."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.hrefs: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        href = dict(attrs).get("href")
        if tag == "a" and href is not None:
            self.hrefs.append(href)

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def test_index_links_every_report_and_says_its_verdict() -> None:
    index = ROOT / "reports" / "index.html"
    raw = index.read_text(encoding="ascii")  # written as ASCII with character references
    page = Links()
    page.feed(raw)
    text = " ".join(" ".join(page.text).split())
    for name, _, _ in GALLERY:
        for kind in ("html", "pdf", "json"):
            assert f"{name}.{kind}" in page.hrefs, (name, kind)
        verdict = json.loads((ROOT / "reports" / f"{name}.json").read_text())["verdict"]
        if verdict["aborted"]:
            assert f"ABORT at {verdict['abort_t_s']:.3f} s" in text, name
    assert all((ROOT / "reports" / href).is_file() for href in page.hrefs)
    assert "http://" not in raw
    assert "https://" not in raw
    assert "<script" not in raw


def test_index_is_escaped_and_deterministic(tmp_path: Path) -> None:
    hostile = "</td><script>alert(1)</script>"
    doc = json.loads((ROOT / "reports" / "zarco_nominal.json").read_text())
    doc["recording"]["path"] = hostile
    result = tmp_path / "r.json"
    result.write_text(json.dumps(doc), encoding="utf-8")
    entry = gallery_entry("r", hostile, result, {"html": None, "pdf": None, "json": "r.json"})
    first, second = tmp_path / "a.html", tmp_path / "b.html"
    render_index([entry], first, tool_version="0")
    render_index([entry], second, tool_version="0")
    assert first.read_bytes() == second.read_bytes()
    raw = first.read_text(encoding="ascii")
    assert "<script>" not in raw
    assert "&lt;/td&gt;&lt;script&gt;alert(1)&lt;/script&gt;" in raw


@pytest.mark.parametrize(("name", "recording", "profile"), GALLERY, ids=[g[0] for g in GALLERY])
def test_gallery_json_is_current(
    name: str, recording: str, profile: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The gallery was made from the repository root with relative paths, as reports/README says.
    if not (ROOT / recording).exists():
        pytest.skip(f"{recording} is not beside this checkout")
    monkeypatch.chdir(ROOT)
    out = tmp_path / "result.json"
    main(["audit", recording, "--profile", profile, "--json", str(out)])
    shipped = json.loads((ROOT / "reports" / f"{name}.json").read_text())
    fresh = json.loads(out.read_text())
    for key in ("tool_version", "audit"):  # the version and the run time are not the result
        shipped.pop(key, None)
        fresh.pop(key, None)
    assert fresh == shipped, "regenerate the gallery: see reports/README.md"
