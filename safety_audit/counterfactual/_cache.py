"""The on-disk detection cache of :mod:`safety_audit.counterfactual`: its keys, format and folder.

An entry is data, never code: an uncompressed npz of numeric arrays and one JSON document,
rebuilt from allow-listed classes only, read from a private folder without following symlinks
(see :class:`_DiskCache`). :mod:`safety_audit.counterfactual` re-exports the public names.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import os
import stat
import warnings
import zipfile
from dataclasses import dataclass
from enum import Enum
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from safety_audit.detectors import (
    Detection,
    FaultRecord,
    ReconfigOutcome,
    RecordedMode,
    SkillRun,
    Unknown,
)
from safety_audit.domains import Availability, FaultSource, Persistence
from safety_audit.errors import OutputError, SafetyAuditWarning, one_line
from safety_audit.outputs import write_bytes
from safety_audit.pipeline import tool_version
from safety_audit.profile import Profile
from safety_audit.readers import IntegrityIssue, IntegrityKind, Signals
from safety_audit.tables import Table

CACHE_ENV = "XDG_CACHE_HOME"
"""The cache lives in ``$XDG_CACHE_HOME/safety-audit`` (``~/.cache/safety-audit`` unset)."""

_CACHE_LAYOUT = "detections-v2"
"""Subfolder of the cache; a new layout gets a new name, so old entries are never misread."""

_SCORING_ONLY = frozenset(
    {"cutpoints", "coefficients", "occurrence", "occurrence_rates_per_h", "dedupe_shared_faults"}
)
"""``model`` options that only scoring reads; every other one (and any added later) is taken
to matter to detection, so that a new option can cost a cache miss but never a stale hit."""

_SCORING_FACTORS = frozenset({"severity", "extent", "occurrence"})
"""A primitive's static factors, which only scoring reads (its χ table and monitors count)."""

_SCORING_SKILL = frozenset({"essential"})
"""A skill's settings that only the task's sum S reads."""

_DETECTION_CODE = ("readers", "detectors", "profile")
"""Packages whose source is part of the cache key, with ``domains.py``:
an edited detector (in a source checkout whose version does not change) misses the cache."""


# --- cache keys -----------------------------------------------------------------------------


def _digest(*parts: object) -> str:
    digest = hashlib.sha256()
    for part in parts:
        # repr of the frozen profile dataclasses is exact (floats round-trip) and ordered as
        # the profile declares its keys: equal reprs are equal settings.
        digest.update(repr(part).encode("utf-8"))
        digest.update(b"\0")
    return digest.hexdigest()


@cache
def _code_digest() -> str:
    root = Path(__file__).resolve().parents[1]  # safety_audit/
    files = [root / "domains.py"]
    for package in _DETECTION_CODE:
        files += sorted((root / package).glob("*.py"))
    digest = hashlib.sha256(tool_version().encode())
    for file in files:
        digest.update(file.name.encode())
        digest.update(file.read_bytes())
    return digest.hexdigest()


def reading_key(profile: Profile, types_digest: str = "") -> str:
    """Return the key of what reading a recording depends on: the profile's ``signals``.

    And the digest of the message definitions given (``--types``, the profile's ``types:``)
    when there are any: a reading is never reused under other definitions.
    """
    if types_digest:
        return _digest("signals", sorted(profile.signals.items()), "types", types_digest)
    return _digest("signals", sorted(profile.signals.items()))


def detection_key(profile: Profile, types_digest: str = "") -> str:
    """Return the key of what detection depends on (the docstring of this module lists it)."""
    skills = [
        (
            name,
            _fields(skill, _SCORING_SKILL | {"primitives"}),
            [_fields(p, _SCORING_FACTORS) for p in skill.primitives],
        )
        for name, skill in sorted(profile.skills.items())
    ]
    return _digest(
        reading_key(profile, types_digest),
        profile.tasks,
        skills,
        sorted(profile.resources.items()),
        sorted(profile.detectors.items()),
        _fields(profile.model, _SCORING_ONLY),
    )


