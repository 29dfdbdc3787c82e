"""Tuning: the sweeps, the recommended overlay and its trade-off, and the observed occurrence.

:func:`tune` reads the corpus once and evaluates profile variants over it (``sweep``). It
chooses the values by coordinate descent over each parameter's grid under one objective: a list
of metrics (:data:`~safety_audit.tuning.metrics.METRICS`) compared in order, fewest wrong
aborts first by default. Two descents run, one over everything at once and one that tunes the
detectors on the detection metrics first (:func:`_recommend` says why), and the better is kept.
The curves of the report are the one-at-a-time sweeps around the recommendation.

The overlay (:func:`overlay_yaml`) is a YAML mapping from key path to value, the form
``load_profile(path, overrides=...)`` takes: the ``--set`` values the tuning started from, and
every swept value it changed. A skill parameter is also written when the recordings carried
another value in their skill_start events than the profile's: the tuning evaluated it pinned,
and an override wins over the recorded value.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from safety_audit.detectors import Detection
from safety_audit.domains import Occurrence
from safety_audit.errors import ConfigError, LogReadError
from safety_audit.model.occurrence import level_of_rate, observed_occurrence
from safety_audit.profile import Profile, load_profile
from safety_audit.readers import TypesArg, resolve_types
from safety_audit.tuning.corpus import Corpus, TruthSet, find_recordings, load_truths, read_corpus
from safety_audit.tuning.metrics import METRICS
from safety_audit.tuning.sweep import (
    Engine,
    Parameter,
    Point,
    Sensitivity,
    Stage,
    Value,
    default_parameters,
    descend,
    full_path,
    parse_sweep,
    sensitivity,
    stage_of,
    sweep,
)

__all__ = [
    "DEFAULT_OBJECTIVE",
    "OccurrenceRow",
    "TuningResult",
    "overlay_yaml",
    "parse_objective",
    "tune",
]

DEFAULT_OBJECTIVE = (
    "wrong_aborts",
    "missed_aborts",
    "missed_faults",
    "false_alarms_per_h",
    "delay_s",
)
"""Fewest wrong aborts, then missed aborts, missed faults, false alarms per hour, delay."""

SUPERVISOR_METRICS = frozenset(
    {
        "wrong_aborts",
        "missed_aborts",
        "abort_delay_s",
        "false_fault_entries_per_h",
        "fault_entry_delay_s",
        "unhandled_faults",
    }
)
"""Metrics the supervisor's decisions make (the rest are the detectors')."""

_PARAM_KEYS = ("p1_s", "p2_s", "a_max_mps2", "timeout_s", "tolerance_m", "tolerance_deg")


@dataclass(frozen=True, slots=True)
class OccurrenceRow:
    """One primitive's occurrence across the corpus.

    Attributes:
        skill: Skill.
        primitive: Primitive.
        declared: The profile's level.
        skill_hours: The skill's running time over the corpus. [h]
        episodes: Fault episodes the recommended detectors raised (promotions not counted).
        rate_per_h: ``episodes / skill_hours``; None when the skill never ran. [1/h]
        observed: Its level by ``model.occurrence_rates_per_h``; None when the skill never ran.
        truth_hours: The skill's running time over the missions whose truth judges it. [h]
        truth_episodes: Labelled faults on the primitive there; None when no truth judges it.
        truth_rate_per_h: Their rate. [1/h]
        truth_level: Its level.
    """

    skill: str
    primitive: str
    declared: Occurrence
    skill_hours: float
    episodes: int
    rate_per_h: float | None
    observed: Occurrence | None
    truth_hours: float
    truth_episodes: int | None
    truth_rate_per_h: float | None
    truth_level: Occurrence | None

    @property
    def key(self) -> str:
        """The key path of the primitive's declared level."""
        return f"{self.skill}.{self.primitive}.occurrence"


