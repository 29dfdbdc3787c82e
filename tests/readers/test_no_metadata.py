"""rosbag2 directories without metadata.yaml: read from their storage files, with a warning.

Each bag is read twice: with its metadata.yaml (its own, or for the realdata directories that
lack one the metadata.yaml ``ros2 bag reindex`` is expected to write, stored beside them), and
with its storage files alone, copied into tmp_path (or read in place, for those realdata
directories, which are never written to). Both must give the same topics and counts, the same
messages (log times and bytes), the same decoded values and the same signals; only the second
warns, in one line naming the storage files. A directory with no storage file at all is still
refused in one line (exit 3 from the command line).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pytest
import yaml
from rosbags.rosbag2 import CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer

from safety_audit.cli import EXIT_OK, EXIT_UNASSESSABLE, main
from safety_audit.errors import LogReadError, SafetyAuditWarning
from safety_audit.pipeline import audit
from safety_audit.profile import load_profile
from safety_audit.readers import MessageDecodeError, Signals, extract_signals, open_log
from safety_audit.readers._recording import storage_files
from safety_audit.reports import result_to_dict
from safety_audit.sim import run_scenario, write_recording

from .conftest import HUMBLE, NS, T0_NS, Rec

ZARCO = load_profile()
REPO = Path(__file__).resolve().parents[2]
_MISSING = "metadata.yaml is missing"


@dataclass(frozen=True)
class Read:
    """Everything a reader hands on about a bag, in comparable form."""

    topics: dict[str, tuple[str, int]]
    span: tuple[int, int]
    messages: list[tuple[str, str, int, bytes]]
    decoded: dict[str, list[str]]
    integrity: tuple[object, ...]
    storage_files: tuple[str, ...]


def _decoded(src: object, raw: object) -> str:
    try:
        return repr(src.deserialize(raw))  # type: ignore[attr-defined]
    except MessageDecodeError as err:
        return f"MessageDecodeError: {err}"


def _read(path: Path) -> Read:
    with open_log(path) as src:
        raws = list(src.iter_messages())
        by_topic: dict[str, list[object]] = {}
        for raw in raws:
            by_topic.setdefault(raw.topic, []).append(raw)
        decoded = {
            topic: [_decoded(src, m) for m in (ms if len(ms) <= 50 else ms[:25] + ms[-25:])]
            for topic, ms in by_topic.items()
        }
        return Read(
            dict(src.topics),
            (src.start_ns, src.end_ns),
            [(m.topic, m.msgtype, m.log_time_ns, m.data) for m in raws],
            decoded,
            src.integrity,
            tuple(p.name for p in getattr(src, "storage_files", ())),
        )


def _read_warned(path: Path) -> tuple[Read, str]:
    with pytest.warns(SafetyAuditWarning, match=_MISSING) as record:
        read = _read(path)
    (warning,) = [w for w in record if issubclass(w.category, SafetyAuditWarning)]
    return read, str(warning.message)


def _storage_only(source: Path, target: Path) -> Path:
    """Copy a bag directory into tmp_path without its metadata.yaml."""
    target.mkdir(parents=True)
    for file in source.iterdir():
        if file.name != "metadata.yaml":
            shutil.copy(file, target / file.name)
    return target


def _assert_warning(text: str, folder: Path, names: tuple[str, ...]) -> None:
    assert "\n" not in text
    assert text.startswith(f"{folder}: {_MISSING}")
    files = "file" if len(names) == 1 else "files"
    assert f"its {len(names)} storage {files} ({', '.join(names[:5])}" in text
    assert "`ros2 bag reindex`" in text


def _assert_same_bag(with_metadata: Read, without: Read) -> None:
    assert without.topics == with_metadata.topics
    assert without.messages == with_metadata.messages
    assert without.decoded == with_metadata.decoded
    assert without.integrity == with_metadata.integrity == ()
    assert with_metadata.storage_files == ()
    if without.messages:
        times = [t for _, _, t, _ in without.messages]
        assert without.span == (times[0], times[-1])
        assert times == sorted(times)
    else:
        assert without.span == (0, 0)
    counts: dict[str, int] = {}
    for topic, _, _, _ in without.messages:
        counts[topic] = counts.get(topic, 0) + 1
    assert counts == {t: n for t, (_, n) in without.topics.items() if n}


def _assert_same_signals(a: Signals, b: Signals) -> None:
    assert (a.format, a.start_ns, a.end_ns) == (b.format, b.start_ns, b.end_ns)
    assert dict(a.topics) == dict(b.topics)
    assert a.integrity == b.integrity
    assert list(a.frames) == list(b.frames)
    for name, frame in a.frames.items():
        pd.testing.assert_frame_equal(
            frame.to_pandas(), b.frames[name].to_pandas(), check_exact=True
        )


# --- real recordings ---------------------------------------------------------------------------

# Bags with metadata.yaml, and how many storage files each has.
REAL_BAGS = {
    "ros2/rosbag2/talker_sqlite3": 1,
    "ros2/rosbag2/talker_mcap": 1,
    "ros2/rosbag2/wbag_sqlite3_split": 5,
    "ros2/rosbag2/wbag_mcap_split": 5,
    "ros2/geocam_rosbags_rs/test_bag_sqlite3": 1,
    "ros2/geocam_rosbags_rs/test_bag_mcap": 1,
    "ros2/plotjuggler/rosbag2_test": 1,  # no stored definitions: the default type store
    "ros2/bagel/db3_file_zstd": 1,
    "ros2/bagel/mcap_file_zstd": 1,
    "ros2/rosbag2/empty_bag": 1,
}
# Their metadata.yaml claims a span their messages do not have (wbag: 2623 to 3034 ns, while
# the messages run from 1000 to 2998 ns); read from the storage files, the span is the messages'.
SPAN_CLAIMED = {"ros2/rosbag2/wbag_sqlite3_split", "ros2/rosbag2/wbag_mcap_split"}


@pytest.mark.parametrize("relative", sorted(REAL_BAGS))
def test_real_bag_reads_the_same_without_its_metadata(
    realdata: Path, tmp_path: Path, relative: str
) -> None:
    source = realdata / relative
    bag = _storage_only(source, tmp_path / "bag")
    before = sorted(p.name for p in bag.iterdir())
    with_metadata = _read(source)
    without, warning = _read_warned(bag)
    assert sorted(p.name for p in bag.iterdir()) == before  # nothing written beside the bag
    _assert_same_bag(with_metadata, without)
    if relative not in SPAN_CLAIMED:
        assert without.span == with_metadata.span
    assert len(without.storage_files) == REAL_BAGS[relative]
    assert list(without.storage_files) == sorted(without.storage_files)  # name_0 ... name_4
    _assert_warning(warning, bag, without.storage_files)


def _reindexed_counts(target: Path) -> dict[str, int]:
    info = yaml.safe_load(target.read_text())["rosbag2_bagfile_information"]
    return {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in info["topics_with_message_count"]
        if t["message_count"]
    }


@pytest.mark.parametrize(
    "name",
    [
        "reindex_test_NO_METADATA",  # db3 files, with their (empty) -wal and -shm files
        "reindex_message_compression_NO_METADATA",  # each message a zstd frame
        "reindex_file_compression_NO_METADATA",  # db3.zstd files
    ],
)
def test_real_bag_that_lacks_metadata_reads_as_reindexed(
    realdata: Path, tmp_path: Path, name: str
) -> None:
    folder = realdata / "ros2/rosbag2" / name
    target = folder.with_name(f"{name}.expected-metadata.yaml")
    before = sorted(p.name for p in folder.iterdir())
    without, warning = _read_warned(folder)  # in place: it is read-only
    assert sorted(p.name for p in folder.iterdir()) == before
    reference = _storage_only(folder, tmp_path / name)
    shutil.copy(target, reference / "metadata.yaml")
    with_metadata = _read(reference)
    _assert_same_bag(with_metadata, without)
    counts = {t: n for t, (_, n) in without.topics.items() if n}
    assert counts == _reindexed_counts(target)
    assert len(without.storage_files) == 4
    assert [n.split(".")[0][-1] for n in without.storage_files] == ["0", "1", "2", "3"]
    _assert_warning(warning, folder, without.storage_files)
    # Decompressed, every payload is CDR (little-endian encapsulation) and decodes.
    assert all(data[:2] == b"\x00\x01" for _, _, _, data in without.messages)
    assert not any(
        d.startswith("MessageDecodeError") for ds in without.decoded.values() for d in ds
    )


def test_real_bag_whose_metadata_alone_is_wrong_reads_from_its_storage(
    realdata: Path, tmp_path: Path
) -> None:
    """wrong_rmw_test's metadata.yaml says ``wrong_format``; its storage says (and holds) cdr."""
    source = realdata / "ros2/rosbag2/wrong_rmw_test_sqlite3"
    with pytest.raises(LogReadError, match="wrong_format"):
        open_log(source)
    without, _ = _read_warned(_storage_only(source, tmp_path / "bag"))
    assert {t: n for t, (_, n) in without.topics.items()} == {
        "/array_topic": 4,
        "/test_topic": 3,
    }
    assert all(data[:2] == b"\x00\x01" for _, _, _, data in without.messages)


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_storage_of_a_foreign_serialisation_is_refused_as_with_metadata(
    tmp_path: Path, storage: StoragePlugin
) -> None:
    source = tmp_path / "source"
    writer = Ros2Writer(source, version=9, storage_plugin=storage)
    with writer:
        conn = writer.add_connection(
            "/t", "std_msgs/msg/String", typestore=HUMBLE, serialization_format="json"
        )
        writer.write(conn, T0_NS, b'{"data": "x"}')
    bag = _storage_only(source, tmp_path / "bag")
    for path in (source, bag):
        with pytest.raises(LogReadError) as err:
            open_log(path)
        text = str(err.value)
        assert "\n" not in text
        assert text.startswith(f"{path}: cannot open the ROS 2 bag")
        assert "Serialization format {'json'} is not supported" in text


