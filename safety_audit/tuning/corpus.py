"""A labelled corpus: recordings, what truly happened in each, and their signals read once.

Two kinds of truth label a recording (``docs/tuning.md``):

* the simulator's ground truth, ``<recording>.truth.json`` (``safety-audit simulate``): its
  ``expected.faults`` are the faults on the GoTo primitives a perfect auditor reports, and its
  ``expected.aborted`` / ``abort_at_s`` whether and when the supervisor must abort;
* a CSV of labelled fault intervals for real missions, one row per fault, with the columns
  ``recording, target, start_s, end_s`` and optionally ``persistence, source, note``
  (:data:`CSV_COLUMNS`). ``target`` is ``skill.primitive``, a ``skill`` (any of its
  primitives), ``abort`` (the mission must be aborted, from ``start_s`` on when given) or
  ``none`` (the recording is labelled and has no fault).

Times are seconds since the recording's first message, in log time, as in every output of the
tool. A recording of the corpus that no truth labels is left out of the scores (it is listed,
not guessed at): missing labels are not "no fault".
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from safety_audit.errors import ConfigError, LogReadError, TimelineError
from safety_audit.profile import Profile
from safety_audit.readers import (
    RECORDING_SUFFIXES,
    Signals,
    UserTypes,
    extract_signals,
    is_recording,
)

__all__ = [
    "CSV_COLUMNS",
    "CSV_REQUIRED",
    "Corpus",
    "Label",
    "Mission",
    "MissionTruth",
    "Skipped",
    "TruthSet",
    "find_recordings",
    "load_truths",
    "read_corpus",
    "recording_name",
]

CSV_COLUMNS = ("recording", "target", "start_s", "end_s", "persistence", "source", "note")
"""Columns of a label CSV, in the order ``docs/tuning.md`` lists them."""

CSV_REQUIRED = ("recording", "target", "start_s", "end_s")
"""The columns a label CSV must have; the others are optional."""

SIM_SCHEMA = "safety-audit/sim-truth"
SIM_SKILL = "goto"
"""The skill the simulator's ground truth covers."""

_PERSISTENCES = ("intermittent", "permanent")
_SOURCES = ("hardware", "software", "unknown")
_START_TOLERANCE_NS = 1_000_000
"""How far a truth file's recording start may lie from the recording's own first message. [ns]"""


@dataclass(frozen=True, slots=True)
class Label:
    """One fault that truly happened.

    Attributes:
        skill: The skill whose primitive failed.
        primitive: The primitive; None when the label names the skill only (any primitive).
        start_s: When it began, since the recording's first message. [s]
        end_s: When it cleared; None when it lasted to the end. [s]
        persistence: ``intermittent`` or ``permanent`` when the label says.
        source: ``hardware``, ``software`` or ``unknown`` when the label says.
        promotion: A /timeout label (the model's own rule turning faults permanent): it counts
            for the supervisor, not as a fault a detector window or limit should find.
        cause: What caused it (the simulator's fault id, or the CSV's note).
    """

    skill: str
    primitive: str | None
    start_s: float
    end_s: float | None
    persistence: str | None = None
    source: str | None = None
    promotion: bool = False
    cause: str = ""


@dataclass(frozen=True, slots=True)
class MissionTruth:
    """What truly happened in one recording.

    Attributes:
        origin: The truth file it came from.
        kind: ``sim`` (a simulator ground truth) or ``csv`` (labelled intervals).
        labels: The faults, in time order.
        abort: Whether the supervisor must abort the mission.
        abort_s: From when an abort is due, when known. [s]
        judged_skills: Skills whose primitives the labels cover completely: a detector fault
            on them that no label explains is a false alarm. Faults of other skills are not
            judged.
        fault_mode_s: Where the truth says when Fault Mode was first due (the simulator's
            replay); None when it does not say or never. [s]
        start_log_time_ns: The recording's first message as the truth file says, if it does.
    """

    origin: str
    kind: str
    labels: tuple[Label, ...]
    abort: bool
    abort_s: float | None
    judged_skills: tuple[str, ...]
    fault_mode_s: float | None = None
    start_log_time_ns: int | None = None


@dataclass(frozen=True, slots=True)
class TruthSet:
    """Every truth given, by recording name (file name, or a bag directory's name).

    Attributes:
        by_name: Recording name to its truth.
        by_path: Resolved recording path to its truth, for simulator truth files that sit
            beside their recording (``x.truth.json`` for ``x.mcap``).
        ambiguous: Names that several simulator truth files give (each still labels the
            recording beside it).
    """

    by_name: Mapping[str, MissionTruth]
    by_path: Mapping[Path, MissionTruth]
    ambiguous: frozenset[str] = frozenset()

    def find(self, recording: Path) -> MissionTruth | None:
        """The truth of a recording: the file beside it first, else by its name."""
        beside = self.by_path.get(recording.resolve())
        if beside is not None:
            return beside
        return self.by_name.get(recording_name(recording))