def _fields(value: object, leave_out: frozenset[str]) -> list[tuple[str, object]]:
    """A dataclass's fields but those named: every field not named counts, new ones too."""
    assert dataclasses.is_dataclass(value)
    return [
        (f.name, getattr(value, f.name))
        for f in dataclasses.fields(value)
        if f.name not in leave_out
    ]


def default_cache_dir() -> Path | None:
    """Return the cache folder: ``$XDG_CACHE_HOME/safety-audit``, else ``~/.cache/safety-audit``.

    None when neither is set nor resolvable (no home directory): no disk cache then.
    """
    base = os.environ.get(CACHE_ENV, "").strip()
    if base and Path(base).is_absolute():  # the XDG spec ignores a relative path
        return Path(base) / "safety-audit"
    try:
        return Path.home() / ".cache" / "safety-audit"
    except RuntimeError:  # no home directory to resolve
        return None


@dataclass(frozen=True, slots=True)
class _Entry:
    """What the disk cache keeps of one detection: the signals it ran on, and its output.

    The signals come too (tens of MB per hour of recording) because the report reads more
    of them than the detection does (the distance travelled, from the odometry); loading them
    is still many times faster than extracting them again.
    """

    key: str
    signals: Signals
    detection: Detection


class _BadEntryError(Exception):
    """A cache entry that is not one this version wrote: refused, never trusted."""


_ENTRY_FORMAT = "safety-audit/detection-cache"
_ENTRY_VERSION = 2
"""Bumped whenever the entry layout changes; an entry of another version is a miss.

2: each signal is a `Table` (its times in ``t{i}``, no index name); 1 held DataFrames."""

_META = "meta"

_RECORDS: dict[str, type] = {
    cls.__name__: cls
    for cls in (
        Detection,
        FaultRecord,
        IntegrityIssue,
        ReconfigOutcome,
        RecordedMode,
        SkillRun,
        Unknown,
    )
}
"""The only classes an entry may name: each is rebuilt from its fields, nothing else runs."""

_ENUMS: dict[str, type[Enum]] = {
    cls.__name__: cls for cls in (Availability, FaultSource, IntegrityKind, Persistence)
}

_SCALARS = (str, int, float, bool, type(None))
_ARRAY_KINDS = frozenset("biuf")
"""numpy dtype kinds stored as arrays (exact bytes); object columns go into the JSON."""


def _tree(value: object) -> object:
    """Encode a detection (or part of one) as JSON values, tagging what JSON cannot tell apart.

    Raises:
        _BadEntryError: A value of a type the cache does not know: the entry is not written.
    """
    if type(value) in _SCALARS:
        return value
    if isinstance(value, Enum):
        if type(value).__name__ not in _ENUMS:
            raise _BadEntryError(f"enum {type(value).__name__}")
        return {"enum": type(value).__name__, "value": value.value}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        name = type(value).__name__
        if _RECORDS.get(name) is not type(value):
            raise _BadEntryError(f"record {name}")
        return {
            "record": name,
            "fields": {f.name: _tree(getattr(value, f.name)) for f in dataclasses.fields(value)},
        }
    if type(value) is tuple:
        return {"tuple": [_tree(v) for v in value]}
    if type(value) is list:
        return {"list": [_tree(v) for v in value]}
    if type(value) is dict:
        return {"dict": [[_tree(k), _tree(v)] for k, v in value.items()]}
    raise _BadEntryError(f"value of type {type(value).__name__}")


