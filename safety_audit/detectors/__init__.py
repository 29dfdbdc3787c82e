"""Safety primitives: rebuild every fault's persistence, source and time span from signals.

The detectors read only signals and the profile; they never score. Missing data is not safety:
where a primitive's inputs are missing or stale during a skill's execution, the primitive is
UNKNOWN over that interval.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from collections.abc import Callable, Mapping

import numpy as np

from safety_audit.detectors._records import (
    Detection,
    FaultRecord,
    ReconfigOutcome,
    RecordedMode,
    SkillRun,
    Unknown,
)
from safety_audit.detectors.generic import monitor_faults, resource_chi
from safety_audit.detectors.goto import FaultDraft, GotoRules, to_record
from safety_audit.domains import Availability, FaultSource
from safety_audit.errors import SafetyAuditWarning
from safety_audit.profile import SKILL_PARAM_KEYS, Profile
from safety_audit.readers import IntegrityKind, Signals
from safety_audit.tables import Table

__all__ = [
    "Detection",
    "FaultRecord",
    "ReconfigOutcome",
    "RecordedMode",
    "SkillRun",
    "Unknown",
    "detect",
    "skill_runs",
]

Rule = Callable[[SkillRun, int, Profile], tuple[list[FaultDraft], list[Unknown]]]
"""A skill's rules bound to one recording's frames, for each of its runs."""
_RULES: Mapping[str, Callable[[dict[str, Table]], Rule]] = {"goto": GotoRules}
"""Detector rules per skill, bound to a recording's frames once (the work that does not
depend on the run done once). A skill without rules is UNKNOWN whenever it runs."""


def skill_runs(signals: Signals, profile: Profile) -> tuple[SkillRun, ...]:
    """Rebuild skill executions from the mission events (``skill_start`` / ``skill_end``).

    Parameters come from the skill_start event over the profile's defaults. Events that are not
    JSON objects are skipped with a :class:`SafetyAuditWarning`.
    """
    frame = signals.frames.get("events")
    if frame is None or "text" not in frame:
        return ()
    runs: list[SkillRun] = []
    open_runs: dict[str, SkillRun] = {}
    bad = 0
    for t_ns, text in zip(frame.t_ns.tolist(), frame["text"].tolist(), strict=True):
        try:
            event = json.loads(str(text))
        except ValueError:
            bad += 1
            continue
        if not isinstance(event, dict):
            bad += 1
            continue
        kind, skill = event.get("event"), event.get("skill")
        if not isinstance(skill, str) or skill not in profile.skills:
            continue
        if profile.skills[skill].active == "always":
            continue  # it runs over the whole recording; its events start nothing
        if kind == "skill_start":
            if skill in open_runs:  # a start without an end: the earlier run ends here
                runs.append(_close(open_runs.pop(skill), int(t_ns), None))
            params = dict(profile.skills[skill].params)
            given = event.get("params")
            if isinstance(given, dict):
                for key in SKILL_PARAM_KEYS:
                    value = given.get(key)
                    if key in profile.skills[skill].pinned:
                        continue  # set by an override: a what-if over the recorded value
                    if isinstance(value, int | float) and not isinstance(value, bool) and value > 0:
                        params[key] = float(value)
            open_runs[skill] = SkillRun(
                skill=skill,
                task=str(event.get("task", "")),
                index=0,
                start_ns=int(t_ns),
                end_ns=None,
                params=params,
            )
        elif kind == "skill_end" and skill in open_runs:
            result = event.get("result")
            runs.append(
                _close(open_runs.pop(skill), int(t_ns), result if isinstance(result, str) else None)
            )
    runs.extend(open_runs.values())
    if bad:
        warnings.warn(
            f"{bad} mission event(s) are not JSON objects and were skipped",
            SafetyAuditWarning,
            stacklevel=2,
        )
    runs.sort(key=lambda r: (r.start_ns, r.skill))
    return tuple(
        SkillRun(r.skill, r.task, i, r.start_ns, r.end_ns, r.params, r.result)
        for i, r in enumerate(runs)
    )


def _close(run: SkillRun, end_ns: int, result: str | None) -> SkillRun:
    return SkillRun(run.skill, run.task, run.index, run.start_ns, end_ns, run.params, result)


_UNREAD_PARAMS = frozenset({"vn_mps"})
"""Parameters the paper gives GoTo that no rule reads: a run without them is still assessed."""


def _missing_params(run: SkillRun) -> list[str]:
    return [k for k in SKILL_PARAM_KEYS if k not in run.params and k not in _UNREAD_PARAMS]


def _unknown_from_integrity(
    signals: Signals, profile: Profile, run: SkillRun, stop_ns: int
) -> list[Unknown]:
    """UNKNOWN intervals where a primitive's inputs are absent or silent during a run."""
    out: list[Unknown] = []
    by_topic: dict[str, list[tuple[int, int, str]]] = {}
    for issue in signals.integrity:
        if issue.kind in (IntegrityKind.GAP, IntegrityKind.MISSING_TOPIC, IntegrityKind.TRUNCATED):
            by_topic.setdefault(issue.topic, []).append(
                (issue.start_ns, issue.end_ns, issue.kind.value)
            )
    for prim in profile.skills[run.skill].primitives:
        for name in prim.inputs:
            spec = profile.signals[name]
            if name not in signals.frames:
                out.append(Unknown(run.skill, prim.name, run.start_ns, stop_ns, f"no {name} data"))
                continue
            for start, end, kind in by_topic.get(spec.topic, []):
                lo, hi = max(start, run.start_ns), min(end, stop_ns)
                if hi > lo:
                    out.append(Unknown(run.skill, prim.name, lo, hi, f"{name} {kind}"))
    return out


