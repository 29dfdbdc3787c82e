"""The pipeline in one readable function: read, detect, score, replay, judge."""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.detectors import Detection, detect
from safety_audit.errors import ConfigError, LogReadError
from safety_audit.model.score import Level
from safety_audit.model.timeline import ScoreTimeline, assessed_skills, ran_skills, score
from safety_audit.profile import Profile, load_profile, read_overrides
from safety_audit.readers import IntegrityKind, Signals, TypesArg, extract_signals
from safety_audit.supervisor.machine import Mode
from safety_audit.supervisor.replay import Replay, replay

if TYPE_CHECKING:
    from safety_audit.frames import Frames

__all__ = [
    "AuditResult",
    "AuditedRecording",
    "Verdict",
    "assess",
    "audit",
    "fingerprint",
    "judge",
    "resolve_profile",
    "tool_version",
]

_LOSSY = (IntegrityKind.UNREADABLE, IntegrityKind.TRUNCATED, IntegrityKind.DECODE_ERROR)


@dataclass(frozen=True, slots=True)
class AuditedRecording:
    """Provenance of the audited recording.

    Attributes:
        path: As given by the user.
        sha256: SHA-256 of the file, or of the bag directory's files in name order.
        format: ``mcap``, ``ros2`` or ``ros1``.
        start_ns: First message, log time. [ns]
        end_ns: Last message, log time. [ns]
        size_bytes: Total size on disk. [B]
    """

    path: Path
    sha256: str
    format: str
    start_ns: int
    end_ns: int
    size_bytes: int


@dataclass(frozen=True, slots=True)
class Verdict:
    """What a reader of the report wants first.

    Attributes:
        final_mode: The supervisor's mode at the end (the first task's, or the aborted one's).
        aborted: Whether the supervisor would have aborted the mission.
        abort_t_ns: When, log time. [ns]
        abort_reason: The guard and its numbers.
        worst_level: Worst level over the skills that ran; None for UNKNOWN: no skill ran,
            none was assessed while it ran, or the only level known is High while some skill
            was UNKNOWN at some time or the file lost data. Never High on missing data.
        assessable: False when some primitive was UNKNOWN or the file was lossy.
        not_assessed: Why not, one line each (most important first).
        nothing_assessed: True when no skill could be assessed at any time: exit code 3.
            ``final_mode`` and ``aborted`` then describe a replay on no data, not the mission.
        not_run: Skills of the profile that never ran (no execution, no fault), in profile
            order: "not run", with no score and no level.
    """

    final_mode: Mode
    aborted: bool
    abort_t_ns: int | None
    abort_reason: str | None
    worst_level: Level | None
    assessable: bool
    not_assessed: tuple[str, ...]
    nothing_assessed: bool
    not_run: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class AuditResult:
    """Everything one audit produced, for the report and the JSON result.

    Attributes:
        recording: The recording's provenance.
        profile: The profile as given (``scores.profile`` is the one the scores used).
        signals: The extracted signals, indexed by log time [ns].
        detection: Fault records, skill runs and UNKNOWN intervals.
        scores: The score timeline, indexed by log time [ns].
        replay: The supervisor's replay of every task.
        verdict: What a reader wants first.
        tool_version: The safety-audit version that audited.
    """

    recording: AuditedRecording
    profile: Profile
    signals: Signals
    detection: Detection
    scores: ScoreTimeline
    replay: Replay
    verdict: Verdict
    tool_version: str

    def frames(self) -> Frames:
        """Return the audit's results as pandas DataFrames, for a notebook.

        Each frame is indexed by ``t_s``, seconds since the recording's first message, and
        holds the log time ``t_ns`` [ns] as a column; see `safety_audit.frames.Frames`. The
        frames read the results as they are (nothing is scored again) and are built anew on
        each call.
        """
        from safety_audit.frames import frames  # noqa: PLC0415 - pandas only when asked

        return frames(self)

    def to_json(self) -> str:
        """Return the versioned JSON result, the document ``safety-audit audit --json`` writes."""
        from safety_audit.reports import dumps, result_to_dict  # noqa: PLC0415

        return dumps(result_to_dict(self))


def tool_version() -> str:
    """Return the installed safety-audit version (read once per process)."""
    import safety_audit  # noqa: PLC0415 - the package's own lookup, without importlib.metadata

    return safety_audit.__version__


def fingerprint(path: Path | str) -> tuple[str, int]:
    """Return the SHA-256 and size of a recording, as its provenance records them.

    Args:
        path: An MCAP file, a ROS 1 bag, or a bag directory (its files hashed in name order,
            each preceded by its relative path).

    Returns:
        (hex SHA-256, total size [B]).
    """
    return _fingerprint(Path(path))


