"""What the detectors found in a simulated recording, compared with its ground truth.

The simulator's ground truth (:attr:`SimResult.expected <safety_audit.sim.SimResult>`) is the
perfect auditor's fault records on the GoTo primitives and the supervisor's replay of them with
the shipped Zarco profile. This module matches an audit's fault records against it, fault by
fault, and the audit's supervisor outcome against the truth's. ``tests/sim/test_truth.py``,
``tests/sim/test_mission_truth.py`` and ``benchmarks/detection.py`` all judge through these
functions, so they cannot disagree.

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
    >>> from safety_audit.audit import audit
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
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from safety_audit.audit import AuditResult
from safety_audit.detectors import FaultRecord, Unknown
from safety_audit.detectors.generic import WATCHDOG_FACTOR
from safety_audit.model.score import Level
from safety_audit.profile import Profile
from safety_audit.sim import GotoTruth, SimResult
from safety_audit.sim._truth import Outcome, SkillFault, TruthFault, perfect_audit_for
from safety_audit.supervisor.machine import Mode

__all__ = [
    "GOTO_SKILL",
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
    "persistence_matches",
    "skill_coverage",
    "skill_false_alarms",
    "source_matches",
    "truth_for",
    "window_hits",
]

GOTO_SKILL = "goto"
"""The skill the ground truth covers."""

TIMEOUT_MATCH_NS = 20_000_000
"""How close a detector /timeout fault must be raised to the truth's. [ns]"""

_HOUR_NS = 3_600_000_000_000

Status = Literal["found", "missed", "wrong_primitive", "wrong_persistence", "wrong_source"]
"""How one truth fault fared."""

SkillStatus = Literal["found", "missed", "wrong_unit", "wrong_persistence", "wrong_source"]
"""How one truth fault on a skill that runs all the time fared."""


RULE_SLACK_NS = 1_000_000_000
"""How much later than the rule's own window a detection may come. [ns]"""

ROTATION_PHASES = {"line": ("line",), "rotation": ("rot1", "rot2")}
"""The GoTo phases each phase-bound primitive's rule runs in."""


