"""Ground truth: what a perfect auditor would report about a simulated mission.

A perfect auditor sees every injected fault exactly while it lasts, on the primitives the
scenario says it impairs, with the declared persistence and source. It applies the model's own
rules on top: the /timeout of a GoTo makes its primitives permanent (``timeout_scope`` of the
profile) and a primitive whose input is silent is UNKNOWN. Its fault records are then scored and
replayed with the shipped profile, by the package's own model and supervisor, which gives the
expected supervisor outcome. The same records, replayed with the onboard supervisor's own
thresholds, give the modes the robot records on ``/zarco/supervisor/mode``.

:func:`perfect_audit_for` is the same auditor for a profile with the skills that run all the
time beside GoTo (``zarco_mission``: Localization, Communication, Energy). On those it records
what each injected fault does to the sensor, link, pack or drive a primitive's monitors watch,
while it lasts (the table in :func:`_effects`), with the persistence the profile's monitors give
an episode of that length, and χ from the resources as the detectors compute it. The GoTo
records are :func:`perfect_audit`'s; the union is scored and replayed with that profile.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from safety_audit.detectors import Detection, FaultRecord, SkillRun, Unknown
from safety_audit.detectors.generic import resource_chi
from safety_audit.domains import FaultSource, Persistence
from safety_audit.errors import SafetyAuditWarning
from safety_audit.model.score import Level
from safety_audit.model.timeline import ScoreTimeline, score
from safety_audit.profile import MonitorSpec, Profile, load_profile
from safety_audit.sim._engine import FaultOccurrence, GotoRun
from safety_audit.sim._scenarios import FaultSpec, OnboardSpec
from safety_audit.supervisor.machine import Mode
from safety_audit.supervisor.replay import Replay, replay

if TYPE_CHECKING:
    from safety_audit.sim import SimResult

__all__ = [
    "JUDGED_PRIMITIVES",
    "Outcome",
    "SkillFault",
    "TruthFault",
    "judged_primitives",
    "onboard_profile",
    "perfect_audit",
    "perfect_audit_for",
]

JUDGED_PRIMITIVES: tuple[tuple[str, str], ...] = (
    ("localization", "gnss"),
    ("localization", "heading"),
    ("localization", "inertial"),
    ("communication", "link"),
    ("energy", "battery"),
    ("energy", "drives"),
)
"""(skill, primitive) beyond GoTo on which :func:`perfect_audit_for` knows what the simulator's
faults do: the ``zarco_mission`` profile's skills that run all the time."""


@dataclass(frozen=True, slots=True)
class TruthFault:
    """One fault as a perfect auditor records it.

    Attributes:
        primitive: GoTo primitive.
        goto: 0-based GoTo index.
        raised_ns: When it became active. [ns]
        cleared_ns: When it cleared, or None while still active at the end. [ns]
        persistence: ``intermittent`` or ``permanent``.
        source: ``hardware``, ``software`` or ``unknown``.
        cause: Id of the injected fault, or ``timeout``.
    """

    primitive: str
    goto: int
    raised_ns: int
    cleared_ns: int | None
    persistence: str
    source: str
    cause: str


@dataclass(frozen=True, slots=True)
class SkillFault:
    """One fault on a primitive of a skill that runs all the time, as a perfect auditor records it.

    Attributes:
        skill: ``localization``, ``communication`` or ``energy``.
        primitive: Its primitive (``gnss``, ``heading``, ``inertial``, ``link``, ``battery``,
            ``drives``).
        unit: ``resource.unit`` the fault takes out (``gnss.gps1``, ``drives.right``...); None
            where the monitors cannot tell which unit is wrong (the compass and the IMU's yaw
            disagree) or the primitive has no resource.
        raised_ns: When it became active. [ns]
        cleared_ns: When it cleared, or None while still active at the end. [ns]
        persistence: ``intermittent``, or ``permanent`` once it lasted the monitor's
            ``permanent_after_s``.
        source: ``hardware``: a sensor, the link, the pack or a drive failed.
        cause: Id of the injected fault occurrence (``undervoltage`` for drive cut-outs of a
            pack no injected fault made sag).
        permanent_ns: When it turned permanent (it scores as intermittent before); None when
            it stays intermittent. [ns]
    """

    skill: str
    primitive: str
    unit: str | None
    raised_ns: int
    cleared_ns: int | None
    persistence: str
    source: str
    cause: str
    permanent_ns: int | None = None


