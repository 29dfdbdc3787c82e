"""An injection campaign: what a profile catches on the user's own nominal recordings.

``safety-audit profile check RECORDING... -o DIR`` (`run_campaign`) audits each untouched
recording (its faults are the background's false alarms), plans for every primitive and
monitor of the profile the fault kinds that should raise it at a few times (`_plan`, from the
expectation table `_expect.EXPECTATIONS`, one row per rule key), and a control per signal (a
kind no reader expects); writes each probe as an injected copy with its truth
(``DIR/recordings``: a labelled corpus ``tune`` reads), audits the copies on the batch's pool
or a Dask cluster (``DIR/audits``), and judges each against its probe (`_judge`). The result,
`Coverage`, is rendered by ``reports`` as ``coverage.html`` and ``coverage.json``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from safety_audit.batch import run_batch
from safety_audit.campaign._expect import (
    EXPECTATIONS,
    GOTO_EXPECTATIONS,
    Expectation,
    expectation,
    known_rules,
)
from safety_audit.campaign._judge import SLACK_S, Outcome, judge
from safety_audit.campaign._plan import (
    Expected,
    Gate,
    Motion,
    Probe,
    Unplanned,
    Unseen,
    moving_spans,
    plan_probes,
)
from safety_audit.detectors import FaultRecord
from safety_audit.errors import (
    ConfigError,
    LogReadError,
    OutputError,
    SafetyAuditError,
    one_line,
)
from safety_audit.inject import inject, truth_path
from safety_audit.outputs import write_text
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import Profile
from safety_audit.readers import IntegrityKind, TypesArg, open_log, resolve_types
from safety_audit.tables import as_numbers

__all__ = [
    "EXPECTATIONS",
    "GOTO_EXPECTATIONS",
    "SLACK_S",
    "Background",
    "CampaignPlan",
    "Cell",
    "Coverage",
    "Expectation",
    "Expected",
    "Gate",
    "Motion",
    "Outcome",
    "Probe",
    "ProbeResult",
    "Unplanned",
    "Unseen",
    "expectation",
    "known_rules",
    "moving_spans",
    "plan_campaign",
    "plan_probes",
    "run_campaign",
]

MAX_PROBES = 2000
"""The most probes one campaign runs."""

_DAMAGE = frozenset({IntegrityKind.UNREADABLE, IntegrityKind.TRUNCATED})
"""Integrity findings that make a recording unfit to copy (as for ``inject``)."""


@dataclass(frozen=True, slots=True)
class Background:
    """One untouched recording of the campaign.

    Attributes:
        path: The recording.
        format: ``mcap``, ``ros2`` or ``ros1``.
        duration_s: First to last message. [s]
        false_alarms: ``skill.primitive/rule@t`` of every fault its audit raises (none is
            injected there). [s]
    """

    path: Path
    format: str
    duration_s: float
    false_alarms: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class ProbeResult:
    """One injected copy and what its audit did.

    Attributes:
        probe: The probe.
        copy: The injected recording, or None when it could not be injected.
        outcomes: Per expected monitor.
        unexpected: Faults in its window no expected monitor explains (a control's alarms).
        error: Why it was not injected or audited, or None.
    """

    probe: Probe
    copy: Path | None
    outcomes: tuple[Outcome, ...]
    unexpected: tuple[str, ...]
    error: str | None = None


@dataclass(frozen=True, slots=True)
class Cell:
    """One primitive and fault kind over every probe of it.

    Attributes:
        target: ``skill.primitive``.
        kind: The fault kind.
        monitors: The monitors probed.
        probes: Outcomes counted.
        detected: Of them, detected within the window (late ones not).
        late: Detected past the window.
        unknown: Marked UNKNOWN instead.
        max_delay_s: The largest delay of a detection, or None. [s]
        window_s: The largest rule window of the monitors probed. [s]
        sources: The sources the detections gave.
        source_ok: Every detection gave the injected source (hardware).
        persistence_ok: Every detection gave the truth's persistence.
        reasons: Why the misses (and late or UNKNOWN ones) were, distinct.
    """

    target: str
    kind: str
    monitors: tuple[str, ...]
    probes: int
    detected: int
    late: int
    unknown: int
    max_delay_s: float | None
    window_s: float
    sources: tuple[str, ...]
    source_ok: bool
    persistence_ok: bool
    reasons: tuple[str, ...]

    @property
    def status(self) -> str:
        """``detected`` (every probe), ``partial``, ``late``, ``unknown`` or ``missed``."""
        if self.detected == self.probes:
            return "detected"
        if self.detected:
            return "partial"
        if self.late:
            return "late"
        if self.unknown:
            return "unknown"
        return "missed"


@dataclass(frozen=True, slots=True)
class Coverage:
    """What a campaign found: the coverage report's data.

    Attributes:
        profile: The profile's name.
        profile_source: Where it came from.
        backgrounds: The untouched recordings.
        results: Every probe, in plan order.
        cells: Per primitive and kind, in the profile's order.
        unplanned: Monitors or kinds no probe tests, with the reason.
        unseen: Signals and fields no primitive reads.
        primitives: Every ``skill.primitive`` of the profile, in order.
        times: Start times per kind.
        seconds: Wall time of the campaign. [s]
    """

    profile: str
    profile_source: str
    backgrounds: tuple[Background, ...]
    results: tuple[ProbeResult, ...]
    cells: tuple[Cell, ...]
    unplanned: tuple[Unplanned, ...]
    unseen: tuple[Unseen, ...]
    primitives: tuple[str, ...]
    times: int
    seconds: float

    @property
    def blind(self) -> tuple[str, ...]:
        """Primitives no fault kind was detected on (late counts; UNKNOWN does not)."""
        seen = {c.target for c in self.cells if c.detected or c.late}
        return tuple(p for p in self.primitives if p not in seen)

    @property
    def controls(self) -> tuple[ProbeResult, ...]:
        """The control probes."""
        return tuple(r for r in self.results if r.probe.control)


def _truth_text(copy: Path, probe: Probe) -> str:
    """The copy's label CSV: one row per expected primitive, or a ``none`` row (a control)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(("recording", "target", "start_s", "end_s", "persistence", "source", "note"))
    fault = probe.fault
    note = f"injected {fault.text}"
    targets = sorted({e.target for e in probe.expected})
    if not targets:
        writer.writerow((copy.name, "none", "", "", "", "", note + " (control)"))
    for target in targets:
        row = (copy.name, target, f"{fault.start_s:g}", f"{fault.end_s:g}", "", "hardware", note)
        writer.writerow(row)
    return buffer.getvalue()


def _suffix(path: Path, fmt: str) -> str:
    if fmt == "ros2":
        return ""
    return path.suffix if path.suffix else {"mcap": ".mcap", "ros1": ".bag"}.get(fmt, "")


def _spans(
    result_runs: Sequence[tuple[str, float, float | None]], end_s: float
) -> dict[str, tuple[float, float]]:
    spans: dict[str, tuple[float, float]] = {}
    for skill, start, stop in result_runs:
        if skill not in spans:
            spans[skill] = (start, end_s if stop is None else stop)
    return spans


@dataclass(frozen=True, slots=True)
class CampaignPlan:
    """The campaign before anything is injected: its backgrounds and its probes.

    Attributes:
        backgrounds: The untouched recordings.
        baselines: Per background, its audit's faults, times since its start (no /timeout).
        probes: Every probe, in plan order.
        unplanned: Monitors or kinds no probe tests, with the reason.
        unseen: Signals and fields no primitive reads.
        motion: Per background, the references of the gated monitors as it has them (times
            since its start). [s]
    """

    backgrounds: tuple[Background, ...]
    baselines: tuple[tuple[FaultRecord, ...], ...]
    probes: tuple[Probe, ...]
    unplanned: tuple[Unplanned, ...]
    unseen: tuple[Unseen, ...]
    motion: tuple[Motion, ...] = ()


def _references(profile: Profile) -> tuple[tuple[str, str], ...]:
    """``(signal, column)`` of every gated monitor's reference, in the profile's order."""
    refs: dict[tuple[str, str], None] = {}
    for skill_name in profile.skill_order():
        for prim in profile.skills[skill_name].primitives:
            for mon in prim.monitors:
                if "reference" in mon.refs and "min_motion" in mon.params:
                    refs[mon.refs["reference"]] = None
    return tuple(refs)


def _motion(result: AuditResult, refs: Sequence[tuple[str, str]]) -> Motion:
    """The references as the recording has them; a derived column (not a field) is left out."""
    out: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]] = {}
    t0 = result.recording.start_ns
    for signal, column in refs:
        frame = result.signals.frames.get(signal)
        if frame is None:  # no topic: no motion to judge under
            out[f"{signal}.{column}"] = (np.zeros(0), np.zeros(0))
        elif column in frame:
            t = (frame.t_ns - t0) / 1e9
            v = as_numbers(frame[column])
            out[f"{signal}.{column}"] = (np.asarray(t, dtype=np.float64), v)
    return out