def _untree(value: object) -> object:
    """Rebuild what :func:`_tree` encoded, from allow-listed classes only.

    Raises:
        _BadEntryError: Anything :func:`_tree` does not write.
    """
    if type(value) in _SCALARS:
        return value
    if type(value) is not dict or len(value) not in (1, 2):
        raise _BadEntryError("malformed value")
    if "tuple" in value:
        return tuple(_untree(v) for v in _items(value["tuple"]))
    if "list" in value:
        return [_untree(v) for v in _items(value["list"])]
    if "dict" in value:
        pairs = [_items(pair) for pair in _items(value["dict"])]
        if any(len(pair) != 2 for pair in pairs):
            raise _BadEntryError("malformed mapping")
        return {_untree(k): _untree(v) for k, v in pairs}
    if "enum" in value:
        enum = _ENUMS.get(str(value.get("enum")))
        if enum is None:
            raise _BadEntryError("unknown enum")
        return enum(value.get("value"))
    if "record" in value:
        cls = _RECORDS.get(str(value.get("record")))
        fields = value.get("fields")
        if cls is None or type(fields) is not dict:
            raise _BadEntryError("unknown record")
        names = {f.name for f in dataclasses.fields(cls)}
        if set(fields) != names:
            raise _BadEntryError(f"{cls.__name__} with other fields")
        return cls(**{k: _untree(v) for k, v in fields.items()})
    raise _BadEntryError("malformed value")


def _items(value: object) -> list[object]:
    if type(value) is not list:
        raise _BadEntryError("malformed list")
    return value


def _encode(entry: _Entry) -> bytes:
    """An entry as an uncompressed npz: numeric arrays as they are, the rest as one JSON array.

    Nothing in it can run code when read: ``numpy.load`` is called with ``allow_pickle=False``
    and the JSON is rebuilt through :func:`_untree`.

    Raises:
        _BadEntryError: The signals hold something the format cannot store exactly.
    """
    signals = entry.signals
    names = {f.name for f in dataclasses.fields(signals)}
    if names != {"path", "format", "start_ns", "end_ns", "frames", "integrity", "topics"}:
        raise _BadEntryError("Signals has fields this cache format does not know")
    arrays: dict[str, np.ndarray] = {}
    frames: list[dict[str, object]] = []
    for i, (name, table) in enumerate(signals.frames.items()):
        if type(name) is not str or type(table) is not Table:
            raise _BadEntryError(f"signal {name!r} is not a plain table")
        arrays[f"t{i}"] = table.t_ns
        columns: list[dict[str, object]] = []
        for j, (column, values) in enumerate(table.items()):
            if values.dtype.kind in _ARRAY_KINDS:
                arrays[f"c{i}_{j}"] = values
                columns.append({"name": column, "array": f"c{i}_{j}"})
            elif values.dtype == object:
                items = values.tolist()
                if any(type(v) not in _SCALARS for v in items):
                    raise _BadEntryError("a text column holds other objects")
                columns.append({"name": column, "values": items})
            else:
                raise _BadEntryError(f"a column of dtype {values.dtype}")
        frames.append({"name": name, "columns": columns})
    meta = {
        "format": _ENTRY_FORMAT,
        "version": _ENTRY_VERSION,
        "key": entry.key,
        "signals": {
            "format": signals.format,
            "start_ns": signals.start_ns,
            "end_ns": signals.end_ns,
            "integrity": _tree(tuple(signals.integrity)),
            "topics": _tree({k: tuple(v) for k, v in signals.topics.items()}),
            "frames": frames,
        },
        "detection": _tree(entry.detection),
    }
    text = json.dumps(meta, allow_nan=True, separators=(",", ":"))
    arrays[_META] = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, allow_pickle=False, **arrays)
    return buffer.getvalue()


