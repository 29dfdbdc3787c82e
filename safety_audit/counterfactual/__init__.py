"""Counterfactual replay: the same recording under changed profile values, against the baseline.

``safety-audit replay RECORDING --set supervisor.xcrit=30`` answers "what would the supervisor
have done with other thresholds (or other detector windows)?" without a new mission. The
recording is read once and the detectors run once per distinct detection setting:

- Reading depends only on the profile's ``signals``; detection on the signals, tasks, skills
  (but not their primitives' severity, extent and occurrence, nor ``essential``), resources,
  detector settings and ``model.timeout_scope``. A change to anything else (the supervisor's
  thresholds and policies, the scoring options and factors) reuses the baseline's detection.
- :class:`Recording` keeps the signals and detections it made in memory, and the detections
  on disk (see :func:`default_cache_dir`) keyed by the recording's SHA-256, those profile parts
  and the tool's version and detector code, so a later run that changes only supervisor values
  neither rereads the recording nor reruns detection. The cache is safe to delete. Its entries
  are data (npz arrays and JSON, versioned), never code: a planted or damaged entry is at
  worst refused, with a warning, and recomputed.

:func:`compare` then lists, per task, where the two mode timelines differ, when each first
entered Fault Mode and aborted, and how the robot's own recorded decisions compare with each.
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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from safety_audit.audit import AuditResult, assess, fingerprint, tool_version
from safety_audit.detectors import detect
from safety_audit.detectors._records import (
    Detection,
    FaultRecord,
    ReconfigOutcome,
    RecordedMode,
    SkillRun,
    Unknown,
)
from safety_audit.domains import Availability, FaultSource, Persistence
from safety_audit.errors import ConfigError, OutputError, SafetyAuditWarning
from safety_audit.outputs import write_bytes
from safety_audit.profile import (
    Profile,
    default_profile_path,
    load_profile,
    resolve_override_path,
    shipped_profiles,
)
from safety_audit.profile.yamlio import load_yaml, read_text
from safety_audit.readers import extract_signals
from safety_audit.readers._source import one_line
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, Signals
from safety_audit.supervisor.machine import Mode
from safety_audit.supervisor.onboard import disagreements
from safety_audit.supervisor.replay import TaskReplay

__all__ = [
    "CACHE_ENV",
    "Change",
    "Counterfactual",
    "ModeDifference",
    "Recording",
    "RunSide",
    "TaskComparison",
    "compare",
    "counterfactual",
    "default_cache_dir",
    "detection_key",
    "reading_key",
]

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


def reading_key(profile: Profile) -> str:
    """Return the key of what reading a recording depends on: the profile's ``signals``."""
    return _digest("signals", sorted(profile.signals.items()))


def detection_key(profile: Profile) -> str:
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
        reading_key(profile),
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
_ENTRY_VERSION = 1
"""Bumped whenever the entry layout changes; an entry of another version is a miss."""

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
    for i, (name, frame) in enumerate(signals.frames.items()):
        if (
            type(name) is not str
            or frame.attrs
            or frame.columns.name is not None
            or frame.columns.has_duplicates
            or not isinstance(frame.index, pd.Index)
            or isinstance(frame.index, pd.MultiIndex)
            or frame.index.dtype.kind not in _ARRAY_KINDS
        ):
            raise _BadEntryError(f"signal {name!r} is not a plain frame")
        if type(frame.index.name) not in (str, type(None)):
            raise _BadEntryError("an index name is not text")
        arrays[f"i{i}"] = frame.index.to_numpy()
        columns: list[dict[str, object]] = []
        for j, column in enumerate(frame.columns):
            series = frame[column]
            if type(column) is not str:
                raise _BadEntryError("a column name is not text")
            if series.dtype.kind in _ARRAY_KINDS and isinstance(series.dtype, np.dtype):
                arrays[f"c{i}_{j}"] = series.to_numpy()
                columns.append({"name": column, "array": f"c{i}_{j}"})
            elif series.dtype == object:
                values = series.tolist()
                if any(type(v) not in _SCALARS for v in values):
                    raise _BadEntryError("a text column holds other objects")
                columns.append({"name": column, "values": values})
            else:
                raise _BadEntryError(f"a column of dtype {series.dtype}")
        frames.append({"name": name, "index_name": frame.index.name, "columns": columns})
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
        frames: dict[str, pd.DataFrame] = {}
        for position, frame in enumerate(_items(sig["frames"])):
            if type(frame) is not dict:
                raise _BadEntryError("malformed frame")
            index = pd.Index(arrays[f"i{position}"], name=frame["index_name"])
            columns: dict[str, object] = {}
            for column in _items(frame["columns"]):
                if type(column) is not dict:
                    raise _BadEntryError("malformed column")
                if "array" in column:
                    columns[str(column["name"])] = arrays[str(column["array"])]
                else:
                    values = _items(column["values"])
                    if any(type(v) not in _SCALARS for v in values):
                        raise _BadEntryError("malformed text column")
                    columns[str(column["name"])] = pd.Series(values, dtype=object, index=index)
            frames[str(frame["name"])] = pd.DataFrame(columns, index=index)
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