def plan_campaign(
    recordings: Sequence[Path],
    profile: Profile,
    *,
    times: int = 2,
    types: TypesArg = None,
    progress: Callable[[str], None] | None = None,
) -> CampaignPlan:
    """Audit each untouched recording and plan the campaign's probes over them.

    Raises:
        ConfigError: No recording, or ``times`` out of range (1 to 10).
        LogReadError: A recording cannot be read, or is damaged (truncated, unreadable parts):
            the copies would be whole where it is not.
    """
    if not recordings:
        raise ConfigError("profile check needs at least one recording")
    if not 1 <= times <= 10:
        msg = f"--times must be 1 to 10, got {times}"
        raise ConfigError(msg)
    say = progress or (lambda _line: None)
    user = resolve_types(profile.types, types)
    backgrounds: list[Background] = []
    baselines: list[list[FaultRecord]] = []
    spans: list[tuple[float, float]] = []
    skill_spans: list[dict[str, tuple[float, float]]] = []
    present: list[frozenset[str]] = []
    motion: list[Motion] = []
    refs = _references(profile)
    for path in recordings:
        with open_log(Path(path), types=user) as source:
            damage = [i for i in source.integrity if i.kind in _DAMAGE]
            topics = set(source.topics)
        present.append(frozenset(n for n, sig in profile.signals.items() if sig.topic in topics))
        if damage:  # the copies would be whole where the recording is not
            first = damage[0]
            msg = f"{path}: damaged ({first.kind.value}: {first.detail}); a campaign needs it whole"
            raise LogReadError(one_line(msg, 400))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = audit(Path(path), profile, progress=False, types=user)
        t0 = result.recording.start_ns
        end_s = (result.recording.end_ns - t0) / 1e9
        runs = [
            (r.skill, (r.start_ns - t0) / 1e9, None if r.end_ns is None else (r.end_ns - t0) / 1e9)
            for r in result.detection.runs
        ]
        base = [
            FaultRecord(
                f.id,
                f.skill,
                f.primitive,
                f.rule,
                f.persistence,
                f.source,
                f.raised_ns - t0,
                None if f.cleared_ns is None else f.cleared_ns - t0,
            )
            for f in result.detection.faults
            if f.rule != "timeout"
        ]
        alarms = tuple(f"{f.skill}.{f.primitive}/{f.rule}@{f.raised_ns / 1e9:.1f}" for f in base)
        backgrounds.append(Background(Path(path), result.recording.format, end_s, alarms))
        baselines.append(base)
        spans.append((0.0, end_s))
        skill_spans.append(_spans(runs, end_s))
        motion.append(_motion(result, refs))
        say(f"background {Path(path).name}: {end_s:.1f} s, {len(alarms)} false alarm(s)")
    probes, unplanned, unseen = plan_probes(profile, spans, skill_spans, times, present, motion)
    return CampaignPlan(
        tuple(backgrounds),
        tuple(tuple(b) for b in baselines),
        probes,
        unplanned,
        unseen,
        tuple(motion),
    )