@dataclass(frozen=True, slots=True)
class Mission:
    """One recording of the corpus, read once.

    Attributes:
        path: The recording.
        signals: Its signals under the corpus profile (held for every detector variant).
        truth: What truly happened; None when no truth labels it.
    """

    path: Path
    signals: Signals
    truth: MissionTruth | None

    @property
    def hours(self) -> float:
        """Length of the recording, in hours."""
        return max(self.signals.end_ns - self.signals.start_ns, 0) / 3.6e12


@dataclass(frozen=True, slots=True)
class Skipped:
    """A recording of the corpus that could not be used.

    Attributes:
        path: The recording.
        reason: One line: why.
    """

    path: Path
    reason: str


@dataclass(frozen=True, slots=True)
class Corpus:
    """The recordings that were read, and those that could not be.

    Attributes:
        missions: In path order.
        skipped: Unreadable recordings, or a truth that does not fit its recording.
    """

    missions: tuple[Mission, ...]
    skipped: tuple[Skipped, ...]

    @property
    def labelled(self) -> tuple[Mission, ...]:
        """The missions some truth labels."""
        return tuple(m for m in self.missions if m.truth is not None)


def recording_name(path: Path) -> str:
    """How labels name a recording: its file name, or its bag directory's name."""
    return Path(path).name


def find_recordings(paths: Iterable[Path]) -> tuple[Path, ...]:
    """The recordings named by the command line: files, ROS 2 bag directories, and folders.

    A folder that is not a recording is searched recursively for recordings, as the readers
    tell them (:func:`~safety_audit.readers.is_recording`: ``*.mcap``, ``*.bag`` and ``*.db3``
    files, ROS 2 bag directories with or without ``metadata.yaml``). Files given by name are
    taken as they are, whatever their suffix.

    Raises:
        ConfigError: A path does not exist.
    """
    found: list[Path] = []
    for given in paths:
        path = Path(given)
        if not path.exists():
            msg = f"{path}: no such file or directory"
            raise ConfigError(msg)
        if path.is_file() or is_recording(path):
            found.append(path)
            continue
        stack = [path]
        while stack:
            folder = stack.pop()
            for child in sorted(folder.iterdir(), reverse=True):
                if is_recording(child):
                    found.append(child)
                elif child.is_dir():
                    stack.append(child)
    unique = sorted({p.resolve(): p for p in found}.values(), key=str)
    return tuple(unique)


# --- truth files ------------------------------------------------------------------------------


def _sim_truth(doc: Mapping[str, object], origin: str) -> MissionTruth:
    """A simulator ground truth (``docs/simulator.md``) as labels."""
    expected = doc.get("expected")
    if not isinstance(expected, Mapping) or not isinstance(expected.get("faults"), list):
        msg = f"{origin}: a simulator truth needs expected.faults"
        raise ConfigError(msg)
    labels = []
    for i, item in enumerate(expected["faults"]):
        if not isinstance(item, Mapping):
            msg = f"{origin}: expected.faults[{i}] must be an object"
            raise ConfigError(msg)
        cause = str(item.get("cause", ""))
        primitive = item.get("primitive")
        if not isinstance(primitive, str) or not primitive:
            msg = f"{origin}: expected.faults[{i}].primitive must be a primitive's name"
            raise ConfigError(msg)
        labels.append(
            Label(
                skill=SIM_SKILL,
                primitive=primitive,
                start_s=_number(item.get("raised_s"), f"{origin}: expected.faults[{i}].raised_s"),
                end_s=(
                    None
                    if item.get("cleared_s") is None
                    else _number(item["cleared_s"], f"{origin}: expected.faults[{i}].cleared_s")
                ),
                persistence=_optional_choice(item.get("persistence"), _PERSISTENCES),
                source=_optional_choice(item.get("source"), _SOURCES),
                promotion=cause == "timeout",
                cause=cause,
            )
        )
    modes = expected.get("modes")
    fault_mode = None
    if isinstance(modes, list):
        fault_mode = next(
            (
                float(m["t_s"])
                for m in modes
                if isinstance(m, Mapping) and m.get("mode") != "NORMAL" and "t_s" in m
            ),
            None,
        )
    abort_at = expected.get("abort_at_s")
    start = doc.get("start_log_time_ns")
    return MissionTruth(
        origin=origin,
        kind="sim",
        labels=tuple(sorted(labels, key=_label_key)),
        abort=bool(expected.get("aborted")),
        abort_s=float(abort_at) if isinstance(abort_at, int | float) else None,
        judged_skills=(SIM_SKILL,),
        fault_mode_s=fault_mode,
        start_log_time_ns=int(start) if isinstance(start, int) else None,
    )


