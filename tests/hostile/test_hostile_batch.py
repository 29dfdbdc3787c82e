"""Hostile batches: names that try to share an output, planted links, a batch that is killed.

- Output names: generated sets of recordings (the same name in many folders, a name that equals
  another mission's digest name, case-only and Unicode-normalisation differences, spaces,
  non-UTF-8 bytes, summary names, hidden and over-long names, symlinks, ``..``, hard links,
  the same file given twice and found by a folder scan) must map missions to outputs
  injectively, one mission per file, and every mission's report must survive the batch.
- The collision of issue 14 with the aborting sample: the fleet still counts its abort.
- Planted symlinks at an output's name and at the old fixed temporary name are never followed.
- A killed batch (SIGKILL, SIGTERM, SIGTERM with a handler, Ctrl-C) leaves no process behind.
"""

from __future__ import annotations

import copy
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safety_audit import batch as batch_module
from safety_audit.batch import (
    Mission,
    MissionOutput,
    _fold,
    audit_mission,
    find_missions,
    run_batch,
)
from safety_audit.cli import main
from safety_audit.errors import OutputError
from safety_audit.profile import Profile, load_profile
from safety_audit.reports._export import csv_cell

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
ABORTING = SAMPLES / "zarco_thruster_fault.mcap"
NOMINAL = SAMPLES / "zarco_nominal.mcap"

NAME_MAX = 255
LONGEST_NAME = NAME_MAX - len(".json") - len("..0123456789ab.tmp")
"""The longest output stem whose files, and the writer's temporary files, fit a file name."""

STEMS = (
    "a",
    "A",
    "a-00000000",
    "index",
    "Fleet",
    "fleet_occurrence",
    ".hidden",
    "with space",
    "ünïcødé",
    "\u00e9",  # é, composed
    "e\u0301",  # é, decomposed: the same name on a normalising file system
    "ß",
    "SS",
    "x" * 240,
    "a.b",
    "a.mcap",
    "-",
    "\udcff",  # a file name that is not UTF-8
    "=cmd",
    "a\nb",  # a newline: an output name never carries it
    "a_b",  # what the newline's name would become
    "\x1b[31mred",
)
FOLDERS = ("d1", "d2", "D1", "deep/er/d1", "sp ace", "ü")


def session_processes(sid: int) -> list[tuple[int, str]]:
    """Live (not zombie) processes of session ``sid``: (pid, command line)."""
    found: list[tuple[int, str]] = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        state, session = fields[0], int(fields[3])
        if session == sid and state != "Z":
            found.append((int(entry.name), cmdline.strip()))
    return found


