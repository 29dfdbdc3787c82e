"""The tuning report: plain report data first, then one self-contained HTML file and JSON.

:func:`safety_audit.tuning.tune` returns the data (a
:class:`~safety_audit.tuning.recommend.TuningResult`); this module is its report.

:func:`build_tuning_report` turns a :class:`~safety_audit.tuning.recommend.TuningResult` into
frozen plain values (numbers rounded once, times in seconds); :func:`tuning_document` is their
JSON form (``tuning.json``, embedded in the page too); :func:`render_tuning_html` draws the
curves with matplotlib as inline SVG and fills the template ``tune.html.j2``. The template
autoescapes everything; only our own SVG passes through ``|safe``. Matplotlib and Jinja2 are
imported only when rendering.
"""

from __future__ import annotations

import io
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.outputs import write_bytes, write_text
from safety_audit.pipeline import tool_version
from safety_audit.reports._format import fmt
from safety_audit.reports._templates import environment

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from safety_audit.tuning import Metrics, MissionScore, Parameter, Point, TuningResult

__all__ = [
    "METRIC_LABELS",
    "TUNING_SCHEMA",
    "TUNING_SCHEMA_VERSION",
    "TUNING_TEMPLATE",
    "TuningReport",
    "build_tuning_report",
    "render_tuning_html",
    "sweep_figure",
    "tuning_document",
    "write_tuning_outputs",
]

TUNING_TEMPLATE = "tune.html.j2"
"""The tuning report's template, in ``safety_audit/reports/templates``."""

TUNING_SCHEMA = "safety-audit/tuning"
TUNING_SCHEMA_VERSION = 1
HASH_SALT = "safety-audit-tuning"
"""Fixed salt of matplotlib's SVG ids: the same curves always get the same bytes."""

_PLACES = 3
_SVG_START = re.compile(r"<svg\b")
_XMLNS = re.compile(r'\s+xmlns(?::xlink)?="[^"]*"')

METRIC_LABELS: Mapping[str, str] = {
    "wrong_aborts": "wrong aborts (abort where the truth does not)",
    "missed_aborts": "missed aborts (no abort where the truth aborts)",
    "missed_faults": "labelled faults missed",
    "false_alarms_per_h": "false alarms per hour",
    "delay_s": "median detection delay [s]",
    "abort_delay_s": "mean abort time minus the truth's [s]",
    "false_fault_entries_per_h": "false Fault Mode entries per hour",
    "fault_entry_delay_s": "median Fault Mode entry delay [s]",
    "unhandled_faults": "labelled faults the supervisor stayed Normal through",
}
"""What the report calls each metric."""

_TABLE_METRICS = (
    "wrong_aborts",
    "missed_aborts",
    "missed_faults",
    "false_alarms_per_h",
    "delay_s",
    "delay_p90_s",
    "wrong_source",
    "wrong_persistence",
    "abort_delay_s",
    "fault_entries_per_h",
    "false_fault_entries_per_h",
    "fault_entry_delay_s",
    "unhandled_faults",
    "requests_per_h",
)
_EXTRA_LABELS = {
    "delay_p90_s": "90th percentile detection delay [s]",
    "wrong_source": "found with another source than labelled",
    "wrong_persistence": "found with another persistence than labelled",
    "fault_entries_per_h": "Fault Mode entries per hour",
    "requests_per_h": "reconfiguration requests per hour",
}


def _r(value: float | None) -> float | None:
    """Round once for the report; counts stay integers."""
    if value is None or isinstance(value, int):
        return value
    return round(float(value), _PLACES)


@dataclass(frozen=True, slots=True)
class MetricsView:
    """One variant's metrics as the report shows them (rounded; None where absent)."""

    values: tuple[tuple[str, float | None], ...]
    labels: int
    found: int

    def get(self, name: str) -> float | None:
        """A metric by name."""
        return dict(self.values)[name]


