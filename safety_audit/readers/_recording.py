"""What a recording is: the one rule the readers, ``batch`` and ``tune`` share.

A recording is an MCAP file, a ROS 1 bag, a lone rosbag2 storage file (``.db3``), or a ROS 2
bag directory: one holding ``metadata.yaml``, or, without it (its recorder was killed, the file
was lost), one holding the storage files of one bag. A folder search takes a bag directory
whole and does not look inside it; every other folder is searched for recordings.

Files are told by their name here: a search must not skip a damaged ``.bag`` (its audit says
why it cannot be read), and :func:`~safety_audit.readers.open_log` reads a file's content
whatever its name.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["RECORDING_SUFFIXES", "is_recording", "storage_files"]

RECORDING_SUFFIXES = (".mcap", ".bag", ".db3")
"""Names of the files a folder search takes: MCAP files, ROS 1 bags, rosbag2 sqlite storage."""

_METADATA = "metadata.yaml"

_STORAGE_NAME = re.compile(r"(?P<stem>.*?)(?:_(?P<index>\d+))?\.(?:db3|mcap)(?:\.zstd)?", re.DOTALL)
"""A rosbag2 storage file: ``<stem>[_<split index>].db3|.mcap``, maybe ``.zstd``-compressed."""


def _split_order(path: Path) -> tuple[str, int, str]:
    match = _STORAGE_NAME.fullmatch(path.name)
    assert match is not None
    index = match.group("index")
    return match.group("stem"), -1 if index is None else int(index), path.name


def storage_files(folder: Path) -> list[Path]:
    """The rosbag2 storage files directly in ``folder``, in split order (``name_0``, ``name_1``...).

    They are the ``.db3`` (sqlite3) and ``.mcap`` files and their zstd-compressed forms
    (``.db3.zstd``, ``.mcap.zstd``); a compressed file whose uncompressed twin is there too (the
    recorder stopped while compressing it) is left out.

    Raises:
        OSError: The directory cannot be listed.
    """
    found = {p.name: p for p in folder.iterdir() if _STORAGE_NAME.fullmatch(p.name) and p.is_file()}
    kept = [p for name, p in found.items() if not (name.endswith(".zstd") and name[:-5] in found)]
    return sorted(kept, key=_split_order)


def _one_bags_splits(files: list[Path]) -> bool:
    """Whether storage files are one bag's: sqlite or compressed storage, or ``<stem>_<n>.mcap``.

    Only rosbag2 writes ``.db3`` and ``.zstd`` storage. Plain ``.mcap`` files are one bag's only
    when they are named as its splits: one stem, every file numbered as rosbag2 numbers them
    (``_0``, ``_1``... ``_10``, never zero-padded), the first split (``_0``) among them. A folder
    of MCAP files named otherwise holds one recording per file: ``run_000.mcap``,
    ``run_001.mcap``... is a fleet's numbering of its missions, not one bag's splits.
    """
    if any(not p.name.endswith(".mcap") for p in files):
        return True
    names = [_STORAGE_NAME.fullmatch(p.name) for p in files]
    stems = {m.group("stem") for m in names if m is not None}
    indices = {m.group("index") for m in names if m is not None}
    if len(stems) != 1 or None in indices:
        return False
    numbered = {i for i in indices if i is not None}
    return all(i == str(int(i)) for i in numbered) and "0" in numbered


def is_recording(path: Path | str) -> bool:
    """Whether ``path`` is one recording: what an audit reads and a folder search takes whole.

    A directory is one when it holds ``metadata.yaml``, or, without it, the storage files of one
    bag (:func:`storage_files`; ``.db3`` or compressed storage, or MCAP files named as one bag's
    splits, ``<stem>_0.mcap``, ``<stem>_1.mcap``...). A file is one when its name ends in
    ``.mcap``, ``.bag`` or ``.db3``. A path that cannot be examined is not one.

    ``open_log`` given a directory by name reads a little more than this: a folder holding one
    MCAP file not named as a split is read as a bag without metadata (it is one recording
    either way); a folder of several such files is refused.

    Args:
        path: A file or directory.
    """
    p = Path(path)
    try:
        if not p.is_dir():
            return p.suffix in RECORDING_SUFFIXES
        if (p / _METADATA).is_file():
            return True
        files = storage_files(p)
    except (OSError, ValueError):  # unreadable, or a NUL in the name
        return False
    return bool(files) and _one_bags_splits(files)
