"""The detection report: every shipped simulator scenario audited and compared with its truth.

``python benchmarks/detection.py [--profile zarco|zarco_mission|PATH] [--seeds 0 1 2]
[--out docs/detection.md]``

Each scenario of ``safety_audit.sim.scenario_names()`` is simulated with each seed, written as
MCAP into a temporary directory, audited with the profile and compared with its ground truth by
``safety_audit.sim.compare`` (the functions ``tests/sim/test_truth.py`` judges with). The result
is a Markdown report: one table row per scenario and seed, the differences of each, and a
summary. The report holds no wall-clock time, so the same code and seeds give the same bytes;
progress and timings go to stderr.

The ground truth covers the GoTo skill under the shipped Zarco profile. With the profile of the
skills that run all the time beside GoTo (``zarco_mission``), the truth is the profile-aware
perfect auditor's (``safety_audit.sim.compare.truth_for``): the faults on Localization,
Communication and Energy are judged in a second table, and the supervisor outcome is compared
with that truth's replay. Skills the truth does not cover (another profile's) are listed without
being judged, and then the outcome is not compared.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from safety_audit.detectors import FaultRecord
from safety_audit.model.score import Level
from safety_audit.pipeline import audit, tool_version
from safety_audit.profile import load_profile
from safety_audit.sim import load_scenario, run_scenario, scenario_names, write_recording
from safety_audit.sim.compare import (
    GOTO_SKILL,
    RULE_SLACK_NS,
    FaultMatch,
    ScenarioComparison,
    SkillFaultMatch,
    compare,
)

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def default_out(profile: str) -> Path:
    """docs/detection.md for zarco, docs/detection_<name without zarco_>.md for the others."""
    if profile == "zarco":
        return DOCS / "detection.md"
    stem = Path(profile).stem if profile.endswith((".yaml", ".yml")) else profile
    return DOCS / f"detection_{stem.removeprefix('zarco_')}.md"


def run_one(name: str, seed: int, profile_arg: str) -> ScenarioComparison:
    """Simulate, write, audit and compare one scenario (in a worker process)."""
    profile = load_profile(profile_arg)
    with tempfile.TemporaryDirectory(prefix="detection-") as tmp:
        sim = write_recording(run_scenario(name, seed=seed), Path(tmp) / f"{name}.mcap")
        return compare(sim, audit(sim.path, profile, progress=False))


# --- formatting -------------------------------------------------------------------------------


def _s(t_ns: int | None, t0_ns: int) -> str:
    return "end" if t_ns is None else f"{(t_ns - t0_ns) / 1e9:.1f}"


def _span(raised_ns: int, cleared_ns: int | None, t0_ns: int) -> str:
    return f"{_s(raised_ns, t0_ns)}–{_s(cleared_ns, t0_ns)} s"


def _n(count: int, word: str) -> str:
    return f"{count} {word}" if count == 1 else f"{count} {word}s"


def _level(level: Level | None) -> str:
    return level.name if level is not None else "UNKNOWN"


def _record(d: FaultRecord, t0_ns: int) -> str:
    return (
        f"{d.id} {d.skill}.{d.primitive} {d.rule} {_span(d.raised_ns, d.cleared_ns, t0_ns)} "
        f"({d.persistence.name.lower()}, {d.source.value})"
    )


def _truth(m: FaultMatch, t0_ns: int) -> str:
    t = m.truth
    return (
        f"`{m.key}` (goto {t.goto}, {_span(t.raised_ns, t.cleared_ns, t0_ns)}, "
        f"{t.persistence}, {t.source})"
    )


def _match_difference(m: FaultMatch, t0_ns: int) -> str | None:
    status = m.status
    if status == "found":
        return None
    head = _truth(m, t0_ns)
    if status == "missed":
        if m.true_rule_ns is None and m.truth.cause != "timeout":
            return f"{head}: missed; the paper's rule does not fire on the true motion either"
        return f"{head}: missed"
    if status == "wrong_primitive":
        found = "; ".join(_record(d, t0_ns) for d in m.elsewhere)
        return f"{head}: wrong primitive, detected as {found}"
    hits = "; ".join(_record(d, t0_ns) for d in m.hits)
    latency = m.latency_ns / 1e9 if m.latency_ns is not None else 0.0
    what = "wrong source" if status == "wrong_source" else "wrong persistence"
    return f"{head}: {what}, detected as {hits} (latency {latency:.2f} s)"


def _skill_truth(m: SkillFaultMatch, t0_ns: int) -> str:
    t = m.truth
    return f"`{m.key}` ({_span(t.raised_ns, t.cleared_ns, t0_ns)}, {t.persistence}, {t.source})"


def _skill_match_difference(m: SkillFaultMatch, t0_ns: int) -> str | None:
    status = m.status
    if status == "found":
        return None
    head = _skill_truth(m, t0_ns)
    if status == "missed":
        # A skill match does not compute the rule on the true motion (only GoTo's does).
        return f"{head}: missed"

    def unit(d: FaultRecord) -> str:
        return f" [{d.unit}]" if d.unit is not None else " [no unit]"

    if status == "wrong_unit":
        found = "; ".join(_record(d, t0_ns) + unit(d) for d in m.other_units)
        return f"{head}: wrong unit, detected as {found}"
    hits = "; ".join(_record(d, t0_ns) for d in m.hits)
    latency = m.latency_ns / 1e9 if m.latency_ns is not None else 0.0
    what = "wrong source" if status == "wrong_source" else "wrong persistence"
    return f"{head}: {what}, detected as {hits} (latency {latency:.2f} s)"


def _outcome_text(aborted: bool, at_ns: int | None, mode: str, level: str, t0_ns: int) -> str:
    if aborted and at_ns is not None:
        return f"ABORT at {_s(at_ns, t0_ns)} s, {level}"
    return f"{mode}, {level}"


def outcome_cell(c: ScenarioComparison) -> str:
    """✓ or ✗ with the audit's outcome (and the truth's when they differ)."""
    o = c.outcome
    got = _outcome_text(
        o.aborted, o.abort_t_ns, o.final_mode.value, _level(o.worst_level), c.start_ns
    )
    if not o.compared:
        return f"{got} (not compared)"
    if o.agrees:
        return f"✓ {got}"
    want = _outcome_text(
        o.truth_aborted,
        o.truth_abort_t_ns,
        o.truth_final_mode.value,
        _level(o.truth_worst_level),
        c.start_ns,
    )
    late = o.abort_late_ns
    if late is not None and late > 0:
        return f"✗ {got}; truth {want} (the same abort, {late / 1e9:.1f} s later)"
    return f"✗ {got}; truth {want}"


def differences(c: ScenarioComparison) -> list[str]:
    """What the audit got otherwise than the truth, one line each."""
    out = [d for m in c.faults if (d := _match_difference(m, c.start_ns)) is not None]
    out.extend(
        f"false alarm {_record(d, c.start_ns)}"
        + (
            "; the paper's rule raises it on the true motion too (the environment held it back)"
            if d in c.environmental
            else ""
        )
        for d in c.false_alarms
    )
    out.extend(
        f"UNKNOWN of {primitive} (goto {goto}, {_span(lo, hi, c.start_ns)}) not reported"
        for primitive, goto, lo, hi in c.missed_unknown
    )
    out.extend(
        d for m in c.skill_faults if (d := _skill_match_difference(m, c.start_ns)) is not None
    )
    out.extend(f"false alarm {_record(d, c.start_ns)}" for d in c.skill_false_alarms)
    out.extend(
        f"UNKNOWN of {skill}.{primitive} ({_span(lo, hi, c.start_ns)}) not reported"
        for skill, primitive, lo, hi in c.missed_skill_unknown
    )
    o = c.outcome
    if o.compared and not o.agrees:
        out.append(f"supervisor outcome: {outcome_cell(c).removeprefix('✗ ')}")
        if o.aborted and o.truth_aborted and not o.abort_matches:
            out.append(f"abort: {o.abort_reason} (truth: guard {o.truth_abort_guard})")
    return out


def _levels(c: ScenarioComparison) -> str:
    ordered = sorted(c.worst_levels, key=lambda kv: (kv[0] != GOTO_SKILL, kv[0]))
    if len(ordered) == 1:
        return _level(ordered[0][1])
    return ", ".join(f"{name} {_level(level)}" for name, level in ordered)


def _other(c: ScenarioComparison) -> str:
    if not c.other_skills:
        return "–"
    return "; ".join(
        f"{d.skill}.{d.primitive} {d.rule} {_span(d.raised_ns, d.cleared_ns, c.start_ns)}"
        for d in c.other_skills
    )


def skill_row(c: ScenarioComparison) -> str:
    """One row of the table of the skills that run all the time."""
    detected = [m for m in c.skill_faults if m.hits]
    found = (
        f"{c.skill_count('found')} ({len(detected)}/{sum(m.persistence_ok for m in detected)}/"
        f"{sum(m.source_ok for m in detected)})"
    )
    latency = c.skill_max_latency_ns
    cells = [
        f"`{c.scenario}`",
        str(c.seed),
        str(len(c.skill_faults)),
        found,
        str(c.skill_count("missed")),
        str(c.skill_count("wrong_unit")),
        f"{latency / 1e9:.2f}" if latency is not None else "–",
        _delay(c.skill_max_delay_ns),
        str(len(c.skill_false_alarms)),
        f"{c.skill_false_alarms_per_hour:.1f}",
    ]
    return "| " + " | ".join(cells) + " |"


def _delay(delay_ns: int | None) -> str:
    """A delay past the rule's reference, flagged when beyond the allowed slack."""
    if delay_ns is None:
        return "–"
    text = f"{delay_ns / 1e9:.2f}"
    return f"**{text}**" if delay_ns > RULE_SLACK_NS else text