def wait_for(check: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(0.05)
    return check()


# --- names ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def template() -> dict[str, Any]:
    """A real mission's JSON result, which the in-process runner below re-addresses."""
    from safety_audit.pipeline import audit  # noqa: PLC0415
    from safety_audit.reports import result_to_dict  # noqa: PLC0415

    return result_to_dict(audit(str(NOMINAL), load_profile(), progress=False))


def in_process(doc: dict[str, Any]) -> Callable[..., None]:
    """A stand-in for the local pool: each mission's result names its own path (no audit)."""
    from safety_audit.reports._json import dumps  # noqa: PLC0415

    def run(
        missions: Sequence[Mission],
        profile: Profile,
        jobs: int,
        done: Callable[[MissionOutput], None],
        budget: int | None = None,
    ) -> None:
        for mission in missions:
            mine = copy.deepcopy(doc)
            mine["recording"]["path"] = mission.path
            html = f"<p>{mission.path}</p>".encode("ascii", "xmlcharrefreplace")
            done(MissionOutput(mission, "ok", None, (), dumps(mine), html))

    return run


def check_injective(missions: Sequence[Mission], files: Sequence[Path]) -> None:
    """One mission per distinct file, names unique (without case or normalisation), valid."""
    inodes = {(p.stat().st_dev, p.stat().st_ino): p for p in files}
    assert len(missions) == len(inodes)
    assert all(m.path == os.path.realpath(m.path) for m in missions)
    assert {(os.stat(m.path).st_dev, os.stat(m.path).st_ino) for m in missions} == set(inodes)
    folded = [_fold(m.name) for m in missions]
    assert len(set(folded)) == len(folded), [m.name for m in missions]
    for m in missions:
        assert m.name
        assert "/" not in m.name
        assert m.name.isprintable() or "\udcff" in m.name
        assert len(os.fsencode(m.name)) <= LONGEST_NAME
        assert _fold(m.name) not in {"index", "fleet", "fleet_primitives", "fleet_occurrence"}


entries = st.lists(
    st.tuples(st.sampled_from(FOLDERS), st.sampled_from(STEMS), st.sampled_from((".mcap", ".bag"))),
    min_size=1,
    max_size=8,
    unique=True,
)


@settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(chosen=entries, data=st.data())
def test_generated_name_sets_map_missions_to_outputs_injectively(
    chosen: list[tuple[str, str, str]],
    data: st.DataObject,
    template: dict[str, Any],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(batch_module, "_run_local", in_process(template))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "fleet"
        files: list[Path] = []
        for folder, stem, suffix in chosen:
            path = root / folder / f"{stem}{suffix}"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(os.fsencode(str(path)))
            files.append(path)
        # Names equal to other missions' digest names, beside them.
        for m in find_missions([root]):
            if m.name != Path(m.path).name.rsplit(".", 1)[0] and data.draw(st.booleans()):
                impostor = root / data.draw(st.sampled_from(FOLDERS)) / f"{m.name}.mcap"
                if not impostor.exists():
                    impostor.parent.mkdir(parents=True, exist_ok=True)
                    impostor.write_bytes(b"impostor")
                    files.append(impostor)
        # Other names for the same files: symlinks, "..", a hard link, given twice.
        links = root / "links"
        links.mkdir()
        given: list[Path] = [root]
        for i, path in enumerate(files):
            how = data.draw(st.sampled_from(("none", "symlink", "dotdot", "hardlink", "twice")))
            if how == "symlink":
                (links / f"l{i}.mcap").symlink_to(path)
                given.append(links / f"l{i}.mcap")
            elif how == "dotdot":
                given.append(root / "d1" / ".." / path.relative_to(root))
            elif how == "hardlink":
                os.link(path, Path(tmp) / f"h{i}.mcap")
                given.append(Path(tmp) / f"h{i}.mcap")
            elif how == "twice":
                given += [path, path]
        order = data.draw(st.permutations(given))
        missions = find_missions(order)
        check_injective(missions, files)
        assert find_missions(list(reversed(order))) == missions  # the order given changes nothing

        out = Path(tmp) / "out"
        result = run_batch(order, out, load_profile(), jobs=1)
        assert [r.path for r in result.rows] == [m.path for m in missions]
        for m in missions:  # every mission's report survived, and is its own
            doc = json.loads((out / f"{m.name}.json").read_bytes())
            assert doc["recording"]["path"] == m.path
            assert (out / f"{m.name}.html").is_file()
        with (out / "fleet.csv").open(encoding="utf-8", newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == len(missions)
        assert {r["mission"] for r in rows} == {
            str(csv_cell(m.name)).encode("utf-8", "backslashreplace").decode() for m in missions
        }
        assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_the_same_recording_however_named_is_one_mission(tmp_path: Path) -> None:
    (tmp_path / "d1").mkdir()
    (tmp_path / "d2").mkdir()
    shutil.copyfile(ABORTING, tmp_path / "d2" / "a.mcap")
    (tmp_path / "alias.mcap").symlink_to(tmp_path / "d2" / "a.mcap")
    given = [
        tmp_path / "d1" / ".." / "d2" / "a.mcap",
        tmp_path / "d2" / "a.mcap",
        tmp_path / "alias.mcap",
        tmp_path,  # found again by the scan
    ]
    (mission,) = find_missions(given)
    assert mission == Mission(os.path.realpath(tmp_path / "d2" / "a.mcap"), "a")
    # A ROS 2 bag's directory and a file of it: one recording.
    bag = tmp_path / "bag"
    shutil.copytree(SAMPLES / "zarco_gps_jumps_ros2", bag)
    inside = sorted(bag.iterdir())
    (found,) = find_missions([*inside, bag, *inside])
    assert found == Mission(os.path.realpath(bag), "bag")


def test_a_symlink_loop_in_a_searched_folder_ends(tmp_path: Path) -> None:
    shutil.copyfile(NOMINAL, tmp_path / "a.mcap")
    for name in ("x", "y", "z"):
        (tmp_path / name).symlink_to(tmp_path)
    found: list[list[Mission]] = []
    thread = threading.Thread(target=lambda: found.append(find_missions([tmp_path])), daemon=True)
    thread.start()
    thread.join(5.0)
    assert found, "find_missions did not end in 5 s"
    assert [m.name for m in found[0]] == ["a"]


def test_a_fifo_is_a_failed_mission_not_a_hung_batch(tmp_path: Path) -> None:
    fifo = tmp_path / "a.mcap"
    os.mkfifo(fifo)
    outputs: list[MissionOutput] = []
    mission = Mission(str(fifo), "a")
    thread = threading.Thread(
        target=lambda: outputs.append(audit_mission(mission, load_profile())), daemon=True
    )
    thread.start()
    thread.join(5.0)
    assert outputs, "a FIFO blocked the audit"
    assert outputs[0].status == "error"
    assert "not a regular file" in (outputs[0].error or "")


# --- the collision of issue 14 --------------------------------------------------------------


def test_a_name_equal_to_the_aborting_missions_digest_name_cannot_hide_the_abort(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for folder in ("d1", "d2", "d3"):
        (tmp_path / folder).mkdir()
    shutil.copyfile(NOMINAL, tmp_path / "d1" / "a.mcap")
    shutil.copyfile(ABORTING, tmp_path / "d2" / "a.mcap")
    names = {Path(m.path).parent.name: m.name for m in find_missions([tmp_path])}
    hidden = names["d2"]  # a-<8 hex digits>
    assert hidden.startswith("a-")
    impostor = tmp_path / "d3" / f"{hidden}.mcap"
    shutil.copyfile(NOMINAL, impostor)

    # The impostor alone first: it has the name, and its outputs are in the folder.
    out = tmp_path / "out"
    first = run_batch([impostor], out, load_profile(), jobs=1)
    assert [r.mission for r in first.rows] == [hidden]

    # Then the whole fleet, resumed: the impostor's JSON never passes for the aborting mission.
    given = [tmp_path / "d1", tmp_path / "d2", tmp_path / "d3", tmp_path / "d1/../d2/a.mcap"]
    code = main(["batch", *map(str, given), "-o", str(out), "-j", "1", "--resume"])
    captured = capsys.readouterr()
    assert "3 mission(s): 1 would have aborted" in captured.out
    # Nothing up to date: the impostor's JSON has d2's name (d3 now has a name of its own).
    assert "0 up to date" in captured.out
    assert code == 0  # no --fail-on here: the summary line and fleet.csv carry the abort
    with (out / "fleet.csv").open(encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh))
    by_folder = {Path(r["path"]).parent.name: r for r in rows}
    assert sorted(by_folder) == ["d1", "d2", "d3"]
    assert len({r["mission"] for r in rows}) == 3
    assert [r["aborted"] for r in rows].count("true") == 1
    assert by_folder["d2"]["mission"] == hidden
    assert by_folder["d2"]["aborted"] == "true"
    assert by_folder["d3"]["mission"] != hidden
    assert json.loads((out / f"{hidden}.json").read_text())["verdict"]["aborted"] is True
    d3 = json.loads((out / f"{by_folder['d3']['mission']}.json").read_text())
    assert d3["recording"]["path"] == os.path.realpath(impostor)
    assert "would have aborted" in (out / "index.html").read_text()


def test_resume_never_takes_another_copys_outputs(tmp_path: Path) -> None:
    for folder in ("x", "y"):
        (tmp_path / folder).mkdir()
        shutil.copyfile(NOMINAL, tmp_path / folder / "a.mcap")  # the same bytes
    out = tmp_path / "out"
    run_batch([tmp_path / "x" / "a.mcap"], out, load_profile(), jobs=1)
    again = run_batch([tmp_path / "y" / "a.mcap"], out, load_profile(), jobs=1, resume=True)
    assert again.resumed == ()
    doc = json.loads((out / "a.json").read_text())
    assert doc["recording"]["path"] == os.path.realpath(tmp_path / "y" / "a.mcap")
    same = run_batch([tmp_path / "y" / "a.mcap"], out, load_profile(), jobs=1, resume=True)
    assert same.resumed == ("a",)


# --- outputs --------------------------------------------------------------------------------


def test_planted_symlinks_are_never_followed(
    tmp_path: Path, template: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(batch_module, "_run_local", in_process(template))
    shutil.copyfile(NOMINAL, tmp_path / "a.mcap")
    out = tmp_path / "out"
    out.mkdir()
    victims: dict[Path, bytes] = {}
    planted = (
        ".a.json.tmp",  # the old fixed temporary names
        ".a.html.tmp",
        ".fleet.csv.tmp",
        ".index.html.tmp",
        "a.json",  # the outputs themselves
        "a.html",
        "fleet.csv",
        "index.html",
    )
    for i, name in enumerate(planted):
        victim = tmp_path / f"victim{i}"
        victim.write_bytes(b"precious %d" % i)
        victims[victim] = victim.read_bytes()
        (out / name).symlink_to(victim)
    run_batch([tmp_path / "a.mcap"], out, load_profile(), jobs=1)
    for victim, before in victims.items():
        assert victim.read_bytes() == before
    for name in ("a.json", "a.html", "fleet.csv", "index.html"):
        assert not (out / name).is_symlink()
        assert (out / name).is_file()
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp") and not p.is_symlink()]


def test_an_output_that_names_an_input_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    listed = out / "fleet.csv"
    listed.write_text("a recording the user named so\n")
    with pytest.raises(OutputError, match="would overwrite the input") as err:
        run_batch([listed, NOMINAL], out, load_profile(), jobs=1)
    assert err.value.usage
    assert listed.read_text() == "a recording the user named so\n"
    bag = tmp_path / "bag"
    shutil.copytree(SAMPLES / "zarco_gps_jumps_ros2", bag)
    with pytest.raises(OutputError, match="would overwrite the input"):
        run_batch([bag], bag / "out", load_profile(), jobs=1)
    assert not (bag / "out").exists()


def test_an_output_folder_that_cannot_be_made_is_an_output_error(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="output folder"):
        run_batch([NOMINAL], tmp_path / "file" / "out", load_profile(), jobs=1)


# --- a killed batch -------------------------------------------------------------------------

SLOW = """
import os, time
from pathlib import Path

import safety_audit.batch as batch


def slow(mission, profile, budget=None):  # a mission that takes minutes
    marks = Path(os.environ["SLOW_MARKS"])
    (marks / f"worker-{os.getpid()}").write_text(str(os.getppid()))
    time.sleep(120)
    return batch._failed(mission, "slow")
"""

CHILD = """
import signal, sys
from pathlib import Path

import safety_audit.batch as batch
import slow_audit
from safety_audit.profile import load_profile

batch.audit_mission = slow_audit.slow
if sys.argv[2] == "handled":  # a program that turns SIGTERM into an exception
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
if __name__ == "__main__":
    paths = [f"/nonexistent/m{i}.mcap" for i in range(6)]
    batch._PRELOAD[:] = ["safety_audit.batch"]  # workers up sooner: no report modules
    batch.run_batch(paths, Path(sys.argv[1]) / "out", load_profile(), jobs=2)
"""


@pytest.mark.parametrize(
    ("how", "sig"),
    [
        ("plain", signal.SIGKILL),
        ("plain", signal.SIGTERM),
        ("handled", signal.SIGTERM),
    ],
    ids=["SIGKILL", "SIGTERM", "SIGTERM-handled"],
)
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="walks /proc")
def test_a_killed_batch_leaves_no_process_behind(
    tmp_path: Path, how: str, sig: signal.Signals
) -> None:
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(CHILD))
    (tmp_path / "slow_audit.py").write_text(textwrap.dedent(SLOW))
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)]),
        "SLOW_MARKS": str(tmp_path),
    }
    child = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path), how],
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        started = wait_for(lambda: len(list(tmp_path.glob("worker-*"))) >= 2, 60.0)
        assert started, child.stderr.read().decode() if child.poll() is not None else "no worker"
        before = session_processes(child.pid)
        # The batch, its fork server, its resource tracker and two workers.
        assert len(before) >= 5, before
        child.send_signal(sig)
        child.wait(10.0)
        gone = wait_for(lambda: not session_processes(child.pid), 5.0)
        assert gone, session_processes(child.pid)
    finally:
        for pid, _ in session_processes(child.pid):
            os.kill(pid, signal.SIGKILL)
        if child.poll() is None:
            child.kill()
            child.wait()
        assert child.stderr is not None
        child.stderr.close()
