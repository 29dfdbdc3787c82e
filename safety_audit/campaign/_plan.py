"""Planning a campaign: for every primitive and monitor, the faults that should raise it.

Each monitor's rule gives the role a fault goes on and the kinds that should raise it
(`_expect.EXPECTATIONS`); each kind is planned at a few times inside the span the primitive's
skill runs, for a window its rule can see (the rule's own window and a few seconds more). One
probe is one injected copy: a probe several monitors should see is planned once, and expects
each. Signals no primitive reads, monitors of a rule key the table does not know, and kinds
whose size cannot be put in the field's unit are listed with the reason instead.

A gated rule (``frozen``) judges only while its reference moves: its probes are planned where
the untouched recording's reference moves for the whole fault (`moving_spans`), and listed as
not planned where it never does for that long.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from safety_audit.campaign._expect import (
    CONTROL_KINDS,
    EXPECTATIONS,
    GOTO_EXPECTATIONS,
    expectation,
    period_of,
    to_field_units,
)
from safety_audit.inject import FaultSpec, fault_targets, parse_fault
from safety_audit.profile import DERIVED_COLUMNS, Profile

__all__ = [
    "Expected",
    "Gate",
    "Motion",
    "Probe",
    "Unplanned",
    "Unseen",
    "moving_spans",
    "plan_probes",
]

_MARGIN_S = 3.0
"""Seconds a fault lasts past its rule's window. [s]"""
_MIN_DURATION_S = 5.0
_GOTO_MARGIN_S = 2.0
"""Seconds a GoTo fault lasts past P1 (or P2): a rule whose window is longer misses it. [s]"""
_GATED_MARGIN_S = 2.0
"""Seconds a gated rule's fault lasts past its window: the reference must move all along. [s]"""
_GATED_PAD_S = 0.5
"""Seconds of motion a gated probe keeps from either end of a moving stretch. [s]"""

_NONE = (np.zeros(0), np.zeros(0))

Motion = Mapping[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]
"""Per reference (``signal.column``): its sample times since the recording's start [s] and its
values, as the untouched recording has them."""


@dataclass(frozen=True, slots=True)
class Gate:
    """The reference a gated rule (``frozen``) judges under: it judges only while it moves.

    Attributes:
        reference: ``signal.column``.
        min_motion: Smallest ``|reference|`` that counts as moving, in its unit.
        max_age_s: Longest gap between two reference samples that still counts as moving;
            None: no limit. [s]
    """

    reference: str
    min_motion: float
    max_age_s: float | None = None


def moving_spans(
    t_s: npt.NDArray[np.float64], values: npt.NDArray[np.float64], gate: Gate
) -> list[tuple[float, float]]:
    """The stretches where the reference moves as the gated rule needs it to.

    A stretch runs from one sample to a later one, every sample from it to the later one with
    ``|value| >= min_motion`` (a NaN is still) and no gap between two over ``max_age_s``.

    Args:
        t_s: Sample times, sorted. [s]
        values: The reference's values.
        gate: The rule's gate.

    Returns:
        ``(first, last)`` sample times of each stretch, in order. [s]
    """
    t = np.asarray(t_s, dtype=np.float64)
    moving = np.abs(np.asarray(values, dtype=np.float64)) >= gate.min_motion
    if not len(t):
        return []
    # A gap too long starts a new stretch: mark the sample after it as a break.
    brk = np.zeros(len(t), dtype=np.bool_)
    if gate.max_age_s is not None:
        brk[1:] = np.diff(t) > gate.max_age_s
    spans: list[tuple[float, float]] = []
    # Loops over the change points only.
    edges = np.flatnonzero(np.diff(np.concatenate([[0], moving.astype(np.int8), [0]])) != 0)
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        cuts = [int(a), *(int(i) for i in np.flatnonzero(brk[a + 1 : b]) + a + 1), int(b)]
        for lo, hi in itertools.pairwise(cuts):
            spans.append((float(t[lo]), float(t[hi - 1])))
    return spans


@dataclass(frozen=True, slots=True)
class Expected:
    """One monitor (or GoTo rule) a probe should raise.

    Attributes:
        skill: The skill.
        primitive: The primitive.
        monitor: The monitor's name (the fault records' ``rule``), or the GoTo rule's window
            parameter for a primitive without monitors (``p1_s``).
        rule: The rule key (``watchdog``), or ``goto``.
        window_s: The rule's own window: how long it may take to raise. [s]
        permanent_after_s: When an episode this long is permanent; None: never. [s]
        gate: The reference a gated rule judges under, or None (it always judges).
    """

    skill: str
    primitive: str
    monitor: str
    rule: str
    window_s: float
    permanent_after_s: float | None = None
    gate: Gate | None = None

    @property
    def target(self) -> str:
        """``skill.primitive``."""
        return f"{self.skill}.{self.primitive}"