def _fingerprint(path: Path, stop: threading.Event | None = None) -> tuple[str, int]:
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    size = 0
    for file in files:
        if file.exists() and not file.is_file():  # a FIFO would block the open for ever
            raise LogReadError(f"{file}: not a regular file (a pipe, socket or device)")
        if path.is_dir():
            digest.update(file.relative_to(path).as_posix().encode())
        with file.open("rb") as fh:
            while chunk := fh.read(1 << 20):
                if stop is not None and stop.is_set():
                    return "", 0  # abandoned: nobody reads this
                digest.update(chunk)
                size += len(chunk)
    return digest.hexdigest(), size


class _Fingerprinting:
    """`_fingerprint` on a second thread while the recording's faults are detected.

    Reading a file and SHA-256 release the GIL, so the hash costs no time on a free core.
    `result` gives the fingerprint or raises what `_fingerprint` raised; leaving the ``with``
    block (an error while detecting) stops the hash at its next MiB and waits for it.
    """

    def __init__(self, path: Path) -> None:
        self._path = path
        self._stop = threading.Event()
        self._out: tuple[str, int] | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="safety-audit-sha256", daemon=True)

    def _run(self) -> None:
        try:
            self._out = _fingerprint(self._path, self._stop)
        except BaseException as err:  # handed over to the caller's thread, raised there
            self._error = err

    def __enter__(self) -> _Fingerprinting:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is not None:
            self._stop.set()
        self._thread.join()

    def result(self) -> tuple[str, int]:
        """The (hex SHA-256, size [B]) of the recording, once the ``with`` block is left."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        assert self._out is not None
        return self._out


def audit(
    path: Path | str,
    profile: Profile | Path | str | None = None,
    *,
    overrides: Mapping[str, object] | Path | str | None = None,
    progress: bool | None = None,
    max_memory_bytes: int | None = None,
    types: TypesArg = None,
) -> AuditResult:
    """Audit one recording.

    Args:
        path: An MCAP file, a ROS 2 bag directory or a ROS 1 bag.
        profile: The robot profile: a shipped profile's name (``"husky"``, ``"zarco"``), the
            path of a YAML file, a loaded `Profile`, or None for the shipped Zarco profile.
        overrides: Profile values to set before validation, as ``--set`` and ``--overrides``
            set them: a mapping of key paths to values (``{"supervisor.xcrit": 30}``), or the
            path of an overrides YAML file. Needs ``profile`` as a name or a path (a loaded
            `Profile` has no YAML left to set values in).
        progress: Progress bar on stderr while reading; None shows it only on a terminal.
        max_memory_bytes: Memory budget for reading the recording (``--max-memory``): one
            decompressed chunk or message may take an eighth of it, a larger one is skipped as
            damage. None: the budget in force, 1 GiB by default. [bytes]
        types: Message definitions for the types the recording carries none of (``--types``;
            with the profile's ``types:``): folders or files of ``.msg``/``.idl`` definitions,
            or ``UserTypes`` (see :func:`safety_audit.readers.extract_signals`).

    Raises:
        LogReadError: The recording cannot be read at all, or a required signal's type is
            defined nowhere.
        ConfigError: The profile or an override is invalid (the message names the key path),
            the overrides file cannot be read, a message definition given is bad, or
            ``max_memory_bytes`` is below 16 MiB.
    """
    profile = resolve_profile(profile, overrides)
    file = Path(path)
    signals = extract_signals(
        file, profile, progress=progress, max_memory_bytes=max_memory_bytes, types=types
    )
    # The hash runs beside the detectors, not beside the read: the read keeps both cores busy
    # already (decompression on one, decoding on the other), the detectors only one.
    with _Fingerprinting(file) as fingerprinting:
        detection = detect(signals, profile)
    sha, size = fingerprinting.result()
    return assess(file, sha, size, signals, detection, profile)


def resolve_profile(
    profile: Profile | Path | str | None,
    overrides: Mapping[str, object] | Path | str | None = None,
) -> Profile:
    """The profile `audit` takes, loaded and validated as the command line loads it.

    Args:
        profile: A shipped profile's name, a YAML file, a `Profile`, or None for Zarco.
        overrides: A mapping of key paths to values, or an overrides YAML file, or None.

    Raises:
        ConfigError: The profile cannot be read or is invalid, an override names no key or has
            a bad value, or overrides are given with a loaded `Profile`.
    """
    if isinstance(overrides, str | Path):
        values = read_overrides(overrides)
    elif isinstance(overrides, Mapping):
        bad = [k for k in overrides if not isinstance(k, str) or not k]
        if bad:
            msg = f"overrides: keys are key paths (supervisor.xcrit), got {repr(bad[0])[:80]}"
            raise ConfigError(msg)
        values = dict(overrides)
    elif overrides is None:
        values = {}
    else:
        given = type(overrides).__name__
        msg = f"overrides: a mapping of key paths to values or a file, got {given}"
        raise ConfigError(msg)
    if isinstance(profile, Profile):
        if values:
            msg = (
                f"overrides need the profile's YAML: give the profile {profile.name!r} by its "
                "shipped name or its file, not as a loaded Profile"
            )
            raise ConfigError(msg)
        return profile
    if profile is not None and not isinstance(profile, str | Path):
        msg = f"profile: a shipped name, a YAML file or a Profile, got {type(profile).__name__}"
        raise ConfigError(msg)
    return load_profile(profile, overrides=values or None)


def assess(
    path: Path,
    sha256: str,
    size_bytes: int,
    signals: Signals,
    detection: Detection,
    profile: Profile,
) -> AuditResult:
    """Run the stages after detection: score, replay and judge.

    `audit` is read, detect, then this. A caller that already holds the signals and the
    detection of a recording (a counterfactual replay that changes only supervisor values)
    starts here; the result is the one `audit` gives for the same inputs.

    Args:
        path: The recording, as given by the user.
        sha256: Its SHA-256 (see `fingerprint`).
        size_bytes: Its size on disk. [B]
        signals: Its extracted signals, whole: they become the result's, and the report
            reads their frames too (the distance travelled).
        detection: The detectors' output for these signals under ``profile``.
        profile: The robot profile.
    """
    timeline = score(detection, profile, signals.start_ns, signals.end_ns)
    supervised = replay(timeline, profile, detection)
    return AuditResult(
        recording=AuditedRecording(
            path=path,
            sha256=sha256,
            format=signals.format,
            start_ns=signals.start_ns,
            end_ns=signals.end_ns,
            size_bytes=size_bytes,
        ),
        profile=profile,
        signals=signals,
        detection=detection,
        scores=timeline,
        replay=supervised,
        verdict=judge(signals, detection, timeline, supervised, profile),
        tool_version=tool_version(),
    )


def judge(
    signals: Signals,
    detection: Detection,
    timeline: ScoreTimeline,
    supervised: Replay,
    profile: Profile,
) -> Verdict:
    """Condense an audit into its verdict. Missing data is never reported as safety."""
    first = supervised.first_abort()
    lead = first if first is not None else supervised.tasks[0]
    reasons: list[str] = []
    order = list(IntegrityKind)
    for issue in sorted(signals.integrity, key=lambda i: (order.index(i.kind), i.start_ns)):
        if issue.kind in _LOSSY or issue.kind is IntegrityKind.MISSING_TOPIC:
            where = f"{issue.kind.value} {issue.topic}" if issue.topic else issue.kind.value
            reasons.append(f"{where}: {issue.detail}")
    spans: dict[tuple[str, str], float] = {}
    for u in detection.unknown:
        key = (u.skill, u.primitive)
        spans[key] = spans.get(key, 0.0) + (u.end_ns - u.start_ns) / 1e9
    reasons.extend(
        f"{skill}.{prim} UNKNOWN for {secs:.1f} s (inputs missing or stale)"
        for (skill, prim), secs in sorted(spans.items())
    )
    if not detection.runs:
        reasons.append("no skill execution found in the mission events")
    ran = ran_skills(detection, signals.end_ns)
    assessed = assessed_skills(timeline, detection)
    not_run = tuple(name for name in profile.skill_order() if name not in ran)
    worst: Level | None = None
    unknown_skill = False
    for name in profile.skill_order():
        if name not in ran:
            continue  # not run: no score, no level; its 0 is only the arithmetic of S
        level = timeline.worst_level(name) if name in assessed else None
        if level is None:
            unknown_skill = True
        elif worst is None or level > worst:
            worst = level
    lossy = any(issue.kind in _LOSSY for issue in signals.integrity)
    if (unknown_skill or lossy) and (worst is None or worst is Level.HIGH):
        worst = None  # High where assessed, but part unassessed or lost: not High
    if not assessed:
        worst = None  # a level on no data would read as safety
    return Verdict(
        final_mode=lead.final_mode,
        aborted=supervised.aborted,
        abort_t_ns=lead.abort_t_ns if first is not None else None,
        abort_reason=lead.abort_reason if first is not None else None,
        worst_level=worst,
        assessable=not reasons,
        not_assessed=tuple(reasons),
        nothing_assessed=not assessed or (not detection.runs and bool(reasons)),
        not_run=not_run,
    )
