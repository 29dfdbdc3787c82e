"""Profile variants over a corpus read once: detection, scoring and replay re-run only as needed.

A variant is a set of profile values by key path, applied with
:func:`safety_audit.profile.load_profile`'s ``overrides``. Each key belongs to the first
pipeline stage it changes (:func:`stage_of`): a detector window or limit (``goto.p1_s``,
``detectors.goto.heal_s``) re-runs detection, scoring and replay; a model value
(``goto.line.occurrence``) scoring and replay; a supervisor threshold (``supervisor.xcrit``)
the replay alone, over the score timelines already computed. Results are cached by the
variant's keys of each stage, so a sweep of Xcrit never detects again.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Literal

from safety_audit.detectors import Detection, detect
from safety_audit.errors import ConfigError
from safety_audit.model.timeline import ScoreTimeline, score
from safety_audit.pipeline import judge
from safety_audit.profile import Profile, load_profile, resolve_override_path
from safety_audit.profile.yamlio import YamlError, clip, load_yaml, read_number, shorten
from safety_audit.supervisor.machine import Mode
from safety_audit.supervisor.replay import replay
from safety_audit.tuning.corpus import Corpus
from safety_audit.tuning.metrics import Metrics, aggregate, score_mission

__all__ = [
    "DEFAULT_GRID",
    "MAX_PASSES",
    "Decisions",
    "Engine",
    "Parameter",
    "Point",
    "Sensitivity",
    "Stage",
    "Value",
    "default_parameters",
    "descend",
    "full_path",
    "parse_sweep",
    "sensitivity",
    "stage_of",
    "sweep",
    "value_of",
]

Stage = Literal["detect", "score", "replay"]
Value = float | int
Variant = tuple[tuple[str, Value], ...]
Decisions = tuple[bool, bool, bool, str, str]
"""What the supervisor decided in one mission: (aborted, entered Fault Mode, requested a
reconfiguration, final mode, worst level)."""

MAX_PASSES = 3
"""Coordinate-descent passes over the parameters at most (it stops earlier once stable)."""

DEFAULT_GRID: tuple[tuple[str, str, str, tuple[float, ...]], ...] = (
    ("goto.p1_s", "P1", "scale", (0.6, 0.8, 1.0, 1.2, 1.6)),
    ("goto.p2_s", "P2", "scale", (0.5, 0.75, 1.0, 1.5, 2.0)),
    ("goto.a_max_mps2", "maximum acceleration", "scale", (0.8, 1.0, 1.2, 1.6)),
    ("detectors.goto.heal_s", "debounce (heal_s)", "absolute", (0.0, 0.5, 1.0, 2.0)),
    ("supervisor.xcrit", "Xcrit", "scale", (0.6, 0.8, 1.0, 1.2, 1.5, 2.0)),
    ("supervisor.ycrit", "Ycrit", "scale", (0.5, 0.75, 1.0, 1.5)),
    ("supervisor.zmin", "Zmin", "scale", (0.75, 0.9, 1.0, 1.2)),
    ("supervisor.w", "W", "offset", (-1.0, 0.0, 1.0, 2.0)),
)
"""The sweep without ``--sweep``: (key, name, how the values follow the profile's, steps).
``scale`` multiplies the profile's value, ``offset`` adds to it, ``absolute`` is the value.
A key the profile cannot take is left out."""

_INTEGER_KEYS = frozenset({"w"})
_SCORE_KEYS = frozenset({"severity", "extent", "occurrence", "chi_by_source"})


@dataclass(frozen=True, slots=True)
class Parameter:
    """One swept profile value.

    Attributes:
        key: The key path, as an override names it (``goto.p1_s``).
        name: What the report calls it (``P1``).
        stage: The first stage it changes.
        base: The profile's value.
        values: The grid, sorted, the profile's value among them.
    """

    key: str
    name: str
    stage: Stage
    base: Value
    values: tuple[Value, ...]


@dataclass(frozen=True, slots=True)
class Point:
    """One variant, evaluated.

    Attributes:
        variant: The swept values, by key, sorted by key.
        metrics: Over the labelled missions; None when the profile rejected the variant.
        error: Why the profile rejected it.
        verdicts: Per mission of the corpus (labelled or not), its decisions (:data:`Decisions`).
    """

    variant: Variant
    metrics: Metrics | None
    error: str | None
    verdicts: tuple[Decisions, ...]

    def get(self, key: str) -> Value:
        """The variant's value of a key.

        Raises:
            KeyError: The variant does not set it.
        """
        return dict(self.variant)[key]


def _skeleton(profile: Profile) -> dict[str, object]:
    """The profile's values as a document, so override paths resolve and read back."""
    skills = {
        name: {
            "params": dict(spec.params),
            "primitives": {
                p.name: {
                    "severity": int(p.severity),
                    "extent": int(p.extent),
                    "occurrence": int(p.occurrence),
                }
                for p in spec.primitives
            },
        }
        for name, spec in profile.skills.items()
    }
    return {
        "skills": skills,
        "supervisor": {
            f.name: getattr(profile.supervisor, f.name)
            for f in dataclasses.fields(profile.supervisor)
        },
        "model": {
            f.name: getattr(profile.model, f.name) for f in dataclasses.fields(profile.model)
        },
        "detectors": {
            name: {f.name: getattr(params, f.name) for f in dataclasses.fields(params)}
            for name, params in profile.detectors.items()
        },
    }


def full_path(profile: Profile, key: str) -> tuple[str, ...]:
    """The full key path a key names in the profile (``goto.p1_s``: skills.goto.params.p1_s).

    Raises:
        ConfigError: The key names nothing in the profile.
    """
    return resolve_override_path(_skeleton(profile), key)


def stage_of(profile: Profile, key: str) -> Stage:
    """The first pipeline stage a key path changes.

    Raises:
        ConfigError: The key names nothing in the profile.
    """
    keys = full_path(profile, key)
    if keys[0] == "supervisor":
        return "replay"
    if keys[0] == "model" or (keys[0] == "skills" and keys[-1] in _SCORE_KEYS):
        return "score"
    return "detect"


def value_of(profile: Profile, key: str) -> Value | None:
    """The profile's value of a key path (None when it has none, a skill parameter unset).

    Raises:
        ConfigError: The key names nothing in the profile.
    """
    node: object = _skeleton(profile)
    for part in full_path(profile, key):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, int | float):
        return None
    return node