# --- synthetic bags ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("storage", "compression"),
    [
        (StoragePlugin.SQLITE3, None),
        (StoragePlugin.MCAP, None),
        (StoragePlugin.SQLITE3, CompressionMode.FILE),
        (StoragePlugin.MCAP, CompressionMode.FILE),
        (StoragePlugin.SQLITE3, CompressionMode.MESSAGE),
        (StoragePlugin.MCAP, CompressionMode.MESSAGE),
    ],
    ids=[
        "sqlite3",
        "mcap",
        "sqlite3-file-zstd",
        "mcap-file-zstd",
        "sqlite3-msg-zstd",
        "mcap-msg-zstd",
    ],
)
def test_written_bag_reads_the_same_without_its_metadata(
    rec, tmp_path: Path, storage: StoragePlugin, compression: CompressionMode | None
) -> None:
    recs = rec.zarco(2.0)
    source = rec.ros2(recs, storage=storage, compression=compression)
    bag = _storage_only(source, tmp_path / "without")
    with_metadata = _read(source)
    without, warning = _read_warned(bag)
    _assert_same_bag(with_metadata, without)
    assert without.span == with_metadata.span == (recs[0].log_ns, recs[-1].log_ns)
    assert len(without.messages) == len(recs)
    _assert_warning(warning, bag, without.storage_files)
    expected = extract_signals(source, ZARCO)
    with pytest.warns(SafetyAuditWarning, match=_MISSING):
        fast = extract_signals(bag, ZARCO)
    with pytest.warns(SafetyAuditWarning, match=_MISSING):
        slow = extract_signals(bag, ZARCO, fast=False)
    assert set(fast.frames) == set(ZARCO.signals)
    _assert_same_signals(fast, expected)
    _assert_same_signals(slow, expected)


