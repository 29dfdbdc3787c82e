"""What the detectors found in a simulated recording, compared with its ground truth.

The simulator's ground truth (:attr:`SimResult.expected <safety_audit.sim.SimResult>`) is the
perfect auditor's fault records on the GoTo primitives and the supervisor's replay of them with
the shipped Zarco profile. This module matches an audit's fault records against it, fault by
fault, and the audit's supervisor outcome against the truth's. ``tests/sim/test_truth.py``,
``tests/sim/test_mission_truth.py`` and ``benchmarks/detection.py`` all judge through these
functions, so they cannot disagree.

This module is the face; the rooms behind it are private: ``_match`` (the one matcher of
detections against a truth window, which :mod:`safety_audit.tuning` uses too), ``_rule_window``
(the paper's GoTo rules on the true motion), ``_match_goto`` (the GoTo truth) and
``_match_skills`` (the skills that run all the time). Import their names from here.

Matching, for one truth fault on primitive *p* of GoTo *g*:

* a /timeout truth is matched by a detector ``timeout`` fault on *p* raised within 20 ms of it;
* any other truth is matched by a detector fault on *p* (not ``timeout``) raised in *g* no later
  than the truth's clearing (or *g*'s end) plus P1 + P2 of *g*, capped at *g*'s end, and not
  cleared before the truth was raised.

Those are the truth fault's *hits*. With hits, it is found when one of them has the truth's
source (else ``wrong_source``) and one has its persistence (else ``wrong_persistence``);
without, it is ``wrong_primitive`` when a detector fault on another GoTo primitive matches the
same window, else ``missed``. The latency is the earliest hit's ``raised_ns`` minus the truth's.

A detector fault on a GoTo primitive (not ``timeout``) is a false alarm when no truth fault on
the same primitive explains it: raised at or after the truth and no later than its clearing (or
its GoTo's end) plus P1 + P2.

With a profile of the skills that run all the time beside GoTo (``zarco_mission``), the truth is
:func:`~safety_audit.sim._truth.perfect_audit_for`'s, scored and replayed with that profile
(:func:`truth_for`), and the faults on the primitives it covers
(:func:`~safety_audit.sim._truth.judged_primitives`: Localization's gnss, heading and inertial,
Communication's link, Energy's battery and drives) are judged alike. For one truth fault on
primitive *p* with unit *u* (or none), a detector fault on *p* is in its window when raised no
later than the truth's clearing (or the recording's end) plus the primitive's monitor lag
(:func:`monitor_lag_ns`), and not cleared before the truth was raised. The *hits* are those with
the truth's unit (both none for a disagreement); without, the ones with another unit make it
``wrong_unit``, else it is ``missed``; with hits, it is found when one of them has the truth's
source (else ``wrong_source``) and one its persistence (else ``wrong_persistence``). A detector
fault on such a primitive is a false alarm when no truth fault on it explains it: raised at or
after the truth, no later than its clearing plus the lag, with the truth's unit (or where
either has none). Faults of skills (or primitives) the truth does not cover are not judged.

The supervisor outcome is compared when the truth covers every skill of the audit's profile:
the profile has the GoTo skill alone (the truth is then ``SimResult.expected``, the shipped
GoTo-only profile's), or every primitive beyond GoTo is judged
(:attr:`OutcomeComparison.compared`).

Example:
    >>> from pathlib import Path
    >>> from safety_audit.pipeline import audit
    >>> from safety_audit.sim import run_scenario, write_recording
    >>> from safety_audit.sim.compare import compare
    >>> sim = write_recording(run_scenario("gps_jumps"), Path("j.mcap"))  # doctest: +SKIP
    >>> comparison = compare(sim, audit(sim.path, progress=False))  # doctest: +SKIP
    >>> [m.coverage for m in comparison.faults]  # doctest: +SKIP
    ['wrong_source:software', 'wrong_source:software']
    >>> from safety_audit.profile import load_profile
    >>> mission = audit(sim.path, load_profile("zarco_mission"), progress=False)  # doctest: +SKIP
    >>> [m.key for m in compare(sim, mission).skill_faults][:2]  # doctest: +SKIP
    ['MULTIPATH.1:localization.gnss[gnss.gps1]', 'MULTIPATH.1:localization.gnss[gnss.gps2]']
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from safety_audit.detectors import FaultRecord
from safety_audit.model.score import Level
from safety_audit.pipeline import AuditResult
from safety_audit.profile import Profile
from safety_audit.sim import SimResult
from safety_audit.sim._match import (
    earliest_raise_ns,
    explains,
    monitor_lag_ns,
    persistence_matches,
    source_matches,
    window_hits,
)
from safety_audit.sim._match_goto import (
    GOTO_SKILL,
    TIMEOUT_MATCH_NS,
    FaultMatch,
    Status,
    coverage,
    false_alarms,
    match_faults,
    missed_unknown,
    on_true_motion,
)
from safety_audit.sim._match_skills import (
    SkillFaultMatch,
    SkillStatus,
    match_skill_faults,
    missed_skill_unknown,
    skill_coverage,
    skill_false_alarms,
    truth_for,
)
from safety_audit.sim._rule_window import (
    ROTATION_PHASES,
    RULE_SLACK_NS,
    rule_reference_ns,
    rule_window_ns,
    true_rule_fires_ns,
    true_rule_ns,
)
from safety_audit.sim._truth import Outcome
from safety_audit.supervisor.machine import Mode

__all__ = [
    "GOTO_SKILL",
    "ROTATION_PHASES",
    "RULE_SLACK_NS",
    "TIMEOUT_MATCH_NS",
    "FaultMatch",
    "OutcomeComparison",
    "ScenarioComparison",
    "SkillFaultMatch",
    "SkillStatus",
    "Status",
    "compare",
    "compare_outcome",
    "coverage",
    "earliest_raise_ns",
    "explains",
    "false_alarms",
    "match_faults",
    "match_skill_faults",
    "missed_skill_unknown",
    "missed_unknown",
    "monitor_lag_ns",
    "on_true_motion",
    "persistence_matches",
    "rule_reference_ns",
    "rule_window_ns",
    "skill_coverage",
    "skill_false_alarms",
    "source_matches",
    "true_rule_fires_ns",
    "true_rule_ns",
    "truth_for",
    "window_hits",
]

_HOUR_NS = 3_600_000_000_000


def _ms(t_ns: int, t0_ns: int) -> float:
    return round((t_ns - t0_ns) / 1e9, 3)


@dataclass(frozen=True, slots=True)
class OutcomeComparison:
    """The audit's supervisor outcome beside the truth's.

    Attributes:
        compared: Whether the two are comparable: the truth covers every skill of the
            audit's profile (GoTo alone, or every primitive beyond it judged).
        start_ns: The recording's first message, for the abort times. [ns]
        aborted: Whether the audit's supervisor aborted.
        abort_t_ns: When. [ns]
        abort_reason: The guard and its numbers.
        final_mode: The audit's final mode.
        worst_level: The audit's worst level (None: UNKNOWN).
        truth_aborted: Whether the truth's supervisor aborted.
        truth_abort_t_ns: When. [ns]
        truth_abort_guard: The guard that aborted.
        truth_final_mode: The truth's final mode.
        truth_worst_level: The truth's worst level, over every skill as the audit's verdict
            takes it (None: UNKNOWN).
    """

    compared: bool
    start_ns: int
    aborted: bool
    abort_t_ns: int | None
    abort_reason: str | None
    final_mode: Mode
    worst_level: Level | None
    truth_aborted: bool
    truth_abort_t_ns: int | None
    truth_abort_guard: str | None
    truth_final_mode: Mode
    truth_worst_level: Level | None

    @property
    def verdict(self) -> tuple[bool, str, str]:
        """(aborted, final mode, worst level name or ``UNKNOWN``) of the audit."""
        worst = self.worst_level.name if self.worst_level is not None else "UNKNOWN"
        return (self.aborted, self.final_mode.value, worst)

    @property
    def truth_verdict(self) -> tuple[bool, str, str]:
        """(aborted, final mode, worst level name or ``UNKNOWN``) of the truth."""
        level = self.truth_worst_level
        return (
            self.truth_aborted,
            self.truth_final_mode.value,
            level.name if level is not None else "UNKNOWN",
        )

    @property
    def abort_matches(self) -> bool:
        """Both aborted at the same millisecond by the same guard, or neither aborted."""
        if not (self.aborted and self.truth_aborted):
            return self.aborted == self.truth_aborted
        if self.abort_t_ns is None or self.truth_abort_t_ns is None:
            return False
        return (
            _ms(self.abort_t_ns, self.start_ns) == _ms(self.truth_abort_t_ns, self.start_ns)
            and self.abort_reason is not None
            and self.abort_reason.startswith(str(self.truth_abort_guard))
        )

    @property
    def agrees(self) -> bool:
        """Same verdict and the same abort (time and guard)."""
        return self.verdict == self.truth_verdict and self.abort_matches

    @property
    def abort_late_ns(self) -> int | None:
        """How much later than the truth's the audit aborted, with the same verdict and guard.

        None unless both aborted by the same guard with the same verdict: the one difference a
        detector that needs its rule's window can make to an outcome the truth reaches at the
        fault's onset.
        """
        if not (self.aborted and self.truth_aborted) or self.verdict != self.truth_verdict:
            return None
        if self.abort_t_ns is None or self.truth_abort_t_ns is None:
            return None
        if self.abort_reason is None or not self.abort_reason.startswith(
            str(self.truth_abort_guard)
        ):
            return None
        return self.abort_t_ns - self.truth_abort_t_ns


def _covers(truth: Outcome, profile: Profile) -> bool:
    """Whether the truth judges every skill of the profile."""
    if set(profile.skills) == {GOTO_SKILL}:
        return True
    judged = set(truth.judged)
    return bool(judged) and all(
        (name, prim.name) in judged
        for name, spec in profile.skills.items()
        if name != GOTO_SKILL
        for prim in spec.primitives
    )


def compare_outcome(sim: SimResult, result: AuditResult) -> OutcomeComparison:
    """The audit's verdict against the truth's supervisor replay (``sim.expected``'s)."""
    verdict = result.verdict
    task = sim.expected.replay.tasks[0]
    first = next((tr for tr in task.transitions if tr.dst is Mode.ABORT), None)
    return OutcomeComparison(
        compared=_covers(sim.expected, result.profile),
        start_ns=sim.start_ns,
        aborted=verdict.aborted,
        abort_t_ns=verdict.abort_t_ns,
        abort_reason=verdict.abort_reason,
        final_mode=verdict.final_mode,
        worst_level=verdict.worst_level,
        truth_aborted=first is not None,
        truth_abort_t_ns=first.t_ns if first is not None else None,
        truth_abort_guard=first.guard.value if first is not None else None,
        truth_final_mode=task.final_mode,
        truth_worst_level=sim.expected.worst_level(),
    )


@dataclass(frozen=True, slots=True)
class ScenarioComparison:
    """One simulated scenario, audited, against its ground truth.

    Attributes:
        scenario: Scenario name.
        seed: Noise seed.
        profile: Name of the audit's profile.
        start_ns: The recording's first message. [ns]
        end_ns: Its last message. [ns]
        injected: Ids of the injected fault occurrences.
        faults: Every truth fault, matched.
        false_alarms: Detector faults on GoTo primitives no truth fault explains.
        missed_unknown: Truth UNKNOWN intervals (primitive, goto, start, end [ns]) the audit
            did not report.
        worst_levels: (skill, worst level; None for UNKNOWN) per skill of the profile.
        other_skills: Detector faults of skills (or primitives) the truth does not cover (not
            judged).
        outcome: The supervisor outcome against the truth's.
        skill_faults: Every truth fault on the skills that run all the time, matched.
        skill_false_alarms: Detector faults on the primitives the truth judges beyond GoTo that
            no truth fault explains.
        missed_skill_unknown: The truth's UNKNOWN intervals beyond GoTo (skill, primitive,
            start, end [ns]) the audit did not report.
        judged: (skill, primitive) beyond GoTo the truth judges.
        true_motion_alarms: ``raised_ns`` of the false alarms the paper's rule also raises on
            the true motion (:func:`on_true_motion`).
    """

    scenario: str
    seed: int
    profile: str
    start_ns: int
    end_ns: int
    injected: tuple[str, ...]
    faults: tuple[FaultMatch, ...]
    false_alarms: tuple[FaultRecord, ...]
    missed_unknown: tuple[tuple[str, int, int, int], ...]
    worst_levels: tuple[tuple[str, Level | None], ...]
    other_skills: tuple[FaultRecord, ...]
    outcome: OutcomeComparison
    skill_faults: tuple[SkillFaultMatch, ...] = ()
    skill_false_alarms: tuple[FaultRecord, ...] = ()
    missed_skill_unknown: tuple[tuple[str, str, int, int], ...] = ()
    judged: tuple[tuple[str, str], ...] = ()
    true_motion_alarms: frozenset[int] = frozenset()

    @property
    def hours(self) -> float:
        """Length of the recording, in hours."""
        return (self.end_ns - self.start_ns) / _HOUR_NS

    def count(self, *statuses: Status) -> int:
        """Truth faults with one of these statuses."""
        return sum(m.status in statuses for m in self.faults)

    @property
    def detected(self) -> tuple[FaultMatch, ...]:
        """Truth faults with hits on their own primitive."""
        return tuple(m for m in self.faults if m.hits)

    @property
    def max_latency_ns(self) -> int | None:
        """The largest detection latency over the detected truth faults, in ns."""
        latencies = [m.latency_ns for m in self.faults if m.latency_ns is not None]
        return max(latencies) if latencies else None

    @property
    def max_delay_ns(self) -> int | None:
        """The largest delay past the rule's own reference (:attr:`FaultMatch.delay_ns`)."""
        delays = [m.delay_ns for m in self.faults if m.delay_ns is not None]
        return max(delays) if delays else None

    @property
    def environmental(self) -> tuple[FaultRecord, ...]:
        """False alarms the paper's rule also raises on the true motion (:func:`on_true_motion`)."""
        return tuple(d for d in self.false_alarms if d.raised_ns in self.true_motion_alarms)

    @property
    def false_alarms_per_hour(self) -> float:
        """False alarms per hour of recording."""
        return len(self.false_alarms) / self.hours if self.hours > 0 else 0.0

    def skill_count(self, *statuses: SkillStatus) -> int:
        """Truth faults on the skills that run all the time with one of these statuses."""
        return sum(m.status in statuses for m in self.skill_faults)

    @property
    def skill_max_latency_ns(self) -> int | None:
        """The largest detection latency over those truth faults with hits, in ns."""
        latencies = [m.latency_ns for m in self.skill_faults if m.latency_ns is not None]
        return max(latencies) if latencies else None

    @property
    def skill_max_delay_ns(self) -> int | None:
        """The largest delay past the monitor lag over those truth faults with hits, in ns."""
        delays = [m.delay_ns for m in self.skill_faults if m.delay_ns is not None]
        return max(delays) if delays else None

    @property
    def skill_false_alarms_per_hour(self) -> float:
        """False alarms on the judged primitives beyond GoTo per hour of recording."""
        return len(self.skill_false_alarms) / self.hours if self.hours > 0 else 0.0

    @property
    def agrees(self) -> bool:
        """Every truth fault found, no false alarm, no missed UNKNOWN, and the same outcome."""
        return (
            self.count("found") == len(self.faults)
            and not self.false_alarms
            and not self.missed_unknown
            and self.skill_count("found") == len(self.skill_faults)
            and not self.skill_false_alarms
            and not self.missed_skill_unknown
            and (self.outcome.agrees or not self.outcome.compared)
        )


def compare(
    sim: SimResult, result: AuditResult, truth: Outcome | None = None
) -> ScenarioComparison:
    """Compare an audit of a simulated recording with the recording's ground truth.

    Args:
        sim: What :func:`~safety_audit.sim.write_recording` returned.
        result: :func:`safety_audit.pipeline.audit` of ``sim.path``.
        truth: The truth to judge against; :func:`truth_for` the audit's profile when None.

    Returns:
        The comparison.
    """
    sim = dataclasses.replace(
        sim, expected=truth if truth is not None else truth_for(sim, result.profile)
    )
    judged = set(sim.expected.judged)
    detection = result.detection
    profile = result.profile
    alarms = false_alarms(sim, detection.faults)
    return ScenarioComparison(
        scenario=sim.scenario.name,
        seed=sim.seed,
        profile=result.profile.name,
        start_ns=sim.start_ns,
        end_ns=sim.end_ns,
        injected=tuple(f.id for f in sim.faults),
        faults=match_faults(sim, detection.faults),
        false_alarms=alarms,
        missed_unknown=missed_unknown(sim, detection.unknown),
        worst_levels=tuple(
            (name, result.scores.worst_level(name)) for name in result.profile.skill_order()
        ),
        other_skills=tuple(
            d
            for d in detection.faults
            if d.skill != GOTO_SKILL and (d.skill, d.primitive) not in judged
        ),
        outcome=compare_outcome(sim, result),
        skill_faults=match_skill_faults(sim, detection.faults, profile),
        skill_false_alarms=skill_false_alarms(sim, detection.faults, profile),
        missed_skill_unknown=missed_skill_unknown(sim, detection.unknown),
        judged=sim.expected.judged,
        true_motion_alarms=frozenset(d.raised_ns for d in alarms if on_true_motion(sim, d)),
    )