def _metrics_view(m: Metrics | None) -> MetricsView | None:
    if m is None:
        return None
    return MetricsView(
        values=tuple((name, _r(getattr(m, name))) for name in _TABLE_METRICS),
        labels=m.labels,
        found=m.found,
    )


@dataclass(frozen=True, slots=True)
class SweepRow:
    """One grid value of one parameter.

    Attributes:
        value: The parameter's value.
        metrics: Its metrics; None when the profile rejected it.
        error: Why it was rejected.
        changes: Missions whose decisions differ from the previous valid value's.
        recommended: Whether this is the recommended value.
        profile: Whether this is the profile's value.
    """

    value: float
    metrics: MetricsView | None
    error: str | None
    changes: int | None
    recommended: bool
    profile: bool


@dataclass(frozen=True, slots=True)
class SweepView:
    """One parameter's sweep around the recommendation.

    Attributes:
        key: Key path.
        name: Its name.
        stage: ``detect``, ``score`` or ``replay``.
        base: The profile's value.
        recommended: The recommended value.
        rows: The grid, in value order.
        figure_id: Unique prefix of the figure's SVG ids.
    """

    key: str
    name: str
    stage: str
    base: float
    recommended: float
    rows: tuple[SweepRow, ...]
    figure_id: str


@dataclass(frozen=True, slots=True)
class OccurrenceView:
    """One primitive's occurrence, declared, observed and labelled (levels by name)."""

    skill: str
    primitive: str
    key: str
    declared: str
    skill_hours: float
    episodes: int
    rate_per_h: float | None
    observed: str | None
    truth_episodes: int | None
    truth_rate_per_h: float | None
    truth_level: str | None

    @property
    def agrees(self) -> bool | None:
        """Whether the observed level is the labelled one; None without labels."""
        if self.truth_level is None or self.observed is None:
            return None
        return self.truth_level == self.observed


@dataclass(frozen=True, slots=True)
class MissionView:
    """One recording: its truth, and the verdicts before and after tuning.

    Attributes:
        recording: The path as given.
        truth: ``sim``, ``csv`` or None (unlabelled).
        truth_abort: Whether its truth aborts; None unlabelled.
        labels: Faults a detector should find; None unlabelled.
        baseline: (aborted, final mode, worst level) with the profile as given.
        recommended: The same with the overlay.
        found: Labels found with the overlay.
        false_alarms: False alarms with the overlay.
        wrong: ``wrong abort``, ``missed abort`` or '' with the overlay.
        baseline_wrong: The same with the profile as given.
    """

    recording: str
    truth: str | None
    truth_abort: bool | None
    labels: int | None
    baseline: tuple[bool, str, str]
    recommended: tuple[bool, str, str]
    found: int | None
    false_alarms: int | None
    wrong: str
    baseline_wrong: str = ""


def _wrong(score: MissionScore | None) -> str:
    if score is not None and score.wrong_abort:
        return "wrong abort"
    if score is not None and score.missed_abort:
        return "missed abort"
    return ""


