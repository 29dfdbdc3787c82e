"""Writing outputs safely: atomically, never through a planted link, never over an input.

Every file safety-audit writes (a report, a JSON result, an overlay, a batch's summaries, a
cache entry) goes through :func:`atomic_output`: the bytes go to a fresh temporary file in the
target's own folder, opened with ``O_CREAT | O_EXCL | O_NOFOLLOW`` (so a name planted there, or a
symlink swapped in, is never followed or reused), are flushed and ``fsync``-ed, and the file is
renamed over the target only when it is whole. A full disk or a killed process leaves the
previous file (or none), never a truncated one, and a failure names the output it concerns.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from safety_audit.errors import OutputError

__all__ = [
    "atomic_output",
    "check_not_input",
    "write_bytes",
    "write_text",
]

_FLAGS = (
    os.O_WRONLY
    | os.O_CREAT
    | os.O_EXCL
    | getattr(os, "O_NOFOLLOW", 0)
    | getattr(os, "O_CLOEXEC", 0)
)
_ATTEMPTS = 16


def _open_temp(folder: Path, name: str, mode: int) -> tuple[int, Path]:
    """A new temporary file beside the target, created exclusively (never an existing name)."""
    for _ in range(_ATTEMPTS):
        temp = folder / f".{name}.{secrets.token_hex(6)}.tmp"
        try:
            return os.open(temp, _FLAGS, mode), temp
        except FileExistsError:
            continue
    msg = f"{folder / name}: could not create a temporary file beside it"
    raise OutputError(msg)


@contextlib.contextmanager
def atomic_output(path: Path | str, *, mode: int = 0o644) -> Iterator[IO[bytes]]:
    """Open ``path`` for writing so that it appears only whole, or not at all.

    Args:
        path: The output file. Its folder must exist.
        mode: Permission bits of the new file (before the umask).

    Yields:
        A binary file object on a temporary file in the same folder.

    Raises:
        OutputError: The output could not be written; the message names it and the cause.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path()
    try:
        fd, temp = _open_temp(folder, target.name, mode)
    except OSError as err:
        raise OutputError(_cause(target, err)) from err
    done = False
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(temp, target)
        done = True
    except OSError as err:
        raise OutputError(_cause(target, err)) from err
    finally:
        if not done:
            with contextlib.suppress(OSError):
                temp.unlink()


def write_bytes(path: Path | str, data: bytes | Iterable[bytes], *, mode: int = 0o644) -> None:
    """Write ``data`` (bytes, or an iterable of byte strings) to ``path`` atomically.

    Raises:
        OutputError: The output could not be written; the message names it and the cause.
    """
    with atomic_output(path, mode=mode) as fh:
        if isinstance(data, bytes | bytearray | memoryview):
            fh.write(data)
        else:
            for part in data:
                fh.write(part)


def write_text(path: Path | str, text: str, *, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically.

    Raises:
        OutputError: The output could not be written; the message names it and the cause.
    """
    write_bytes(path, text.encode(encoding))


def check_not_input(outputs: Iterable[tuple[str, Path | None]], inputs: Iterable[Path]) -> None:
    """Refuse an output path that names an input (or the folder of a bag being read).

    Args:
        outputs: ``(option, path)`` pairs; a None path is skipped.
        inputs: The recordings (and profiles, overlays) the command reads.

    Raises:
        OutputError: With ``usage = True``: ``option`` would overwrite an input.
    """
    resolved = [_resolve(p) for p in inputs]
    for option, out in outputs:
        if out is None:
            continue
        target = _resolve(out)
        for source in resolved:
            if target == source or source in target.parents:
                msg = f"{option} {out} would overwrite the input {source}"
                raise OutputError(msg, usage=True)
            with contextlib.suppress(OSError):
                if target.exists() and source.exists() and target.samefile(source):
                    msg = f"{option} {out} would overwrite the input {source}"
                    raise OutputError(msg, usage=True)


def _resolve(path: Path) -> Path:
    try:
        return Path(path).resolve()
    except (OSError, RuntimeError):
        return Path(os.path.abspath(path))


def _cause(target: Path, err: OSError) -> str:
    return f"{target}: could not write: {err.strerror or err}"
