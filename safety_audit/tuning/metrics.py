"""How one profile variant fares on a labelled mission, and over the corpus.

Matching is :mod:`safety_audit.sim.compare`'s own (:func:`~safety_audit.sim.compare.window_hits`
and :func:`~safety_audit.sim.compare.explains`), applied to labels of any skill:

* a label on *skill.primitive* (or on *skill*, any primitive) that begins at *t0* during a run
  of its skill is **found** by a detector fault on it (not ``timeout``) raised no earlier than
  the run's start and no later than the label's end (or the run's) plus the detection lag,
  capped at the run's end, and not cleared before *t0*. The lag is the run's P1 + P2 for a
  skill with those parameters (GoTo), else the primitive's monitor lag
  (:func:`~safety_audit.sim.compare.monitor_lag_ns`). The **detection delay** is the earliest
  such fault's raise time minus *t0* (0 when a fault was already active).
* a detector fault (not ``timeout``) on a judged skill is a **false alarm** when no label on its
  primitive explains it: raised at or after the label's start and no later than its end (or
  its run's) plus the lag.
* /timeout labels (the model's own rule) are neither found nor missed: no window or limit
  decides them. They explain faults, and they count for the supervisor.

The supervisor's verdict against the truth: a **wrong abort** aborts a mission whose truth does
not; a **missed abort** does not abort one whose truth does. A **false Fault Mode entry** leaves
Normal while no label is active (up to its end plus the lag).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from safety_audit.detectors import Detection, FaultRecord, SkillRun
from safety_audit.pipeline import Verdict
from safety_audit.profile import Profile
from safety_audit.sim.compare import (
    earliest_raise_ns,
    explains,
    monitor_lag_ns,
    persistence_matches,
    source_matches,
    window_hits,
)
from safety_audit.supervisor.machine import Mode
from safety_audit.supervisor.replay import Replay
from safety_audit.tuning.corpus import Label, Mission

__all__ = ["METRICS", "Metrics", "MissionScore", "aggregate", "score_mission"]

_NS = 1_000_000_000

METRICS = (
    "wrong_aborts",
    "missed_aborts",
    "missed_faults",
    "false_alarms_per_h",
    "delay_s",
    "abort_delay_s",
    "false_fault_entries_per_h",
    "fault_entry_delay_s",
    "unhandled_faults",
)
"""Metrics an objective can name, each better when lower."""


@dataclass(frozen=True, slots=True)
class MissionScore:
    """One labelled mission under one profile variant.

    Attributes:
        name: The recording's path as given.
        hours: Length of the recording. [h]
        labels: Labels a detector should find (not /timeout).
        found: Of those, found on their primitive.
        wrong_source: Found, but no matching fault has the label's source (when it gives one).
        wrong_persistence: Found, but none has the label's persistence (when it gives one).
        delays_s: Detection delay of each found label. [s]
        false_alarms: Detector faults no label explains.
        aborted: Whether the replayed supervisor aborted.
        abort_s: When, since the recording's first message. [s]
        truth_abort: Whether the truth aborts.
        truth_abort_s: From when the truth's abort is due. [s]
        final_mode: The replay's final mode.
        worst_level: The worst skill level (``UNKNOWN`` for missing data).
        fault_entries: Times the supervisor left Normal.
        false_fault_entries: Of those, while no label was active.
        fault_entry_delays_s: Per label, how long after it began the supervisor was out of
            Normal (labels during which it never was are left out). [s]
        requests: Reconfiguration requests.
    """

    name: str
    hours: float
    labels: int
    found: int
    wrong_source: int
    wrong_persistence: int
    delays_s: tuple[float, ...]
    false_alarms: int
    aborted: bool
    abort_s: float | None
    truth_abort: bool
    truth_abort_s: float | None
    final_mode: str
    worst_level: str
    fault_entries: int
    false_fault_entries: int
    fault_entry_delays_s: tuple[float, ...]
    requests: int = 0

    @property
    def missed(self) -> int:
        """Labels not found."""
        return self.labels - self.found

    @property
    def wrong_abort(self) -> bool:
        """Aborted where the truth does not."""
        return self.aborted and not self.truth_abort

    @property
    def missed_abort(self) -> bool:
        """Did not abort where the truth does."""
        return self.truth_abort and not self.aborted

    @property
    def unhandled(self) -> int:
        """Labels during which the supervisor never left Normal."""
        return self.labels - len(self.fault_entry_delays_s)


@dataclass(frozen=True, slots=True)
class Metrics:
    """One profile variant over the labelled corpus.

    Attributes:
        missions: Labelled missions scored.
        hours: Their total length. [h]
        labels: Labels a detector should find.
        found: Of those, found.
        missed_faults: Of those, not found.
        wrong_source: Found with another source than labelled.
        wrong_persistence: Found with another persistence than labelled.
        false_alarms: Detector faults no label explains.
        false_alarms_per_h: Per hour of recording. [1/h]
        delay_s: Median detection delay over the found labels; None when none was found. [s]
        delay_p90_s: Its 90th percentile. [s]
        delay_max_s: Its maximum. [s]
        wrong_aborts: Missions aborted that the truth does not abort.
        missed_aborts: Missions the truth aborts that were not.
        abort_delay_s: Mean abort time minus the truth's, over missions where both abort and
            the truth says when; None without such a mission. [s]
        false_fault_entries_per_h: Fault Mode entries while no label was active, per hour. [1/h]
        fault_entry_delay_s: Median time from a label's start to the supervisor out of Normal.
            [s]
        fault_entries_per_h: Times the supervisor left Normal, per hour. [1/h]
        unhandled_faults: Labels during which the supervisor never left Normal (a mild fault
            need not leave it: the thresholds decide, so this is shown, not judged).
        requests_per_h: Reconfiguration requests per hour. [1/h]
        per_mission: The missions, in corpus order.
    """

    missions: int
    hours: float
    labels: int
    found: int
    missed_faults: int
    wrong_source: int
    wrong_persistence: int
    false_alarms: int
    false_alarms_per_h: float
    delay_s: float | None
    delay_p90_s: float | None
    delay_max_s: float | None
    wrong_aborts: int
    missed_aborts: int
    abort_delay_s: float | None
    false_fault_entries_per_h: float
    fault_entry_delay_s: float | None
    fault_entries_per_h: float
    unhandled_faults: int
    requests_per_h: float
    per_mission: tuple[MissionScore, ...]

    def value(self, name: str) -> float:
        """A metric by name as an objective compares it; an absent delay is infinite."""
        if name == "abort_delay_s":
            # As an objective: the mean size of the error, so early and late cannot cancel.
            errors = [
                abs(s.abort_s - s.truth_abort_s)
                for s in self.per_mission
                if s.aborted and s.abort_s is not None and s.truth_abort_s is not None
            ]
            return statistics.fmean(errors) if errors else math.inf
        raw = getattr(self, name)
        if raw is None:
            return math.inf
        return float(raw)


def _stop_ns(run: SkillRun, end_ns: int) -> int:
    return run.end_ns if run.end_ns is not None else end_ns


def _run_at(runs: Sequence[SkillRun], skill: str, t_ns: int, end_ns: int) -> SkillRun | None:
    """The run of ``skill`` going on at ``t_ns`` (the latest one started by then)."""
    going = [r for r in runs if r.skill == skill and r.start_ns <= t_ns <= _stop_ns(r, end_ns)]
    return max(going, key=lambda r: r.start_ns) if going else None


def _lag_ns(run: SkillRun | None, profile: Profile, label: Label) -> int:
    if run is not None and "p1_s" in run.params and "p2_s" in run.params:
        return round((run.params["p1_s"] + run.params["p2_s"]) * _NS)
    prims = (
        [label.primitive]
        if label.primitive is not None
        else [p.name for p in profile.skills[label.skill].primitives]
    )
    return max(monitor_lag_ns(profile, label.skill, p) for p in prims)


@dataclass(frozen=True, slots=True)
class _Window:
    label: Label
    start_ns: int
    lo_ns: int
    hi_ns: int
    explain_hi_ns: int


def _label_windows(
    labels: Sequence[Label], detection: Detection, profile: Profile, start_ns: int, end_ns: int
) -> list[_Window]:
    out = []
    for label in labels:
        t0 = start_ns + round(label.start_s * _NS)
        run = _run_at(detection.runs, label.skill, t0, end_ns)
        lag = _lag_ns(run, profile, label)
        stop = _stop_ns(run, end_ns) if run is not None else end_ns
        t1 = start_ns + round(label.end_s * _NS) if label.end_s is not None else stop
        lo = run.start_ns if run is not None else start_ns
        out.append(_Window(label, t0, lo, min(t1 + lag, stop), t1 + lag))
    return out


def _explains(w: _Window, d: FaultRecord) -> bool:
    return explains(
        d,
        skill=w.label.skill,
        primitive=w.label.primitive,
        onset_ns=w.start_ns,
        hi_ns=w.explain_hi_ns,
    )


def score_mission(
    mission: Mission,
    profile: Profile,
    detection: Detection,
    supervised: Replay,
    verdict: Verdict,
) -> MissionScore:
    """Judge one labelled mission's detection and replay against its truth."""
    truth = mission.truth
    if truth is None:
        msg = f"{mission.path} has no truth"
        raise ValueError(msg)
    start, end = mission.signals.start_ns, mission.signals.end_ns
    windows = _label_windows(truth.labels, detection, profile, start, end)
    faults = [d for d in detection.faults if d.rule != "timeout"]
    found = wrong_source = wrong_persistence = 0
    delays: list[float] = []
    for w in windows:
        if w.label.promotion:
            continue
        hits = window_hits(
            faults,
            skill=w.label.skill,
            primitive=w.label.primitive,
            lo_ns=w.lo_ns,
            hi_ns=w.hi_ns,
            onset_ns=w.start_ns,
        )
        first = earliest_raise_ns(hits)
        if first is None:
            continue
        found += 1
        delays.append(max(first - w.start_ns, 0) / _NS)
        if w.label.source is not None and not source_matches(hits, w.label.source):
            wrong_source += 1
        if w.label.persistence is not None and not persistence_matches(hits, w.label.persistence):
            wrong_persistence += 1
    judged = set(truth.judged_skills)
    false_alarms = sum(
        1 for d in faults if d.skill in judged and not any(_explains(w, d) for w in windows)
    )
    entries: list[int] = []
    out_of_normal: list[tuple[int, int]] = []
    requests = 0
    for task in supervised.tasks:
        requests += len(task.requests)
        entries += [t.t_ns for t in task.transitions if t.src is Mode.NORMAL]
        out_of_normal += [(a, b) for a, b, m in task.modes(start, end) if m is not Mode.NORMAL]
    false_entries = sum(
        1 for t in entries if not any(w.start_ns <= t <= w.explain_hi_ns for w in windows)
    )
    entry_delays = []
    for w in windows:
        if w.label.promotion:
            continue
        overlapping = [a for a, b in out_of_normal if a <= w.explain_hi_ns and b > w.start_ns]
        if overlapping:
            entry_delays.append(max(min(overlapping) - w.start_ns, 0) / _NS)
    worst = verdict.worst_level.name if verdict.worst_level is not None else "UNKNOWN"
    return MissionScore(
        name=str(mission.path),
        hours=mission.hours,
        labels=sum(not w.label.promotion for w in windows),
        found=found,
        wrong_source=wrong_source,
        wrong_persistence=wrong_persistence,
        delays_s=tuple(delays),
        false_alarms=false_alarms,
        aborted=verdict.aborted,
        abort_s=(verdict.abort_t_ns - start) / _NS if verdict.abort_t_ns is not None else None,
        truth_abort=truth.abort,
        truth_abort_s=truth.abort_s,
        final_mode=verdict.final_mode.value,
        worst_level=worst,
        fault_entries=len(entries),
        false_fault_entries=false_entries,
        fault_entry_delays_s=tuple(entry_delays),
        requests=requests,
    )