def _always_runs(signals: Signals, profile: Profile, first: int) -> list[SkillRun]:
    """One execution over the whole recording for every skill that is ``active: always``."""
    always = [name for name, spec in sorted(profile.skills.items()) if spec.active == "always"]
    return [
        SkillRun(
            name,
            ", ".join(t.name for t in profile.tasks if name in t.skills),
            first + i,
            signals.start_ns,
            None,
            dict(profile.skills[name].params),
        )
        for i, name in enumerate(always)
    ]


def detect(signals: Signals, profile: Profile) -> Detection:
    """Run every skill's rules over its executions.

    A skill's own rules (GoTo's) and its primitives' generic monitors both run; a primitive with
    neither is UNKNOWN whenever its skill runs.

    Args:
        signals: The extracted signals.
        profile: Skills, parameters and detector settings.

    Returns:
        Fault records (ids ``F001``... in raise order), UNKNOWN intervals and skill runs.
    """
    frames = dict(signals.frames)
    runs = skill_runs(signals, profile)
    runs = (*runs, *_always_runs(signals, profile, len(runs)))
    found: list[FaultRecord] = []
    unknown: list[Unknown] = []
    bound: dict[str, Rule] = {}
    for run in runs:
        stop_ns = run.end_ns if run.end_ns is not None else signals.end_ns
        skill = profile.skills[run.skill]
        bind = _RULES.get(run.skill)
        monitored = {p.name for p in skill.primitives if p.monitors}
        if monitored:
            records, gaps = monitor_faults(
                run, stop_ns, frames, profile, recording_end_ns=signals.end_ns
            )
            found.extend(records)
            unknown.extend(gaps)
        if bind is None:
            for prim in skill.primitives:
                if prim.name not in monitored:
                    reason = f"no detector rules for {run.skill}.{prim.name}"
                    unknown.append(Unknown(run.skill, prim.name, run.start_ns, stop_ns, reason))
            unknown.extend(_unknown_from_integrity(signals, profile, run, stop_ns))
            continue
        missing = _missing_params(run)
        if missing:
            for prim in skill.primitives:
                reason = "skill parameters missing: " + ", ".join(missing)
                unknown.append(Unknown(run.skill, prim.name, run.start_ns, stop_ns, reason))
            continue
        rule = bound.get(run.skill)
        if rule is None:
            rule = bound[run.skill] = bind(frames)
        drafts, gaps = rule(run, stop_ns, profile)
        unknown.extend(gaps)
        unknown.extend(_unknown_from_integrity(signals, profile, run, stop_ns))
        found.extend(to_record(d, "", run.skill) for d in drafts)
    found = _propagated_sources(found, runs, profile)
    found = resource_chi(found, profile)
    found += _propagated_faults(found, runs, profile, signals.end_ns)
    found = resource_chi(found, profile)
    found.sort(key=lambda f: (f.raised_ns, f.primitive, f.rule, f.skill))
    faults = [dataclasses.replace(f, id=f"F{i:03d}") for i, f in enumerate(found, start=1)]
    return Detection(
        faults=tuple(faults),
        unknown=_merged(unknown),
        runs=runs,
        reconfig_outcomes=_outcomes(signals.frames.get("reconfig_result")),
        recorded_modes=_modes(signals.frames.get("supervisor_mode")),
    )