@dataclass(frozen=True, slots=True)
class Outcome:
    """The perfect auditor's findings and the supervisor's replay of them.

    Attributes:
        faults: Fault records on the GoTo primitives, in raise order.
        unknown: (primitive, goto, start, end [ns]) where a GoTo input is silent.
        timeline: The model's score timeline.
        replay: The supervisor's replay.
        skill_faults: Fault records on the skills that run all the time, in raise order (empty
            for :func:`perfect_audit`, whose profile is GoTo alone).
        skill_unknown: (skill, primitive, start, end [ns]) where one of those primitives is
            UNKNOWN: its monitors' input is silent and no fault of it covers the silence.
        judged: (skill, primitive) beyond GoTo that this truth covers: what it does not list
            there is a false alarm.
    """

    faults: tuple[TruthFault, ...]
    unknown: tuple[tuple[str, int, int, int], ...]
    timeline: ScoreTimeline
    replay: Replay
    skill_faults: tuple[SkillFault, ...] = ()
    skill_unknown: tuple[tuple[str, str, int, int], ...] = ()
    judged: tuple[tuple[str, str], ...] = ()

    @property
    def goto_max_risk(self) -> float:
        """The largest GoTo score R over the recording."""
        column = np.asarray(self.timeline.skills["goto"], dtype=np.float64)
        known = column[~np.isnan(column)]
        return float(known.max()) if len(known) else 0.0

    def worst_level(self) -> Level | None:
        """The worst level over every skill, as the audit's verdict takes it.

        None (UNKNOWN) when no skill was worse than High and some skill was never fully
        assessed: missing data is not safety.
        """
        worst: Level | None = None
        unknown = False
        for name in self.timeline.skills.columns:
            level = self.timeline.worst_level(str(name))
            if level is None:
                unknown = True
            elif worst is None or level > worst:
                worst = level
        if unknown and (worst is None or worst is Level.HIGH):
            return None
        return worst

    def modes(self) -> list[tuple[int, Mode]]:
        """(time [ns], mode) after every instant at which the mode changed."""
        out: list[tuple[int, Mode]] = []
        for tr in self.replay.tasks[0].transitions:
            if out and out[-1][0] == tr.t_ns:
                out[-1] = (tr.t_ns, tr.dst)
            else:
                out.append((tr.t_ns, tr.dst))
        return out


@dataclass(frozen=True, slots=True)
class _Run:
    """A GoTo as the perfect auditor sees it: its span in log time."""

    index: int
    start_ns: int
    end_ns: int
    params: Mapping[str, float]
    result: str


@dataclass(frozen=True, slots=True)
class _Span:
    """An injected fault occurrence in log time (end None: it lasts to the end)."""

    id: str
    fault: FaultSpec
    start_ns: int
    end_ns: int | None


def _t_ns(step: int, start_ns: int, step_ns: int) -> int:
    return start_ns + step * step_ns


