"""``readers.is_recording``: the one rule of what a recording is, shared by batch and tune.

Every kind is built in tmp_path (an MCAP file, a ROS 1 bag, a lone ``.db3``, bag directories
with and without ``metadata.yaml``, in every storage form) and the real recordings are walked
in place; ``batch.find_missions`` and ``tuning.find_recordings`` must find the same recordings.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from safety_audit.batch import find_missions
from safety_audit.readers import RECORDING_SUFFIXES, is_recording
from safety_audit.tuning import find_recordings


def _folder(root: Path, *names: str) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    for name in names:
        (root / name).write_bytes(b"")
    return root


@pytest.mark.parametrize("name", ["a.mcap", "a.bag", "a.db3", "odd name.mcap"])
def test_a_file_named_as_a_recording_is_one(tmp_path: Path, name: str) -> None:
    assert is_recording(_folder(tmp_path, name) / name)


@pytest.mark.parametrize(
    "name", ["a.json", "a.mcap.zstd", "a.db3-wal", "a.db3-shm", "metadata.yaml", "mcap", "a.MCAP"]
)
def test_a_file_named_otherwise_is_not(tmp_path: Path, name: str) -> None:
    assert not is_recording(_folder(tmp_path, name) / name)


@pytest.mark.parametrize(
    "names",
    [
        ("metadata.yaml",),  # a bag with metadata, whatever else it holds
        ("metadata.yaml", "talker.mcap"),
        ("talker.db3",),  # sqlite storage: only rosbag2 writes it
        ("b_0.db3", "b_1.db3", "b_0.db3-wal"),
        ("part_0.db3.zstd",),  # file-compressed storage
        ("part_0.mcap.zstd", "part_1.mcap.zstd"),
        ("wbag_0.mcap", "wbag_1.mcap", "wbag_2.mcap"),  # named as one bag's splits
        ("rec_0.mcap",),
        ("rec_0.mcap", "rec_1.mcap.zstd"),
        ("a.mcap", "b_0.db3"),  # sqlite storage among the files: a bag
    ],
)
def test_a_bag_directory_is_one(tmp_path: Path, names: tuple[str, ...]) -> None:
    assert is_recording(_folder(tmp_path / "bag", *names))


@pytest.mark.parametrize(
    "names",
    [
        (),
        ("notes.txt", "a.db3-wal", "a.db3-shm", "x.zstd"),
        ("a.mcap", "b.mcap"),  # a folder of MCAP files: one recording each
        ("talker.mcap",),  # not named as a split: the file is the recording
        ("run_1.mcap", "run_2.mcap"),  # numbered, but no first split
        ("a_0.mcap", "b_0.mcap"),  # two stems: two bags' first splits, not one bag
        ("a_0.mcap", "a.mcap"),
        ("run_000.mcap", "run_001.mcap", "run_002.mcap"),  # a fleet's zero-padded numbering
        ("m_00.mcap", "m_01.mcap"),
        ("m_0.mcap", "m_01.mcap"),  # one of them is not a split's name
    ],
)
def test_a_folder_that_holds_no_single_bag_is_not_one(
    tmp_path: Path, names: tuple[str, ...]
) -> None:
    assert not is_recording(_folder(tmp_path / "folder", *names))


def test_a_nested_storage_name_is_a_folder_not_storage(tmp_path: Path) -> None:
    (tmp_path / "folder" / "x.db3").mkdir(parents=True)
    assert not is_recording(tmp_path / "folder")
    assert not is_recording(tmp_path / "folder" / "x.db3")  # a directory named .db3, empty


def test_what_cannot_be_examined_is_not_one(tmp_path: Path) -> None:
    assert not is_recording(tmp_path / "missing")
    assert not is_recording("bad\0name")
    assert is_recording(tmp_path / "missing.mcap")  # named as one: its audit says it is missing


def test_the_suffixes_are_the_files_is_recording_takes() -> None:
    assert RECORDING_SUFFIXES == (".mcap", ".bag", ".db3")


def _tree(root: Path) -> dict[str, bool]:
    """A tree of every kind; the value is whether it is one recording."""
    kinds = {
        "flat/a.mcap": True,
        "flat/b.bag": True,
        "flat/notes.txt": False,
        "mcaps/x.mcap": True,  # a folder of MCAP files: each is one
        "mcaps/y.mcap": True,
        "fleet/run_000.mcap": True,  # a fleet's numbering: a mission each, not one bag's splits
        "fleet/run_001.mcap": True,
        "bags/with_meta/metadata.yaml": False,
        "bags/with_meta/with_meta_0.mcap": False,
        "bags/no_meta_sqlite/no_meta_sqlite_0.db3": False,
        "bags/no_meta_sqlite/no_meta_sqlite_1.db3": False,
        "bags/no_meta_split/wbag_0.mcap": False,
        "bags/no_meta_split/wbag_1.mcap": False,
        "bags/zstd/part_0.db3.zstd": False,
    }
    for name in kinds:
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(b"")
    found = {name: flag for name, flag in kinds.items() if flag}
    for bag in ("with_meta", "no_meta_sqlite", "no_meta_split", "zstd"):
        found[f"bags/{bag}"] = True
    return found


def test_batch_and_tune_find_the_same_recordings(tmp_path: Path) -> None:
    expected = sorted(str(tmp_path / name) for name in _tree(tmp_path))
    by_batch = sorted(m.path for m in find_missions([tmp_path]))
    by_tune = sorted(str(p.resolve()) for p in find_recordings([tmp_path]))
    assert by_batch == expected
    assert by_tune == expected
    assert all(is_recording(p) for p in expected)


def test_tune_finds_a_bag_without_metadata(realdata: Path) -> None:
    """The issue's case: ``tune`` skipped a ROS 2 bag without metadata.yaml the readers open."""
    bag = realdata / "ros2" / "rosbag2" / "reindex_test_NO_METADATA"
    found = find_recordings([realdata / "ros2" / "rosbag2"])
    assert bag in found
    assert not any(p.parent == bag for p in found)  # the bag whole, not its storage files
    missions = [Path(m.path) for m in find_missions([realdata / "ros2" / "rosbag2"])]
    assert bag.resolve() in missions
    assert not any(p.parent == bag.resolve() for p in missions)


def test_the_real_recordings(realdata: Path) -> None:
    bags = [p for p in (realdata / "ros2").glob("*/*") if p.is_dir()]
    assert len(bags) >= 20
    assert all(is_recording(p) for p in bags), [p for p in bags if not is_recording(p)]
    files = [*realdata.glob("mcap/*/*.mcap"), *realdata.glob("ros1/*/*.bag")]
    assert files
    assert all(is_recording(p) for p in files)
    folders = [p for p in (*realdata.glob("mcap/*"), *realdata.glob("ros1/*")) if p.is_dir()]
    # folders of MCAP files (solvcon: four encodings of one drive, rosbag2: three recordings)
    # and of ROS 1 bags are searched, not read as one bag
    assert folders
    assert not any(is_recording(p) for p in folders)
    assert not any(is_recording(p) for p in (realdata / "ros2").glob("*"))  # groups of bags
    missions = {Path(m.path) for m in find_missions([realdata / "ros2", realdata / "mcap"])}
    assert set(bags) <= missions
    assert {p.resolve() for p in realdata.glob("mcap/*/*.mcap")} <= missions
    assert {p.resolve() for p in find_recordings([realdata / "ros2", realdata / "mcap"])} == {
        p.resolve() for p in missions
    }