def _fed(profile: Profile, cause: FaultRecord, skill: str, primitive: str) -> bool:
    """Whether ``cause``'s primitive feeds ``skill.primitive`` (or the whole skill)."""
    feeds = profile.skills[cause.skill].primitive(cause.primitive).feeds
    return skill in feeds or f"{skill}.{primitive}" in feeds


def _singular_spans(fault: FaultRecord, profile: Profile, end_ns: int) -> list[tuple[int, int]]:
    """Where a fault leaves its primitive no redundancy at all (χ Singular)."""
    prim = profile.skills[fault.skill].primitive(fault.primitive)
    stop = fault.cleared_ns if fault.cleared_ns is not None else end_ns
    if not fault.chi_steps:  # χ as the scorer takes it (MODEL.md's precedence)
        chi = fault.chi
        if chi is None:
            chi = prim.chi_by_source.get(fault.source, Availability.SINGULAR)
        return [(fault.raised_ns, stop)] if chi is Availability.SINGULAR else []
    spans: list[tuple[int, int]] = []
    for i, (t, chi) in enumerate(fault.chi_steps):
        nxt = fault.chi_steps[i + 1][0] if i + 1 < len(fault.chi_steps) else stop
        if chi is Availability.SINGULAR and nxt > t:
            if spans and spans[-1][1] == t:
                spans[-1] = (spans[-1][0], nxt)
            else:
                spans.append((t, nxt))
    return spans


def _propagated_faults(
    faults: list[FaultRecord], runs: tuple[SkillRun, ...], profile: Profile, end_ns: int
) -> list[FaultRecord]:
    """Faults a feeding primitive with no redundancy left causes in the primitives it feeds.

    Both GNSS receivers lost: the position GoTo's Line reads is dead reckoning, and Line is
    impaired while a GoTo runs, whatever its own rule sees (the paper's example of a
    Localization fault that propagates to navigation). Only ``skill.primitive`` entries of
    ``feeds`` raise faults; a whole-skill entry attributes sources only.
    """
    out: list[FaultRecord] = []
    for c in faults:
        if c.source is not FaultSource.HARDWARE or c.rule == "timeout":
            continue
        targets = [
            tuple(fed.split(".", 1))
            for fed in profile.skills[c.skill].primitive(c.primitive).feeds
            if "." in fed
        ]
        if not targets:
            continue
        for lo, hi in _singular_spans(c, profile, end_ns):
            for skill, primitive in targets:
                for run in runs:
                    stop = run.end_ns if run.end_ns is not None else end_ns
                    if run.skill != skill or run.start_ns >= hi or stop <= lo:
                        continue
                    raised, cleared = max(lo, run.start_ns), min(hi, stop)
                    if cleared <= raised:
                        continue
                    out.append(
                        FaultRecord(
                            id="",
                            skill=skill,
                            primitive=primitive,
                            rule="propagated",
                            persistence=c.persistence,
                            source=FaultSource.HARDWARE,
                            raised_ns=raised,
                            cleared_ns=None
                            if cleared >= end_ns and c.cleared_ns is None
                            else cleared,
                            permanent_ns=(
                                None if c.permanent_ns is None else max(raised, c.permanent_ns)
                            ),
                            evidence={
                                "source_from": (
                                    f"{c.skill}.{c.primitive} {c.rule} (hardware) left no "
                                    f"redundancy (Singular): what {skill}.{primitive} reads is lost"
                                ),
                                "cause_raised_ns": c.raised_ns,
                            },
                        )
                    )
    return _union(out)