def _goto_truth(
    runs: Sequence[_Run],
    spans: Sequence[_Span],
    task: str,
    end_ns: int,
    profile: Profile,
    apply_timeout: bool,
) -> tuple[list[TruthFault], list[tuple[str, int, int, int]], list[SkillRun]]:
    """The perfect auditor's GoTo fault records, UNKNOWN intervals and GoTo runs."""
    faults: list[TruthFault] = []
    unknown: list[tuple[str, int, int, int]] = []
    skill_runs: list[SkillRun] = []
    for run in runs:
        run_start, run_end, params = run.start_ns, run.end_ns, run.params
        skill_runs.append(
            SkillRun("goto", task, run.index, run_start, run_end, dict(params), run.result)
        )
        own: list[TruthFault] = []
        for span in spans:
            hi = end_ns if span.end_ns is None else span.end_ns
            lo, hi = max(span.start_ns, run_start), min(hi, run_end)
            if hi <= lo:
                continue
            fault = span.fault
            if fault.target == "imu" and fault.mode == "dropout":
                unknown.append(("acceleration_control", run.index, lo, hi))
            for primitive in fault.affects:
                own.append(
                    TruthFault(
                        primitive,
                        run.index,
                        lo,
                        hi if hi < run_end else run_end,
                        fault.persistence,
                        fault.source,
                        span.id,
                    )
                )
        at = run_start + round(params["timeout_s"] * 1e9)
        if apply_timeout and run_end > at:
            for prim in profile.skills["goto"].primitives:
                prior = [f for f in own if f.primitive == prim.name and f.raised_ns <= at]
                active = [f for f in prior if f.cleared_ns is None or f.cleared_ns > at]
                if profile.model.timeout_scope == "active_only" and not active:
                    continue
                source = prior[-1].source if prior else "unknown"
                own.append(
                    TruthFault(prim.name, run.index, at, run_end, "permanent", source, "timeout")
                )
        faults.extend(own)
    faults.sort(key=lambda f: (f.raised_ns, f.primitive, f.cause))
    return faults, unknown, skill_runs


def _goto_records(faults: Sequence[TruthFault]) -> list[FaultRecord]:
    return [
        FaultRecord(
            id=f"T{i:03d}",
            skill="goto",
            primitive=f.primitive,
            rule=f.cause,
            persistence=Persistence[f.persistence.upper()],
            source=FaultSource(f.source),
            raised_ns=f.raised_ns,
            cleared_ns=f.cleared_ns,
        )
        for i, f in enumerate(faults, start=1)
    ]


def perfect_audit(
    runs: Sequence[GotoRun],
    occurrences: Sequence[FaultOccurrence],
    task: str,
    start_ns: int,
    end_ns: int,
    step_ns: int,
    profile: Profile | None = None,
    *,
    apply_timeout: bool = True,
) -> Outcome:
    """Score and replay the injected faults as a perfect auditor would.

    Args:
        runs: The GoTos that ran.
        occurrences: The injected fault occurrences.
        task: Task name of the mission.
        start_ns: Recording start (log time of step 0). [ns]
        end_ns: Recording end. [ns]
        step_ns: Simulation step. [ns]
        profile: Profile to score and replay with; the shipped one when None.
        apply_timeout: Whether the /timeout rule applies (an onboard supervisor may skip it).

    Returns:
        Fault records, UNKNOWN intervals, scores and the replay.
    """
    profile = profile or load_profile()
    goto_runs = [
        _Run(
            run.index,
            _t_ns(run.start_step, start_ns, step_ns),
            _t_ns(run.end_step, start_ns, step_ns),
            run.waypoint.params.as_event_params(),
            run.result,
        )
        for run in runs
    ]
    spans = [
        _Span(
            occ.fault.id if occ.fault.count == 1 else f"{occ.fault.id}.{occ.index + 1}",
            occ.fault,
            _t_ns(occ.start_step, start_ns, step_ns),
            None if occ.end_step is None else _t_ns(occ.end_step, start_ns, step_ns),
        )
        for occ in occurrences
    ]
    faults, unknown, skill_runs = _goto_truth(
        goto_runs, spans, task, end_ns, profile, apply_timeout
    )
    records = tuple(_goto_records(faults))
    gaps = tuple(Unknown("goto", p, lo, hi, "imu silent") for p, _, lo, hi in unknown)
    detection = Detection(faults=records, unknown=gaps, runs=tuple(skill_runs))
    timeline = score(detection, profile, start_ns, end_ns)
    return Outcome(tuple(faults), tuple(unknown), timeline, replay(timeline, profile, detection))


# --- the skills that run all the time -----------------------------------------------------------


