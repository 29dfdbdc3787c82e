"""Stage two of the report, on paper: report data rendered into a paginated PDF.

The PDF has the HTML report's sections, in the same order and under the same headings, with the
same figures drawn as vector graphics: each figure's drawing function (see ``_figures``) draws
into the page itself, its constrained layout confined to a rectangle of the figure's size.
Text, tables and the verdict banner are laid out by the small flow layout of ``_pdf_layout``
over landscape A4 pages drawn with matplotlib's PDF backend, so no dependency beyond the one the
figures need. This module holds the sections; the engine knows nothing of audits.

Recorded text is untrusted here too. Nothing needs escaping in a PDF, but a string must not
break the layout: the engine cleans and wraps every string it draws (see ``_pdf_layout``).

The bytes are deterministic: no creation date, a fixed creator and producer, fonts embedded as
subset TrueType, and the timestamp shown is the one the HTML report shows.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.reports._data import NOT_RUN, UNKNOWN, RunTime, recording_span, run_time
from safety_audit.reports._format import display, factor_label, fmt
from safety_audit.reports._pdf_layout import MUTED, Cell, Col, Flow

if TYPE_CHECKING:
    from safety_audit.reports._data import ReportData, SkillView
    from safety_audit.reports._figures import FigureSpec

__all__ = ["render_pdf"]

_BANNERS = {
    "abort": ("#fdecec", "#b3141b", "#b3141b"),
    "ok": ("#e8f5eb", "#1f7a33", "#1f7a33"),
    "unassessable": ("#fff4d6", "#c08a00", "#8a5a00"),
    "nothing": ("#ececec", "#555555", "#333333"),
}
"""Verdict banner: background, bar and headline colours, as the HTML stylesheet has them."""

MODE_TEXT = {
    "NORMAL": "#ffffff",
    "FAULT": "#222222",
    "ASSESSMENT": "#0b2540",
    "RECONFIGURING": "#ffffff",
    "ABORT": "#ffffff",
}


def _level(level: str) -> Cell:
    from safety_audit.reports._figures import BAND_COLOURS, BAND_TEXT  # noqa: PLC0415

    if level == NOT_RUN:
        return Cell("not run", "#ffffff", "#555555", True)
    return Cell(level, BAND_COLOURS.get(level, "#e6e6e6"), BAND_TEXT.get(level, "#333333"), True)


def _mode(mode: str) -> Cell:
    from safety_audit.reports._figures import MODE_COLOURS  # noqa: PLC0415

    return Cell(mode, MODE_COLOURS.get(mode, "#9e9e9e"), MODE_TEXT.get(mode, "#ffffff"), True)


# --- the report's sections, in the HTML report's order ---------------------------------------


def _verdict(flow: Flow, data: ReportData) -> None:
    v, p = data.verdict, data.provenance
    worst = v.worst_level
    if v.nothing_assessed:
        worst += " (nothing assessed: cannot tell)"
    elif worst == UNKNOWN:
        worst += " (missing data is not safety)"
    facts = [("Worst level", worst)]
    if v.not_run:
        facts.append(("Not run", ", ".join(v.not_run)))
    facts += [
        ("Final mode", f"{v.final_mode}, on no data" if v.nothing_assessed else v.final_mode),
        (
            "Recording",
            f"{p.recording_path} ({p.recording_format}, {fmt(data.mission.duration_s)} s)",
        ),
    ]
    if v.status == "abort":
        task = f" (task {v.abort_task})" if v.abort_task else ""
        sub = [f"The fault supervisor would have aborted the mission{task}: {v.abort_reason}"]
        flow.banner(f"ABORT at {fmt(v.abort_t_s)} s", sub, facts, _BANNERS["abort"])
    elif v.status == "ok":
        sub = [
            "The fault supervisor would not have aborted the mission, and every skill was "
            "assessed over the whole recording."
        ]
        flow.banner("No abort", sub, facts, _BANNERS["ok"])
    elif v.nothing_assessed:
        first = (
            "No skill could be assessed at any time: this report says nothing about the "
            "mission's safety. No score, no level and no mode below is a finding of safety:"
        )
        sub = [first, *(f"\N{BULLET} {reason}" for reason in v.not_assessed)]
        flow.banner("CANNOT TELL: NOTHING ASSESSED", sub, facts, _BANNERS["nothing"])
    else:
        first = (
            "No abort was found in the parts that could be assessed, but missing data is "
            "not safety:"
        )
        sub = [first, *(f"\N{BULLET} {reason}" for reason in v.not_assessed)]
        flow.banner("NOT FULLY ASSESSABLE", sub, facts, _BANNERS["unassessable"])
    if v.status == "abort" and not v.assessable:
        sub = [
            "Parts of the recording could not be assessed; there, the absence of a finding "
            "means nothing:",
            *(f"\N{BULLET} {reason}" for reason in v.not_assessed),
        ]
        flow.banner("NOT FULLY ASSESSABLE", sub, [], _BANNERS["unassessable"])


def _integrity(flow: Flow, data: ReportData) -> None:
    flow.heading("Data integrity")
    if data.integrity:
        flow.para(
            f"{len(data.integrity)} finding(s). Times are seconds since the recording's first "
            "message."
        )
        flow.table(
            [
                Col("Kind", 1.2),
                Col("Topic", 2.4, mono=True),
                Col("Start [s]", 0.9, "right"),
                Col("End [s]", 0.9, "right"),
                Col("Duration [s]", 1.0, "right"),
                Col("Detail", 4.0),
            ],
            [
                [
                    i.kind,
                    i.topic or "(whole file)",
                    fmt(i.start_t_s),
                    fmt(i.end_t_s),
                    fmt(i.duration_s),
                    i.detail,
                ]
                for i in data.integrity
            ],
        )
    else:
        flow.para(
            "No integrity issue: no gaps, reordering, clock disagreements, decode errors or "
            "missing topics were found.",
            colour="#1f7a33",
            bold=True,
        )
    if data.clocks:
        flow.heading("Clocks", 3)
        stamps = {c.stamp for c in data.clocks}
        clock = "header stamp" if "header" in stamps else "log time"
        uniform = f" Here every signal is timed by its {clock}." if len(stamps) == 1 else ""
        flow.para(
            "The clock each signal's samples are timed by: the recording's log time or the "
            f"message's header stamp (the profile's stamp chooses).{uniform}"
        )
    if data.clocks and len({c.stamp for c in data.clocks}) > 1:
        flow.table(
            [Col("Signal", 2.0, mono=True), Col("Topic", 3.4, mono=True), Col("Clock", 1.6)],
            [
                [c.signal, c.topic, "header stamp" if c.stamp == "header" else "log time"]
                for c in data.clocks
            ],
        )
    if data.unknown:
        flow.heading("UNKNOWN intervals", 3)
        flow.para(
            'Primitives whose inputs were missing or stale; they are never counted as "no fault".'
        )
        flow.table(
            [
                Col("Skill", 1.2),
                Col("Primitive", 1.6),
                Col("Start [s]", 0.9, "right"),
                Col("End [s]", 0.9, "right"),
                Col("Reason", 5.0),
            ],
            [
                [u.skill, u.primitive, fmt(u.start_t_s), fmt(u.end_t_s), u.reason]
                for u in data.unknown
            ],
        )


def _mission(flow: Flow, data: ReportData) -> None:
    m = data.mission
    flow.heading("Mission")
    distance = (
        f"{fmt(m.distance_m, 1)} m, along {m.distance_source}"
        if m.distance_m is not None
        else "unknown: the recording has no position track"
    )
    flow.kv(
        [
            ("Duration", f"{fmt(m.duration_s)} s"),
            ("Distance", distance),
            ("Tasks", "; ".join(f"{t.name} ({', '.join(t.skills)})" for t in data.tasks)),
            ("Skill runs", str(len(m.runs))),
            ("Topics", str(len(m.topics))),
        ]
    )
    flow.table(
        [
            Col("Skill", 1.1),
            Col("Task", 1.1),
            Col("#", 0.4, "right"),
            Col("Start [s]", 0.9, "right"),
            Col("End [s]", 0.9, "right"),
            Col("Duration [s]", 1.0, "right"),
            Col("Result", 1.0),
            Col("Parameters", 4.2, mono=True),
        ],
        [
            [
                r.skill,
                r.task,
                str(r.index),
                fmt(r.start_t_s),
                fmt(r.end_t_s),
                fmt(r.end_t_s - r.start_t_s) if r.end_t_s is not None else "(running at the end)",
                r.result or "(none logged)",
                ", ".join(f"{name}={display(value)}" for name, value in r.params),
            ]
            for r in m.runs
        ],
        empty="No skill execution was found in the mission events.",
    )
    if m.topics:
        flow.heading(f"Topics in the recording ({len(m.topics)})", 4)
        flow.table(
            [
                Col("Topic", 4.0, mono=True),
                Col("Type", 4.0, mono=True),
                Col("Messages", 1.0, "right"),
            ],
            [[t.topic, t.msgtype, str(t.count)] for t in m.topics],
        )


def _trajectory(flow: Flow, data: ReportData, specs: dict[str, FigureSpec]) -> None:
    intro = (
        "The path in metres east and north: odometry and each GNSS receiver, with a marker "
        "where the supervisor's mode changed (coloured by the mode it entered) and a cross "
        f"where a fault rose (coloured by its level). {data.trajectory.note}"
    )
    caption = (
        "Trajectory, east [m] against north [m], equal scales. Markers are placed on "
        f"{data.trajectory.reference} at the event's time."
    )
    if "map" in specs:
        flow.keep_with_figure(64.0, specs["map"], caption)
    flow.heading("Trajectory")
    if "map" not in specs:
        flow.para(
            "The recording has no position track (no odometry pose and no GNSS fix the profile "
            "maps), so there is no map.",
            colour=MUTED,
        )
        return
    flow.para(intro)
    flow.figure(specs["map"], caption)


def _why(flow: Flow, data: ReportData, s: SkillView) -> None:
    w = s.worst
    if w is None:
        return
    score = partial(fmt, places=data.score_places)
    flow.heading(f"Why R reached {score(w.score)}", 4)
    flow.para(
        f"At {fmt(w.t_s)} s, R of {s.name} is the score of fault {w.fault_id} ({w.rule}, "
        f"{w.source}) on primitive {w.primitive}:"
    )
    flow.para(
        f"R = \N{GREEK CAPITAL LETTER UPSILON} \N{MULTIPLICATION SIGN} (\N{GREEK SMALL LETTER CHI}"
        f" + \N{GREEK SMALL LETTER PSI}) = (Severity {w.severity} \N{MULTIPLICATION SIGN} Extent "
        f"{w.extent}) \N{MULTIPLICATION SIGN} (\N{GREEK SMALL LETTER CHI} {w.availability} + "
        f"Persistence {w.persistence} \N{MULTIPLICATION SIGN} Occurrence {w.occurrence}) = "
        f"{score(w.upsilon)} \N{MULTIPLICATION SIGN} ({score(w.chi_term)} + {score(w.psi)}) = "
        f"{score(w.score)}",
        mono=True,
    )
    x = "\N{MULTIPLICATION SIGN}"
    flow.table(
        [
            Col("Factor", 2.2),
            Col("Value", 1.3, "right"),
            Col("Meaning", 3.6),
            Col("Part of R", 1.6, "right"),
        ],
        [
            [
                "Severity \N{MULTIPLICATION SIGN} Extent (\N{GREEK CAPITAL LETTER UPSILON})",
                f"{w.severity} {x} {w.extent} = {score(w.upsilon)}",
                f"{factor_label('severity', w.severity)}, {factor_label('extent', w.extent)}",
                "scales both parts",
            ],
            [
                "Availability (\N{GREEK SMALL LETTER CHI})",
                score(w.chi_term),
                f"{factor_label('availability', w.availability)}: the redundancy left",
                f"\N{GREEK CAPITAL LETTER UPSILON} {x} \N{GREEK SMALL LETTER CHI} = "
                f"{score(w.from_availability)}",
            ],
            [
                "Persistence \N{MULTIPLICATION SIGN} Occurrence (\N{GREEK SMALL LETTER PSI})",
                f"{w.persistence} {x} {w.occurrence} = {score(w.psi)}",
                f"{factor_label('persistence', w.persistence)}, occurrence "
                f"{factor_label('occurrence', w.occurrence)} ({data.occurrence_scoring})",
                f"\N{GREEK CAPITAL LETTER UPSILON} {x} \N{GREEK SMALL LETTER PSI} = "
                f"{score(w.from_persistence)}",
            ],
        ],
    )


def _skill_caption(data: ReportData, s: SkillView) -> str:
    return (
        f"R of skill {s.name} against mission time [s]; hatched: R UNKNOWN (inputs missing "
        "or stale), dotted: some primitive UNKNOWN. Dashed lines: the supervisor's "
        "thresholds (Zcrit on R; ZZcrit, Zmin, Xcrit and Ycrit on the task's cumulative S). "
        f"Where R is UNKNOWN the replay entered it by the {data.policy.unknown} policy. "
        "Below the modes, one row per primitive: its fault episodes, light while "
        "intermittent and dark once permanent, striped when the source is software, crossed "
        "when unknown; grey hatching where the primitive was UNKNOWN."
    )


def _timelines(flow: Flow, data: ReportData, specs: dict[str, FigureSpec]) -> None:
    if data.skills:
        first = data.skills[0]
        flow.keep_with_figure(110.0, specs[f"skill-{first.name}"], _skill_caption(data, first))
    flow.heading("Safety-state timelines")
    bands = ", ".join(b.label for b in data.bands)
    flow.para(
        "Each skill's safety state R (the worst of its primitives' scores, paper Eq. 1) over the "
        "five level bands, with the fault supervisor's mode and each primitive's fault episodes "
        "below it on the same time axis, in seconds since the recording's first message. "
        f"Level bands (score ranges, the background of the R panel): {bands}."
    )
    score = partial(fmt, places=data.score_places)
    for s in data.skills:
        # The skill's heading and summary stay on the page of its figure and caption.
        caption = _skill_caption(data, s)
        flow.keep_with_figure(36.0, specs[f"skill-{s.name}"], caption)
        flow.heading(f"Skill {s.name}", 3)
        essential = (
            "counts in S"
            if s.essential
            else "not essential: does not count in S, can still abort alone"
        )
        summary = (
            f"Worst level {s.worst_level}    Max R {score(s.max_score)}"
            if s.ran
            else "Not run: this skill never ran in the recording; no score, no level"
        )
        flow.para(f"{summary}    {essential}    Task(s): {', '.join(s.tasks) or '(none)'}")
        flow.figure(specs[f"skill-{s.name}"], caption)
        _why(flow, data, s)
        flow.heading(f"Timeline of R as a table ({len(s.steps)} step(s))", 4)
        flow.table(
            [
                Col("From [s]", 1.0, "right"),
                Col("To [s]", 1.0, "right"),
                Col("R", 0.8, "right"),
                Col("Level", 1.1),
                Col("Worst primitive", 2.0),
                Col("UNKNOWN", 1.3),
            ],
            [
                [
                    fmt(st.t_s),
                    fmt(st.end_t_s),
                    score(st.score),
                    _level(st.level),
                    st.primitive,
                    "yes" if st.unknown else ("some primitive" if st.partial_unknown else ""),
                ]
                for st in s.steps
            ],
        )


def _transitions(flow: Flow, data: ReportData) -> None:
    score = partial(fmt, places=data.score_places)
    flow.heading("Supervisor transitions")
    for t in data.tasks:
        no_data = data.verdict.nothing_assessed or not t.assessed
        final = f"{t.final_mode}, on no data" if no_data else t.final_mode
        aborted = (
            f", aborted at {fmt(t.abort_t_s)} s: {t.abort_reason}"
            if t.abort_t_s is not None
            else ""
        )
        th = t.thresholds
        flow.para(
            f"Task {t.name}: final mode {final}{aborted}. S sums R over "
            f"{', '.join(t.counted) or 'no skill'}. Thresholds: Zcrit {score(th.zcrit)}, ZZcrit "
            f"{score(th.zzcrit)}, Zmin {score(th.zmin)}, Xcrit {score(th.xcrit)}, Ycrit "
            f"{score(th.ycrit)}, W {th.w}."
        )
    flow.table(
        [
            Col("t [s]", 0.9, "right"),
            Col("Task", 1.2),
            Col("From", 1.3),
            Col("To", 1.3),
            Col("Guard", 1.7, mono=True),
            Col("S", 0.7, "right"),
            Col("max R", 0.7, "right"),
            Col("Skill", 1.1),
            Col("Fails", 0.5, "right"),
        ],
        [
            [
                fmt(t.t_s),
                t.task,
                _mode(t.src),
                _mode(t.dst),
                t.guard,
                score(t.s),
                score(t.max_r),
                t.skill,
                str(t.fails),
            ]
            for t in data.transitions
        ],
        empty=(
            "No transition, but the replay had no assessed score: this says nothing about the "
            "mission."
            if data.verdict.nothing_assessed
            else "No transition: the supervisor stayed in NORMAL throughout."
        ),
    )
    flow.heading("Advisory measures", 3)
    flow.para(
        "The paper's decision primitive for the worst skill's level (section 3.3), where it "
        "changed. Advisory only: it never drives the supervisor (erratum E10 in docs/model.md)."
    )
    flow.table(
        [
            Col("t [s]", 1.0, "right"),
            Col("Task", 1.5),
            Col("Worst level", 1.3),
            Col("Measure", 4.0),
        ],
        [[fmt(a.t_s), a.task, _level(a.level), a.measure] for a in data.advisory],
        empty="No advisory measure.",
    )
    flow.heading("The robot's own supervisor", 3)
    if not data.onboard_recorded:
        flow.para(
            "The recording does not carry the onboard supervisor's mode (the profile's "
            "supervisor_mode signal), so its decisions cannot be compared.",
            colour=MUTED,
        )
    elif data.onboard:
        flow.para(
            "Where the mode the robot recorded differs from the recomputed one for at least a "
            "second, with the task's S and highest R at the start. A robot that stayed NORMAL "
            "where the model enters Fault Mode has thresholds or scores other than the profile's."
        )
        flow.table(
            [
                Col("From [s]", 1.0, "right"),
                Col("To [s]", 1.0, "right"),
                Col("Task", 1.3),
                Col("Recorded", 1.6, mono=True),
                Col("Recomputed", 1.4),
                Col("S", 0.7, "right"),
                Col("max R", 0.7, "right"),
            ],
            [
                [
                    fmt(o.start_t_s),
                    fmt(o.end_t_s),
                    o.task,
                    o.recorded,
                    _mode(o.recomputed),
                    score(o.s),
                    score(o.max_r),
                ]
                for o in data.onboard
            ],
        )
    else:
        flow.para(
            "The robot's recorded mode agrees with the recomputed one throughout (to within a "
            "second).",
            colour=MUTED,
        )


def _faults(flow: Flow, data: ReportData) -> None:
    score = partial(fmt, places=data.score_places)
    flow.heading("Faults")
    if not data.faults:
        flow.para(
            "No fault was detected, but nothing could be assessed: the absence of a fault "
            "means nothing here."
            if data.verdict.nothing_assessed
            else "No fault was detected.",
            colour=MUTED,
        )
        return
    flow.para(
        "Score = Severity \N{MULTIPLICATION SIGN} Extent \N{MULTIPLICATION SIGN} "
        "(\N{GREEK SMALL LETTER CHI} + Persistence \N{MULTIPLICATION SIGN} Occurrence) of each "
        "fault on its primitive. Times in seconds since the recording start."
    )
    flow.table(
        [
            Col("Id", 0.6, mono=True),
            Col("Skill", 0.9),
            Col("Primitive", 1.5),
            Col("Rule", 1.3, mono=True),
            Col("Persistence", 1.1),
            Col("Source", 0.9),
            Col("\N{GREEK SMALL LETTER CHI}", 0.3, "right"),
            Col("Score", 0.6, "right"),
            Col("Level", 0.9),
            Col("Raised [s]", 0.9, "right"),
            Col("Cleared [s]", 1.0, "right"),
            Col("Evidence", 3.4, mono=True),
        ],
        [
            [
                f.id,
                f.skill,
                f.primitive,
                f.rule,
                f.persistence,
                f.source,
                "?" if f.chi is None else str(f.chi),
                score(f.score),
                _level(f.level),
                fmt(f.raised_t_s),
                fmt(f.cleared_t_s) if f.cleared_t_s is not None else "active at end",
                "\n".join(f"{name}={display(value)}" for name, value in f.evidence),
            ]
            for f in data.faults
        ],
    )


def _occurrence(flow: Flow, data: ReportData) -> None:
    flow.heading("Occurrence: declared versus observed")
    declared = (
        ", as the paper does; an observed level above the declared one says the profile may be "
        "optimistic"
        if data.occurrence_scoring == "declared"
        else ""
    )
    flow.para(
        "Each primitive's occurrence as the profile declares it and as this recording shows it: "
        "fault episodes per hour of its skill's running time, mapped to a level by "
        f"model.occurrence_rates_per_h. The scores use the {data.occurrence_scoring} level"
        f"{declared}. One short recording is weak evidence of a rate."
    )
    flow.table(
        [
            Col("Skill", 1.2),
            Col("Primitive", 1.8),
            Col("Declared", 1.2),
            Col("Observed", 1.4),
            Col("Episodes", 0.8, "right"),
            Col("Skill time [s]", 1.1, "right"),
            Col("Rate [1/h]", 0.9, "right"),
            Col("Worse than declared", 1.4),
        ],
        [
            [
                o.skill,
                o.primitive,
                o.declared,
                o.observed or "(skill never ran)",
                str(o.episodes),
                fmt(o.skill_s),
                fmt(o.rate_per_h, 1),
                Cell("yes", "#fff4d6", "#8a5a00", True) if o.worse_than_declared else "no",
            ]
            for o in data.occurrence
        ],
        empty="The profile declares no primitive.",
    )


def _reconfiguration(flow: Flow, data: ReportData) -> None:
    score = partial(fmt, places=data.score_places)
    pol = data.policy
    flow.heading("Reconfiguration requests and outcomes")
    configured = (
        f" (profile: {pol.reconfig_configured})" if pol.reconfig_configured != pol.reconfig else ""
    )
    how = ""
    if pol.reconfig == "score_drop":
        how = (
            ": success when the first requested skill's R falls below its value at the request "
            f"within {fmt(pol.settle_s)} s, otherwise failure after {fmt(pol.settle_s)} s"
        )
    elif pol.reconfig == "logged":
        how = ": outcomes read from the recording"
    exhausted = "abort the mission" if pol.abort_on_exhausted else "hold in FAULT"
    flow.para(
        f"Outcome policy: {pol.reconfig}{configured}{how}. The recording cannot tell what a "
        "reconfiguration that never happened would have done, so this policy is an assumption "
        f"of the audit. Exhausted reconfigurations {exhausted}."
    )
    flow.table(
        [
            Col("t [s]", 0.9, "right"),
            Col("Task", 1.2),
            Col("Skills (R), in priority order", 3.0),
            Col("Outcome", 1.0),
            Col("Outcome at [s]", 1.1, "right"),
            Col("Decided by", 1.2),
        ],
        [
            [
                fmt(r.t_s),
                r.task,
                ", ".join(
                    f"{name} ({score(value)})"
                    for name, value in zip(r.skills, r.scores, strict=True)
                ),
                r.outcome,
                fmt(r.outcome_t_s),
                r.decided_by or "",
            ]
            for r in data.requests
        ],
        empty="The supervisor requested no reconfiguration.",
    )
    if data.anomalies:
        flow.heading("Ignored events", 3)
        flow.table(
            [
                Col("t [s]", 0.9, "right"),
                Col("Task", 1.2),
                Col("Kind", 1.6, mono=True),
                Col("Detail", 5.0),
            ],
            [[fmt(a.t_s), a.task, a.kind, a.detail] for a in data.anomalies],
        )


def _pairs(items: Sequence[tuple[str, object]]) -> str:
    return ", ".join(f"{name}={display(value)}" for name, value in items)  # type: ignore[arg-type]


def _profile(flow: Flow, data: ReportData) -> None:
    p = data.provenance
    flow.heading("Profile")
    flow.kv(
        [
            ("Name", p.profile_name),
            ("Source", p.profile_source),
            ("SHA-256", p.profile_sha256),
            ("Supervisor", _pairs(p.supervisor)),
            ("Level cut points", ", ".join(b.label for b in data.bands)),
            ("Scoring", _pairs(p.model)),
            ("Coefficients", _pairs(p.coefficients)),
        ]
    )
    flow.heading("Primitives and their static factors", 3)
    flow.para(
        "Score of a fault = Severity \N{MULTIPLICATION SIGN} Extent \N{MULTIPLICATION SIGN} "
        "(\N{GREEK SMALL LETTER CHI} + Persistence \N{MULTIPLICATION SIGN} Occurrence); "
        "\N{GREEK SMALL LETTER CHI} follows the fault's source (0 redundant, 1 eminent, "
        "2 singular) unless the redundancy left decides it."
    )
    flow.table(
        [
            Col("Skill", 1.1),
            Col("Primitive", 1.7),
            Col("Severity", 1.3, "right"),
            Col("Extent", 1.1, "right"),
            Col("Occurrence", 1.0, "right"),
            Col("\N{GREEK SMALL LETTER CHI} by source", 1.7, mono=True),
            Col("Inputs", 1.5, mono=True),
            Col("Monitors", 2.4, mono=True),
        ],
        [
            [
                f.skill,
                f.primitive,
                f"{f.severity} ({factor_label('severity', f.severity)})",
                f"{f.extent} ({factor_label('extent', f.extent)})",
                str(f.occurrence)
                + (f", scored {f.occurrence_used}" if f.occurrence_used != f.occurrence else ""),
                ", ".join(f"{src}={chi}" for src, chi in f.chi_by_source),
                ", ".join(f.inputs),
                ", ".join(f.monitors),
            ]
            for f in data.factors
        ],
    )


def _provenance(flow: Flow, data: ReportData, stamp: str, span: str) -> None:
    p = data.provenance
    flow.heading("Provenance")
    flow.kv(
        [
            ("Tool", f"safety-audit {p.tool_version}"),
            ("Recording", p.recording_path),
            ("Format", p.recording_format),
            ("SHA-256", p.recording_sha256),
            ("Size", f"{p.recording_size_bytes} B"),
            ("Recording time", span),
            ("Log time", f"{p.start_ns} ns to {p.end_ns} ns"),
            ("Profile", f"{p.profile_name} ({p.profile_source})"),
            ("Profile SHA-256", p.profile_sha256),
            ("Supervisor", _pairs(p.supervisor)),
            ("Level cut points", ", ".join(display(c) for c in p.cutpoints)),
            ("Coefficients", _pairs(p.coefficients)),
            (
                "Policies",
                f"reconfig={data.policy.reconfig}, unknown={data.policy.unknown}, "
                f"timeout_scope={data.policy.timeout_scope}",
            ),
            (
                "Model",
                'A. Leite, A. Pinto, A. Matos, "A Safety Monitoring Model for a Faulty Mobile '
                'Robot", Robotics 7(3), 32, 2018, doi:10.3390/robotics7030032, with the errata '
                "and decisions of docs/model.md.",
            ),
            ("Audit run", stamp),
        ]
    )
    flow.para(
        "The machine-readable result (schema safety-audit/result) is the JSON the audit writes "
        "with --json; the HTML report embeds it.",
        colour=MUTED,
    )


def render_pdf(
    data: ReportData, path: Path | str, *, generated_at: datetime | RunTime | None = None
) -> None:
    """Write the report as a paginated PDF with the HTML report's sections and figures.

    Args:
        data: The report data from :func:`~safety_audit.reports.build_report`.
        path: Output file; overwritten.
        generated_at: When the audit ran, as the HTML report takes it (``SOURCE_DATE_EPOCH``
            if set, else the wall clock now); the recording's own log time is shown beside it.

    Raises:
        ConfigError: ``SOURCE_DATE_EPOCH`` is malformed.
    """
    # Deferred so that importing safety_audit.reports loads no matplotlib.
    from matplotlib import rc_context  # noqa: PLC0415
    from matplotlib.backends.backend_pdf import PdfPages  # noqa: PLC0415

    from safety_audit.reports._figures import figure_specs, style  # noqa: PLC0415
    from safety_audit.reports._text import clean  # noqa: PLC0415

    run, span = run_time(generated_at), recording_span(data.provenance)
    prov = data.provenance
    name = (
        prov.recording_path
        if len(prov.recording_path) <= 90
        else ("\N{HORIZONTAL ELLIPSIS}" + prov.recording_path[-89:])
    )
    footer = (
        f"safety-audit {prov.tool_version} \N{EM DASH} audit of {name} \N{EM DASH} "
        f"audit run {run.label} \N{EM DASH} recording {span}"
    )
    metadata = {
        "Title": clean(f"Safety audit of {prov.recording_path}"),
        "Creator": f"safety-audit {prov.tool_version}",
        "Producer": f"safety-audit {prov.tool_version}",
        "CreationDate": None,
    }
    # matplotlib 3.11 sizes the PDF's font subsets by ps.fonttype, whose default (3) puts
    # every character past U+00FF (the model's symbols, dashes) into a second copy of each
    # font; at 42 each font is embedded once, as one subset of up to 65,536 glyphs.
    with style(), rc_context({"ps.fonttype": 42}):
        specs = figure_specs(data)
        from safety_audit.outputs import atomic_output  # noqa: PLC0415 - never truncated

        with atomic_output(path) as out, PdfPages(out, metadata=metadata) as pdf:
            flow = Flow(pdf, footer)
            _verdict(flow, data)
            _integrity(flow, data)
            _mission(flow, data)
            _trajectory(flow, data, specs)
            _timelines(flow, data, specs)
            _transitions(flow, data)
            _faults(flow, data)
            _occurrence(flow, data)
            _reconfiguration(flow, data)
            _profile(flow, data)
            _provenance(flow, data, run.label, span)
            flow.finish()