def _grid_values(base: Value, how: str, steps: Sequence[float], integer: bool) -> list[Value]:
    values: list[Value] = []
    for step in steps:
        if how == "scale":
            raw = base * step
        elif how == "offset":
            raw = base + step
        else:
            raw = step
        if integer:
            values.append(max(round(raw), 0))
        else:
            values.append(round(raw, 3))
    return values


def _check(
    profile_path: Path | str | None, base: Mapping[str, object], key: str, value: Value
) -> str | None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_profile(profile_path, {**base, key: value})
    except ConfigError as err:
        return str(err)
    return None


def default_parameters(
    profile: Profile, profile_path: Path | str | None, base: Mapping[str, object]
) -> tuple[tuple[Parameter, ...], tuple[str, ...]]:
    """The default sweep for this profile, and a note for each key it cannot take."""
    out: list[Parameter] = []
    notes: list[str] = []
    for key, name, how, steps in DEFAULT_GRID:
        try:
            current = value_of(profile, key)
            stage = stage_of(profile, key)
        except ConfigError:
            notes.append(f"{key} is not swept: profile {profile.name} has no such value")
            continue
        if current is None:
            notes.append(f"{key} is not swept: profile {profile.name} does not set it")
            continue
        integer = key.rsplit(".", 1)[-1] in _INTEGER_KEYS
        values = _grid_values(current, how, steps, integer)
        problem = _check(profile_path, base, key, current)
        if problem is not None:
            notes.append(f"{key} is not swept: {problem}")
            continue
        out.append(_parameter(key, name, stage, current, values))
    return tuple(out), tuple(notes)


def _parameter(
    key: str, name: str, stage: Stage, base: Value, values: Sequence[Value]
) -> Parameter:
    grid = sorted({*values, base}, key=float)
    return Parameter(key=key, name=name, stage=stage, base=base, values=tuple(grid))