def judged_primitives(profile: Profile) -> tuple[tuple[str, str], ...]:
    """(skill, primitive) of ``profile`` beyond GoTo that :func:`perfect_audit_for` covers.

    Those of :data:`JUDGED_PRIMITIVES` the profile has, on a skill that runs all the time
    (``active: always``: over the whole recording, as the truth's records are).
    """
    out = []
    for skill, primitive in JUDGED_PRIMITIVES:
        spec = profile.skills.get(skill)
        if (
            spec is not None
            and spec.active == "always"
            and any(p.name == primitive for p in spec.primitives)
        ):
            out.append((skill, primitive))
    return tuple(out)


@dataclass(frozen=True, slots=True)
class _Effect:
    """What one injected fault does to one primitive a monitor watches.

    Attributes:
        skill: Skill of the primitive.
        primitive: The primitive.
        unit: The simulator's name of the unit that fails (``gps1``, ``imu``, ``right``...),
            or None where the monitors can only see a disagreement.
        rule: The monitor rule that watches for it: its monitors give the persistence and the
            tolerance.
    """

    skill: str
    primitive: str
    unit: str | None
    rule: str


_GNSS_RULE = {"dropout": "watchdog", "no_fix": "limit", "jump": "rate"}
"""Which of the GNSS monitors sees each failure mode of a receiver."""


def _effects(fault: FaultSpec) -> list[_Effect]:
    """The primitives an injected fault impairs among :data:`JUDGED_PRIMITIVES`.

    * a GNSS ``dropout``, ``no_fix`` or ``jump`` of one receiver takes that receiver out of
      ``localization.gnss``; of both (target ``gps``), both;
    * a compass ``bias``, ``stuck`` or ``noise`` makes the compass disagree with the IMU's yaw
      in ``localization.heading``: which of the two is wrong is not known (no unit);
    * an IMU ``dropout`` takes the IMU out of ``localization.heading``; an IMU ``bias`` or
      ``spikes`` makes its accelerometer disagree with the odometry (``localization.inertial``);
    * a ``link`` loss is ``communication.link``; a battery ``sag`` is ``energy.battery``;
    * any thruster fault takes that drive out of ``energy.drives``;
    * a ``software.*`` fault is GoTo's alone.

    The drives' under-voltage cut-outs come from the vehicle's state, not from a fault's table
    entry (:func:`_cutouts`).
    """
    target, mode = fault.target, fault.mode
    if target in ("gps1", "gps2", "gps"):
        receivers = ("gps1", "gps2") if target == "gps" else (target,)
        return [_Effect("localization", "gnss", r, _GNSS_RULE[mode]) for r in receivers]
    if target == "compass":
        return [_Effect("localization", "heading", None, "cross_check")]
    if target == "imu":
        if mode == "dropout":
            return [_Effect("localization", "heading", "imu", "watchdog")]
        return [_Effect("localization", "inertial", None, "cross_check")]
    if target == "link":
        return [_Effect("communication", "link", None, "watchdog")]
    if target == "battery":
        return [_Effect("energy", "battery", None, "floor")]
    if target.startswith("thruster."):
        return [_Effect("energy", "drives", target.removeprefix("thruster."), "tracking")]
    return []


def _unit(profile: Profile, effect: _Effect) -> str | None:
    """``resource.unit`` of the effect's unit among its primitive's resources, if declared.

    An effect without a unit (a disagreement) takes the whole resource when the primitive's
    monitor of its rule says so (a bare resource name as its unit), else none.
    """
    prim = profile.skills[effect.skill].primitive(effect.primitive)
    if effect.unit is None:
        whole = {
            m.unit
            for m in prim.monitors
            if m.rule == effect.rule and m.unit is not None and "." not in m.unit
        }
        return next(iter(whole)) if len(whole) == 1 else None
    for name in prim.resources:
        if effect.unit in profile.resources[name].units:
            return f"{name}.{effect.unit}"
    return None


def _monitors(profile: Profile, effect: _Effect, unit: str | None) -> list[MonitorSpec]:
    """The primitive's monitors of the effect's rule on its unit (or without a unit)."""
    prim = profile.skills[effect.skill].primitive(effect.primitive)
    return [m for m in prim.monitors if m.rule == effect.rule and m.unit == unit]