@dataclass(frozen=True, slots=True)
class Probe:
    """One injected copy: a fault, and what should raise it.

    Attributes:
        name: A file-name-safe id, unique in the campaign.
        fault: The fault.
        expected: The monitors that should raise it (empty: a control).
        recording: Index of the background recording in the campaign.
        fallbacks: Faults to try instead, in order, when this one cannot be injected (a
            control's ``delay`` on a message without a header).
    """

    name: str
    fault: FaultSpec
    expected: tuple[Expected, ...]
    recording: int = 0
    fallbacks: tuple[FaultSpec, ...] = ()

    @property
    def control(self) -> bool:
        """A fault no monitor is expected to raise."""
        return not self.expected


@dataclass(frozen=True, slots=True)
class Unseen:
    """A signal (or field) the profile cannot see: no primitive reads it.

    Attributes:
        signal: ``signal`` or ``signal.field``.
        reason: Why.
    """

    signal: str
    reason: str


@dataclass(frozen=True, slots=True)
class Unplanned:
    """A monitor, or one of its kinds, that no probe tests, and why.

    Attributes:
        skill: The skill.
        primitive: The primitive.
        monitor: The monitor's name.
        rule: Its rule key.
        kind: The fault kind, or ``""`` for the whole monitor.
        reason: Why (``no expectation`` for a rule key the table does not know).
    """

    skill: str
    primitive: str
    monitor: str
    rule: str
    kind: str
    reason: str


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")[:80]


def _fmt(value: float) -> str:
    return f"{value:.9g}"


def _times(span: tuple[float, float], count: int, duration_s: float, at_start: bool) -> list[float]:
    """``count`` start times in seconds spread over ``span``, each leaving ``duration_s``."""
    lo, hi = span
    room = hi - lo - duration_s
    if room <= 0:
        return []
    if at_start:
        return [lo + 0.5] if room > 0.5 else []
    return [round(lo + room * (i + 1) / (count + 1), 1) for i in range(count)]


def _gated_times(
    span: tuple[float, float], moving: Sequence[tuple[float, float]], count: int, duration_s: float
) -> list[float]:
    """Start times for a gated rule's fault: only where its reference moves all along.

    ``count`` times spread over the parts of ``span`` where a fault of ``duration_s`` lies
    inside a moving stretch, `_GATED_PAD_S` from its ends; none where no part is long enough.
    """
    lo, hi = span
    pieces = []
    for a, b in moving:
        first = max(a, lo) + _GATED_PAD_S
        last = min(b, hi) - _GATED_PAD_S - duration_s
        if last >= first + 0.1:  # room for the start's rounding
            pieces.append((first + 0.05, last - 0.05))
    total = sum(b - a for a, b in pieces)
    out = []
    for i in range(count if pieces else 0):
        q = total * (i + 1) / (count + 1)
        for a, b in pieces:
            if q <= b - a:
                out.append(round(a + q, 1))
                break
            q -= b - a
    return sorted(set(out))


def _gate_of(mon_refs: Mapping[str, tuple[str, str]], params: Mapping[str, float]) -> Gate | None:
    """The gate of a monitor with a ``reference`` and ``min_motion``, else None."""
    ref = mon_refs.get("reference")
    min_motion = params.get("min_motion")
    if ref is None or min_motion is None:
        return None
    max_age = params.get("max_age_s")
    return Gate(f"{ref[0]}.{ref[1]}", float(min_motion), None if max_age is None else max_age)


def _field_of(profile: Profile, signal: str, column: str) -> list[str]:
    """The mapped fields a fault must change for ``column`` to change."""
    fields = profile.signals[signal].fields
    if column in fields:
        return [column]
    sources = [f for f in DERIVED_COLUMNS.get(column, ()) if f in fields]
    if column == "east_m" and "lon_deg" in sources:
        return ["lon_deg"]  # east moves with the longitude, north with the latitude
    return sources[:1]


