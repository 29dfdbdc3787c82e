"""``open_log``: tell the recording's format from its content and open the matching reader."""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.errors import LogReadError, SafetyAuditWarning, one_line
from safety_audit.readers._bounded import ROS1_MAGIC
from safety_audit.readers._mcap import MCAP_MAGIC, McapSource
from safety_audit.readers._recording import is_recording, storage_files
from safety_audit.readers._source import CAUSE_CHARS, Format, LogSource, read_error
from safety_audit.readers._usertypes import TypesArg, UserTypes, resolve_types

if TYPE_CHECKING:
    from safety_audit.readers._rosbag import BagSource

__all__ = ["open_log"]

_ROSBAG_PREFIX = b"#ROSBAG V"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
_SIGNATURE_BYTES = 16
_NAMED_FILES = 5


def open_log(path: Path | str, *, types: TypesArg = None) -> LogSource:
    """Open a recording, detecting its format from its content rather than its name.

    MCAP files are recognised by their magic bytes, ROS 1 bags by ``#ROSBAG V2.0``, ROS 2 bags
    by the ``metadata.yaml`` of their directory (sqlite3 or mcap storage); a lone rosbag2
    ``.db3`` storage file is read too. A bag directory without ``metadata.yaml`` is read from
    its storage files (``.db3``, ``.mcap``, and their ``.zstd`` forms, in split order), with a
    :class:`~safety_audit.errors.SafetyAuditWarning` that names them, when they are one bag's
    (:func:`~safety_audit.readers.is_recording`: sqlite or compressed storage, MCAP files named
    as splits ``<name>_0.mcap``...; a lone MCAP file too). A folder of several MCAP files named
    otherwise holds several recordings, not one bag, and is refused. Use the result as a
    context manager.

    Args:
        path: File or bag directory.
        types: Message definitions for the types the recording carries none of (a ROS 2
            sqlite3 bag from Humble or earlier): parsed ``UserTypes``, or folders and files of
            ``.msg``/``.idl`` definitions (see :func:`safety_audit.readers.load_types`). A
            definition the recording carries wins; one that differs from it is a
            TYPE_CONFLICT finding.

    Returns:
        The open recording.

    Raises:
        LogReadError: The path does not exist, cannot be read, is empty, is not a regular
            file or directory (a FIFO would block), or is not a recording (a directory with
            neither ``metadata.yaml`` nor storage files, or one holding several MCAP
            recordings that are not one bag's splits). The message is one
            line naming the file and the cause.
        ConfigError: ``types`` names a definition that cannot be read (one line naming the
            file and the cause).

    Warns:
        SafetyAuditWarning: A bag directory without ``metadata.yaml`` was read from its
            storage files (one line, naming them).
    """
    file = Path(path)
    user = resolve_types((), types)
    try:
        if file.is_dir():
            return _open_directory(file, user)
        if not file.exists():
            raise read_error(file, "no such file or directory")
        if not file.is_file():  # a FIFO, socket or device: reading it could wait for ever
            raise read_error(file, "not a regular file (a pipe, socket or device)")
        with file.open("rb") as stream:
            head = stream.read(_SIGNATURE_BYTES)
    except PermissionError:
        raise read_error(file, "permission denied") from None
    except OSError as err:
        raise read_error(file, f"cannot read: {err.strerror or err}") from None
    if not head:
        raise read_error(file, "empty file (0 bytes), not a recording")
    starts = (
        (MCAP_MAGIC, "an MCAP file"),
        (ROS1_MAGIC, "a ROS 1 bag"),
        (_SQLITE_MAGIC, "an SQLite file"),
    )
    for magic, name in starts:
        if len(head) < len(magic) and magic.startswith(head):
            unit = "byte" if len(head) == 1 else "bytes"
            cause = f"cut short: {len(head)} {unit}, the start of {name} and nothing more"
            raise read_error(file, cause)
    try:
        if head.startswith(MCAP_MAGIC):
            return McapSource(file, user)
        if head.startswith(ROS1_MAGIC):
            return _bag(file, "ros1", user)
        if head.startswith(_ROSBAG_PREFIX):
            version = head[len(_ROSBAG_PREFIX) :].split(b"\n", 1)[0].decode("ascii", "replace")
            raise read_error(file, f"ROS bag format version {version} is not supported (2.0 is)")
        if head.startswith(_SQLITE_MAGIC):
            if file.suffix == ".db3":
                return _bag(file, "ros2", user)
            raise read_error(
                file, "an SQLite file not named .db3; if it is rosbag2 storage, open its bag"
            )
        if head.startswith(_ZSTD_MAGIC):
            raise read_error(
                file, "zstd-compressed file; open the bag directory that holds it, or decompress"
            )
    except LogReadError:
        raise
    except PermissionError:
        raise read_error(file, "permission denied") from None
    except OSError as err:
        raise read_error(file, f"cannot read: {err.strerror or err}") from None
    except Exception as err:  # never let a library traceback escape for bad input
        raise read_error(file, f"cannot open: {one_line(err, CAUSE_CHARS)}") from None
    raise read_error(file, "not a recording: no MCAP or ROS bag signature")


def _bag(path: Path, fmt: Format, user: UserTypes | None) -> BagSource:
    """A ROS bag, through rosbags (imported on first use: an MCAP file never needs it)."""
    from safety_audit.readers._rosbag import BagSource  # noqa: PLC0415

    return BagSource(path, fmt, user)


def _open_directory(folder: Path, user: UserTypes | None) -> LogSource:
    if (folder / "metadata.yaml").is_file():
        if not os.access(folder / "metadata.yaml", os.R_OK):
            raise read_error(folder, "permission denied on metadata.yaml")
        return _bag(folder, "ros2", user)
    files = storage_files(folder)
    if not files:
        raise read_error(
            folder, "directory holds no bag (no metadata.yaml, no rosbag2 .db3 or .mcap file)"
        )
    if len(files) > 1 and not is_recording(folder):
        raise read_error(
            folder,
            f"a folder of {len(files)} MCAP recordings, not one bag: no metadata.yaml, and its "
            "files are not named as one bag's splits (<name>_0.mcap, <name>_1.mcap...); "
            "open one file, or list them all with `safety-audit info` or audit them with "
            "`safety-audit batch`",
        )
    source = _bag(folder, "ros2", user)
    try:
        warnings.warn(_read_without_metadata(folder, source), SafetyAuditWarning, stacklevel=3)
    except BaseException:  # warnings turned into errors: do not leak the open files
        source.close()
        raise
    return source


def _read_without_metadata(folder: Path, source: BagSource) -> str:
    names = [p.name for p in source.storage_files]
    shown = ", ".join(names[:_NAMED_FILES])
    if len(names) > _NAMED_FILES:
        shown += f" and {len(names) - _NAMED_FILES} more"
    files = "file" if len(names) == 1 else "files"
    return one_line(
        f"{folder}: metadata.yaml is missing, so the bag was read from its {len(names)} "
        f"storage {files} ({shown}); `ros2 bag reindex` would restore metadata.yaml",
        600,
    )