# --- one recording under several profiles ---------------------------------------------------


class Recording:
    """One recording audited under several profiles, read and detected as little as possible.

    Attributes:
        path: The recording, as given.
        reads: How many times the recording was read (extracted) by this object.
        detections: How many times the detectors ran.
        disk_hits: Detections taken from the disk cache.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        cache_dir: Path | None = None,
        use_disk_cache: bool = True,
        progress: bool | None = False,
    ) -> None:
        """Prepare to audit ``path``.

        Args:
            path: An MCAP file, a ROS 2 bag directory or a ROS 1 bag.
            cache_dir: The disk cache's folder; :func:`default_cache_dir` when None.
            use_disk_cache: False keeps the caches in memory only.
            progress: Progress bar while reading (None: only on a terminal).
        """
        self.path = Path(path)
        root = cache_dir if cache_dir is not None else default_cache_dir()
        disk = use_disk_cache and root is not None and _DiskCache.SUPPORTED
        self._disk = _DiskCache(root) if disk and root is not None else None
        self._progress = progress
        self._fingerprint: tuple[str, int] | None = None
        self._signals: dict[str, Signals] = {}
        self._detections: dict[str, tuple[Signals, Detection]] = {}
        self.reads = 0
        self.detections = 0
        self.disk_hits = 0

    @property
    def sha256(self) -> str:
        """SHA-256 of the recording (computed once)."""
        return self._identity()[0]

    def _identity(self) -> tuple[str, int]:
        if self._fingerprint is None:
            self._fingerprint = fingerprint(self.path)
        return self._fingerprint

    def _read(self, profile: Profile) -> Signals:
        key = reading_key(profile)
        if key not in self._signals:
            self.reads += 1
            self._signals[key] = extract_signals(self.path, profile, progress=self._progress)
        return self._signals[key]

    def detected(self, profile: Profile) -> tuple[Signals, Detection]:
        """Return the signals and the detection under ``profile``, from a cache where it can.

        Raises:
            LogReadError: The recording cannot be read.
        """
        sha, _ = self._identity()
        # The path too: a reader's integrity details may name the file they were read from.
        key = _digest(sha, str(self.path), detection_key(profile), _code_digest())
        if key in self._detections:
            return self._detections[key]
        entry = self._disk.load(key) if self._disk is not None else None
        if entry is not None:
            self.disk_hits += 1
            found = (dataclasses.replace(entry.signals, path=self.path), entry.detection)
        else:
            signals = self._read(profile)
            self.detections += 1
            found = (signals, detect(signals, profile))
            if self._disk is not None:
                self._disk.store(_Entry(key, signals, found[1]))
        self._detections[key] = found
        return found

    def audit(self, profile: Profile) -> AuditResult:
        """Audit the recording under ``profile``: the same result as :func:`audit` gives.

        Raises:
            LogReadError: The recording cannot be read.
        """
        signals, detection = self.detected(profile)
        sha, size = self._identity()
        return assess(self.path, sha, size, signals, detection, profile)


# --- the comparison -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Change:
    """One changed profile value.

    Attributes:
        path: The key path as given (``supervisor.xcrit``, ``goto.p1_s``).
        key: The full key path it names (``skills.goto.params.p1_s``).
        baseline: The baseline profile's value as YAML text, or None where the profile leaves
            it at its default.
        variant: The value set, as YAML text.
    """

    path: str
    key: str
    baseline: str | None
    variant: str


@dataclass(frozen=True, slots=True)
class ModeDifference:
    """An interval where the variant's mode is not the baseline's.

    Attributes:
        task: Task.
        start_ns: Start, log time. [ns]
        end_ns: End. [ns]
        baseline: The baseline's mode there.
        variant: The variant's mode there.
    """

    task: str
    start_ns: int
    end_ns: int
    baseline: Mode
    variant: Mode


@dataclass(frozen=True, slots=True)
class RunSide:
    """One task's replay under one profile, condensed.

    Attributes:
        first_fault_ns: First entry into Fault Mode, or None. [ns]
        abort_ns: The abort, or None. [ns]
        abort_reason: Its guard and numbers, or None.
        final_mode: Mode at the end.
        transitions: Number of mode changes.
        fault_time_ns: Time spent outside Normal Mode before any abort. [ns]
        onboard_disagreements: Intervals where the robot's recorded mode differs from this
            replay's (see :mod:`safety_audit.supervisor.onboard`); None when it recorded none.
        modes: The mode as (start, end, mode) intervals over the recording.
    """

    first_fault_ns: int | None
    abort_ns: int | None
    abort_reason: str | None
    final_mode: Mode
    transitions: int
    fault_time_ns: int
    onboard_disagreements: int | None
    modes: tuple[tuple[int, int, Mode], ...]


@dataclass(frozen=True, slots=True)
class TaskComparison:
    """One task under both profiles.

    Attributes:
        task: Task name.
        baseline: The baseline's replay.
        variant: The variant's replay.
        differences: Where the two mode timelines differ, in time order.
    """

    task: str
    baseline: RunSide
    variant: RunSide
    differences: tuple[ModeDifference, ...]

    @property
    def first_fault_shift_ns(self) -> int | None:
        """Return the variant's first Fault Mode entry minus the baseline's; < 0 is earlier [ns]."""
        a, b = self.baseline.first_fault_ns, self.variant.first_fault_ns
        return None if a is None or b is None else b - a

    @property
    def differs_ns(self) -> int:
        """Return the total time the two mode timelines differ [ns]."""
        return sum(d.end_ns - d.start_ns for d in self.differences)


@dataclass(frozen=True, slots=True)
class Counterfactual:
    """A recording audited under a baseline profile and under changed values.

    Attributes:
        baseline: The audit under the baseline profile.
        variant: The audit under the changed profile.
        changes: The values changed, in the order given.
        tasks: The comparison per task, in the profile's task order.
        detection_rerun: Whether the change reached detection (else the baseline's was used).
        reads: How many times the recording was read for this comparison.
        detections: How many times the detectors ran (0 where both came from the disk cache).
    """

    baseline: AuditResult
    variant: AuditResult
    changes: tuple[Change, ...]
    tasks: tuple[TaskComparison, ...]
    detection_rerun: bool
    reads: int
    detections: int


def _profile_doc(profile_path: Path | str | None) -> object:
    """The baseline profile's YAML document, located as :func:`load_profile` locates it."""
    if profile_path is None:
        file = default_profile_path()
    elif not Path(profile_path).is_file() and str(profile_path) in shipped_profiles():
        file = default_profile_path().with_name(f"{profile_path}.yaml")
    else:
        file = Path(profile_path)
    try:
        return load_yaml(read_text(file, "profile"))
    except ConfigError:
        return None  # load_profile has already said what is wrong with it


def _dump(value: object) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    return text.removesuffix("...").strip()


def _changes(profile_path: Path | str | None, overrides: Mapping[str, object]) -> list[Change]:
    doc = _profile_doc(profile_path)
    out: list[Change] = []
    for path, value in overrides.items():
        key: tuple[str, ...] = tuple(path.split("."))
        baseline: str | None = None
        if isinstance(doc, Mapping):
            key = resolve_override_path(doc, path)
            node: object = doc
            for part in key:
                node = node.get(part) if isinstance(node, Mapping) else None
            baseline = None if node is None else _dump(node)
        out.append(Change(path, ".".join(key), baseline, _dump(value)))
    return out


def _side(result: AuditResult, task: TaskReplay) -> RunSide:
    start, end = result.signals.start_ns, result.signals.end_ns
    modes = tuple(task.modes(start, end))
    first = next((t.t_ns for t in task.transitions if t.dst is Mode.FAULT), None)
    outside = sum(b - a for a, b, m in modes if m not in {Mode.NORMAL, Mode.ABORT})
    recorded = result.detection.recorded_modes
    return RunSide(
        first_fault_ns=first,
        abort_ns=task.abort_t_ns,
        abort_reason=task.abort_reason,
        final_mode=task.final_mode,
        transitions=len(task.transitions),
        fault_time_ns=outside,
        onboard_disagreements=len(disagreements(recorded, task, start, end)) if recorded else None,
        modes=modes,
    )


def _differences(
    task: str,
    ours: Sequence[tuple[int, int, Mode]],
    theirs: Sequence[tuple[int, int, Mode]],
    end_ns: int,
) -> tuple[ModeDifference, ...]:
    cuts = sorted({a for a, _, _ in ours} | {a for a, _, _ in theirs})
    out: list[ModeDifference] = []
    i = j = 0
    for k, a in enumerate(cuts):
        b = cuts[k + 1] if k + 1 < len(cuts) else end_ns
        while i + 1 < len(ours) and ours[i + 1][0] <= a:
            i += 1
        while j + 1 < len(theirs) and theirs[j + 1][0] <= a:
            j += 1
        base, var = ours[i][2], theirs[j][2]
        if base is var or b <= a:
            continue
        last = out[-1] if out else None
        if last and last.end_ns == a and (last.baseline, last.variant) == (base, var):
            out[-1] = dataclasses.replace(last, end_ns=b)
        else:
            out.append(ModeDifference(task, a, b, base, var))
    return tuple(out)


def compare(baseline: AuditResult, variant: AuditResult) -> tuple[TaskComparison, ...]:
    """Compare two audits of one recording task by task (tasks both profiles declare).

    Args:
        baseline: The audit under the baseline profile.
        variant: The audit of the same recording under the changed profile.
    """
    theirs = {t.task: t for t in variant.replay.tasks}
    end = baseline.signals.end_ns
    out: list[TaskComparison] = []
    for task in baseline.replay.tasks:
        if task.task not in theirs:
            continue
        a, b = _side(baseline, task), _side(variant, theirs[task.task])
        out.append(TaskComparison(task.task, a, b, _differences(task.task, a.modes, b.modes, end)))
    return tuple(out)


def counterfactual(
    path: Path | str,
    overrides: Mapping[str, object],
    profile_path: Path | str | None = None,
    *,
    recording: Recording | None = None,
    use_disk_cache: bool = True,
    progress: bool | None = False,
) -> Counterfactual:
    """Audit a recording under a profile and under the same profile with changed values.

    Args:
        path: The recording.
        overrides: Key path to value, as ``--set`` gives them (see
            :func:`safety_audit.profile.apply_overrides`).
        profile_path: The baseline profile: a YAML file, a shipped name, or None for Zarco.
        recording: A :class:`Recording` of ``path`` to reuse (its caches carry over).
        use_disk_cache: Whether to use the on-disk detection cache.
        progress: Progress bar while reading.

    Raises:
        ConfigError: The profile or an override is invalid.
        LogReadError: The recording cannot be read.
    """
    if not overrides:
        msg = "replay needs at least one --set PATH=VALUE to compare with the baseline"
        raise ConfigError(msg)
    base_profile = load_profile(profile_path)
    var_profile = load_profile(profile_path, overrides)
    changes = _changes(profile_path, overrides)
    rec = recording or Recording(path, use_disk_cache=use_disk_cache, progress=progress)
    reads, runs = rec.reads, rec.detections
    baseline = rec.audit(base_profile)
    variant = rec.audit(var_profile)
    return Counterfactual(
        baseline=baseline,
        variant=variant,
        changes=tuple(changes),
        tasks=compare(baseline, variant),
        detection_rerun=detection_key(base_profile) != detection_key(var_profile),
        reads=rec.reads - reads,
        detections=rec.detections - runs,
    )