def _decode(data: bytes, key: str, path: Path) -> _Entry:
    """Rebuild an entry :func:`_encode` wrote.

    Raises:
        _BadEntryError: It is not one (garbage, cut short, another version or key).
    """
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            members = archive.infolist()
        # np.savez stores members uncompressed: a compressed one (a zip bomb) is not ours.
        if any(m.compress_type != zipfile.ZIP_STORED for m in members) or (
            sum(m.file_size for m in members) > len(data)
        ):
            raise _BadEntryError("not an entry this cache wrote")
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
        meta = json.loads(arrays.pop(_META).tobytes().decode("utf-8"))
        if type(meta) is not dict or meta.get("format") != _ENTRY_FORMAT:
            raise _BadEntryError("not a detection cache entry")
        if meta.get("version") != _ENTRY_VERSION:
            raise _BadEntryError(f"entry version {meta.get('version')!r}, not {_ENTRY_VERSION}")
        if meta.get("key") != key:
            raise _BadEntryError("entry of another key")
        sig = meta["signals"]
        frames: dict[str, Table] = {}
        for position, frame in enumerate(_items(sig["frames"])):
            if type(frame) is not dict or set(frame) != {"name", "columns"}:
                raise _BadEntryError("malformed frame")
            name = frame["name"]
            if type(name) is not str or name in frames:
                raise _BadEntryError("malformed signal name")
            frames[name] = _table(arrays.pop(f"t{position}"), _items(frame["columns"]), arrays)
        if arrays:
            raise _BadEntryError("arrays no signal holds")
        integrity = _untree(sig["integrity"])
        topics = _untree(sig["topics"])
        detection = _untree(meta["detection"])
        if not (
            type(integrity) is tuple
            and all(isinstance(i, IntegrityIssue) for i in integrity)
            and type(topics) is dict
            and isinstance(detection, Detection)
            and type(sig["format"]) is str
            and type(sig["start_ns"]) is int
            and type(sig["end_ns"]) is int
        ):
            raise _BadEntryError("malformed entry")
        signals = Signals(
            path=path,
            format=sig["format"],
            start_ns=sig["start_ns"],
            end_ns=sig["end_ns"],
            frames=frames,
            integrity=integrity,
            topics=topics,
        )
    except _BadEntryError:
        raise
    except Exception as err:  # garbage of any shape: refused, never a traceback
        raise _BadEntryError(f"unreadable ({type(err).__name__})") from None
    return _Entry(key, signals, detection)


def _table(
    t_ns: npt.NDArray[Any], columns: list[object], arrays: dict[str, npt.NDArray[Any]]
) -> Table:
    """One signal's table from its times and the entry's columns, each array taken once.

    Raises:
        _BadEntryError: Times that are not sorted int64, or a column that is not one
            :func:`_encode` writes (a number array or a list of scalars, one per row, its name
            new).
    """
    if t_ns.dtype != np.int64 or t_ns.ndim != 1 or bool(np.any(t_ns[1:] < t_ns[:-1])):
        raise _BadEntryError("times that are not sorted int64 nanoseconds")
    data: dict[str, npt.NDArray[Any]] = {}
    for column in columns:
        if type(column) is not dict or len(column) != 2 or type(column.get("name")) is not str:
            raise _BadEntryError("malformed column")
        name = column["name"]
        if name in data:
            raise _BadEntryError("a column named twice")
        if "array" in column:
            values = arrays.pop(str(column["array"]))
            if values.dtype.kind not in _ARRAY_KINDS or values.shape != t_ns.shape:
                raise _BadEntryError("malformed number column")
        else:
            items = _items(column.get("values"))
            if len(items) != len(t_ns) or any(type(v) not in _SCALARS for v in items):
                raise _BadEntryError("malformed text column")
            text = np.empty(len(items), dtype=object)
            text[:] = items  # one scalar per element
            values = text
        data[name] = values
    return Table(t_ns, data)


_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_DIRECTORY = getattr(os, "O_DIRECTORY", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)