def parse_sweep(text: str, profile: Profile) -> Parameter:
    """A parameter from ``KEY=V1,V2,...`` (each value read as YAML, so ``30`` is 30).

    Raises:
        ConfigError: No ``=``, no values, a value that is not a number, or a key the profile
            has no value for.
    """
    key, eq, raw = text.partition("=")
    key = key.strip()
    shown = shorten(text)
    if not eq or not key:
        msg = f"--sweep {shown}: expected KEY=V1,V2,..., for example supervisor.xcrit=16,20,24"
        raise ConfigError(msg)
    values: list[Value] = []
    for item in raw.split(","):
        # Each value is read as a profile's are (safety_audit.profile.yamlio): a finite number.
        try:
            value = load_yaml(item) if item.strip() else None
        except YamlError:
            value = None
        try:
            typed = value is None or (isinstance(value, float) and not math.isfinite(value))
            number = read_number(item.strip() if typed else value, clip(key))
        except ConfigError as err:
            finite = "finite" in str(err)
            msg = (
                f"--sweep {shown}: {err}"
                if finite
                else f"--sweep {shown}: {shorten(item.strip())} is not a number"
            )
            raise ConfigError(msg) from None
        values.append(value if isinstance(value, int) else number)
    stage = stage_of(profile, key)
    current = value_of(profile, key)
    if current is None:
        msg = f"--sweep {shown}: profile {profile.name} has no value at {clip(key)}"
        raise ConfigError(msg)
    name = next((n for k, n, _, _ in DEFAULT_GRID if k == key), key)
    return _parameter(key, name, stage, current, values)


class Engine:
    """Evaluates variants over a corpus read once, caching each stage's output.

    Args:
        corpus: The missions, their signals already read.
        profile_path: The base profile (a path, a shipped name, or None for Zarco).
        base: Overrides every variant starts from (``--set``).
        stages: The stage of every key a variant may set.
    """

    def __init__(
        self,
        corpus: Corpus,
        profile_path: Path | str | None,
        base: Mapping[str, object],
        stages: Mapping[str, Stage],
    ) -> None:
        self.corpus = corpus
        self.profile_path = profile_path
        self.base = dict(base)
        self.stages = dict(stages)
        self.notes: set[str] = set()
        self.evaluated = 0
        self._points: dict[Variant, Point] = {}
        self._detections: dict[Variant, tuple[Detection, ...]] = {}
        self._timelines: dict[Variant, tuple[ScoreTimeline, ...]] = {}
        self.detection_runs = 0

    def _subset(self, variant: Variant, stages: tuple[Stage, ...]) -> Variant:
        return tuple((k, v) for k, v in variant if self.stages[k] in stages)

    def profile(self, variant: Variant) -> Profile:
        """The profile of a variant (base overrides, then the variant's values).

        Raises:
            ConfigError: The profile rejects the variant.
        """
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            profile = load_profile(self.profile_path, {**self.base, **dict(variant)})
        self.notes.update(" ".join(str(w.message).split()) for w in caught)
        return profile

    def detections(self, variant: Variant, profile: Profile) -> tuple[Detection, ...]:
        """Detection of every mission under the variant's detector values (cached)."""
        key = self._subset(variant, ("detect",))
        if key not in self._detections:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                self._detections[key] = tuple(
                    detect(m.signals, profile) for m in self.corpus.missions
                )
            self.notes.update(" ".join(str(w.message).split()) for w in caught)
            self.detection_runs += 1
        return self._detections[key]

    def timelines(self, variant: Variant, profile: Profile) -> tuple[ScoreTimeline, ...]:
        """Score timelines of every mission under the variant (cached by detect+score keys)."""
        key = self._subset(variant, ("detect", "score"))
        if key not in self._timelines:
            detections = self.detections(variant, profile)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                self._timelines[key] = tuple(
                    score(d, profile, m.signals.start_ns, m.signals.end_ns)
                    for d, m in zip(detections, self.corpus.missions, strict=True)
                )
            self.notes.update(" ".join(str(w.message).split()) for w in caught)
        return self._timelines[key]

    def evaluate(self, values: Mapping[str, Value]) -> Point:
        """Evaluate a variant (cached): metrics over the labelled missions, verdicts of all."""
        variant: Variant = tuple(sorted(values.items()))
        if variant in self._points:
            return self._points[variant]
        try:
            profile = self.profile(variant)
        except ConfigError as err:
            point = Point(variant, None, " ".join(str(err).split()), ())
            self._points[variant] = point
            return point
        detections = self.detections(variant, profile)
        timelines = self.timelines(variant, profile)
        verdicts = []
        scores = []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for mission, det, tl in zip(self.corpus.missions, detections, timelines, strict=True):
                supervised = replay(tl, profile, det)
                verdict = judge(mission.signals, det, tl, supervised, profile)
                worst = verdict.worst_level.name if verdict.worst_level is not None else "UNKNOWN"
                entered = any(
                    tr.dst is Mode.FAULT for task in supervised.tasks for tr in task.transitions
                )
                asked = any(task.requests for task in supervised.tasks)
                verdicts.append((verdict.aborted, entered, asked, verdict.final_mode.value, worst))
                if mission.truth is not None:
                    scores.append(score_mission(mission, profile, det, supervised, verdict))
        self.notes.update(" ".join(str(w.message).split()) for w in caught)
        point = Point(variant, aggregate(scores), None, tuple(verdicts))
        self._points[variant] = point
        self.evaluated += 1
        return point