@dataclass(frozen=True, slots=True)
class TuningResult:
    """Everything a tuning run produced, for the report, the JSON and the overlay.

    Attributes:
        profile: The base profile (with the ``--set`` values).
        base_overrides: The ``--set`` values.
        corpus: The recordings read (signals held) and those skipped.
        parameters: The swept parameters, detector ones first.
        objective: The metrics the recommendation minimises, in order.
        baseline: The profile as given (skill parameters as the recordings carry them).
        recommended: The recommended values of every swept parameter.
        recommended_point: Its evaluation.
        sweeps: Per parameter key, the sweep around the recommendation.
        sensitivity: Verdict changes per step, most sensitive first.
        occurrence: Per primitive, observed across the corpus under the recommendation.
        occurrence_point: The recommendation with the observed levels as declared levels;
            None when no level differs.
        overlay: The recommended overlay (key path to value).
        notes: What the run could not do, and the warnings of the profile variants.
        variants: Variants evaluated.
        detection_runs: Times the detectors ran over the corpus (one per detector variant).
    """

    profile: Profile
    base_overrides: Mapping[str, object]
    corpus: Corpus
    parameters: tuple[Parameter, ...]
    objective: tuple[str, ...]
    baseline: Point
    recommended: Mapping[str, Value]
    recommended_point: Point
    sweeps: Mapping[str, tuple[Point, ...]]
    sensitivity: tuple[Sensitivity, ...]
    occurrence: tuple[OccurrenceRow, ...]
    occurrence_point: Point | None
    overlay: Mapping[str, object]
    notes: tuple[str, ...]
    variants: int
    detection_runs: int

    @property
    def changed(self) -> tuple[Parameter, ...]:
        """The swept parameters whose recommended value differs from the profile's."""
        return tuple(p for p in self.parameters if self.recommended[p.key] != p.base)


def parse_objective(text: str) -> tuple[str, ...]:
    """An objective from ``metric,metric,...``.

    Raises:
        ConfigError: An unknown metric, a repeated one, or none.
    """
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in METRICS]
    if not names or unknown or len(set(names)) != len(names):
        what = f"unknown metric(s) {', '.join(unknown)}" if unknown else "each metric once"
        msg = f"--objective {text!r}: {what}; choose from {', '.join(METRICS)}"
        raise ConfigError(msg)
    return names


def _occurrence(
    corpus: Corpus, detections: Sequence[Detection], profile: Profile
) -> tuple[OccurrenceRow, ...]:
    hours: dict[tuple[str, str], float] = {}
    episodes: dict[tuple[str, str], int] = {}
    truth_hours: dict[tuple[str, str], float] = {}
    truth_episodes: dict[tuple[str, str], int] = {}
    for mission, det in zip(corpus.missions, detections, strict=True):
        for o in observed_occurrence(det, profile, mission.signals.end_ns):
            key = (o.skill, o.primitive)
            hours[key] = hours.get(key, 0.0) + o.skill_hours
            episodes[key] = episodes.get(key, 0) + o.episodes
            truth = mission.truth
            if truth is not None and o.skill in truth.judged_skills:
                truth_hours[key] = truth_hours.get(key, 0.0) + o.skill_hours
                truth_episodes[key] = truth_episodes.get(key, 0) + sum(
                    1
                    for label in truth.labels
                    if not label.promotion
                    and label.skill == o.skill
                    and label.primitive == o.primitive
                )
    bounds = profile.model.occurrence_rates_per_h
    rows = []
    for skill in profile.skill_order():
        for prim in profile.skills[skill].primitives:
            key = (skill, prim.name)
            h = hours.get(key, 0.0)
            rate = episodes.get(key, 0) / h if h > 0 else None
            th = truth_hours.get(key, 0.0)
            t_eps = truth_episodes.get(key)
            t_rate = t_eps / th if t_eps is not None and th > 0 else None
            rows.append(
                OccurrenceRow(
                    skill=skill,
                    primitive=prim.name,
                    declared=prim.occurrence,
                    skill_hours=h,
                    episodes=episodes.get(key, 0),
                    rate_per_h=rate,
                    observed=level_of_rate(rate, bounds) if rate is not None else None,
                    truth_hours=th,
                    truth_episodes=t_eps,
                    truth_rate_per_h=t_rate,
                    truth_level=level_of_rate(t_rate, bounds) if t_rate is not None else None,
                )
            )
    return tuple(rows)