def _tolerance(monitors: Sequence[MonitorSpec]) -> float | None:
    values = [m.params["tolerance"] for m in monitors if "tolerance" in m.params]
    return min(values) if values else None


def _beyond_tolerance(
    fault: FaultSpec, monitors: Sequence[MonitorSpec], duration_s: float, imu_rate_hz: float
) -> bool:
    """Whether the fault takes its signal beyond what the profile's monitor tolerates.

    A perfect auditor under a profile holds a sensor to that profile's tolerance: an error the
    profile accepts as normal is no fault. Without a tolerance (no such monitor) every fault
    counts. The shipped scenarios are far from the line either way.

    * compass ``noise``: a fault when its standard deviation reaches the heading cross-check's
      tolerance. Below, most readings stay within it and the cross-check wants ``confirm_s`` of
      them in a row beyond it; ``sensors_degraded``'s 6 deg is well under zarco_mission's
      0.26 rad (14.9 deg), so it is nothing there, as its note says of the fused yaw.
    * compass ``bias``: a fault when larger than the tolerance (``compass_bias``: 25 deg).
    * IMU ``bias``: a fault when the horizontal accelerometer bias exceeds the inertial
      cross-check's tolerance (``imu_bias``: 0.6 against 0.5 m/s^2); a gyro bias alone does not
      reach the accelerometer.
    * IMU ``spikes``: a spike is one sample, and the cross-check confirms a fault only after
      ``confirm_s`` of samples in a row (three at 100 Hz in zarco_mission: "a stray spike is
      not a fault"). The spikes are a fault when they exceed the tolerance and are dense
      enough that such a run of spiked samples is expected at least once over the occurrence
      (each sample spiked with chance rate / IMU rate): ``imu_spikes``' 60 Hz gives dozens,
      ``sensors_degraded``'s 1 Hz about one in a hundred missions.
    * a thruster ``gain``: a fault when a full command departs from its delivery by more than
      the drive tracking's tolerance (``thruster_weak``: 0.4 against 0.2).

    Other modes (a dropout, a stuck reading, a jump, a cut-out...) are always faults.
    """
    tolerance = _tolerance(monitors)
    if tolerance is None:
        return True
    p = fault.params
    if fault.target == "compass" and fault.mode == "noise":
        return p["noise_deg"] >= math.degrees(tolerance)
    if fault.target == "compass" and fault.mode == "bias":
        return abs(p["bias_deg"]) > math.degrees(tolerance)
    if fault.target == "imu" and fault.mode == "bias":
        return math.hypot(p["accel_bias_x_mps2"], p["accel_bias_y_mps2"]) > tolerance
    if fault.target == "imu" and fault.mode == "spikes":
        if p["spike_mps2"] <= tolerance:
            return False
        chance = min(1.0, p["spike_rate_hz"] / imu_rate_hz)
        confirm_s = min(m.confirm_s for m in monitors)
        in_a_row = math.floor(confirm_s * imu_rate_hz + 1e-9) + 1
        samples = duration_s * imu_rate_hz
        return samples * chance**in_a_row >= 1.0
    if fault.target.startswith("thruster.") and fault.mode == "gain":
        return abs(1.0 - p["gain"]) > tolerance
    return True


def _persistence(
    monitors: Sequence[MonitorSpec], raised_ns: int, cleared_ns: int | None, end_ns: int
) -> tuple[str, int | None]:
    """Intermittent, or permanent from ``permanent_after_s`` on once it lasted that long."""
    declared = [m.permanent_after_s for m in monitors if m.permanent_after_s is not None]
    if not declared:
        return "intermittent", None
    after_ns = round(min(declared) * 1e9)
    lasted_ns = (cleared_ns if cleared_ns is not None else end_ns) - raised_ns
    if lasted_ns >= after_ns:
        return "permanent", raised_ns + after_ns
    return "intermittent", None