@dataclass(frozen=True, slots=True)
class TuningReport:
    """Everything the tuning report shows, as plain values.

    Attributes:
        tool_version: The installed safety-audit version.
        profile_name: Base profile.
        profile_source: Where it came from (with its ``--set`` values).
        profile_sha256: Its SHA-256 (of the text and overrides).
        base_overrides: The ``--set`` values, ``key=value``.
        objective: The metrics minimised, in order, with their labels.
        recordings: Recordings read.
        labelled: Of those, labelled.
        hours: Labelled recording time. [h]
        skipped: (recording, reason) not used.
        unlabelled: Recordings read that no truth labels.
        changes: (key, name, profile value, recommended value) of every swept parameter.
        overlay_yaml: The overlay file's text.
        comparison: (metric, label, baseline, recommended, with observed occurrence).
        occurrence: Per primitive.
        occurrence_bounds: ``model.occurrence_rates_per_h``. [1/h]
        detector_sweeps: Sweeps of detection and scoring parameters.
        supervisor_sweeps: Sweeps of supervisor parameters.
        sensitivity: (name, key, mean decision changes per step, per-step changes, abort
            changes per step), most sensitive first.
        missions: Per recording.
        notes: What the run could not do, and warnings.
        variants: Variants evaluated.
        detection_runs: Detector variants run over the corpus.
    """

    tool_version: str
    profile_name: str
    profile_source: str
    profile_sha256: str
    base_overrides: tuple[str, ...]
    objective: tuple[tuple[str, str], ...]
    recordings: int
    labelled: int
    hours: float
    skipped: tuple[tuple[str, str], ...]
    unlabelled: tuple[str, ...]
    changes: tuple[tuple[str, str, float, float], ...]
    overlay_yaml: str
    comparison: tuple[tuple[str, str, float | None, float | None, float | None], ...]
    occurrence: tuple[OccurrenceView, ...]
    occurrence_bounds: tuple[float, float, float]
    detector_sweeps: tuple[SweepView, ...]
    supervisor_sweeps: tuple[SweepView, ...]
    sensitivity: tuple[tuple[str, str, float, tuple[int, ...], tuple[int, ...]], ...]
    missions: tuple[MissionView, ...]
    notes: tuple[str, ...]
    variants: int
    detection_runs: int


def _dump(value: object) -> str:
    return json.dumps(value, sort_keys=True)


def _sweep_view(p: Parameter, points: Sequence[Point], recommended: float, index: int) -> SweepView:
    rows = []
    previous: Point | None = None
    for value, point in zip(p.values, points, strict=True):
        changes = None
        if point.metrics is not None:
            if previous is not None:
                changes = sum(
                    a != b for a, b in zip(previous.verdicts, point.verdicts, strict=True)
                )
            previous = point
        rows.append(
            SweepRow(
                value=float(value),
                metrics=_metrics_view(point.metrics),
                error=point.error,
                changes=changes,
                recommended=value == recommended,
                profile=value == p.base,
            )
        )
    return SweepView(
        key=p.key,
        name=p.name,
        stage=p.stage,
        base=float(p.base),
        recommended=float(recommended),
        rows=tuple(rows),
        figure_id=f"sweep{index}-",
    )