def test_split_bag_is_read_in_the_numeric_order_of_its_parts(rec, tmp_path: Path) -> None:
    """Twelve parts whose messages share one log time: ties come out part by part, 0 to 11."""
    bag = tmp_path / "split"
    bag.mkdir()
    for i in range(12):
        recs = [Rec("/t", "std_msgs/msg/String", T0_NS, {"data": f"part {i}"})]
        recs += [Rec("/u", "std_msgs/msg/Float64", T0_NS + (i + 1) * NS, {"data": float(i)})]
        part = rec.ros2(recs, name=f"part{i}")
        (db3,) = part.glob("*.db3")
        db3.rename(bag / f"split_{i}.db3")
    names = tuple(f"split_{i}.db3" for i in range(12))
    without, warning = _read_warned(bag)
    assert without.storage_files == names
    _assert_warning(warning, bag, names)
    assert "split_4.db3 and 7 more)" in warning
    assert without.topics == {"/t": ("std_msgs/msg/String", 12), "/u": ("std_msgs/msg/Float64", 12)}
    assert _strings(bag)[:12] == [f"part {i}" for i in range(12)]
    assert [t for _, _, t, _ in without.messages][12:] == [T0_NS + (i + 1) * NS for i in range(12)]
    assert without.span == (T0_NS, T0_NS + 12 * NS)


