"""Batch audits: per-mission results identical to single audits, a bad file survived, resume.

The expected verdicts come from the samples' ground-truth files, the expected per-mission
outputs from the ``audit`` command run on its own.
"""

from __future__ import annotations

import csv
import hashlib
import importlib
import json
import os
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

from safety_audit.batch import BatchResult, _workers_env, find_missions, run_batch
from safety_audit.cli import EXIT_OK, EXIT_UNASSESSABLE, main
from safety_audit.profile import load_profile

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_logs"
GOOD = (
    "zarco_nominal.mcap",
    "zarco_thruster_fault.mcap",
    "zarco_onboard_misconfigured.mcap",
    "zarco_nominal_no_imu.mcap",
    "zarco_gps_jumps_ros2",
)
HOSTILE = "<img src=x onerror=alert(1)>"
CORRUPT = f"{HOSTILE}.mcap"
FORMULA = "=cmd.mcap"


def truth(name: str) -> dict[str, object]:
    stem = name.removesuffix(".mcap")
    expected = json.loads((SAMPLES / f"{stem}.truth.json").read_text())["expected"]
    assert isinstance(expected, dict)
    return expected


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Five good recordings (one a ROS 2 bag directory) in a nested folder, a file that is not a
    recording, and a good one whose name a spreadsheet would read as a formula."""
    root = tmp_path_factory.mktemp("corpus")
    (root / "day1").mkdir()
    for name in GOOD:
        src = SAMPLES / name
        if src.is_dir():
            shutil.copytree(src, root / "day1" / name)
        else:
            shutil.copyfile(src, root / "day1" / name)
    (root / CORRUPT).write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    shutil.copyfile(SAMPLES / "zarco_nominal.mcap", root / FORMULA)
    (root / "day1" / "notes.txt").write_text("not a recording, and not named like one")
    return root


@pytest.fixture(scope="module")
def batch(corpus: Path, tmp_path_factory: pytest.TempPathFactory) -> BatchResult:
    out = tmp_path_factory.mktemp("out")
    lines: list[str] = []
    result = run_batch([corpus], out, load_profile(), jobs=2, progress=lines.append)
    assert len([line for line in lines if line.startswith("[")]) == len(GOOD) + 2
    return result


def test_discovery_finds_recordings_and_bag_directories_in_path_order(corpus: Path) -> None:
    missions = find_missions([corpus])
    paths = [Path(m.path).relative_to(corpus).as_posix() for m in missions]
    assert paths == sorted(paths)
    assert set(paths) == {f"day1/{n}" for n in GOOD} | {CORRUPT, FORMULA}
    names = {Path(m.path).name: m.name for m in missions}
    assert names["zarco_gps_jumps_ros2"] == "zarco_gps_jumps_ros2"
    assert names["zarco_nominal.mcap"] == "zarco_nominal"
    # The same stem twice gets a digest of the resolved path each; so do the summary's names.
    twice = find_missions([corpus / "day1" / "zarco_nominal.mcap", SAMPLES / "zarco_nominal.mcap"])
    assert len({m.name for m in twice}) == 2
    for m in twice:
        assert m.path == os.path.realpath(m.path)
        digest = hashlib.sha256(os.fsencode(m.path)).hexdigest()[:8]
        assert m.name == f"zarco_nominal-{digest}"
    (index,) = find_missions([Path("elsewhere/index.mcap")])
    assert index.name.startswith("index-")


def test_each_mission_is_what_a_single_audit_writes(batch: BatchResult, tmp_path: Path) -> None:
    by_path = {Path(r.path).name: r for r in batch.rows}
    for name in ("zarco_thruster_fault.mcap", "zarco_gps_jumps_ros2"):
        row = by_path[name]
        single = tmp_path / row.mission
        code = main(["audit", row.path, "-q", "--json", f"{single}.json", "-o", f"{single}.html"])
        assert code == EXIT_OK
        assert (batch.directory / f"{row.mission}.json").read_bytes() == Path(
            f"{single}.json"
        ).read_bytes()
        assert (batch.directory / f"{row.mission}.html").read_bytes() == Path(
            f"{single}.html"
        ).read_bytes()


def test_every_missions_json_is_the_audits(batch: BatchResult) -> None:
    from safety_audit.pipeline import audit  # noqa: PLC0415
    from safety_audit.reports import result_to_dict  # noqa: PLC0415
    from safety_audit.reports._json import dumps  # noqa: PLC0415

    ok = [r for r in batch.rows if r.status == "ok"]
    assert len(ok) == len(GOOD) + 1
    for row in ok:
        expected = dumps(result_to_dict(audit(row.path, load_profile(), progress=False)))
        assert (batch.directory / f"{row.mission}.json").read_text(encoding="utf-8") == expected


def test_the_summary_holds_every_mission_with_its_verdict(batch: BatchResult) -> None:
    rows = read_csv(batch.directory / "fleet.csv")
    assert [r["path"] for r in rows] == sorted(r["path"] for r in rows)
    by_name = {Path(r["path"]).name: r for r in rows}
    for name in GOOD:
        row, expected = by_name[name], truth(name)
        assert row["status"] == "ok"
        assert row["aborted"] == ("true" if expected["aborted"] else "false"), name
        if "worst_level" in expected:
            assert row["worst_level"] == expected["worst_level"], name
        if "assessable" in expected:
            assert row["assessable"] == ("true" if expected["assessable"] else "false"), name
        doc = json.loads((batch.directory / row["json"]).read_text())
        assert row["sha256"] == doc["recording"]["sha256"]
    # The robot that disagreed with the model (sample_logs/README): one interval.
    assert by_name["zarco_onboard_misconfigured.mcap"]["onboard_disagreements"] == "1"
    assert by_name["zarco_nominal.mcap"]["onboard_disagreements"] == ""  # not recorded
    missing = by_name["zarco_nominal_no_imu.mcap"]["not_assessed"]
    assert "/zarco/imu/data" in missing


def test_a_bad_file_is_a_row_with_its_one_line_error(batch: BatchResult, corpus: Path) -> None:
    (bad,) = batch.failed
    assert Path(bad.path).name == CORRUPT
    assert bad.status == "error"
    assert bad.error is not None
    assert "\n" not in bad.error
    assert CORRUPT in bad.error
    assert not (batch.directory / f"{bad.mission}.json").exists()
    rows = read_csv(batch.directory / "fleet.csv")
    (row,) = [r for r in rows if r["status"] == "error"]
    assert row["error"] == bad.error
    assert row["aborted"] == ""


def test_a_formula_like_name_is_quoted_in_the_csv(batch: BatchResult) -> None:
    rows = read_csv(batch.directory / "fleet.csv")
    assert "'=cmd" in [r["mission"] for r in rows]
    assert (batch.directory / "=cmd.json").is_file()  # the file keeps its own name


def test_faults_per_primitive_pool_over_the_fleet(batch: BatchResult) -> None:
    docs = [json.loads((batch.directory / r.json).read_text()) for r in batch.rows if r.json]
    pooled = {
        (r["skill"], r["primitive"]): r for r in read_csv(batch.directory / "fleet_occurrence.csv")
    }
    bounds = load_profile().model.occurrence_rates_per_h
    levels = ("VERY_LOW", "LOW", "HIGH", "RELATIVELY_HIGH")
    for key, row in pooled.items():
        prims = [
            p
            for d in docs
            for p in d["occurrence"]["primitives"]
            if (p["skill"], p["primitive"]) == key
        ]
        episodes = sum(p["episodes"] for p in prims)
        hours = sum(p["skill_s"] for p in prims) / 3600.0
        assert int(row["episodes"]) == episodes
        assert float(row["rate_per_h"]) == pytest.approx(episodes / hours, abs=1e-3)
        level = levels[sum(episodes / hours > b for b in bounds)]
        assert row["observed"] == level
    # The thruster fault's AccelerationControl episodes (3 surges) are in it.
    assert int(pooled[("goto", "acceleration_control")]["episodes"]) >= 3
    per_mission = read_csv(batch.directory / "fleet_primitives.csv")
    assert len(per_mission) == sum(len(d["occurrence"]["primitives"]) for d in docs)


def test_the_fleet_page_is_self_contained_and_escaped(batch: BatchResult) -> None:
    html = (batch.directory / "index.html").read_text(encoding="ascii")
    assert "<img" not in html
    assert "&lt;img src=x onerror=alert(1)&gt;" in html

    class Links(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.refs: list[str] = []

        def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
            assert tag not in {"script", "link", "img", "iframe"}
            self.refs += [v or "" for k, v in attrs if k in {"href", "src"}]

    page = Links()
    page.feed(html)
    for ref in page.refs:
        assert "://" not in ref
        if not ref.startswith("#"):
            assert (batch.directory / ref.replace("%3D", "=")).is_file(), ref
    assert "would have aborted" in html
    assert "zarco_thruster_fault" in html


def test_resume_skips_what_is_up_to_date_and_gives_the_same_summary(
    batch: BatchResult, corpus: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    shutil.copytree(batch.directory, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    again = run_batch([corpus], out, load_profile(), jobs=1, resume=True)
    assert len(again.resumed) == len(GOOD) + 1  # everything but the bad file
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def _two_nominal_copies(tmp_path: Path) -> Path:
    """A folder of two copies of the nominal sample, ``a.mcap`` and ``b.mcap``."""
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for name in ("a.mcap", "b.mcap"):
        shutil.copyfile(SAMPLES / "zarco_nominal.mcap", corpus / name)
    return corpus


def test_resume_audits_again_what_changed(tmp_path: Path) -> None:
    corpus = _two_nominal_copies(tmp_path)
    out = tmp_path / "out"
    first = run_batch([corpus], out, load_profile(), jobs=1)
    assert [r.aborted for r in first.rows] == [False, False]
    # b is now another recording: its SHA-256 no longer matches its JSON.
    shutil.copyfile(SAMPLES / "zarco_thruster_fault.mcap", corpus / "b.mcap")
    second = run_batch([corpus], out, load_profile(), jobs=1, resume=True)
    assert second.resumed == ("a",)
    assert [r.aborted for r in second.rows] == [False, True]
    # Another profile matches nothing.
    other = load_profile(None, {"supervisor.ycrit": 12})
    third = run_batch([corpus], out, other, jobs=1, resume=True)
    assert third.resumed == ()
    doc = json.loads((out / "a.json").read_text())
    assert doc["profile"]["sha256"] == other.sha256


def test_batch_command_exit_code_and_progress(
    corpus: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = [str(corpus / "day1" / "zarco_nominal.mcap")]
    assert main(["batch", *good, "-o", str(tmp_path / "a"), "--jobs", "1"]) == EXIT_OK
    assert main(["batch", *good, str(corpus / CORRUPT), "-o", str(tmp_path / "b")]) == (
        EXIT_UNASSESSABLE
    )
    captured = capsys.readouterr()
    assert "[1/1] zarco_nominal: no abort" in captured.err
    assert "2 mission(s): 0 would have aborted, 1 not assessed" in captured.out
    assert "Traceback" not in captured.err


def test_parquet_copies_hold_the_csv_rows(batch: BatchResult) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    assert batch.parquet
    for name in ("fleet", "fleet_primitives", "fleet_occurrence"):
        table = pq.read_table(str(batch.directory / f"{name}.parquet"))
        rows = read_csv(batch.directory / f"{name}.csv")
        assert table.num_rows == len(rows)
        assert table.column_names == list(rows[0])


def test_workers_start_with_one_blas_thread_unless_the_user_says(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    with _workers_env():
        assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
        assert os.environ["OMP_NUM_THREADS"] == "3"  # the user's own setting stands
    assert "OPENBLAS_NUM_THREADS" not in os.environ
    assert os.environ["OMP_NUM_THREADS"] == "3"


_HEAP_PROBE = """
import contextlib, json, resource
import numpy as np
from safety_audit.batch._missions import _mission_heap