def plan_probes(
    profile: Profile,
    spans: Sequence[tuple[float, float]],
    skill_spans: Sequence[dict[str, tuple[float, float]]],
    times: int = 2,
    present: Sequence[frozenset[str]] | None = None,
    motion: Sequence[Motion] | None = None,
) -> tuple[tuple[Probe, ...], tuple[Unplanned, ...], tuple[Unseen, ...]]:
    """Plan every probe of a campaign over its background recordings.

    Args:
        profile: The profile whose primitives are probed.
        spans: Per recording, its span, first to last message. [s]
        skill_spans: Per recording, the span each skill runs in (its first run; a skill that
            never runs there is absent). [s]
        times: Start times per kind, spread over the span.
        present: Per recording, the signals whose topic it has (None: every one); a fault
            is planned only on a recording that has its signal.
        motion: Per recording, the references of its gated monitors as it has them; a gated
            monitor's probes go only where its reference moves for the whole fault (a
            recording with no samples of it gets none). None, or a reference absent from the
            mapping (a derived column): not known, spread like every other probe.

    Returns:
        The probes, the monitors or kinds no probe tests (with the reason), and the signals
        no primitive reads.
    """
    by_spec: dict[tuple[int, str], list[Expected]] = {}
    specs: dict[tuple[int, str], FaultSpec] = {}
    unplanned: list[Unplanned] = []
    fallbacks: dict[tuple[int, str], tuple[FaultSpec, ...]] = {}

    def has(index: int, signal: str) -> bool:
        return present is None or signal in present[index]

    def add(index: int, text: str, expected: Expected | None) -> None:
        key = (index, text)
        if key not in specs:
            specs[key] = parse_fault(text)
            by_spec[key] = []
        if expected is not None and expected not in by_spec[key]:
            by_spec[key].append(expected)

    for skill_name in profile.skill_order():
        skill = profile.skills[skill_name]
        for prim in skill.primitives:
            if not prim.monitors and prim.name in GOTO_EXPECTATIONS:
                goto = GOTO_EXPECTATIONS[prim.name]
                window = float(skill.params.get(goto.window_param, 5.0))
                duration = max(_MIN_DURATION_S, window + _GOTO_MARGIN_S)
                param = ""
                if goto.param is not None:
                    param = ":" + _fmt(3.0 * float(skill.params.get(goto.param, 1.0)))
                where = goto.signal + (f".{goto.field}" if goto.field else "")
                exp = Expected(skill_name, prim.name, goto.window_param, "goto", window)
                planned = False
                for index, spans_of in enumerate(skill_spans):
                    span = spans_of.get(skill_name)
                    if span is None or not has(index, goto.signal):
                        continue
                    for t in _times(span, times, duration, goto.at_start):
                        add(index, f"{where}:{goto.kind}@{_fmt(t)}+{_fmt(duration)}{param}", exp)
                        planned = True
                if not planned:
                    unplanned.append(
                        Unplanned(
                            skill_name,
                            prim.name,
                            "",
                            "goto",
                            goto.kind,
                            "the skill never runs long enough in the recordings, or none has "
                            f"the topic of {goto.signal}",
                        )
                    )
                continue
            if not prim.monitors:
                reason = "no monitor, and no GoTo rule of that name: nothing to inject against"
                unplanned.append(Unplanned(skill_name, prim.name, "", "", "", reason))
                continue
            for mon in prim.monitors:
                row = expectation(mon.rule)
                if row is None:
                    reason = f"no expectation: the table has no row for rule {mon.rule!r}"
                    unplanned.append(
                        Unplanned(skill_name, prim.name, mon.name, mon.rule, "", reason)
                    )
                    continue
                role = row.role if row.role in mon.refs else next(iter(mon.refs))
                signal, column = mon.refs[role]
                period = period_of(profile, signal)
                window = row.window(mon, period)
                gate = _gate_of(mon.refs, mon.params)
                duration = max(_MIN_DURATION_S, window + _MARGIN_S)
                if gate is not None:  # as short as it may be: the reference moves all along
                    duration = math.ceil((window + _GATED_MARGIN_S) * 10.0) / 10.0
                exp = Expected(
                    skill_name, prim.name, mon.name, mon.rule, window, mon.permanent_after_s, gate
                )
                partner = mon.refs.get("y") if role == "x" else None
                for kind, params_of in row.kinds.items():
                    if gate is not None and partner is not None and kind == "stuck":
                        why = (
                            f"a stuck holds one field; {partner[0]}.{partner[1]} (y) still "
                            "moves, so the value is not frozen: the stale probe freezes it whole"
                        )
                        unplanned.append(
                            Unplanned(skill_name, prim.name, mon.name, mon.rule, kind, why)
                        )
                        continue
                    if kind in ("dropout", "stale", "stuck") and not column:
                        fields: list[str | None] = [None]
                    elif kind == "stale" and partner is not None:
                        fields = [None]  # the whole message repeated: x and y stand still
                    elif not column:
                        # A whole fix: move its latitude (north).
                        fields = list(_field_of(profile, signal, "north_m")) or [None]
                    else:
                        fields = list(_field_of(profile, signal, column))
                    if kind == "dropout":
                        fields = [None]
                    params = params_of(mon, column or "north_m")
                    if params is None or not fields:
                        why = f"no {kind} of this size can be put on {signal}.{column or '*'}"
                        unplanned.append(
                            Unplanned(skill_name, prim.name, mon.name, mon.rule, kind, why)
                        )
                        continue
                    field = fields[0]
                    if field is not None and params and kind in ("jump", "bias"):
                        converted = to_field_units(column or "north_m", field, params[0])
                        if converted is None:
                            why = f"{column} comes from {field}: a {kind} cannot be sized in it"
                            unplanned.append(
                                Unplanned(skill_name, prim.name, mon.name, mon.rule, kind, why)
                            )
                            continue
                        params = (converted, *params[1:])
                    if kind == "jump" and mon.rule == "rate":
                        params = (params[0] * period,)  # one sample's step at ten times the rate
                    where = signal + (f".{field}" if field else "")
                    extra = "".join(":" + _fmt(p) for p in params)
                    planned = False
                    for index, spans_of in enumerate(skill_spans):
                        span = spans_of.get(skill_name)
                        if span is None or not has(index, signal):
                            continue
                        ref = motion[index] if motion is not None else {}
                        if gate is not None and gate.reference in ref:
                            t_ref, v_ref = ref[gate.reference]
                            moving = moving_spans(t_ref, v_ref, gate)
                            starts = _gated_times(span, moving, times, duration)
                        else:
                            starts = _times(span, times, duration, False)
                        for t in starts:
                            add(index, f"{where}:{kind}@{_fmt(t)}+{_fmt(duration)}{extra}", exp)
                            planned = True
                    if not planned:
                        why = "no recording is long enough for the fault's window"
                        if (
                            gate is not None
                            and motion is not None
                            and any(gate.reference in m for m in motion)
                        ):
                            where_ = "this recording" if len(skill_spans) == 1 else "any recording"
                            why = (
                                f"the reference {gate.reference} never exceeds "
                                f"{_fmt(gate.min_motion)} for {_fmt(duration + 2 * _GATED_PAD_S)}"
                                f" s in {where_} while {skill_name} runs: the rule judges "
                                "nothing while it is still"
                            )
                            if not any(len(m.get(gate.reference, _NONE)[0]) for m in motion):
                                why = f"no recording has samples of the reference {gate.reference}"
                        if not any(has(i, signal) for i in range(len(skill_spans))):
                            topic = profile.signals[signal].topic
                            why = f"no recording has the topic of {signal} ({topic})"
                        unplanned.append(
                            Unplanned(skill_name, prim.name, mon.name, mon.rule, kind, why)
                        )
    # Controls: per signal some monitor reads, a kind none of its readers expects.
    read: dict[str, set[str]] = {}
    for skill_name in profile.skill_order():
        for prim in profile.skills[skill_name].primitives:
            for mon in prim.monitors:
                row = EXPECTATIONS.get(mon.rule)
                kinds = set(row.kinds) if row is not None else set()
                for sig, _ in mon.refs.values():
                    read.setdefault(sig, set()).update(kinds)
    for index, span in enumerate(spans):
        for sig in sorted(read):
            if not has(index, sig):
                continue
            controls = [k for k in CONTROL_KINDS if k not in read[sig]]
            if not controls or span[1] - span[0] < 3 * _MIN_DURATION_S:
                continue
            start = round(span[0] + (span[1] - span[0]) * 0.4, 1)
            texts = [
                f"{sig}:{k}@{_fmt(start)}+{_fmt(_MIN_DURATION_S)}"
                + (":0.05" if k == "delay" else "")
                for k in controls
            ]
            add(index, texts[0], None)
            fallbacks[(index, texts[0])] = tuple(parse_fault(t) for t in texts[1:])
    probes = []
    for n, (key, spec) in enumerate(specs.items()):
        index, text = key
        name = f"r{index}_{n:03d}_{_slug(text)}"
        probes.append(Probe(name, spec, tuple(by_spec[key]), index, fallbacks.get(key, ())))
    unseen = []
    for sig_name, mapped in sorted(profile.signals.items()):
        if not fault_targets(profile, sig_name):
            unseen.append(Unseen(sig_name, "no primitive reads the signal (no input, no monitor)"))
            continue
        for field in mapped.fields:
            if not fault_targets(profile, sig_name, field):
                reason = "no monitor reads the field or a column derived from it"
                unseen.append(Unseen(f"{sig_name}.{field}", reason))
    return tuple(probes), tuple(unplanned), tuple(unseen)