class _DiskCache:
    """Detections on disk, one file per key, in a format that cannot run code.

    An entry is an uncompressed npz of numeric arrays and one JSON document (see
    :func:`_encode`), read with ``allow_pickle=False`` and rebuilt from allow-listed classes
    only, so a planted or damaged file can at worst be refused. It is read only from a folder
    the current user owns that neither group nor others may write to (the folder is created
    private, 0o700), opened without following symlinks (the folder first, the entry then
    relative to its descriptor, so neither can be swapped between the check and the read), and
    only if the descriptor's owner is the current user and neither group nor others may write
    it. A refused entry is a cache miss with a :class:`~safety_audit.errors.SafetyAuditWarning`;
    entries are written with :func:`~safety_audit.outputs.write_bytes` (a private temporary file
    beside the target, renamed over it). Where the system cannot open a file relative to a
    folder's descriptor without following symlinks (Windows), there is no disk cache.
    """

    SUPPORTED = os.open in os.supports_dir_fd and hasattr(os, "O_NOFOLLOW")
    """Whether entries can be opened as safely as described."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.folder = root / _CACHE_LAYOUT
        self._refused_folder = False

    @staticmethod
    def _name(key: str) -> str:
        return f"{key}.npz"

    def _refuse(self, what: str) -> None:
        warnings.warn(
            one_line(f"detection cache: {what}; it is not used", limit=400),
            SafetyAuditWarning,
            stacklevel=4,
        )

    def _folder_fd(self, *, create: bool) -> int | None:
        """The cache folder, opened without following a symlink, if it is private to us."""
        if create:
            for folder in (self.root, self.folder):
                with contextlib.suppress(FileExistsError):
                    folder.mkdir(mode=0o700, parents=folder is self.root)
        try:
            fd = os.open(self.folder, os.O_RDONLY | _DIRECTORY | _NOFOLLOW)
        except FileNotFoundError:
            return None
        except OSError as err:
            if not self._refused_folder:
                self._refused_folder = True
                self._refuse(f"{self.folder} cannot be opened as a folder ({err.strerror})")
            return None
        problem = _not_private(os.fstat(fd), folder=True)
        if problem is not None:
            os.close(fd)
            if not self._refused_folder:
                self._refused_folder = True
                self._refuse(f"{self.folder} {problem}")
            return None
        return fd

    def load(self, key: str) -> _Entry | None:
        """Return the entry of ``key``, or None (absent, or refused with a warning)."""
        folder = self._folder_fd(create=False)
        if folder is None:
            return None
        name = self._name(key)
        try:
            try:
                # O_NONBLOCK: a FIFO planted as an entry must not hang the replay.
                fd = os.open(name, os.O_RDONLY | _NOFOLLOW | _NONBLOCK, dir_fd=folder)
            except FileNotFoundError:
                return None
            except OSError as err:  # ELOOP: a symlink planted where an entry goes
                self._refuse(f"entry {self.folder / name} cannot be opened ({err.strerror})")
                return None
            try:
                problem = _not_private(os.fstat(fd), folder=False)
                if problem is not None:
                    self._refuse(f"entry {self.folder / name} {problem}")
                    return None
                with os.fdopen(os.dup(fd), "rb") as fh:
                    data = fh.read()
            except OSError as err:
                self._refuse(f"entry {self.folder / name} cannot be read ({err.strerror})")
                return None
            finally:
                os.close(fd)
        finally:
            os.close(folder)
        try:
            return _decode(data, key, Path())
        except _BadEntryError as err:
            self._refuse(f"entry {self.folder / name} is refused ({err})")
            return None

    def store(self, entry: _Entry) -> None:
        """Write an entry; a cache that cannot be written is no cache, not an error."""
        try:
            data = _encode(entry)
        except _BadEntryError:
            return  # signals this format cannot store exactly: not cached
        try:
            folder = self._folder_fd(create=True)
        except OSError:
            return
        if folder is None:
            return
        os.close(folder)
        with contextlib.suppress(OutputError, OSError):
            write_bytes(self.folder / self._name(entry.key), data, mode=0o600)


def _not_private(st: os.stat_result, *, folder: bool) -> str | None:
    """Why a cache folder or entry must not be trusted, or None."""
    getuid = getattr(os, "getuid", None)
    kind = stat.S_ISDIR if folder else stat.S_ISREG
    if not kind(st.st_mode):
        return "is not a regular file" if not folder else "is not a folder"
    if getuid is not None and st.st_uid != getuid():
        return f"belongs to another user (uid {st.st_uid})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"may be written by group or others (mode {stat.S_IMODE(st.st_mode):o})"
    return None
