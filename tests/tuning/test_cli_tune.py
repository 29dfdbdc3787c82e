"""The ``tune`` command: its outputs are deterministic, and every failure is one line.

A small corpus (three missions of the session corpus, and a file that is no recording) with a
grid of a few values keeps these cheap; the done-when run is ``test_tune_corpus``.
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path
from typing import Any

import pytest
import yaml
from click.testing import CliRunner
from tunekit import SimCorpus

from safety_audit.cli import cli, main
from safety_audit.detectors import Detection, detect
from safety_audit.profile import Profile, load_profile
from safety_audit.readers import Signals, extract_signals
from safety_audit.sim import truth_path
from safety_audit.tuning import tune
from safety_audit.tuning.recommend import check_loadable

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
SMALL = ("nominal", "thruster_cutouts", "thruster_loss")
GRID = ["--sweep", "goto.p1_s=4,5", "--sweep", "supervisor.xcrit=20,30"]


@pytest.fixture
def small_corpus(sim_corpus: SimCorpus, tmp_path: Path) -> Path:
    folder = tmp_path / "small"
    folder.mkdir()
    done: set[str] = set()
    for sim in sim_corpus.sims:
        if sim.scenario.name in SMALL and sim.scenario.name not in done:
            done.add(sim.scenario.name)
            shutil.copy(sim.path, folder / sim.path.name)
            shutil.copy(truth_path(sim.path), folder / truth_path(sim.path).name)
    (folder / "broken.mcap").write_bytes(b"this is not an MCAP file\n")
    return folder


def test_outputs_are_byte_identical_and_a_bad_file_is_skipped(
    small_corpus: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    outputs = []
    for run in ("a", "b"):
        out = tmp_path / run
        code = main(
            ["tune", str(small_corpus), "--truth", str(small_corpus), "-o", str(out), *GRID]
        )
        assert code == 0
        outputs.append({p.name: p.read_bytes() for p in sorted(out.iterdir())})
    assert set(outputs[0]) == {"tune.html", "tuning.json", "recommended.yaml"}
    assert outputs[0] == outputs[1]
    err = capsys.readouterr().err
    skipped = [line for line in err.splitlines() if "broken.mcap" in line]
    assert len(skipped) == 2  # one line per run
    assert skipped[0].startswith("safety-audit: skipped ")
    assert "Traceback" not in err
    assert b"broken.mcap" in outputs[0]["tune.html"]
    check_loadable(outputs[0]["recommended.yaml"].decode(), None)


def test_nothing_readable_exits_3_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 64)
    code = main(
        [
            "tune",
            str(bad),
            "--truth",
            str(SAMPLES / "zarco_nominal.truth.json"),
            "-o",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3
    assert len(err) == 1
    assert "bad.mcap" in err[0]


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--sweep", "supervisor.xcritt=1,2"], "xcritt"),
        (["--sweep", "goto.p1_s=4,five"], "'five' is not a number"),
        (["--objective", "wrong_aborts,speed"], "unknown metric(s) speed"),
        (["--set", "supervisor.xcrit"], "PATH=VALUE"),
    ],
)
def test_bad_options_exit_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], needle: str
) -> None:
    rec = SAMPLES / "zarco_nominal.mcap"
    truth = SAMPLES / "zarco_nominal.truth.json"
    code = main(["tune", str(rec), "--truth", str(truth), "-o", str(tmp_path / "o"), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1
    assert needle in err[0]


def test_bad_truth_exits_2_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    labels = tmp_path / "labels.csv"
    labels.write_text("recording,start_s,end_s\nzarco_nominal.mcap,1,2\n", encoding="utf-8")
    code = main(
        [
            "tune",
            str(SAMPLES / "zarco_nominal.mcap"),
            "--truth",
            str(labels),
            "-o",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1
    assert "labels.csv" in err[0]
    assert "target" in err[0]


@pytest.mark.parametrize("kind", ["missing", "dangling", "not_utf8", "missing_dir"])
def test_a_truth_that_cannot_be_read_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    truth = tmp_path / ("gone" if kind == "missing_dir" else "labels.csv")
    if kind == "dangling":
        truth.symlink_to(tmp_path / "nowhere.csv")
    elif kind == "not_utf8":
        truth.write_bytes(b"recording,target\n\xff\xfe\x00bad\n")
    out = tmp_path / "o"
    code = main(
        ["tune", str(SAMPLES / "zarco_nominal.mcap"), "--truth", str(truth), "-o", str(out)]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err  # labels are the user's input, like a profile: not exit 3
    assert len(err) == 1
    assert truth.name in err[0]
    assert not out.exists()


def test_unlabelled_corpus_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    labels = tmp_path / "labels.csv"
    labels.write_text("recording,target,start_s,end_s\nother.mcap,none,,\n", encoding="utf-8")
    code = main(
        [
            "tune",
            str(SAMPLES / "zarco_nominal.mcap"),
            "--truth",
            str(labels),
            "-o",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "no recording of the corpus is labelled" in err


def test_an_override_of_a_skill_parameter_wins_over_the_recording() -> None:
    """The recordings carry P1 = 5 in their skill_start events; a what-if must not be ignored."""
    rec = SAMPLES / "zarco_thruster_fault.mcap"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = load_profile()
        what_if = load_profile(None, {"goto.p1_s": 9.0})
        signals = extract_signals(rec, base, progress=False)
        recorded = detect(signals, base)
        changed = detect(signals, what_if)
    assert {r.params["p1_s"] for r in recorded.runs} == {5.0}
    assert {r.params["p1_s"] for r in changed.runs} == {9.0}
    assert [f.raised_ns for f in recorded.faults] != [f.raised_ns for f in changed.faults]
    # Other recorded parameters still come from the recording.
    assert [r.params["timeout_s"] for r in changed.runs] == [
        r.params["timeout_s"] for r in recorded.runs
    ]


def test_overlay_text_is_a_mapping_of_key_paths(tmp_path: Path) -> None:
    text = "# comment\ngoto.p1_s: 6.0\nsupervisor.xcrit: 24\n"
    profile = check_loadable(text, None)
    assert profile.skills["goto"].params["p1_s"] == 6.0
    assert profile.supervisor.xcrit == 24
    assert yaml.safe_load("{}\n") == {}
    assert check_loadable("{}\n", None).supervisor.xcrit == 20


def test_help_lists_the_options() -> None:
    result = CliRunner().invoke(cli, ["tune", "--help"])
    assert result.exit_code == 0
    for option in ("--truth", "--profile", "--set", "--sweep", "--objective", "--output"):
        assert option in result.output


def test_each_recording_is_read_once_and_detection_runs_per_detector_variant(
    small_corpus: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Counted around the real functions: a supervisor variant never detects again."""
    reads: list[Path] = []
    detections: list[Signals] = []

    def counting_extract(path: Path, profile: Profile, **kwargs: Any) -> Signals:
        reads.append(Path(path))
        return extract_signals(path, profile, **kwargs)

    def counting_detect(signals: Signals, profile: Profile) -> Detection:
        detections.append(signals)
        return detect(signals, profile)

    monkeypatch.setattr("safety_audit.tuning.corpus.extract_signals", counting_extract)
    monkeypatch.setattr("safety_audit.tuning.sweep.detect", counting_detect)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = tune(
            [small_corpus],
            [small_corpus],
            sweeps=["goto.p1_s=4,5", "supervisor.xcrit=16,20,30", "supervisor.w=0,1"],
        )
    missions = len(result.corpus.missions)
    assert missions == len(SMALL)
    assert len(reads) == len(SMALL) + 1  # every recording once, the broken file included
    assert len(set(reads)) == len(reads)
    # The profile as given (recorded P1), then P1 pinned at 4 and at 5: three detector variants.
    assert result.detection_runs == 3
    assert len(detections) == 3 * missions
    assert result.variants > result.detection_runs