def run_campaign(
    recordings: Sequence[Path],
    profile: Profile,
    out_dir: Path,
    *,
    times: int = 2,
    seed: int = 0,
    jobs: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[str], None] | None = None,
    types: TypesArg = None,
) -> Coverage:
    """Run an injection campaign over nominal recordings and judge every probe.

    Args:
        recordings: The user's nominal recordings (MCAP files, ROS 2 or ROS 1 bags).
        profile: The profile whose primitives are probed.
        out_dir: The campaign's folder: ``recordings/`` (the copies and their truths) and
            ``audits/`` (the batch's results) are made in it.
        times: Start times per kind and monitor (1 to 10).
        seed: Seed of the injections' draws.
        jobs: Local workers of the batch (None: the CPUs available).
        scheduler: A Dask scheduler's address to audit the copies on instead.
        progress: Called with one line per step (for stderr).
        types: Message definitions for types the recordings carry none of.

    Raises:
        ConfigError: No recording, ``times`` out of range, a recording the profile cannot
            audit, or too many probes.
        LogReadError: A recording cannot be read.
        OutputError: The folder cannot be written, or holds a campaign already.
    """
    began = time.perf_counter()
    say = progress or (lambda _line: None)
    user = resolve_types(profile.types, types)
    out_dir = Path(out_dir)
    copies_dir = out_dir / "recordings"
    audits_dir = out_dir / "audits"
    for folder in (copies_dir, audits_dir):
        if folder.is_dir() and any(folder.iterdir()):
            # Old copies would stay in the corpus tune reads, beside the new ones.
            msg = (
                f"-o {out_dir}: {folder.name}/ holds a campaign already (remove it, or another -o)"
            )
            raise OutputError(msg, usage=True)
    plan = plan_campaign(recordings, profile, times=times, types=user, progress=say)
    backgrounds, baselines = plan.backgrounds, plan.baselines
    planned, unplanned, unseen = plan.probes, plan.unplanned, plan.unseen
    probes = list(planned)
    if len(probes) > MAX_PROBES:
        msg = f"the campaign plans {len(probes)} probes, more than {MAX_PROBES}; give fewer --times"
        raise ConfigError(msg)
    try:
        copies_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f"{copies_dir}: could not create the folder: {err.strerror or err}"
        raise OutputError(msg) from err
    copies: dict[str, Path] = {}
    errors: dict[str, str] = {}
    for n, probe in enumerate(probes, start=1):
        src = backgrounds[probe.recording]
        copy = copies_dir / (probe.name + _suffix(src.path, src.format))
        tried: list[str] = []
        chosen = probe
        for fault in (probe.fault, *probe.fallbacks):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    inject(src.path, copy, [fault], profile, seed=seed, types=user)
            except SafetyAuditError as err:
                tried.append(one_line(str(err), 300))
                continue
            if fault is not probe.fault:  # a control's fallback: the probe is the one injected
                chosen = dataclasses.replace(probe, fault=fault, fallbacks=())
                probes[n - 1] = chosen
            break
        else:
            errors[probe.name] = "; ".join(tried)[:400]
            continue
        write_text(truth_path(copy), _truth_text(copy, chosen))
        copies[chosen.name] = copy
        if n % 10 == 0 or n == len(probes):
            say(f"injected {n}/{len(probes)}")
    docs: dict[str, dict[str, object]] = {}
    if copies:
        batch = run_batch(
            sorted(copies.values()),
            audits_dir,
            profile,
            jobs=jobs,
            scheduler=scheduler,
            types=user,
            html=False,  # nobody reads a copy's report: the JSON is judged
        )
        by_path = {Path(r.path).resolve(): r for r in batch.rows}
        for name, copy in copies.items():
            row = by_path.get(copy.resolve())
            if row is None or row.json is None:
                errors[name] = one_line(row.error or "not audited", 300) if row else "not audited"
                continue
            docs[name] = json.loads((audits_dir / row.json).read_text(encoding="utf-8"))
    results = []
    for probe in probes:
        doc = docs.get(probe.name)
        if doc is None:
            why = errors.get(probe.name, "not audited")
            outcomes = tuple(
                Outcome(e, "not_injected", None, (), (), (), "intermittent", why)
                for e in probe.expected
            )
            results.append(ProbeResult(probe, None, outcomes, (), why))
            continue
        outcomes, unexpected = judge(
            probe, doc, baselines[probe.recording], plan.motion[probe.recording]
        )
        results.append(ProbeResult(probe, copies[probe.name], outcomes, unexpected))
    primitives = tuple(
        f"{s}.{p.name}" for s in profile.skill_order() for p in profile.skills[s].primitives
    )
    return Coverage(
        profile=profile.name,
        profile_source=profile.source,
        backgrounds=tuple(backgrounds),
        results=tuple(results),
        cells=_cells(results, primitives),
        unplanned=unplanned,
        unseen=unseen,
        primitives=primitives,
        times=times,
        seconds=time.perf_counter() - began,
    )