def faults(heap, count, words):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    with heap():  # one mission
        for _ in range(count):
            np.ones(words)  # freed at once
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

sizes = [(400, 1 << 17), (40, 9 << 17)]  # 1 MiB arrays; 9 MiB ones, as a group of chunks
print(json.dumps([[faults(h, n, w) for h in (contextlib.nullcontext, _mission_heap)]
                  for n, w in sizes]))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_a_mission_reuses_its_arrays_where_the_environment_pinned_malloc(tmp_path: Path) -> None:
    """Dask's nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``: without the mission's
    heap settings every 1 MiB array is mapped and page-faulted anew (256 faults each), and so
    is every 9 MiB buffer of a group of MCAP chunks."""
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"}
    run = subprocess.run(
        [sys.executable, "-c", _HEAP_PROBE], capture_output=True, text=True, check=True, env=env
    )
    (outside, inside), (outside_9, inside_9) = json.loads(run.stdout)
    assert outside > 400 * 200  # the probe sees the pinned behaviour: 256 faults per MiB
    assert inside < outside / 20
    # However large the pages the kernel faults in a fresh map (4 KiB, or folios of up to
    # 2 MiB), each 9 MiB map takes several; reused, the buffer takes none after the first.
    assert outside_9 > 40 * 4
    assert inside_9 < outside_9 / 8  # a group's buffer is reused too