def build_tuning_report(result: TuningResult) -> TuningReport:
    """Condense a tuning run into the report's plain values (no HTML, no figures)."""
    from safety_audit.tuning import overlay_yaml  # noqa: PLC0415 - the tuner loads on use

    labelled = result.corpus.labelled
    rec = result.recommended_point
    base = result.baseline
    occ = result.occurrence_point
    comparison = []
    for name in _TABLE_METRICS:
        label = METRIC_LABELS.get(name) or _EXTRA_LABELS[name]
        values = [
            _r(getattr(pt.metrics, name)) if pt is not None and pt.metrics is not None else None
            for pt in (base, rec, occ)
        ]
        comparison.append((name, label, values[0], values[1], values[2]))
    sweeps = [
        _sweep_view(p, result.sweeps[p.key], float(result.recommended[p.key]), i)
        for i, p in enumerate(result.parameters)
    ]
    scored = {s.name: s for s in (rec.metrics.per_mission if rec.metrics else ())}
    scored_base = {s.name: s for s in (base.metrics.per_mission if base.metrics else ())}
    missions = []
    for i, mission in enumerate(result.corpus.missions):
        name = str(mission.path)
        s = scored.get(name)
        b, r = base.verdicts[i], rec.verdicts[i]
        missions.append(
            MissionView(
                recording=name,
                truth=mission.truth.kind if mission.truth is not None else None,
                truth_abort=mission.truth.abort if mission.truth is not None else None,
                labels=s.labels if s is not None else None,
                baseline=(b[0], b[3], b[4]),
                recommended=(r[0], r[3], r[4]),
                found=s.found if s is not None else None,
                false_alarms=s.false_alarms if s is not None else None,
                wrong=_wrong(s),
                baseline_wrong=_wrong(scored_base.get(name)),
            )
        )
    return TuningReport(
        tool_version=tool_version(),
        profile_name=result.profile.name,
        profile_source=result.profile.source,
        profile_sha256=result.profile.sha256,
        base_overrides=tuple(f"{k}={_dump(v)}" for k, v in sorted(result.base_overrides.items())),
        objective=tuple((n, METRIC_LABELS[n]) for n in result.objective),
        recordings=len(result.corpus.missions),
        labelled=len(labelled),
        hours=round(sum(m.hours for m in labelled), 6),
        skipped=tuple((str(s.path), s.reason) for s in result.corpus.skipped),
        unlabelled=tuple(str(m.path) for m in result.corpus.missions if m.truth is None),
        changes=tuple(
            (p.key, p.name, float(p.base), float(result.recommended[p.key]))
            for p in result.parameters
        ),
        overlay_yaml=overlay_yaml(result),
        comparison=tuple(comparison),
        occurrence=tuple(
            OccurrenceView(
                skill=o.skill,
                primitive=o.primitive,
                key=o.key,
                declared=o.declared.name,
                skill_hours=round(o.skill_hours, 6),
                episodes=o.episodes,
                rate_per_h=_r(o.rate_per_h),
                observed=o.observed.name if o.observed is not None else None,
                truth_episodes=o.truth_episodes,
                truth_rate_per_h=_r(o.truth_rate_per_h),
                truth_level=o.truth_level.name if o.truth_level is not None else None,
            )
            for o in result.occurrence
        ),
        occurrence_bounds=result.profile.model.occurrence_rates_per_h,
        detector_sweeps=tuple(s for s in sweeps if s.stage != "replay"),
        supervisor_sweeps=tuple(s for s in sweeps if s.stage == "replay"),
        sensitivity=tuple(
            (s.name, s.key, round(s.per_step, 3), s.changes, s.abort_changes)
            for s in result.sensitivity
        ),
        missions=tuple(missions),
        notes=result.notes,
        variants=result.variants,
        detection_runs=result.detection_runs,
    )


def _metrics_doc(m: MetricsView | None) -> dict[str, object] | None:
    if m is None:
        return None
    return {"labels": m.labels, "found": m.found, **dict(m.values)}


def _sweep_doc(s: SweepView) -> dict[str, object]:
    return {
        "key": s.key,
        "name": s.name,
        "stage": s.stage,
        "profile_value": s.base,
        "recommended_value": s.recommended,
        "points": [
            {
                "value": row.value,
                "metrics": _metrics_doc(row.metrics),
                "error": row.error,
                "decision_changes": row.changes,
            }
            for row in s.rows
        ],
    }