def _label_key(label: Label) -> tuple[float, str, str]:
    return (label.start_s, label.skill, label.primitive or "")


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        msg = f"{where} must be a number, got {value!r}"
        raise ConfigError(msg)
    return float(value)


def _optional_choice(value: object, choices: Sequence[str]) -> str | None:
    if value is None or value == "":
        return None
    text = str(value).strip().lower()
    return text if text in choices else None


def _parse_time(text: str, where: str, *, required: bool) -> float | None:
    text = text.strip()
    if not text:
        if required:
            msg = f"{where} is empty; give seconds since the recording's first message"
            raise ConfigError(msg)
        return None
    try:
        value = float(text)
    except ValueError:
        msg = f"{where} must be a number of seconds, got {text!r}"
        raise ConfigError(msg) from None
    if not math.isfinite(value) or value < 0:
        msg = f"{where} must be a finite number of seconds >= 0, got {text!r}"
        raise ConfigError(msg)
    return value


def _csv_truths(text: str, origin: str, profile: Profile) -> dict[str, MissionTruth]:
    """Label rows of a CSV, grouped by recording (``docs/tuning.md`` defines the columns)."""
    reader = csv.DictReader(io.StringIO(text))
    header = [h.strip() for h in (reader.fieldnames or [])]
    missing = [c for c in CSV_REQUIRED if c not in header]
    unknown = [c for c in header if c not in CSV_COLUMNS]
    if missing or unknown:
        parts = []
        if missing:
            parts.append("lacks column(s) " + ", ".join(missing))
        if unknown:
            parts.append("has unknown column(s) " + ", ".join(unknown))
        msg = f"{origin}: {' and '.join(parts)} (columns: {', '.join(CSV_COLUMNS)})"
        raise ConfigError(msg)
    rows: dict[str, list[Label]] = {}
    aborts: dict[str, float | None] = {}
    for line, raw in enumerate(reader, start=2):
        row = {k.strip(): (v or "").strip() for k, v in raw.items() if k is not None}
        where = f"{origin}: line {line}"
        name = row["recording"]
        if not name:
            msg = f"{where}: recording is empty"
            raise ConfigError(msg)
        target = row["target"]
        rows.setdefault(name, [])
        if target == "none":
            continue
        if target == "abort":
            at = _parse_time(row["start_s"], f"{where}: start_s", required=False)
            aborts[name] = at if name not in aborts else _earliest(aborts[name], at)
            continue
        skill, _, primitive = target.partition(".")
        if skill not in profile.skills:
            known = ", ".join(sorted(profile.skills))
            msg = (
                f"{where}: target {target!r} names no skill of profile {profile.name} "
                f"(skills: {known}; or abort, none)"
            )
            raise ConfigError(msg)
        names = [p.name for p in profile.skills[skill].primitives]
        if primitive and primitive not in names:
            msg = (
                f"{where}: target {target!r}: skill {skill} has no primitive {primitive!r} "
                f"(it has {', '.join(names)})"
            )
            raise ConfigError(msg)
        start = _parse_time(row["start_s"], f"{where}: start_s", required=True)
        end = _parse_time(row["end_s"], f"{where}: end_s", required=False)
        assert start is not None  # required above
        if end is not None and end < start:
            msg = f"{where}: end_s {end:g} is before start_s {start:g}"
            raise ConfigError(msg)
        persistence = row.get("persistence", "").lower() or None
        if persistence is not None and persistence not in _PERSISTENCES:
            msg = f"{where}: persistence must be intermittent or permanent, got {persistence!r}"
            raise ConfigError(msg)
        source = row.get("source", "").lower() or None
        if source is not None and source not in _SOURCES:
            msg = f"{where}: source must be hardware, software or unknown, got {source!r}"
            raise ConfigError(msg)
        rows[name].append(
            Label(
                skill=skill,
                primitive=primitive or None,
                start_s=start,
                end_s=end,
                persistence=persistence,
                source=source,
                cause=row.get("note", ""),
            )
        )
    skills = tuple(profile.skill_order())
    return {
        name: MissionTruth(
            origin=origin,
            kind="csv",
            labels=tuple(sorted(labels, key=_label_key)),
            abort=name in aborts,
            abort_s=aborts.get(name),
            judged_skills=skills,
        )
        for name, labels in rows.items()
    }


def _earliest(a: float | None, b: float | None) -> float | None:
    if a is None or b is None:
        return None
    return min(a, b)


def _truth_files(paths: Iterable[Path]) -> list[Path]:
    out: list[Path] = []
    for given in paths:
        path = Path(given)
        if not path.exists():
            msg = f"--truth {path}: no such file or folder"
            raise ConfigError(msg)
        if path.is_dir():
            # Simulator truths, and the label CSVs inject and profile check write beside
            # each copy (a campaign's recordings/ folder is a labelled corpus).
            found = [*path.rglob("*.truth.json"), *path.rglob("*.truth.csv")]
            out.extend(sorted(found))
        else:
            out.append(path)
    return out


