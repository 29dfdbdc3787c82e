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

The disk cache (its keys, its npz + JSON format and its private folder) lives in ``_cache``;
its public names are re-exported here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

# The cache, and the names of its format the tests of hostile entries reach from here.
from safety_audit.counterfactual._cache import (  # noqa: F401
    _CACHE_LAYOUT,
    CACHE_ENV,
    _code_digest,
    _decode,
    _digest,
    _DiskCache,
    _encode,
    _Entry,
    default_cache_dir,
    detection_key,
    reading_key,
)
from safety_audit.detectors import Detection, detect
from safety_audit.errors import ConfigError
from safety_audit.pipeline import AuditResult, assess, fingerprint
from safety_audit.profile import (
    Profile,
    default_profile_path,
    load_profile,
    resolve_override_path,
    shipped_profiles,
)
from safety_audit.profile.yamlio import load_yaml, read_text
from safety_audit.readers import Signals, TypesArg, UserTypes, extract_signals, resolve_types
from safety_audit.supervisor.machine import Mode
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
        types: TypesArg = None,
    ) -> None:
        """Prepare to audit ``path``.

        Args:
            path: An MCAP file, a ROS 2 bag directory or a ROS 1 bag.
            cache_dir: The disk cache's folder; :func:`default_cache_dir` when None.
            use_disk_cache: False keeps the caches in memory only.
            progress: Progress bar while reading (None: only on a terminal).
            types: Message definitions for the types the recording carries none of (with
                each profile's ``types:``); their digest is part of every cache key.
        """
        self.path = Path(path)
        root = cache_dir if cache_dir is not None else default_cache_dir()
        disk = use_disk_cache and root is not None and _DiskCache.SUPPORTED
        self._disk = _DiskCache(root) if disk and root is not None else None
        self._progress = progress
        self._fingerprint: tuple[str, int] | None = None
        self._signals: dict[str, Signals] = {}
        self._detections: dict[str, tuple[Signals, Detection]] = {}
        self._types = types
        self._resolved: dict[tuple[Path, ...], UserTypes | None] = {}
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

    def _user_types(self, profile: Profile) -> UserTypes | None:
        """The definitions in force under ``profile`` (its ``types:`` and ours), read once."""
        if profile.types not in self._resolved:
            self._resolved[profile.types] = resolve_types(profile.types, self._types)
        return self._resolved[profile.types]

    def _read(self, profile: Profile) -> Signals:
        user = self._user_types(profile)
        key = reading_key(profile, user.digest if user else "")
        if key not in self._signals:
            self.reads += 1
            self._signals[key] = extract_signals(
                self.path,
                dataclasses.replace(profile, types=()) if profile.types else profile,
                progress=self._progress,
                types=user,
            )
        return self._signals[key]

    def detected(self, profile: Profile) -> tuple[Signals, Detection]:
        """Return the signals and the detection under ``profile``, from a cache where it can.

        Raises:
            LogReadError: The recording cannot be read.
        """
        sha, _ = self._identity()
        # The path too: a reader's integrity details may name the file they were read from.
        user = self._user_types(profile)
        key = _digest(
            sha, str(self.path), detection_key(profile, user.digest if user else ""), _code_digest()
        )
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
        # The replay found them already; counted here per task.
        onboard_disagreements=(
            sum(d.task == task.task for d in result.replay.onboard) if recorded else None
        ),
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
    types: TypesArg = None,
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
        types: Message definitions for the types the recording carries none of
            (``--types``), with the profile's ``types:``; ignored with ``recording``, which
            has its own.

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
    rec = recording or Recording(
        path, use_disk_cache=use_disk_cache, progress=progress, types=types
    )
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