def _strings(bag: Path) -> list[str]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)
        with open_log(bag) as src:
            return [str(src.deserialize(m).data) for m in src.iter_messages()]  # type: ignore[attr-defined]


def test_storage_files_are_listed_in_split_order(tmp_path: Path) -> None:
    for name in (
        "b_10.db3",
        "b_2.db3",
        "b_1.db3",
        "b_1.db3.zstd",  # its uncompressed twin is there: the recorder stopped compressing it
        "b_0.mcap",
        "b_3.mcap.zstd",
        "b_2.db3-wal",
        "b_2.db3-shm",
        "notes.zstd",
        "readme.txt",
    ):
        (tmp_path / name).write_bytes(b"")
    (tmp_path / "nested.db3").mkdir()
    names = [p.name for p in storage_files(tmp_path)]
    assert names == ["b_0.mcap", "b_1.db3", "b_2.db3", "b_3.mcap.zstd", "b_10.db3"]


@pytest.mark.parametrize(
    ("name", "content", "words"),
    [
        ("rec_0.db3", b"not an sqlite database at all" * 10, "ROS 2 bag"),
        ("rec_0.db3.zstd", b"\x28\xb5\x2f\xfd" + b"\xff" * 40, "ROS 2 bag"),
        ("rec_0.mcap", b"\x89MCAP0\r\n" + b"\xff" * 40, "damaged or cut"),
    ],
)
def test_damaged_storage_without_metadata_is_refused_in_one_line(
    tmp_path: Path, name: str, content: bytes, words: str
) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / name).write_bytes(content)
    with pytest.raises(LogReadError) as err:
        open_log(bag)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"{bag}: ")
    assert words in text