def tuning_document(report: TuningReport) -> dict[str, object]:
    """The report as JSON values (``tuning.json``); times in seconds, rates per hour."""
    return {
        "schema": TUNING_SCHEMA,
        "schema_version": TUNING_SCHEMA_VERSION,
        "tool_version": report.tool_version,
        "profile": {
            "name": report.profile_name,
            "source": report.profile_source,
            "sha256": report.profile_sha256,
            "overrides": list(report.base_overrides),
        },
        "objective": [name for name, _ in report.objective],
        "corpus": {
            "recordings": report.recordings,
            "labelled": report.labelled,
            "labelled_hours": report.hours,
            "skipped": [{"recording": r, "reason": why} for r, why in report.skipped],
            "unlabelled": list(report.unlabelled),
        },
        "recommended": {
            key: {"name": name, "profile": base, "recommended": value}
            for key, name, base, value in report.changes
        },
        "overlay": report.overlay_yaml,
        "comparison": [
            {"metric": n, "baseline": b, "recommended": r, "observed_occurrence": o}
            for n, _, b, r, o in report.comparison
        ],
        "occurrence": {
            "rates_per_h": list(report.occurrence_bounds),
            "primitives": [
                {
                    "skill": o.skill,
                    "primitive": o.primitive,
                    "declared": o.declared,
                    "skill_hours": o.skill_hours,
                    "episodes": o.episodes,
                    "rate_per_h": o.rate_per_h,
                    "observed": o.observed,
                    "truth_episodes": o.truth_episodes,
                    "truth_rate_per_h": o.truth_rate_per_h,
                    "truth_level": o.truth_level,
                }
                for o in report.occurrence
            ],
        },
        "sweeps": [_sweep_doc(s) for s in (*report.detector_sweeps, *report.supervisor_sweeps)],
        "sensitivity": [
            {
                "key": key,
                "name": name,
                "changes_per_step": per_step,
                "changes": list(changes),
                "abort_changes": list(aborts),
            }
            for name, key, per_step, changes, aborts in report.sensitivity
        ],
        "missions": [
            {
                "recording": m.recording,
                "truth": m.truth,
                "truth_abort": m.truth_abort,
                "labels": m.labels,
                "baseline": {"aborted": m.baseline[0], "final_mode": m.baseline[1]},
                "recommended": {"aborted": m.recommended[0], "final_mode": m.recommended[1]},
                "found": m.found,
                "false_alarms": m.false_alarms,
                "wrong": m.wrong or None,
                "baseline_wrong": m.baseline_wrong or None,
            }
            for m in report.missions
        ],
        "notes": list(report.notes),
        "variants": report.variants,
        "detection_runs": report.detection_runs,
    }


# --- figures ----------------------------------------------------------------------------------

_REC_COLOUR = "#c62828"
_BASE_COLOUR = "#1a3a6b"
_SERIES = (
    ("wrong_aborts", "wrong aborts", "#c62828", "o"),
    ("missed_aborts", "missed aborts", "#8e44ad", "s"),
    ("missed_faults", "faults missed", "#ef6c00", "^"),
    ("unhandled_faults", "faults left in Normal", "#00796b", "D"),
)


def _inline(svg: str, prefix: str) -> str:
    start = _SVG_START.search(svg)
    body = _XMLNS.sub("", svg[start.start() :] if start else svg)
    body = body.replace(' id="', f' id="{prefix}')
    body = body.replace("url(#", f"url(#{prefix}")
    body = body.replace('xlink:href="#', f'xlink:href="#{prefix}')
    return body.strip() + "\n"


def _tradeoff(ax: Axes, sweep: SweepView, x_metric: str, y_metric: str) -> None:
    rows = [r for r in sweep.rows if r.metrics is not None]
    xs = [r.metrics.get(x_metric) if r.metrics else None for r in rows]
    ys = [r.metrics.get(y_metric) if r.metrics else None for r in rows]
    pts = [
        (float(x), float(y), r)
        for x, y, r in zip(xs, ys, rows, strict=True)
        if x is not None and y is not None
    ]
    if pts:
        ax.plot([p[0] for p in pts], [p[1] for p in pts], color="#555555", lw=1.0, marker="o")
        for x, y, r in pts:
            ax.annotate(
                fmt(r.value, 3).rstrip("0").rstrip("."),
                (x, y),
                textcoords="offset points",
                xytext=(4, 4),
                fontsize=8,
            )
            if r.profile:
                ax.plot([x], [y], ls="none", marker="o", ms=11, mfc="none", mec=_BASE_COLOUR)
            if r.recommended:
                ax.plot([x], [y], ls="none", marker="*", ms=13, color=_REC_COLOUR)
    else:
        ax.text(0.5, 0.5, "no value: nothing found", transform=ax.transAxes, ha="center")
    ax.set_xlabel(METRIC_LABELS[x_metric])
    ax.set_ylabel(METRIC_LABELS[y_metric])
    ax.grid(visible=True, lw=0.4, color="#dddddd")
    ax.margins(x=0.15, y=0.2)
    # Rates are never negative: start the axis at 0 (a little before, so a point there shows).
    right = max([p[0] for p in pts] or [0.0])
    ax.set_xlim(-0.05 * max(right, 1.0), max(right * 1.15, 1.0))