def _union(faults: list[FaultRecord]) -> list[FaultRecord]:
    """One propagated fault per fed primitive over overlapping spans, its causes all named."""
    never = np.iinfo(np.int64).max
    out: list[FaultRecord] = []
    for f in sorted(faults, key=lambda f: (f.skill, f.primitive, f.raised_ns)):
        last = out[-1] if out else None
        last_end = never if last is None or last.cleared_ns is None else last.cleared_ns
        if (
            last
            and (last.skill, last.primitive) == (f.skill, f.primitive)
            and f.raised_ns <= last_end
        ):
            end = (
                None
                if f.cleared_ns is None or last.cleared_ns is None
                else max(f.cleared_ns, last.cleared_ns)
            )
            causes = str(last.evidence["source_from"])
            extra = str(f.evidence["source_from"])
            evidence = {
                **last.evidence,
                "source_from": causes if extra in causes else f"{causes}; {extra}",
            }
            persistence = max(last.persistence, f.persistence)
            out[-1] = dataclasses.replace(
                last, cleared_ns=end, evidence=evidence, persistence=persistence
            )
        else:
            out.append(f)
    return out


def _propagated_sources(
    faults: list[FaultRecord], runs: tuple[SkillRun, ...], profile: Profile
) -> list[FaultRecord]:
    """Attribute a skill rule's software fault to a sensor fault that propagated into it.

    A skill's own rules (GoTo's) decide the source from the actuators: thrusters that obey
    their commands make a fault software. A sensor fault looks the same to them. Where a
    primitive that ``feeds`` the skill (Localization feeds GoTo, the paper's example of a fault
    that propagates) has a hardware fault active within the P1 window before the fault was
    raised, the fault's source is hardware, with that fault as the evidence.
    """
    causes = [
        f
        for f in faults
        if f.source is FaultSource.HARDWARE
        and profile.skills[f.skill].primitive(f.primitive).feeds
        and f.rule != "timeout"
    ]
    if not causes:
        return faults
    out: list[FaultRecord] = []
    for f in faults:
        if f.source is not FaultSource.SOFTWARE or f.skill not in _RULES:
            out.append(f)
            continue
        run = max(
            (r for r in runs if r.skill == f.skill and r.start_ns <= f.raised_ns),
            key=lambda r: r.start_ns,
            default=None,
        )  # the run the fault was raised in
        lookback = round(run.params.get("p1_s", 0.0) * 1e9) if run is not None else 0
        cause = next(
            (
                c
                for c in causes
                if _fed(profile, c, f.skill, f.primitive)
                and c.raised_ns <= f.raised_ns
                and (c.cleared_ns is None or c.cleared_ns >= f.raised_ns - lookback)
            ),
            None,
        )
        if cause is None:
            out.append(f)
            continue
        evidence = dict(f.evidence)
        evidence["source_from"] = (
            f"{cause.skill}.{cause.primitive} {cause.rule} (hardware) active within P1 before: "
            "a sensor fault that propagated; the thrusters alone said software"
        )
        out.append(dataclasses.replace(f, source=FaultSource.HARDWARE, evidence=evidence))
    return out


def _merged(intervals: list[Unknown]) -> tuple[Unknown, ...]:
    """Union of overlapping UNKNOWN intervals per primitive, their reasons joined."""
    out: list[Unknown] = []
    ordered = sorted(intervals, key=lambda u: (u.skill, u.primitive, u.start_ns, u.end_ns))
    for u in ordered:
        last = out[-1] if out else None
        if (
            last
            and (last.skill, last.primitive) == (u.skill, u.primitive)
            and u.start_ns <= last.end_ns
        ):
            reasons = (
                last.reason if u.reason in last.reason.split("; ") else f"{last.reason}; {u.reason}"
            )
            out[-1] = Unknown(
                u.skill, u.primitive, last.start_ns, max(last.end_ns, u.end_ns), reasons
            )
        else:
            out.append(u)
    return tuple(sorted(out, key=lambda u: (u.start_ns, u.skill, u.primitive)))


def _outcomes(frame: Table | None) -> tuple[ReconfigOutcome, ...]:
    """Logged reconfiguration outcomes: a ``success`` column, true/false or 1/0 or text."""
    if frame is None or "success" not in frame:
        return ()
    out = []
    for t_ns, value in zip(frame.t_ns.tolist(), frame["success"].tolist(), strict=True):
        text = str(value).strip().lower()
        out.append(ReconfigOutcome(int(t_ns), text in {"1", "1.0", "true", "success", "ok"}))
    return tuple(out)


def _modes(frame: Table | None) -> tuple[RecordedMode, ...]:
    if frame is None or "mode" not in frame:
        return ()
    return tuple(
        RecordedMode(int(t), str(m).strip().upper())
        for t, m in zip(frame.t_ns.tolist(), frame["mode"].tolist(), strict=True)
    )