def _cutouts(sim: SimResult, heal_s: float) -> list[tuple[int, int | None]]:
    """Stretches the drives were cut out by the pack voltage, restarts under ``heal_s`` joined.

    The drives cut out below the pack's cut-off voltage and restart once it recovers past the
    restart voltage (``_engine._Battery``); under a sagging pack they restart for a fraction of
    a second between cut-outs. A drive that ran for less than the tracking monitor's
    ``heal_s`` has not recovered by the profile's own measure: one fault, not dozens.
    """
    track = sim.track
    down = np.asarray(track.undervoltage, dtype=bool)
    if not down.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], down.astype(np.int8), [0]])))
    t = track.t_ns
    out: list[tuple[int, int | None]] = []
    heal_ns = round(heal_s * 1e9)
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        lo = int(t[a])
        hi = int(t[b]) if b < len(t) else None
        if out and out[-1][1] is not None and lo - int(out[-1][1]) < heal_ns:
            out[-1] = (out[-1][0], hi)
        else:
            out.append((lo, hi))
    return out


def _skill_truth(
    sim: SimResult, profile: Profile, judged: Sequence[tuple[str, str]]
) -> tuple[list[SkillFault], list[tuple[str, str, int, int]]]:
    """The perfect auditor's records on the skills that run all the time, and their UNKNOWN."""
    faults: list[SkillFault] = []
    unknown: list[tuple[str, str, int, int]] = []
    end_ns = sim.end_ns
    imu_rate_hz = sim.scenario.sensors.imu.rate_hz

    def add(effect: _Effect, lo: int, hi: int | None, cause: str, fault: FaultSpec | None) -> None:
        if (effect.skill, effect.primitive) not in judged:
            return
        unit = _unit(profile, effect)
        monitors = _monitors(profile, effect, unit)
        duration_s = ((hi if hi is not None else end_ns) - lo) / 1e9
        if fault is not None and not _beyond_tolerance(fault, monitors, duration_s, imu_rate_hz):
            return
        persistence, permanent_ns = _persistence(monitors, lo, hi, end_ns)
        faults.append(
            SkillFault(
                effect.skill,
                effect.primitive,
                unit,
                lo,
                hi,
                persistence,
                FaultSource.HARDWARE.value,
                cause,
                permanent_ns,
            )
        )

    for interval in sim.faults:
        for effect in _effects(interval.fault):
            add(effect, interval.start_ns, interval.end_ns, interval.id, interval.fault)
        fault = interval.fault
        # The IMU silent: the accelerometer cross-check cannot see (no fault covers it there;
        # the heading's own watchdog covers the heading).
        if (
            fault.target == "imu"
            and fault.mode == "dropout"
            and ("localization", "inertial") in judged
        ):
            stop = interval.end_ns if interval.end_ns is not None else end_ns
            unknown.append(("localization", "inertial", interval.start_ns, stop))
    drives = _Effect("energy", "drives", None, "tracking")
    if ("energy", "drives") in judged:
        sides = profile.skills["energy"].primitive("drives")
        heal = [m.heal_s for m in sides.monitors if m.rule == "tracking"]
        batteries = [f for f in sim.faults if f.fault.target == "battery"]
        for lo, hi in _cutouts(sim, max(heal, default=0.0)):
            cause = next(
                (
                    f.id
                    for f in batteries
                    if f.start_ns <= lo and (f.end_ns is None or lo < f.end_ns)
                ),
                "undervoltage",
            )
            for side in ("left", "right"):
                add(dataclasses.replace(drives, unit=side), lo, hi, cause, None)
    faults.sort(key=lambda f: (f.raised_ns, f.skill, f.primitive, f.unit or "", f.cause))
    return faults, unknown