def _recorded_elsewhere(point_detections: Sequence[Detection], profile: Profile) -> set[str]:
    """Skill parameter keys some recording carried with another value than the profile's."""
    out: set[str] = set()
    for det in point_detections:
        for run in det.runs:
            defaults = profile.skills[run.skill].params
            for key in _PARAM_KEYS:
                if key in run.params and run.params[key] != defaults.get(key):
                    out.add(f"{run.skill}.{key}")
    return out


def _skill_param(profile: Profile, key: str) -> str | None:
    """``skill.param`` when a key path names a skill parameter (``goto.p1_s``), else None."""
    keys = full_path(profile, key)
    if len(keys) == 4 and keys[0] == "skills" and keys[2] == "params":
        return f"{keys[1]}.{keys[3]}"
    return None


def _recommend(
    engine: Engine,
    parameters: Sequence[Parameter],
    start: Mapping[str, Value],
    goal: Sequence[str],
) -> dict[str, Value]:
    """The better of two coordinate descents, by the objective (then fewer changes).

    One descends over every parameter at once under the whole objective. It can stall where
    a better detector needs another supervisor (finding a fault makes a strict supervisor
    abort, so missing it looks better), so the other first tunes the detectors on the
    detection metrics alone, then the supervisor for those detectors under the whole
    objective, then everything under the whole objective from there.
    """
    joint = descend(engine, parameters, start, goal)
    detection_goal = tuple(n for n in goal if n not in SUPERVISOR_METRICS)
    upstream = [p for p in parameters if p.stage != "replay"]
    downstream = [p for p in parameters if p.stage == "replay"]
    staged = dict(start)
    if detection_goal and upstream:
        staged = descend(engine, upstream, staged, detection_goal)
    staged = descend(engine, downstream, staged, goal)
    staged = descend(engine, parameters, staged, goal)

    def rank(values: Mapping[str, Value]) -> tuple[tuple[float, ...], int]:
        point = engine.evaluate(values)
        changes = sum(values[p.key] != p.base for p in parameters)
        if point.metrics is None:
            return ((float("inf"),) * len(goal), changes)
        return (tuple(point.metrics.value(n) for n in goal), changes)

    return joint if rank(joint) <= rank(staged) else staged


