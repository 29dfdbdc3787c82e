"""``safety-audit profile check`` end to end on the nominal Zarco sample, with a small plan.

The GoTo-only ``zarco`` profile at one time per kind: three probes, each injected, audited on
the batch's pool and judged; the coverage report written as JSON and HTML, the copies with their
truth CSVs. Bad input: one line on stderr and the exit code, nothing written.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from safety_audit.cli import main

SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs"
NOMINAL = SAMPLE / "zarco_nominal.mcap"


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("check") / "campaign"
    args = ["profile", "check", str(NOMINAL), "--profile", "zarco", "--times", "1", "-j", "2"]
    assert main([*args, "-o", str(out), "-q"]) == 0
    return out


def test_the_coverage_json_judges_every_primitive(campaign: Path) -> None:
    doc = json.loads((campaign / "coverage.json").read_text(encoding="utf-8"))
    assert doc["schema"] == "safety-audit/coverage"
    assert doc["profile"] == "zarco"
    assert doc["blind_primitives"] == []
    cells = {(c["target"], c["kind"]): c for c in doc["cells"]}
    assert set(cells) == {
        ("goto.line", "stuck"),
        ("goto.rotation", "stuck"),
        ("goto.acceleration_control", "bias"),
    }
    for cell in cells.values():
        assert cell["status"] == "detected", cell
        assert cell["max_delay_s"] <= cell["window_s"] + 2.0
    # A sensor's fault that stops the pose: the GoTo rule finds it, and blames software (the
    # thrusters follow their commands): the report says the source differs.
    assert cells[("goto.line", "stuck")]["sources"] == ["software"]
    assert not cells[("goto.line", "stuck")]["source_ok"]
    assert doc["backgrounds"][0]["false_alarms"] == []


def test_the_copies_and_their_truth_are_a_labelled_corpus(campaign: Path) -> None:
    copies = sorted((campaign / "recordings").glob("*.mcap"))
    assert len(copies) == 3
    for copy in copies:
        truth = copy.with_name(copy.name.removesuffix(".mcap") + ".truth.csv")
        rows = list(csv.DictReader(truth.read_text(encoding="utf-8").splitlines()))
        assert rows
        assert all(r["recording"] == copy.name for r in rows)
        assert all(r["target"].startswith("goto.") and r["source"] == "hardware" for r in rows)
        assert (campaign / "audits" / (copy.stem + ".json")).is_file()


def test_the_html_page(campaign: Path) -> None:
    html = (campaign / "coverage.html").read_text(encoding="ascii")
    assert "Coverage of profile <code>zarco</code>" in html
    assert "Every primitive of the profile has at least one fault kind detected." in html
    assert "goto.rotation" in html
    assert "method" not in html
    assert "http://" not in html
    assert "https://" not in html


@pytest.mark.parametrize(
    ("args", "code", "says"),
    [
        (["--times", "0"], 2, "--times"),
        (["--profile", "no_such_profile"], 2, "no_such_profile"),
    ],
)
def test_bad_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], code: int, says: str
) -> None:
    out = tmp_path / "out"
    assert main(["profile", "check", str(NOMINAL), "-o", str(out), *args]) == code
    assert says in capsys.readouterr().err
    assert not out.exists()


def test_missing_and_damaged_recordings(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["profile", "check", str(tmp_path / "x.mcap"), "-o", str(out)]) == 2
    assert "no such file" in capsys.readouterr().err
    damaged = SAMPLE / "zarco_thruster_fault_truncated.mcap"
    assert main(["profile", "check", str(damaged), "-o", str(out), "-q"]) == 3
    err = capsys.readouterr().err
    assert "damaged" in err
    assert len(err.strip().splitlines()) == 1
    assert not (out / "coverage.json").exists()


def test_a_folder_that_holds_a_campaign_is_refused(
    campaign: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = sorted(p.name for p in (campaign / "recordings").iterdir())
    args = ["profile", "check", str(NOMINAL), "--profile", "zarco", "--times", "1", "-q"]
    assert main([*args, "-o", str(campaign)]) == 2
    assert "holds a campaign already" in capsys.readouterr().err
    assert sorted(p.name for p in (campaign / "recordings").iterdir()) == before


def test_on_a_dask_cluster_the_coverage_is_the_local_pools(campaign: Path, tmp_path: Path) -> None:
    from distributed import LocalCluster  # noqa: PLC0415 - only this test needs it

    with LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0"
    ) as cluster:
        out = tmp_path / "dask"
        args = ["profile", "check", str(NOMINAL), "--profile", "zarco", "--times", "1", "-q"]
        assert main([*args, "-o", str(out), "--scheduler", cluster.scheduler_address]) == 0
    local = json.loads((campaign / "coverage.json").read_text(encoding="utf-8"))
    dask = json.loads((out / "coverage.json").read_text(encoding="utf-8"))
    assert dask["cells"] == local["cells"]
    assert [p["outcomes"] for p in dask["probes"]] == [p["outcomes"] for p in local["probes"]]