Objective = Callable[[Point], tuple[float, ...]]


def _rank(point: Point, objective: Sequence[str]) -> tuple[float, ...]:
    if point.metrics is None:
        return (math.inf,) * len(objective)
    return tuple(point.metrics.value(name) for name in objective)


def descend(
    engine: Engine,
    params: Sequence[Parameter],
    start: Mapping[str, Value],
    objective: Sequence[str],
) -> dict[str, Value]:
    """Coordinate descent: each parameter in turn takes its best grid value, the others held.

    Best is the smallest objective, compared metric by metric in the objective's order; on a
    tie the current value stays (a change must buy something), then the value nearest the
    profile's. Passes repeat until none changes anything, at most :data:`MAX_PASSES`.
    """
    current = dict(start)
    for _ in range(MAX_PASSES):
        changed = False
        for p in params:
            best_value = current[p.key]
            best = (_rank(engine.evaluate(current), objective), 0, 0.0)
            for value in p.values:
                if value == current[p.key]:
                    continue
                rank = _rank(engine.evaluate({**current, p.key: value}), objective)
                distance = abs(float(value) - float(p.base))
                candidate = (rank, 1, distance)
                if candidate < best:
                    best, best_value = candidate, value
            if best_value != current[p.key]:
                current[p.key] = best_value
                changed = True
        if not changed:
            break
    return current


def sweep(
    engine: Engine, params: Sequence[Parameter], around: Mapping[str, Value]
) -> dict[str, tuple[Point, ...]]:
    """One-at-a-time sweeps: each parameter over its grid, the others at ``around``."""
    return {
        p.key: tuple(engine.evaluate({**around, p.key: value}) for value in p.values)
        for p in params
    }


@dataclass(frozen=True, slots=True)
class Sensitivity:
    """How much the decisions move along one parameter's grid.

    Attributes:
        key: The parameter's key path.
        name: Its name.
        steps: Steps between neighbouring valid grid values.
        changes: Per step, missions whose decisions (:data:`Decisions`) changed.
        abort_changes: Per step, missions whose abort decision changed.
        per_step: Mean verdict changes per step.
    """

    key: str
    name: str
    steps: int
    changes: tuple[int, ...]
    abort_changes: tuple[int, ...]
    per_step: float


def sensitivity(
    params: Sequence[Parameter], sweeps: Mapping[str, Sequence[Point]]
) -> tuple[Sensitivity, ...]:
    """Verdict changes per grid step of each parameter, most sensitive first (ties by key)."""
    out = []
    for p in params:
        valid = [pt for pt in sweeps[p.key] if pt.metrics is not None]
        changes, aborts = [], []
        for a, b in pairwise(valid):
            changes.append(sum(x != y for x, y in zip(a.verdicts, b.verdicts, strict=True)))
            aborts.append(sum(x[0] != y[0] for x, y in zip(a.verdicts, b.verdicts, strict=True)))
        steps = len(changes)
        out.append(
            Sensitivity(
                key=p.key,
                name=p.name,
                steps=steps,
                changes=tuple(changes),
                abort_changes=tuple(aborts),
                per_step=sum(changes) / steps if steps else 0.0,
            )
        )
    return tuple(sorted(out, key=lambda s: (-s.per_step, s.key)))
