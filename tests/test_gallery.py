"""The gallery in reports/ shows what the tool says today about the shipped samples."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from safety_audit.cli import main

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = sorted((ROOT / "sample_logs").glob("*.mcap"))


def test_every_sample_has_a_gallery_report() -> None:
    assert SAMPLES
    for sample in SAMPLES:
        assert (ROOT / "reports" / f"{sample.stem}.html").is_file(), sample.name
        assert (ROOT / "reports" / f"{sample.stem}.json").is_file(), sample.name


@pytest.mark.parametrize("sample", SAMPLES, ids=[s.stem for s in SAMPLES])
def test_gallery_json_is_current(
    sample: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The gallery was made from the repository root with relative paths, as reports/README says.
    monkeypatch.chdir(ROOT)
    out = tmp_path / "result.json"
    main(["audit", str(sample.relative_to(ROOT)), "--json", str(out)])
    shipped = json.loads((ROOT / "reports" / f"{sample.stem}.json").read_text())
    fresh = json.loads(out.read_text())
    for key in ("tool_version",):
        shipped.pop(key, None)
        fresh.pop(key, None)
    assert fresh == shipped, "regenerate the gallery: see reports/README.md"