class _Libc:
    """What `_mission_heap` asks of the C library, recorded."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, int, int]] = []

    def mallopt(self, param: int, value: int) -> int:
        self.calls.append(("mallopt", param, value))
        return 1

    def malloc_trim(self, pad: int) -> int:
        self.calls.append(("malloc_trim", pad, 0))
        return 1


@pytest.mark.parametrize(
    ("env", "restored"),
    [
        ({"MALLOC_TRIM_THRESHOLD_": "65536"}, (128 << 10, 65536)),
        ({"MALLOC_MMAP_THRESHOLD_": "1048576"}, (1 << 20, 128 << 10)),
        ({"MALLOC_TRIM_THRESHOLD_": "lots"}, (128 << 10, 128 << 10)),
        ({}, None),
    ],
)
def test_the_mission_heap_is_set_back_after_the_mission(
    monkeypatch: pytest.MonkeyPatch, env: dict[str, str], restored: tuple[int, int] | None
) -> None:
    _missions = importlib.import_module("safety_audit.batch._missions")  # the module itself

    for name in ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_"):
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    libc = _Libc()
    monkeypatch.setattr(_missions, "_libc", lambda: libc)
    with pytest.raises(RuntimeError), _missions._mission_heap():
        raise RuntimeError  # set back however the mission ends
    if restored is None:
        assert libc.calls == []  # nothing pinned: malloc left as it is
        return
    mmap, trim = -3, -1
    assert libc.calls == [
        ("mallopt", mmap, 16 << 20),
        ("mallopt", trim, 32 << 20),
        ("mallopt", mmap, restored[0]),
        ("mallopt", trim, restored[1]),
        ("malloc_trim", 0, 0),
    ]


def _links(html: str) -> list[str]:
    class Links(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.refs: list[str] = []

        def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
            self.refs += [v or "" for k, v in attrs if k == "href"]

    page = Links()
    page.feed(html)
    return [r for r in page.refs if not r.startswith("#")]


def test_a_batch_without_html_writes_and_links_no_report(tmp_path: Path) -> None:
    corpus = _two_nominal_copies(tmp_path)
    out = tmp_path / "out"
    first = run_batch([corpus], out, load_profile(), jobs=1, html=False)
    assert sorted(p.name for p in out.glob("*.html")) == ["index.html"]
    assert [r.html for r in first.rows] == [None, None]
    assert [r.json for r in first.rows] == ["a.json", "b.json"]
    assert all(s.html is None for s in first.suites)
    links = _links((out / "index.html").read_text(encoding="ascii"))
    assert "a.json" in links
    for ref in links:  # the fleet page points at nothing that was not written
        assert (out / ref).is_file(), ref
    # Resuming without HTML needs only the JSON results.
    again = run_batch([corpus], out, load_profile(), jobs=1, resume=True, html=False)
    assert again.resumed == ("a", "b")
    assert [r.html for r in again.rows] == [None, None]
    # The batch's own (with HTML) does not take them as up to date: it writes the reports.
    full = run_batch([corpus], out, load_profile(), jobs=1, resume=True)
    assert full.resumed == ()
    assert [r.html for r in full.rows] == ["a.html", "b.html"]
    assert (out / "a.html").is_file()
    # Audited again without HTML, a report of the earlier audit is no longer left beside it.
    run_batch([corpus], out, load_profile(), jobs=1, html=False)
    assert sorted(p.name for p in out.glob("*.html")) == ["index.html"]