def _counts(ax: Axes, sweep: SweepView) -> None:
    rows = [r for r in sweep.rows if r.metrics is not None]
    xs = [r.value for r in rows]
    top = 1.0
    for i, (metric, label, colour, marker) in enumerate(_SERIES):
        ys = [r.metrics.get(metric) if r.metrics else None for r in rows]
        values = [float(y) if y is not None else 0.0 for y in ys]
        top = max([top, *values])
        # Markers shrink series by series, so equal counts stay visible one inside the other.
        ax.plot(
            xs, values, color=colour, marker=marker, ms=10 - 2 * i, lw=2.2 - 0.4 * i, label=label
        )
    ax.axvline(sweep.base, color=_BASE_COLOUR, lw=1.0, ls=(0, (4, 3)), label="profile's value")
    ax.axvline(sweep.recommended, color=_REC_COLOUR, lw=1.0, label="recommended")
    ax.set_xlabel(f"{sweep.name} ({sweep.key})")
    ax.set_ylabel("missions or faults")
    ax.set_ylim(-0.1 * top - 0.2, top * 1.15 + 0.2)
    ax.grid(visible=True, lw=0.4, color="#dddddd")
    ax.legend(fontsize=7.5, frameon=False, loc="upper left", bbox_to_anchor=(1.0, 1.0))


def sweep_figure(sweep: SweepView) -> str:
    """Draw one parameter's sweep: its trade-off curve and its decision counts, as inline SVG."""
    import matplotlib as mpl  # noqa: PLC0415 - only the renderer draws
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    if sweep.stage == "replay":
        x_metric, y_metric = "false_fault_entries_per_h", "fault_entry_delay_s"
    else:
        x_metric, y_metric = "false_alarms_per_h", "delay_s"
    with mpl.rc_context(
        {
            "svg.hashsalt": HASH_SALT,
            "svg.fonttype": "path",
            "font.family": "DejaVu Sans",
            "font.size": 8.5,
            "axes.labelsize": 8.5,
            "path.simplify": False,
        }
    ):
        fig = Figure(figsize=(10.5, 3.1), layout="constrained")
        FigureCanvasAgg(fig)
        left, right = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.25]})
        _tradeoff(left, sweep, x_metric, y_metric)
        left.set_title(f"{sweep.name}: the trade-off")
        _counts(right, sweep)
        right.set_title(f"{sweep.name}: decisions against the truth")
        buffer = io.StringIO()
        fig.savefig(
            buffer,
            format="svg",
            metadata={"Date": None, "Creator": None, "Format": None, "Type": None},
        )
    return _inline(buffer.getvalue(), sweep.figure_id)


def render_tuning_html(report: TuningReport) -> str:
    """Render the tuning report as one self-contained HTML page."""
    env = environment()
    figures = {s.key: sweep_figure(s) for s in (*report.detector_sweeps, *report.supervisor_sweeps)}
    document = json.loads(json.dumps(tuning_document(report), allow_nan=False))
    return env.get_template(TUNING_TEMPLATE).render(
        report=report, figures=figures, document=document, labels=METRIC_LABELS
    )


def write_tuning_outputs(result: TuningResult, out_dir: Path) -> dict[str, Path]:
    """Write ``tune.html``, ``tuning.json`` and ``recommended.yaml`` into a directory.

    Returns:
        What was written, by kind (``report``, ``json``, ``overlay``).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    report = build_tuning_report(result)
    paths = {
        "report": out_dir / "tune.html",
        "json": out_dir / "tuning.json",
        "overlay": out_dir / "recommended.yaml",
    }
    html = render_tuning_html(report)
    write_bytes(paths["report"], html.encode("ascii", "xmlcharrefreplace"))
    text = json.dumps(tuning_document(report), indent=2, allow_nan=False) + "\n"
    write_text(paths["json"], text)
    write_text(paths["overlay"], report.overlay_yaml)
    return paths