def tune(
    paths: Sequence[Path],
    truth_paths: Sequence[Path],
    profile_path: Path | str | None = None,
    *,
    overrides: Mapping[str, object] | None = None,
    sweeps: Sequence[str] = (),
    objective: Sequence[str] = DEFAULT_OBJECTIVE,
    types: TypesArg = None,
) -> TuningResult:
    """Tune a profile on a labelled corpus.

    Args:
        paths: Recordings, ROS 2 bag directories, or folders of them.
        truth_paths: Simulator truth files, label CSVs, or folders of truth files.
        profile_path: The base profile; the shipped Zarco profile when None.
        overrides: ``--set`` values the tuning starts from (key path to value).
        sweeps: ``KEY=V1,V2,...`` grids to sweep instead of the default grid
            (:data:`~safety_audit.tuning.sweep.DEFAULT_GRID`); a key given twice keeps the last.
        objective: The metrics to minimise, in order.
        types: Message definitions for the types the recordings carry none of (``--types``),
            with the profile's ``types:``.

    Returns:
        The result.

    Raises:
        ConfigError: A bad profile, override, sweep, objective or truth file, or no recording
            that a truth labels.
        LogReadError: A truth file cannot be read.
    """
    base = dict(overrides or {})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        profile = load_profile(profile_path, base)
    notes = {" ".join(str(w.message).split()) for w in caught}
    if sweeps:
        chosen = {p.key: p for p in (parse_sweep(text, profile) for text in sweeps)}
    else:
        defaults, skipped_notes = default_parameters(profile, profile_path, base)
        notes.update(skipped_notes)
        chosen = {p.key: p for p in defaults}
    order: dict[Stage, int] = {"detect": 0, "score": 1, "replay": 2}
    parameters = tuple(sorted(chosen.values(), key=lambda p: (order[p.stage], p.key)))
    truths: TruthSet = load_truths(truth_paths, profile)
    user = resolve_types(profile.types, types)
    corpus = read_corpus(find_recordings(paths), truths, profile, user)
    if not corpus.missions and corpus.skipped:
        first = corpus.skipped[0]
        msg = (
            f"no recording of the corpus could be read ({len(corpus.skipped)} skipped); "
            f"{first.path}: {first.reason}"
        )
        raise LogReadError(msg)
    if not corpus.labelled:
        read = len(corpus.missions)
        msg = (
            f"no recording of the corpus is labelled by the truth given ({read} read, "
            f"{len(corpus.skipped)} skipped): name them in the label CSV or give their "
            "<recording>.truth.json"
        )
        raise ConfigError(msg)
    occurrence_keys = {
        f"{s}.{p.name}.occurrence": stage_of(profile, f"{s}.{p.name}.occurrence")
        for s in profile.skills
        for p in profile.skills[s].primitives
    }
    engine = Engine(
        corpus, profile_path, base, {**occurrence_keys, **{p.key: p.stage for p in parameters}}
    )
    baseline = engine.evaluate({})
    start: dict[str, Value] = {p.key: p.base for p in parameters}
    goal = tuple(objective)
    recommended = _recommend(engine, parameters, start, goal)
    around = sweep(engine, parameters, recommended)
    point = engine.evaluate(recommended)
    rec_profile = engine.profile(point.variant)
    detections = engine.detections(point.variant, rec_profile)
    occurrence = _occurrence(corpus, detections, profile)
    levels = {
        row.key: int(row.observed)
        for row in occurrence
        if row.observed is not None and row.observed != row.declared
    }
    occurrence_point = engine.evaluate({**recommended, **levels}) if levels else None
    pinned = _recorded_elsewhere(engine.detections(baseline.variant, profile), profile)
    overlay: dict[str, object] = dict(base)
    for p in parameters:
        value = recommended[p.key]
        if value != p.base or _skill_param(profile, p.key) in pinned:
            overlay[p.key] = value
    _check_overlay(profile_path, overlay)
    notes.update(engine.notes)
    return TuningResult(
        profile=profile,
        base_overrides=base,
        corpus=corpus,
        parameters=parameters,
        objective=goal,
        baseline=baseline,
        recommended=recommended,
        recommended_point=point,
        sweeps=around,
        sensitivity=sensitivity(parameters, around),
        occurrence=occurrence,
        occurrence_point=occurrence_point,
        overlay=dict(sorted(overlay.items())),
        notes=tuple(sorted(notes)),
        variants=engine.evaluated,
        detection_runs=engine.detection_runs,
    )


def _check_overlay(profile_path: Path | str | None, overlay: Mapping[str, object]) -> None:
    """The overlay loads as overrides of the base profile (it was evaluated, so it must)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_profile(profile_path, overlay)


def overlay_yaml(result: TuningResult) -> str:
    """The recommended overlay as YAML, with what it was tuned on and for in comments."""
    m = result.recommended_point.metrics
    lines = [
        "# safety-audit tuning overlay: profile values by key path. Load it as overrides:",
        "#   load_profile(PROFILE, overrides=yaml.safe_load(open(THIS_FILE)))",
        f"# base profile: {result.profile.name} ({_base_source(result)})",
        f"# objective: minimise {', then '.join(result.objective)}",
        f"# corpus: {len(result.corpus.labelled)} labelled recording(s) of "
        f"{len(result.corpus.missions)} read",
    ]
    if m is not None:
        lines.append(
            f"# with it: {m.wrong_aborts} wrong abort(s), {m.missed_aborts} missed abort(s), "
            f"{m.missed_faults} of {m.labels} fault(s) missed, "
            f"{m.false_alarms_per_h:.2f} false alarm(s) per hour"
        )
    body = yaml.safe_dump(dict(result.overlay), default_flow_style=False, sort_keys=True)
    return "\n".join(lines) + "\n" + body


def _base_source(result: TuningResult) -> str:
    source = result.profile.source
    return source.split(" with ", 1)[0]


def check_loadable(text: str, profile_path: Path | str | None) -> Profile:
    """Load an overlay's text as overrides of a profile (what a user does with it).

    Raises:
        ConfigError: The text is not a mapping of key paths, or the profile rejects it.
    """
    doc = yaml.safe_load(text)
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        msg = "a tuning overlay must be a YAML mapping of key paths to values"
        raise ConfigError(msg)
    return load_profile(profile_path, doc)