def _quantile(values: Sequence[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    # Nearest rank: a value that occurred, never an interpolation between two.
    return ordered[max(math.ceil(q * len(ordered)) - 1, 0)]


def aggregate(scores: Sequence[MissionScore]) -> Metrics:
    """Sum the missions' scores into the corpus metrics."""
    hours = sum(s.hours for s in scores)
    delays = [d for s in scores for d in s.delays_s]
    entry_delays = [d for s in scores for d in s.fault_entry_delays_s]
    abort_delays = [
        s.abort_s - s.truth_abort_s
        for s in scores
        if s.aborted and s.truth_abort and s.abort_s is not None and s.truth_abort_s is not None
    ]
    false_alarms = sum(s.false_alarms for s in scores)
    false_entries = sum(s.false_fault_entries for s in scores)
    labels = sum(s.labels for s in scores)
    found = sum(s.found for s in scores)
    return Metrics(
        missions=len(scores),
        hours=hours,
        labels=labels,
        found=found,
        missed_faults=labels - found,
        wrong_source=sum(s.wrong_source for s in scores),
        wrong_persistence=sum(s.wrong_persistence for s in scores),
        false_alarms=false_alarms,
        false_alarms_per_h=false_alarms / hours if hours > 0 else 0.0,
        delay_s=statistics.median(delays) if delays else None,
        delay_p90_s=_quantile(delays, 0.9),
        delay_max_s=max(delays) if delays else None,
        wrong_aborts=sum(s.wrong_abort for s in scores),
        missed_aborts=sum(s.missed_abort for s in scores),
        abort_delay_s=statistics.fmean(abort_delays) if abort_delays else None,
        false_fault_entries_per_h=false_entries / hours if hours > 0 else 0.0,
        fault_entry_delay_s=statistics.median(entry_delays) if entry_delays else None,
        fault_entries_per_h=sum(s.fault_entries for s in scores) / hours if hours > 0 else 0.0,
        unhandled_faults=sum(s.unhandled for s in scores),
        requests_per_h=sum(s.requests for s in scores) / hours if hours > 0 else 0.0,
        per_mission=tuple(scores),
    )