def row(c: ScenarioComparison, multi_skill: bool) -> str:
    """One table row (``multi_skill``: with the skills the truth does not judge)."""
    detected = c.detected
    found = (
        f"{c.count('found')} ({len(detected)}/{sum(m.persistence_ok for m in detected)}/"
        f"{sum(m.source_ok for m in detected)})"
    )
    missed = str(c.count("missed"))
    if c.count("wrong_primitive"):
        missed += f" (+{c.count('wrong_primitive')} wrong primitive)"
    latency = c.max_latency_ns
    delay = c.max_delay_ns
    cells = [
        f"`{c.scenario}`",
        str(c.seed),
        str(len(c.injected)),
        str(len(c.faults)),
        found,
        missed,
        str(c.count("wrong_source")),
        f"{latency / 1e9:.2f}" if latency is not None else "–",
        _delay(delay),
        str(len(c.false_alarms)),
        f"{c.false_alarms_per_hour:.1f}",
        _levels(c),
        outcome_cell(c),
    ]
    if multi_skill:
        cells.append(_other(c))
    return "| " + " | ".join(cells) + " |"


def summary(comparisons: Sequence[ScenarioComparison]) -> str:
    """The totals, in one paragraph."""
    matches = [m for c in comparisons for m in c.faults]

    def n(status: str) -> int:
        return sum(m.status == status for m in matches)

    alarms = sum(len(c.false_alarms) for c in comparisons)
    hours = sum(c.hours for c in comparisons)
    nominal = [c for c in comparisons if not c.injected]
    nominal_alarms = sum(len(c.false_alarms) for c in nominal)
    nominal_hours = sum(c.hours for c in nominal)
    names = ", ".join(sorted({f"`{c.scenario}`" for c in nominal}))
    latencies = [m.latency_ns for m in matches if m.latency_ns is not None]
    delays = [m.delay_ns for m in matches if m.delay_ns is not None]
    late = sum(d > RULE_SLACK_NS for d in delays)
    compared = [c for c in comparisons if c.outcome.compared]
    text = (
        f"**Summary.** {_n(len(comparisons), 'run')}, "
        f"{_n(sum(len(c.injected) for c in comparisons), 'injected fault occurrence')}, "
        f"{_n(len(matches), 'truth fault')}: {n('found')} found, {n('missed')} missed, "
        f"{n('wrong_primitive')} on the wrong primitive, {n('wrong_source')} with the wrong "
        f"source, {n('wrong_persistence')} with the wrong persistence; "
    )
    if latencies:
        text += f"latency at most {max(latencies) / 1e9:.2f} s; "
    if delays:
        text += (
            f"past the rule's own window at most {max(delays) / 1e9:.2f} s "
            f"({late} later than {RULE_SLACK_NS / 1e9:.0f} s); "
        )
    environmental = sum(len(c.environmental) for c in comparisons)
    text += (
        f"{_n(alarms, 'false alarm')} ({environmental} of them raised by the paper's rule on the "
        f"true motion too) in {hours:.2f} h of missions "
        f"({alarms / hours:.1f} per hour); "
        f"over the nominal missions ({names or 'none'}) {nominal_alarms} in "
        f"{nominal_hours:.2f} h ({nominal_alarms / nominal_hours if nominal_hours else 0.0:.1f} "
        "per hour); "
    )
    if any(c.judged for c in comparisons):
        skill = [m for c in comparisons for m in c.skill_faults]

        def k(status: str) -> int:
            return sum(m.status == status for m in skill)

        skill_alarms = sum(len(c.skill_false_alarms) for c in comparisons)
        skill_latencies = [m.latency_ns for m in skill if m.latency_ns is not None]
        skill_delays = [m.delay_ns for m in skill if m.delay_ns is not None]
        text += (
            f"on the skills that run all the time, {_n(len(skill), 'truth fault')}: "
            f"{k('found')} found, {k('missed')} missed, {k('wrong_unit')} with the wrong unit, "
            f"{k('wrong_source')} with the wrong source, {k('wrong_persistence')} with the "
            "wrong persistence; "
        )
        if skill_latencies:
            text += f"latency at most {max(skill_latencies) / 1e9:.2f} s; "
        if skill_delays:
            skill_late = sum(d > RULE_SLACK_NS for d in skill_delays)
            text += (
                f"past the monitor lag at most {max(skill_delays) / 1e9:.2f} s "
                f"({skill_late} later than {RULE_SLACK_NS / 1e9:.0f} s); "
            )
        text += f"{_n(skill_alarms, 'false alarm')} ({skill_alarms / hours:.1f} per hour); "
    if compared:
        agree = sum(c.outcome.agrees for c in compared)
        text += f"supervisor outcome as the truth's in {agree} of {len(compared)} runs."
    else:
        text += "supervisor outcome not compared (the profile has skills beyond GoTo)."
    return text