def _recording_beside(truth_file: Path) -> list[Path]:
    """The recordings a simulator truth file sits beside (``x.truth.json`` for ``x.mcap``)."""
    stem = truth_file.name.removesuffix(".truth.json")
    return [truth_file.with_name(stem + s) for s in ("", *RECORDING_SUFFIXES)]


def load_truths(paths: Iterable[Path], profile: Profile) -> TruthSet:
    """Read every truth given: simulator truth files, label CSVs, or folders of truth files.

    Truths are labels the user gives, like a profile: one that is missing or unreadable is a
    usage error (exit 2), not an unassessable recording.

    Raises:
        ConfigError: A truth path does not exist, a truth file cannot be read or is neither
            kind, a label names an unknown skill or primitive,
            or two truths label the same recording name.
    """
    by_name: dict[str, MissionTruth] = {}
    by_path: dict[Path, MissionTruth] = {}
    ambiguous: set[str] = set()
    for file in _truth_files(paths):
        origin = str(file)
        try:
            text = file.read_text(encoding="utf-8-sig")
        except OSError as err:
            msg = f"{file}: cannot read truth: {err.strerror or err}"
            raise ConfigError(msg) from err
        except UnicodeDecodeError as err:
            msg = f"{file}: truth is not UTF-8 text"
            raise ConfigError(msg) from err
        if file.suffix.lower() == ".csv":
            found = _csv_truths(text, origin, profile)
        else:
            try:
                doc = json.loads(text)
            except ValueError as err:
                msg = f"{file}: truth is neither a label CSV (.csv) nor JSON: {err}"
                raise ConfigError(msg) from None
            if not isinstance(doc, dict) or doc.get("schema") != SIM_SCHEMA:
                msg = f"{file}: a JSON truth must be a simulator ground truth ({SIM_SCHEMA})"
                raise ConfigError(msg)
            truth = _sim_truth(doc, origin)
            found = {str(doc.get("recording", "")): truth}
            for beside in _recording_beside(file):
                if beside.exists():
                    by_path[beside.resolve()] = truth
        for name, truth in found.items():
            if name in ambiguous:
                continue
            other = by_name.get(name)
            if other is not None and other != truth:
                if other.kind == "sim" and truth.kind == "sim":
                    # Same file name in two folders: each truth still labels the recording
                    # beside it; the name alone no longer says which.
                    ambiguous.add(name)
                    del by_name[name]
                    continue
                msg = f"{truth.origin}: labels recording {name!r}, which {other.origin} labels too"
                raise ConfigError(msg)
            by_name[name] = truth
    return TruthSet(by_name=by_name, by_path=by_path, ambiguous=frozenset(ambiguous))


# --- reading ----------------------------------------------------------------------------------


def read_corpus(
    recordings: Sequence[Path], truths: TruthSet, profile: Profile, types: UserTypes | None = None
) -> Corpus:
    """Read every recording once with the profile's signal map.

    A recording that cannot be read, or whose simulator truth starts elsewhere than the
    recording, is skipped with the reason; the rest of the corpus is read. ``types``: the
    message definitions in force (the profile's ``types:`` with ``--types``), read once.
    """
    reading = dataclasses.replace(profile, types=()) if types is not None else profile
    missions: list[Mission] = []
    skipped: list[Skipped] = []
    for path in recordings:
        try:
            signals = extract_signals(path, reading, progress=False, types=types)
        except (LogReadError, TimelineError, OSError) as err:
            skipped.append(Skipped(path, _reason(err)))
            continue
        truth = truths.find(path)
        if truth is None and recording_name(path) in truths.ambiguous:
            skipped.append(
                Skipped(
                    path,
                    f"several truth files label a recording named {recording_name(path)}; "
                    "put its own beside it as <name>.truth.json",
                )
            )
            continue
        if (
            truth is not None
            and truth.start_log_time_ns is not None
            and abs(truth.start_log_time_ns - signals.start_ns) > _START_TOLERANCE_NS
        ):
            skipped.append(
                Skipped(
                    path,
                    f"{truth.origin} starts at log time {truth.start_log_time_ns} ns, the "
                    f"recording at {signals.start_ns} ns: the truth is another recording's",
                )
            )
            continue
        missions.append(Mission(path, signals, truth))
    return Corpus(tuple(missions), tuple(skipped))


def _reason(err: Exception) -> str:
    if isinstance(err, OSError):
        where = err.filename or ""
        text = f"{where}: {err.strerror or err}" if where else str(err.strerror or err)
    else:
        text = str(err)
    return " ".join(text.split())