def _cells(results: Sequence[ProbeResult], primitives: Sequence[str]) -> tuple[Cell, ...]:
    grouped: dict[tuple[str, str], list[Outcome]] = {}
    for r in results:
        for o in r.outcomes:
            grouped.setdefault((o.expected.target, r.probe.fault.kind), []).append(o)
    order = {p: i for i, p in enumerate(primitives)}
    cells = []
    for (target, kind), outs in sorted(
        grouped.items(), key=lambda kv: (order.get(kv[0][0], 0), kv[0][1])
    ):
        hits = [o for o in outs if o.status in ("detected", "late")]
        delays = [o.delay_s for o in hits if o.delay_s is not None]
        cells.append(
            Cell(
                target=target,
                kind=kind,
                monitors=tuple(dict.fromkeys(o.expected.monitor for o in outs)),
                probes=len(outs),
                detected=sum(o.status == "detected" for o in outs),
                late=sum(o.status == "late" for o in outs),
                unknown=sum(o.status == "unknown" for o in outs),
                max_delay_s=max(delays) if delays else None,
                window_s=max(o.expected.window_s for o in outs),
                sources=tuple(sorted({s for o in hits for s in o.sources})),
                source_ok=all(o.source_ok for o in hits),
                persistence_ok=all(o.persistence_ok for o in hits),
                reasons=tuple(dict.fromkeys(o.reason for o in outs if o.reason)),
            )
        )
    return tuple(cells)