def render(
    comparisons: Sequence[ScenarioComparison],
    command: str,
    own_seeds: Sequence[tuple[str, int]],
    profile_name: str,
    profile_source: str,
    profile_sha: str,
    skills: Sequence[str],
) -> str:
    """The whole report."""
    multi = set(skills) != {GOTO_SKILL}
    judged = sorted({s for c in comparisons for s, _ in c.judged})
    unjudged = multi and not all(c.outcome.compared for c in comparisons)
    if judged:
        truth = (
            "The truth is the perfect auditor's fault records on the GoTo primitives (one per "
            "primitive and GoTo a fault impairs, and the /timeout's) and on the primitives of "
            f"the skills that run all the time ({', '.join(judged)}): the records each injected "
            "fault makes, while it lasts, on the receiver, compass, IMU, link, pack or drive "
            "their monitors watch, with the monitors' persistence and chi from the resources "
            "(`safety_audit.sim._truth.perfect_audit_for`); and its supervisor replay with this "
            "profile (`tests/sim/test_mission_truth.py` judges this profile with the same "
            "functions)."
        )
    else:
        truth = (
            "The truth is the perfect auditor's fault records on the GoTo primitives (one per "
            "primitive and GoTo a fault impairs, and the /timeout's), and its supervisor replay "
            "with the shipped `zarco` profile."
        )
    lines = [
        f"# Detection report: profile `{profile_name}`",
        "",
        f"Generated by `{command}` with safety-audit {tool_version()} (profile "
        f"{profile_source}, sha256 {profile_sha[:16]}). Do not edit: regenerate it.",
        "",
        "Every shipped simulator scenario is simulated with each seed, written as MCAP, audited "
        "with the profile (`safety_audit.pipeline.audit`) and compared with its ground truth by "
        "`safety_audit.sim.compare`, the functions `tests/sim/test_truth.py` judges with. " + truth,
        "",
        "- **injected**: fault occurrences the scenario injects; **truth**: the perfect "
        "auditor's fault records.",
        "- **found**: truth faults found with the right primitive, source and persistence; in "
        "brackets, those detected on the right primitive / with the right persistence / with "
        "the right source. A detection matches a truth fault when it is on its primitive, "
        "raised in its GoTo no later than its clearing plus P1 + P2, and not cleared before it "
        "was raised (a /timeout: raised within 20 ms).",
        "- **missed**: no detection on any GoTo primitive in the window (one on another "
        "primitive is counted as *wrong primitive*); **wrong source**: detected on the right "
        "primitive, never with the truth's source.",
        "- **max latency**: the largest delay from the truth's raise to the first matching "
        "detection.",
        "- **past the rule**: the largest delay of the first matching detection past the "
        "moment the primitive's own rule can first be expected to fire: for a fault of the "
        "motion (a thruster, the software, the link's failsafe, the battery) when the paper's "
        "rule first fires on the simulator's true motion (P1 of no progress, P2 above the "
        "acceleration limit); for a sensor fault, which the true motion does not show, one "
        "window after the primitive can first see it (its raise, or its next phase's start). "
        "In bold when later than 1 s: the rule's window plus 1 s is the budget.",
        "- **false alarms**: detections on GoTo primitives (not /timeout) that no truth fault "
        "explains; **FA/h**: per hour of mission.",
        "- **worst level**: the audit's worst level"
        + (" per skill" if multi else " of GoTo")
        + " over the recording (UNKNOWN: never fully assessed).",
    ]
    if unjudged:
        lines += [
            "- **outcome**: the audit's supervisor outcome, *not compared*: the profile has "
            f"skills beyond GoTo ({', '.join(s for s in skills if s != GOTO_SKILL)}), which the "
            "ground truth does not cover, and its supervisor sums every skill's score.",
            "- **other skills**: what the detectors of those skills found, not judged "
            "(seconds since the recording's start).",
        ]
    else:
        lines.append(
            "- **outcome**: ✓ when the audit's supervisor ends in the truth's mode with the "
            "truth's worst level"
            + (" (the worst over every skill)" if multi else "")
            + ", and aborts (or not) at the same millisecond by the same guard; ✗ gives both "
            "(and how much later the audit aborted, where it is the same abort: the truth "
            "raises a fault at its onset, a rule after its window)."
        )
    if judged:
        lines += [
            "- **skills that run all the time** (second table): **truth**: the perfect "
            "auditor's records on their primitives, one per unit a fault takes out (a "
            "disagreement of two units has none); **found**: with the truth's unit, source and "
            "persistence; in brackets, those detected with the truth's unit / with the right "
            "persistence / with the right source. A detection matches a truth record when it "
            "is on its primitive, raised no later than its clearing plus the primitive's "
            "monitor lag (a watchdog's silence plus a period; else confirm_s, max_age_s and a "
            "period), and not cleared before it was raised. **wrong unit**: detected on the "
            "primitive only with another unit, or a unit where the truth has none (or none "
            "where it has one); **false alarms**: detections on those primitives no truth "
            "record of a compatible unit explains.",
        ]
    seeds = sorted({c.seed for c in comparisons})
    differ = [(name, own) for name, own in own_seeds if own not in seeds]
    note = (
        "The seeds replace each scenario file's own, with which `tests/sim/test_truth.py` runs "
        "them; "
        + (
            "they differ for "
            + ", ".join(f"`{name}` (own seed {own})" for name, own in differ)
            + ", so its rows may differ from the tests' `KNOWN_GAPS`."
            if differ
            else "they are the same for every scenario here."
        )
    )
    lines += [
        "",
        "Times are seconds since the recording's first message; GoTos are 0-based. " + note,
        "",
    ]
    header = [
        "scenario",
        "seed",
        "injected",
        "truth",
        "found",
        "missed",
        "wrong source",
        "max latency [s]",
        "past the rule [s]",
        "false alarms",
        "FA/h",
        "worst level",
        "outcome",
    ]
    if unjudged:
        header.append("other skills")
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "|".join("---" for _ in header) + "|")
    lines.extend(row(c, unjudged) for c in comparisons)
    if judged:
        skill_header = [
            "scenario",
            "seed",
            "truth",
            "found",
            "missed",
            "wrong unit",
            "max latency [s]",
            "past the lag [s]",
            "false alarms",
            "FA/h",
        ]
        lines += [
            "",
            f"Skills that run all the time ({', '.join(judged)}):",
            "",
            "| " + " | ".join(skill_header) + " |",
            "|" + "|".join("---" for _ in skill_header) + "|",
        ]
        lines.extend(skill_row(c) for c in comparisons)
    lines += ["", summary(comparisons), "", "## Differences", ""]
    for c in comparisons:
        diffs = differences(c)
        lines.append(f"### `{c.scenario}`, seed {c.seed}")
        lines.append("")
        lines.extend([f"- {d}" for d in diffs] or ["None."])
        lines.append("")
    return "\n".join(lines)