def perfect_audit_for(sim: SimResult, profile: Profile | None = None) -> Outcome:
    """The perfect auditor of a simulated recording, scored and replayed with ``profile``.

    The GoTo records are :func:`perfect_audit`'s (a sensor fault that impairs a GoTo primitive
    is hardware there, as the detectors' propagation from Localization makes it). Where the
    profile has the skills that run all the time (:func:`judged_primitives`), each injected
    fault adds its records on them while it lasts (:func:`_effects`): a receiver's dropout, no
    fix or jump on ``localization.gnss`` with that receiver's unit; a compass bias or stuck
    reading on ``localization.heading`` (a disagreement, no unit); the IMU silent there with
    unit ``heading.imu`` (and ``localization.inertial`` UNKNOWN meanwhile); IMU bias or spikes
    on ``localization.inertial``; a link loss on ``communication.link``; a sagging pack on
    ``energy.battery``; a thruster fault, or the drives' under-voltage cut-outs, on
    ``energy.drives`` with the drive's unit. A fault within the monitor's tolerance is none
    (:func:`_beyond_tolerance`). The source is hardware; the persistence is intermittent, or
    permanent once the record lasted the monitors' ``permanent_after_s``; χ follows the
    resources as :func:`safety_audit.detectors.generic.resource_chi` computes it.

    With the shipped ``zarco`` profile (GoTo alone) it gives what :func:`perfect_audit` gives
    (``SimResult.expected``).

    Args:
        sim: What :func:`~safety_audit.sim.write_recording` returned.
        profile: Profile to score and replay with; the shipped ``zarco`` one when None.

    Returns:
        Fault records, UNKNOWN intervals, scores and the replay.
    """
    profile = profile or load_profile()
    runs = [_Run(g.index, g.start_ns, g.end_ns, g.params, g.result) for g in sim.gotos]
    spans = [_Span(f.id, f.fault, f.start_ns, f.end_ns) for f in sim.faults]
    task = sim.scenario.mission.task
    goto, goto_unknown, skill_runs = _goto_truth(runs, spans, task, sim.end_ns, profile, True)
    judged = judged_primitives(profile)
    generic, generic_unknown = _skill_truth(sim, profile, judged)
    records = _goto_records(goto)
    records.extend(
        FaultRecord(
            id=f"T{i:03d}",
            skill=f.skill,
            primitive=f.primitive,
            rule=f.cause,
            persistence=Persistence[f.persistence.upper()],
            source=FaultSource(f.source),
            raised_ns=f.raised_ns,
            cleared_ns=f.cleared_ns,
            permanent_ns=f.permanent_ns,
            unit=f.unit,
        )
        for i, f in enumerate(generic, start=len(records) + 1)
    )
    gaps = [Unknown("goto", p, lo, hi, "imu silent") for p, _, lo, hi in goto_unknown]
    gaps.extend(Unknown(s, p, lo, hi, "imu silent") for s, p, lo, hi in generic_unknown)
    always = sorted(name for name, spec in profile.skills.items() if spec.active == "always")
    skill_runs.extend(
        SkillRun(
            name, "", len(skill_runs) + i, sim.start_ns, None, dict(profile.skills[name].params)
        )
        for i, name in enumerate(always)
    )
    detection = Detection(
        faults=tuple(resource_chi(records, profile)), unknown=tuple(gaps), runs=tuple(skill_runs)
    )
    with warnings.catch_warnings():
        # One thruster behind both GoTo and Energy counts in both skills' R, as the audit's
        # does; the audit warns of it, the truth has nothing to warn about.
        warnings.simplefilter("ignore", SafetyAuditWarning)
        timeline = score(detection, profile, sim.start_ns, sim.end_ns)
    return Outcome(
        tuple(goto),
        tuple(goto_unknown),
        timeline,
        replay(timeline, profile, detection),
        skill_faults=tuple(generic),
        skill_unknown=tuple(generic_unknown),
        judged=judged,
    )


def onboard_profile(onboard: OnboardSpec, base: Profile | None = None) -> Profile:
    """The shipped profile with the onboard supervisor's own thresholds."""
    base = base or load_profile()
    given: Mapping[str, float] = onboard.supervisor
    if not given:
        return base
    sup = base.supervisor
    onboard_params = dataclasses.replace(
        sup,
        zcrit=given.get("zcrit", sup.zcrit),
        zzcrit=given.get("zzcrit", sup.zzcrit),
        zmin=given.get("zmin", sup.zmin),
        xcrit=given.get("xcrit", sup.xcrit),
        ycrit=given.get("ycrit", sup.ycrit),
        w=int(given.get("w", sup.w)),
    )
    return dataclasses.replace(base, supervisor=onboard_params)
