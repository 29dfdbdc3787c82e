"""The batch on a Dask distributed cluster gives the same files as the local process pool."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import dask
import pytest
from distributed import LocalCluster

from safety_audit.batch import run_batch
from safety_audit.cli import EXIT_UNASSESSABLE, EXIT_USAGE, main
from safety_audit.profile import load_profile

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_logs"


def files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_dask_on_a_local_cluster_writes_what_the_local_pool_writes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for name in ("zarco_thruster_fault.mcap", "zarco_onboard_misconfigured.mcap"):
        shutil.copyfile(SAMPLES / name, corpus / name)
    (corpus / "cut.mcap").write_bytes(b"#ROSBAG V2.0\n" + bytes(64))
    local = run_batch([corpus], tmp_path / "local", load_profile(), jobs=2)
    assert [r.status for r in local.rows] == ["error", "ok", "ok"]

    # In-process workers keep the test quick; two threads run two tasks at once.
    with LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0"
    ) as cluster:
        out = tmp_path / "dask"
        code = main(
            ["batch", str(corpus), "-o", str(out), "--scheduler", cluster.scheduler_address]
        )
        # A relative path is sent absolute: workers do not run in this directory.
        monkeypatch.chdir(tmp_path)
        rel = tmp_path / "relative"
        args = ["batch", "corpus/zarco_thruster_fault.mcap", "-o", str(rel)]
        assert main([*args, "--scheduler", cluster.scheduler_address]) == 0
        recorded = json.loads((rel / "zarco_thruster_fault.json").read_text())["recording"]
        assert recorded["path"] == str(corpus / "zarco_thruster_fault.mcap")
    assert code == EXIT_UNASSESSABLE  # the cut file, reported, not fatal
    assert files(out) == files(tmp_path / "local")
    assert "[3/3]" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    recording = str(SAMPLES / "zarco_nominal.mcap")
    args = ["batch", recording, "-o", str(tmp_path), "--scheduler", "tcp://127.0.0.1:1"]
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code = main(args)
    assert code == EXIT_UNASSESSABLE
    err = capsys.readouterr().err
    assert "tcp://127.0.0.1:1" in err
    assert len(err.strip().splitlines()) == 1
    assert main([*args, "--jobs", "2"]) == EXIT_USAGE