def _command(profile: str, seeds: Sequence[int], out: Path, scenarios: Sequence[str] | None) -> str:
    try:
        shown = out.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        shown = str(out)
    words = ["python benchmarks/detection.py", "--profile", profile, "--seeds"]
    words += [str(s) for s in seeds]
    if scenarios:
        words += ["--scenarios", *scenarios]
    return " ".join([*words, "--out", shown])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument(
        "--profile",
        default="zarco",
        help="a shipped profile's name (zarco, zarco_mission) or a profile YAML file",
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="noise seeds")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the report (default docs/detection.md for zarco, docs/detection_mission.md for "
        "zarco_mission)",
    )
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument(
        "--scenarios", nargs="+", default=None, help="only these scenarios (default: all)"
    )
    args = parser.parse_args(argv)
    profile = load_profile(args.profile)
    out: Path = args.out if args.out is not None else default_out(args.profile)
    names = tuple(args.scenarios) if args.scenarios else scenario_names()
    jobs = [(name, seed) for name in names for seed in args.seeds]
    print(
        f"{len(jobs)} runs ({len(names)} scenarios x {len(args.seeds)} seeds), profile "
        f"{profile.name}, {args.workers} workers",
        file=sys.stderr,
    )
    began = time.perf_counter()
    results: dict[tuple[str, int], ScenarioComparison] = {}
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = {
            pool.submit(run_one, name, seed, args.profile): (name, seed) for name, seed in jobs
        }
        for done, future in enumerate(as_completed(futures), start=1):
            name, seed = futures[future]
            c = future.result()
            results[name, seed] = c
            print(
                f"[{done:>2}/{len(jobs)}] {name} seed {seed}: {c.count('found')}/{len(c.faults)} "
                f"found, {len(c.false_alarms)} false alarms "
                f"({time.perf_counter() - began:.0f} s)",
                file=sys.stderr,
            )
    comparisons = [results[job] for job in jobs]
    text = render(
        comparisons,
        _command(args.profile, args.seeds, out, args.scenarios),
        [(name, load_scenario(name).seed) for name in names],
        profile.name,
        profile.source,
        profile.sha256,
        profile.skill_order(),
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n", encoding="utf-8")
    print(f"wrote {out} in {time.perf_counter() - began:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