# --- the simulator's bags and the command line -------------------------------------------------


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The nominal mission as ``safety-audit simulate --format ros2 [--compress]`` writes it."""
    sim = run_scenario("nominal")
    root = tmp_path_factory.mktemp("sim")
    return {
        "plain": write_recording(sim, root / "plain", "ros2").path,
        "zstd": write_recording(sim, root / "zstd", "ros2", compress=True).path,
    }


@pytest.mark.parametrize("kind", ["plain", "zstd"])
def test_simulated_bag_reads_and_audits_the_same_without_its_metadata(
    simulated: dict[str, Path], tmp_path: Path, kind: str
) -> None:
    source = simulated[kind]
    bag = _storage_only(source, tmp_path / "bag")
    without, warning = _read_warned(bag)
    _assert_same_bag(_read(source), without)
    assert without.storage_files == ((f"{kind}.db3.zstd",) if kind == "zstd" else ("plain.db3",))
    _assert_warning(warning, bag, without.storage_files)
    expected = extract_signals(source, ZARCO)
    with pytest.warns(SafetyAuditWarning, match=_MISSING):
        signals = extract_signals(bag, ZARCO)
    _assert_same_signals(signals, expected)
    if kind == "plain":
        reference = result_to_dict(audit(source, ZARCO))
        with pytest.warns(SafetyAuditWarning, match=_MISSING):
            result = result_to_dict(audit(bag, ZARCO))
        for doc in (reference, result):
            doc.pop("recording")
        assert json.dumps(result, sort_keys=True) == json.dumps(reference, sort_keys=True)


def test_cli_audit_and_info_read_a_bag_without_metadata(
    simulated: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _storage_only(simulated["plain"], tmp_path / "bag")
    assert main(["audit", "-q", str(simulated["plain"])]) == EXIT_OK
    reference = capsys.readouterr()
    assert main(["audit", "-q", str(bag)]) == EXIT_OK
    got = capsys.readouterr()
    assert got.out.replace(str(bag), "X") == reference.out.replace(str(simulated["plain"]), "X")
    lines = got.err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"safety-audit: warning: {bag}: {_MISSING}")
    assert "(plain.db3)" in lines[0]

    runs = {
        path: subprocess.run(
            [sys.executable, "-m", "safety_audit", "info", "--format", "json", str(path)],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=False,
        )
        for path in (simulated["plain"], bag)
    }
    for run in runs.values():
        assert run.returncode == EXIT_OK, run.stderr
        assert "Traceback" not in run.stderr
    docs = {path: json.loads(run.stdout) for path, run in runs.items()}
    for doc in docs.values():
        doc.pop("path")
        doc.pop("size_bytes")  # less by the size of metadata.yaml
        doc.pop("timing_source")  # without metadata.yaml every message is read
    assert docs[bag] == docs[simulated["plain"]]
    assert runs[simulated["plain"]].stderr == ""
    assert runs[bag].stderr.splitlines() == [
        line for line in runs[bag].stderr.splitlines() if _MISSING in line
    ]  # the warning is the one line on stderr, as audit prints it
    assert runs[bag].stderr.startswith(f"safety-audit: warning: {bag}: {_MISSING}")


@pytest.mark.parametrize(
    "contents",
    [
        (),
        ("readme.txt",),
        ("rec_0.db3-wal", "rec_0.db3-shm"),  # sqlite side files without their database
        ("notes.zstd",),
        ("sub/rec_0.db3",),  # storage files one level down are not this directory's
    ],
    ids=["empty", "readme", "sqlite-side-files", "other-zstd", "nested"],
)
def test_directory_without_storage_files_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], contents: tuple[str, ...]
) -> None:
    folder = tmp_path / "dir"
    folder.mkdir()
    for name in contents:
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(b"x")
    with pytest.raises(LogReadError) as err:
        open_log(folder)
    assert str(err.value) == (
        f"{folder}: directory holds no bag (no metadata.yaml, no rosbag2 .db3 or .mcap file)"
    )
    for command in ("audit", "info"):
        assert main([command, str(folder)]) == EXIT_UNASSESSABLE
        captured = capsys.readouterr()
        (line,) = captured.err.splitlines()
        if command == "info" and contents == ("sub/rec_0.db3",):
            # info lists the recordings of a folder as batch finds them: the bag sub/ is one
            assert "\n  sub " in captured.out
            assert line == f"safety-audit: {folder}: 1 of 1 recording could not be read"
            continue
        assert line.startswith(f"safety-audit: {folder}: directory holds no bag")
        assert "Traceback" not in captured.err


def test_cli_refusal_has_no_traceback_in_a_subprocess(tmp_path: Path) -> None:
    (tmp_path / "readme.txt").write_text("hello")
    run = subprocess.run(
        [sys.executable, "-m", "safety_audit", "audit", str(tmp_path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == EXIT_UNASSESSABLE
    (line,) = run.stderr.splitlines()
    assert line.startswith(f"safety-audit: {tmp_path}: directory holds no bag")
