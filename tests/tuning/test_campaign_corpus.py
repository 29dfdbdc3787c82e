"""``tune`` on a campaign's folder: a labelled corpus of faults injected into a real background.

The campaign (``profile check``, GoTo-only ``zarco`` profile, one time per kind) injects faults
into the nominal Zarco sample that last the shipped P1 (5 s) plus 2 s; started from a P1 of 8 s,
which cannot see them end, ``tune`` on the campaign's ``recordings/`` (its own truth CSVs beside
each copy, found through the folder) must recommend a shorter P1, as it does on the simulated
corpus (``test_tune_corpus.py``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from safety_audit.cli import main
from safety_audit.profile import load_profile
from safety_audit.tuning import find_recordings, load_truths

NOMINAL = Path(__file__).resolve().parents[2] / "sample_logs" / "zarco_nominal.mcap"


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("campaign")
    args = ["profile", "check", str(NOMINAL), "--profile", "zarco", "--times", "1", "-q"]
    assert main([*args, "-o", str(out / "c"), "-j", "2"]) == 0
    return out / "c" / "recordings"


def test_tune_recovers_a_mis_set_p1_from_the_injected_corpus(corpus: Path, tmp_path: Path) -> None:
    out = tmp_path / "tuning"
    args = ["tune", str(corpus), "--truth", str(corpus), "--profile", "zarco", "-o", str(out)]
    assert main([*args, "--set", "goto.p1_s=8", "--sweep", "goto.p1_s=3,5,8"]) == 0
    doc = json.loads((out / "tuning.json").read_text(encoding="utf-8"))
    rec = doc["recommended"]["goto.p1_s"]
    assert rec["profile"] == 8.0
    assert rec["recommended"] < 8.0
    rows = {row["metric"]: row for row in doc["comparison"]}
    assert rows["missed_faults"]["baseline"] > 0
    assert rows["missed_faults"]["recommended"] == 0
    assert len(doc["missions"]) == 3


def test_a_folder_of_truth_csvs_labels_its_recordings(corpus: Path) -> None:
    truths = load_truths([corpus], load_profile("zarco"))
    names = {p.name for p in find_recordings([corpus])}
    assert names
    assert names == set(truths.by_name)