def _wrap(angle: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return np.asarray((angle + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def rule_window_ns(goto: GotoTruth, primitive: str) -> int:
    """The window of the paper's rule of a GoTo primitive: P1 for Line and Rotation, else P2."""
    key = "p1_s" if primitive in ROTATION_PHASES else "p2_s"
    return round(goto.params[key] * 1e9)


def true_rule_fires_ns(
    sim: SimResult, goto: GotoTruth, primitive: str, lo_ns: int, hi_ns: int
) -> int | None:
    """When the paper's rule of a GoTo primitive first fires on the true motion, or None.

    The rule is judged as a perfect auditor would, on the simulator's true state: Line when the
    distance to the goal has not decreased by 0.05 m over P1 (and is beyond the tolerance),
    Rotation when the heading error has not decreased by 1 deg over P1 (beyond the tolerance),
    both only in their own phases and from P1 into them; AccelerationControl when the
    horizontal acceleration (a 20-step moving mean) stays above ``a_max`` for longer than P2.
    Only firings whose window ends in ``[lo_ns, hi_ns + window]`` count.
    """
    track, t = sim.track, sim.track.t_ns
    window_ns = rule_window_ns(goto, primitive)
    if primitive in ROTATION_PHASES:
        gx, gy = goto.goal_xy_m
        if primitive == "line":
            distance = np.hypot(gx - track.x_m, gy - track.y_m)
        bearing = np.arctan2(gy - track.y_m, gx - track.x_m)
        first: int | None = None
        for phase in goto.phases:
            if phase.phase not in ROTATION_PHASES[primitive]:
                continue
            now = np.flatnonzero(
                (t >= max(phase.start_ns + window_ns, lo_ns))
                & (t <= min(phase.end_ns, hi_ns + window_ns))
            )
            back = np.searchsorted(t, t[now] - window_ns)
            if primitive == "line":
                stuck = (distance[now] > distance[back] - 0.05) & (
                    distance[now] > goto.params["tolerance_m"]
                )
            else:
                target = bearing if phase.phase == "rot1" else math.radians(goto.goal_theta_deg)
                error = np.abs(_wrap(target - track.yaw_rad))
                stuck = (error[now] > error[back] - math.radians(1.0)) & (
                    error[now] > math.radians(goto.params["tolerance_deg"])
                )
            hit = np.flatnonzero(stuck)
            if len(hit):
                at = int(t[now[hit[0]]])
                first = at if first is None else min(first, at)
        return first
    a_h = np.hypot(track.du_mps2, track.centripetal_mps2)
    smooth = np.convolve(a_h, np.ones(20) / 20)[: len(t)]
    above = (t >= goto.start_ns) & (t <= goto.end_ns) & (smooth > goto.params["a_max_mps2"])
    edges = np.flatnonzero(np.diff(np.concatenate([[0], above.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if t[b - 1] - t[a] > window_ns and t[a] <= hi_ns + window_ns and t[b - 1] >= lo_ns:
            return max(int(t[a]) + window_ns, lo_ns)
    return None


def true_rule_ns(sim: SimResult, truth: TruthFault) -> int | None:
    """When the truth's primitive's rule first fires on the true motion over the truth's span.

    None for a /timeout, and where the paper's rule never fires on the true motion: a sensor
    fault (only the sensed state is wrong), or a motion fault too weak at this seed to stop the
    progress the rule measures.
    """
    if truth.cause == "timeout":
        return None
    goto = next(g for g in sim.gotos if g.index == truth.goto)
    hi = truth.cleared_ns if truth.cleared_ns is not None else goto.end_ns
    return true_rule_fires_ns(sim, goto, truth.primitive, truth.raised_ns, hi)


def rule_reference_ns(sim: SimResult, truth: TruthFault) -> int:
    """The earliest a detector on the truth's primitive can be expected to raise it.

    A /timeout at its own time. Otherwise when the primitive's rule first fires on the true
    motion (:func:`true_rule_fires_ns`), for a fault of the motion itself (a thruster, the
    software, the link's failsafe, the battery); when the true motion does not show it (a
    sensor fault: only the sensed state is wrong), one window after the primitive can first see
    it: the truth's raise, or the start of the primitive's next phase. A detection is late when
    it comes more than :data:`RULE_SLACK_NS` after this.
    """
    goto = next(g for g in sim.gotos if g.index == truth.goto)
    if truth.cause == "timeout":
        return truth.raised_ns
    hi = truth.cleared_ns if truth.cleared_ns is not None else goto.end_ns
    fires = true_rule_ns(sim, truth)
    if fires is not None:
        return fires
    onset = truth.raised_ns
    phases = ROTATION_PHASES.get(truth.primitive)
    if phases is not None:
        starts = [
            p.start_ns
            for p in goto.phases
            if p.phase in phases and p.end_ns > truth.raised_ns and p.start_ns <= hi
        ]
        onset = max(onset, min(starts, default=onset))
    return onset + rule_window_ns(goto, truth.primitive)


def _lag_ns(goto: GotoTruth) -> int:
    return round((goto.params["p1_s"] + goto.params["p2_s"]) * 1e9)


def _hi_ns(truth: TruthFault, goto: GotoTruth) -> int:
    """The latest a detection explained by ``truth`` can be raised (before the GoTo cap)."""
    return (truth.cleared_ns if truth.cleared_ns is not None else goto.end_ns) + _lag_ns(goto)


# --- the one matcher: every judge of detections against a truth (this module's GoTo and
# all-the-time skills, and safety_audit.tuning's labels of any skill) goes through these.


def window_hits(
    faults: Sequence[FaultRecord],
    *,
    skill: str,
    primitive: str | None,
    lo_ns: int | None,
    hi_ns: int,
    onset_ns: int,
) -> list[FaultRecord]:
    """The detector faults that match one truth window, in their order.

    Args:
        faults: Detector fault records.
        skill: The truth's skill.
        primitive: The truth's primitive; None for any primitive of the skill.
        lo_ns: The earliest raise that counts; None for no lower bound. [ns]
        hi_ns: The latest raise that counts. [ns]
        onset_ns: When the truth began: a fault cleared before it does not match. [ns]
    """
    return [
        d
        for d in faults
        if d.skill == skill
        and (primitive is None or d.primitive == primitive)
        and (lo_ns is None or lo_ns <= d.raised_ns)
        and d.raised_ns <= hi_ns
        and (d.cleared_ns is None or d.cleared_ns >= onset_ns)
    ]


def explains(
    d: FaultRecord, *, skill: str, primitive: str | None, onset_ns: int, hi_ns: int
) -> bool:
    """Whether a truth on ``skill.primitive`` from ``onset_ns`` explains detector fault ``d``.

    It does when ``d`` is on the truth's primitive (any, for None) and was raised at or after
    the truth's onset and no later than ``hi_ns`` (its clearing plus the detection lag). [ns]
    """
    return (
        d.skill == skill
        and (primitive is None or d.primitive == primitive)
        and onset_ns <= d.raised_ns <= hi_ns
    )


def source_matches(hits: Sequence[FaultRecord], source: str) -> bool:
    """Whether some hit has the truth's ``source`` (a :class:`Source` value)."""
    return any(d.source.value == source for d in hits)


def persistence_matches(hits: Sequence[FaultRecord], persistence: str) -> bool:
    """Whether some hit has the truth's ``persistence`` (``intermittent`` or ``permanent``)."""
    return any(d.persistence.name.lower() == persistence for d in hits)


def earliest_raise_ns(hits: Sequence[FaultRecord]) -> int | None:
    """Return the earliest hit's ``raised_ns`` in ns; None without hits."""
    return min((d.raised_ns for d in hits), default=None)


def _goto_window(
    faults: Sequence[FaultRecord], truth: TruthFault, goto: GotoTruth, primitive: str | None
) -> list[FaultRecord]:
    """Non-timeout faults on ``primitive`` (any, for None) in ``truth``'s window in ``goto``."""
    return window_hits(
        [d for d in faults if d.rule != "timeout"],
        skill=GOTO_SKILL,
        primitive=primitive,
        lo_ns=goto.start_ns,
        hi_ns=min(_hi_ns(truth, goto), goto.end_ns),
        onset_ns=truth.raised_ns,
    )


def _hits(truth: TruthFault, goto: GotoTruth, faults: Sequence[FaultRecord]) -> list[FaultRecord]:
    if truth.cause == "timeout":
        return [
            d
            for d in faults
            if d.primitive == truth.primitive
            and d.rule == "timeout"
            and abs(d.raised_ns - truth.raised_ns) < TIMEOUT_MATCH_NS
        ]
    return _goto_window(faults, truth, goto, truth.primitive)


class _Truth(Protocol):
    @property
    def raised_ns(self) -> int: ...
    @property
    def source(self) -> str: ...
    @property
    def persistence(self) -> str: ...


class _HitChecks:
    """What a truth fault's hits say of it, for both kinds of match below."""

    __slots__ = ()
    truth: _Truth
    hits: tuple[FaultRecord, ...]

    @property
    def source_ok(self) -> bool:
        """Whether some hit has the truth's source."""
        return source_matches(self.hits, self.truth.source)

    @property
    def persistence_ok(self) -> bool:
        """Whether some hit has the truth's persistence."""
        return persistence_matches(self.hits, self.truth.persistence)

    @property
    def latency_ns(self) -> int | None:
        """The earliest hit's ``raised_ns`` minus the truth's, in ns; None without hits."""
        first = earliest_raise_ns(self.hits)
        return None if first is None else first - self.truth.raised_ns


@dataclass(frozen=True, slots=True)
class FaultMatch(_HitChecks):
    """One truth fault and the detector faults that match it.

    Attributes:
        truth: The perfect auditor's fault record.
        hits: Detector faults on its primitive in its window (see the module's doc).
        elsewhere: Without hits, detector faults on other GoTo primitives in the same window.
        reference_ns: When a detector can first be expected to raise it
            (:func:`rule_reference_ns`); None when not computed. [ns]
        true_rule_ns: When the primitive's rule fires on the true motion (:func:`true_rule_ns`);
            None when it does not (or for a /timeout). [ns]
    """

    truth: TruthFault
    hits: tuple[FaultRecord, ...]
    elsewhere: tuple[FaultRecord, ...] = ()
    reference_ns: int | None = None
    true_rule_ns: int | None = None

    @property
    def key(self) -> str:
        """``cause:primitive``, as ``KNOWN_GAPS`` of the tests names it."""
        return f"{self.truth.cause}:{self.truth.primitive}"

    @property
    def coverage(self) -> str:
        """``found``, ``missed`` or ``wrong_source:<the hits' sources>`` (persistence aside)."""
        if not self.hits:
            return "missed"
        if self.source_ok:
            return "found"
        return "wrong_source:" + ",".join(sorted({d.source.value for d in self.hits}))

    @property
    def status(self) -> Status:
        """Found, or the first criterion it fails: primitive, source, persistence."""
        if not self.hits:
            return "wrong_primitive" if self.elsewhere else "missed"
        if not self.source_ok:
            return "wrong_source"
        if not self.persistence_ok:
            return "wrong_persistence"
        return "found"

    @property
    def delay_ns(self) -> int | None:
        """The earliest hit's ``raised_ns`` past :attr:`reference_ns`; None without either."""
        first = earliest_raise_ns(self.hits)
        if first is None or self.reference_ns is None:
            return None
        return first - self.reference_ns


def _goto_faults(faults: Sequence[FaultRecord]) -> list[FaultRecord]:
    return [d for d in faults if d.skill == GOTO_SKILL]


def match_faults(sim: SimResult, faults: Sequence[FaultRecord]) -> tuple[FaultMatch, ...]:
    """Match every truth fault of ``sim`` with the detector faults, in the truth's order."""
    gotos = {g.index: g for g in sim.gotos}
    ours = _goto_faults(faults)
    out = []
    for truth in sim.expected.faults:
        goto = gotos[truth.goto]
        hits = _hits(truth, goto, ours)
        elsewhere: list[FaultRecord] = []
        if not hits and truth.cause != "timeout":
            elsewhere = [
                d for d in _goto_window(ours, truth, goto, None) if d.primitive != truth.primitive
            ]
        out.append(FaultMatch(truth, tuple(hits), tuple(elsewhere), rule_reference_ns(sim, truth)))
    return tuple(out)


def coverage(sim: SimResult, faults: Sequence[FaultRecord]) -> dict[str, str]:
    """``cause:primitive`` -> :attr:`FaultMatch.coverage`.

    A key that several truth faults share (a fault clipped to two GoTos, the /timeout of each
    GoTo) holds the last one's: :func:`match_faults` has them all.
    """
    return {m.key: m.coverage for m in match_faults(sim, faults)}


def false_alarms(sim: SimResult, faults: Sequence[FaultRecord]) -> tuple[FaultRecord, ...]:
    """Detector faults on GoTo primitives (not /timeout) that no truth fault explains."""
    gotos = {g.index: g for g in sim.gotos}
    alarms = []
    for d in _goto_faults(faults):
        if d.rule == "timeout":
            continue
        explained = any(
            explains(
                d,
                skill=GOTO_SKILL,
                primitive=truth.primitive,
                onset_ns=truth.raised_ns,
                hi_ns=_hi_ns(truth, gotos[truth.goto]),
            )
            for truth in sim.expected.faults
        )
        if not explained:
            alarms.append(d)
    return tuple(alarms)


def on_true_motion(sim: SimResult, d: FaultRecord) -> bool:
    """Whether the paper's rule also raises a GoTo detection on the true motion.

    Its rule fires on the simulator's true state in a window that ends while the detection is
    active (from one window before its raise): the motion really was impaired, by the
    environment (a gust holding a Rotation back) if no injected fault explains it.
    """
    goto = next((g for g in sim.gotos if g.start_ns <= d.raised_ns <= g.end_ns), None)
    if goto is None or d.rule == "timeout":
        return False
    window = rule_window_ns(goto, d.primitive)
    hi = d.cleared_ns if d.cleared_ns is not None else goto.end_ns
    return true_rule_fires_ns(sim, goto, d.primitive, d.raised_ns - window, hi) is not None


def _overlapped(unknown: Sequence[Unknown], skill: str, primitive: str, lo: int, hi: int) -> bool:
    """Whether a detector UNKNOWN of ``skill.primitive`` overlaps [lo, hi)."""
    return any(
        u.skill == skill and u.primitive == primitive and u.start_ns < hi and u.end_ns > lo
        for u in unknown
    )


def missed_unknown(
    sim: SimResult, unknown: Sequence[Unknown]
) -> tuple[tuple[str, int, int, int], ...]:
    """The truth's UNKNOWN intervals (primitive, goto, start, end) no detector UNKNOWN overlaps."""
    return tuple(
        (primitive, goto, lo, hi)
        for primitive, goto, lo, hi in sim.expected.unknown
        if not _overlapped(unknown, GOTO_SKILL, primitive, lo, hi)
    )


# --- the skills that run all the time ---------------------------------------------------------


def truth_for(sim: SimResult, profile: Profile) -> Outcome:
    """The truth an audit with ``profile`` is judged against.

    ``sim.expected`` (the shipped GoTo-only profile's) when the profile has the GoTo skill
    alone; else :func:`~safety_audit.sim._truth.perfect_audit_for` with that profile.
    """
    if set(profile.skills) == {GOTO_SKILL}:
        return sim.expected
    return perfect_audit_for(sim, profile)


def monitor_lag_ns(profile: Profile, skill: str, primitive: str) -> int:
    """How long after a fault clears a primitive's monitors may still raise it, in ns.

    The largest over its monitors of: for a watchdog, ``factor`` + 1 periods of its signal (the
    last message came up to a period before the silence began); for the other rules,
    ``confirm_s`` plus ``max_age_s`` plus the slowest input's period (the first bad sample,
    the other input's hold, the confirmation).
    """
    prim = profile.skills[skill].primitive(primitive)
    lag_s = 0.0
    for mon in prim.monitors:
        periods = [profile.signals[sig].period_s or 0.0 for sig, _ in mon.refs.values()]
        period = max(periods, default=0.0)
        if mon.rule == "watchdog":
            lag_s = max(lag_s, (mon.params.get("factor", WATCHDOG_FACTOR) + 1.0) * period)
        else:
            lag_s = max(lag_s, mon.confirm_s + mon.params.get("max_age_s", 0.0) + period)
    return round(lag_s * 1e9)


def _skill_hi_ns(truth: SkillFault, end_ns: int, lag_ns: int) -> int:
    return (truth.cleared_ns if truth.cleared_ns is not None else end_ns) + lag_ns


@dataclass(frozen=True, slots=True)
class SkillFaultMatch(_HitChecks):
    """One truth fault on a skill that runs all the time and the detector faults that match it.

    Attributes:
        truth: The perfect auditor's fault record.
        hits: Detector faults on its primitive in its window with its unit (see the module's
            doc).
        other_units: Without hits, detector faults on its primitive in its window with another
            unit (or with a unit where the truth has none, or none where it has one).
        lag_ns: The primitive's monitor lag the window allows after the truth clears. [ns]
    """

    truth: SkillFault
    hits: tuple[FaultRecord, ...]
    other_units: tuple[FaultRecord, ...] = ()
    lag_ns: int = 0

    @property
    def key(self) -> str:
        """``cause:skill.primitive[unit]``, as ``KNOWN_GAPS_MISSION`` of the tests names it."""
        t = self.truth
        unit = f"[{t.unit}]" if t.unit is not None else ""
        return f"{t.cause}:{t.skill}.{t.primitive}{unit}"

    @property
    def status(self) -> SkillStatus:
        """Found, or the first criterion it fails: unit, source, persistence."""
        if not self.hits:
            return "wrong_unit" if self.other_units else "missed"
        if not self.source_ok:
            return "wrong_source"
        if not self.persistence_ok:
            return "wrong_persistence"
        return "found"

    @property
    def coverage(self) -> str:
        """The status, with what the detectors said instead after a colon.

        ``found``, ``missed``, ``wrong_unit:<the units found, none for no unit>``,
        ``wrong_source:<the hits' sources>`` or ``wrong_persistence:<the hits' persistences>``.
        """
        status = self.status
        if status == "wrong_unit":
            units = sorted({d.unit or "none" for d in self.other_units})
            return "wrong_unit:" + ",".join(units)
        if status == "wrong_source":
            return "wrong_source:" + ",".join(sorted({d.source.value for d in self.hits}))
        if status == "wrong_persistence":
            found = sorted({d.persistence.name.lower() for d in self.hits})
            return "wrong_persistence:" + ",".join(found)
        return status

    @property
    def delay_ns(self) -> int | None:
        """The latency past the primitive's monitor lag (its rules' window); None without hits."""
        latency = self.latency_ns
        return None if latency is None else latency - self.lag_ns


def match_skill_faults(
    sim: SimResult, faults: Sequence[FaultRecord], profile: Profile
) -> tuple[SkillFaultMatch, ...]:
    """Match every truth fault of ``sim.expected.skill_faults`` with the detector faults."""
    out = []
    for truth in sim.expected.skill_faults:
        lag = monitor_lag_ns(profile, truth.skill, truth.primitive)
        hi = _skill_hi_ns(truth, sim.end_ns, lag)
        window = window_hits(
            faults,
            skill=truth.skill,
            primitive=truth.primitive,
            lo_ns=None,
            hi_ns=hi,
            onset_ns=truth.raised_ns,
        )
        hits = tuple(d for d in window if d.unit == truth.unit)
        others = () if hits else tuple(d for d in window if d.unit != truth.unit)
        out.append(SkillFaultMatch(truth, hits, others, lag))
    return tuple(out)


def skill_coverage(
    sim: SimResult, faults: Sequence[FaultRecord], profile: Profile
) -> dict[str, str]:
    """``cause:skill.primitive[unit]`` -> :attr:`SkillFaultMatch.coverage`."""
    return {m.key: m.coverage for m in match_skill_faults(sim, faults, profile)}


def skill_false_alarms(
    sim: SimResult, faults: Sequence[FaultRecord], profile: Profile
) -> tuple[FaultRecord, ...]:
    """Detector faults on the primitives the truth judges beyond GoTo that none explains."""
    judged = set(sim.expected.judged)
    alarms = []
    for d in faults:
        if (d.skill, d.primitive) not in judged:
            continue
        lag = monitor_lag_ns(profile, d.skill, d.primitive)
        explained = any(
            (d.unit is None or truth.unit is None or d.unit == truth.unit)
            and explains(
                d,
                skill=truth.skill,
                primitive=truth.primitive,
                onset_ns=truth.raised_ns,
                hi_ns=_skill_hi_ns(truth, sim.end_ns, lag),
            )
            for truth in sim.expected.skill_faults
        )
        if not explained:
            alarms.append(d)
    return tuple(alarms)


def missed_skill_unknown(
    sim: SimResult, unknown: Sequence[Unknown]
) -> tuple[tuple[str, str, int, int], ...]:
    """The truth's UNKNOWN (skill, primitive, start, end) beyond GoTo no detector one overlaps."""
    return tuple(
        (skill, primitive, lo, hi)
        for skill, primitive, lo, hi in sim.expected.skill_unknown
        if not _overlapped(unknown, skill, primitive, lo, hi)
    )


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
        result: :func:`safety_audit.audit.audit` of ``sim.path``.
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
