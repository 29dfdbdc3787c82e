"""The gallery in reports/ shows what the tool says today about the shipped samples."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from safety_audit.cli import main

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = sorted((ROOT / "sample_logs").glob("*.mcap"))
GALLERY = [
    tuple(line.split("\t"))
    for line in (ROOT / "reports" / "gallery.tsv").read_text().splitlines()
    if line.strip()
]
"""(report name, recording relative to the repository root, profile) per gallery report."""


def test_every_sample_has_a_gallery_report() -> None:
    assert SAMPLES
    listed = {(recording, profile) for _, recording, profile in GALLERY}
    for sample in SAMPLES:
        assert (f"sample_logs/{sample.name}", "zarco") in listed, sample.name
    for name, _, _ in GALLERY:
        assert (ROOT / "reports" / f"{name}.html").is_file(), name
        assert (ROOT / "reports" / f"{name}.json").is_file(), name
    assert {p for _, _, p in GALLERY} >= {"zarco", "zarco_mission", "husky"}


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
    for key in ("tool_version",):
        shipped.pop(key, None)
        fresh.pop(key, None)
    assert fresh == shipped, "regenerate the gallery: see reports/README.md"
