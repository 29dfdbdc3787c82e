"""The report's map, worst-moment decomposition, occurrence and profile sections.

Expected values come from the paper's factors and the sample's ground truth, not from the code
under test: GoTo's AccelerationControl is Severity 6, Extent 2, Occurrence 3 (zarco.yaml, the
paper's §4), so its permanent singular fault scores 6 × 2 × (2 + 2 × 3) = 96.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from safety_audit.domains import FaultSource, Persistence
from safety_audit.pipeline import AuditResult, audit
from safety_audit.reports import build_report, render_html, write_json
from safety_audit.reports._figures import _episode_parts
from safety_audit.reports._html import render_html_text
from safety_audit.reports._text import MONO, clean, text_width_pt, wrap

ROOT = Path(__file__).resolve().parents[2]
THRUSTER = ROOT / "sample_logs" / "zarco_thruster_fault.mcap"


@pytest.fixture(scope="module")
def thruster() -> AuditResult:
    if not THRUSTER.is_file():
        pytest.skip(f"{THRUSTER} is not in this checkout")
    return audit(THRUSTER, progress=False)


def test_worst_moment_of_the_worked_example(thruster: AuditResult) -> None:
    data = build_report(thruster)
    (goto,) = data.skills
    w = goto.worst
    assert w is not None
    assert w.t_s == pytest.approx(122.0)  # the abort, when /timeout makes every fault permanent
    assert (w.primitive, w.rule, w.source) == ("acceleration_control", "timeout", "hardware")
    assert (w.severity, w.extent, w.availability, w.persistence, w.occurrence) == (6, 2, 2, 2, 3)
    assert (w.upsilon, w.chi_term, w.psi) == (12.0, 2.0, 6.0)
    assert w.score == 96.0 == goto.max_score
    assert (w.from_availability, w.from_persistence) == (24.0, 72.0)
    fault = next(f for f in data.faults if f.id == w.fault_id)
    assert fault.primitive == "acceleration_control"
    assert fault.persistence == "PERMANENT"


def test_worst_moment_while_intermittent(cases: Any) -> None:
    """Before /timeout the worst is AccelerationControl's intermittent fault: 12 × (2 + 3)."""
    result = cases.make_result(faults=cases.thruster_faults()[:3])
    w = build_report(result).skills[0].worst
    assert w is not None
    assert w.t_s == pytest.approx(10.0)
    assert (w.persistence, w.psi, w.score) == (1, 3.0, 60.0)


def test_worst_moment_follows_the_redundancy_left(cases: Any) -> None:
    """χ drops to 1 (eminent) half-way: the worst moment is while χ was still 2."""
    fault = dataclasses.replace(
        cases.thruster_faults()[0],
        chi_steps=((cases.at(20.0), 1),),
        source=FaultSource.HARDWARE,
        persistence=Persistence.INTERMITTENT,
    )
    w = build_report(cases.make_result(faults=[fault])).skills[0].worst
    assert w is not None
    assert w.t_s == pytest.approx(10.0)
    assert w.availability == 2


def test_no_worst_moment_without_a_fault(ok_result: AuditResult) -> None:
    assert build_report(ok_result).skills[0].worst is None


def test_trajectory_of_the_worked_example(thruster: AuditResult) -> None:
    data = build_report(thruster)
    view = data.trajectory
    kinds = [(t.signal, t.kind) for t in view.tracks]
    assert kinds == [("odom", "odometry"), ("gps1", "gnss"), ("gps2", "gnss")]
    assert view.reference == "odom"
    odom, gps1, _ = view.tracks
    # The GNSS tracks, projected and placed, follow the odometry (the sample has no GNSS fault).
    gaps = [
        math.hypot(e - ge, n - gn)
        for t, e, n in zip(odom.t_s, odom.east_m, odom.north_m, strict=True)
        for gt, ge, gn in [_nearest(gps1, t)]
        if abs(gt - t) < 0.05
    ]
    assert len(gaps) > 100
    assert sorted(gaps)[len(gaps) // 2] < 1.0
    # Distance: at least the straight line from start to end, at most 2 m/s for the whole run.
    straight = math.hypot(odom.east_m[-1] - odom.east_m[0], odom.north_m[-1] - odom.north_m[0])
    assert data.mission.distance_source == "odom"
    assert data.mission.distance_m is not None
    assert straight < data.mission.distance_m < 2.0 * data.mission.duration_s
    # A marker for each fault onset and each time a task's mode settled.
    faults = [m for m in view.markers if m.kind == "fault"]
    assert sorted(m.label for m in faults) == sorted(f.id for f in data.faults)
    modes = [m for m in view.markers if m.kind == "mode"]
    assert len(modes) == len({(t.t_s, t.task) for t in data.transitions})
    assert modes[-1].label == "ABORT"


def _nearest(track: Any, t: float) -> tuple[float, float, float]:
    k = min(
        range(len(track.t_s)),
        key=lambda i: abs(track.t_s[i] - t) if track.t_s[i] == track.t_s[i] else 1e9,
    )
    return track.t_s[k], track.east_m[k], track.north_m[k]


def test_no_map_without_a_position_track(abort_result: AuditResult) -> None:
    data = build_report(abort_result)  # its odometry has x but no y: no planar track
    assert data.trajectory.tracks == ()
    assert data.mission.distance_m is None
    html = render_html_text(data)
    assert "the recording has no position track" in html


def test_html_has_the_new_sections(
    thruster: AuditResult, tmp_path: Path, validate: Callable[[object], list[str]]
) -> None:
    data = build_report(thruster)
    page = tmp_path / "r.html"
    render_html(data, page)
    html = page.read_text(encoding="ascii")
    for anchor in ("trajectory", "occurrence", "profile", "why-goto"):
        assert f'id="{anchor}"' in html, anchor
        assert f'href="#{anchor}"' in html or anchor == "why-goto", anchor
    assert "Why R reached 96" in html
    assert (
        "(Severity 6 &times; Extent 2) &times; (&chi; 2 + Persistence 2 &times; Occurrence 3)"
        in html
    )
    assert html.count("<svg") == 2  # the map and the skill's figure
    assert "<!-- east [m] -->" in html  # the map's axis label (drawn as paths)
    assert f"{data.mission.distance_m:.1f} m, along odom" in html
    assert data.provenance.profile_sha256 in html
    # The JSON result carries the same, and still validates.
    out = tmp_path / "r.json"
    write_json(thruster, out)
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert validate(doc) == []
    assert doc["mission"]["distance_m"] == data.mission.distance_m
    assert doc["skills"][0]["worst"]["psi"] == 6.0
    prims = {p["primitive"]: p for p in doc["profile"]["primitives"]}
    assert (prims["line"]["severity"], prims["line"]["occurrence"]) == (6, 1)


def test_gantt_splits_an_episode_where_it_turned_permanent(abort_result: AuditResult) -> None:
    data = build_report(abort_result)
    fault = dataclasses.replace(data.faults[0], permanent_t_s=25.0, persistence="PERMANENT")
    parts = _episode_parts(fault, data.mission.duration_s)
    assert parts == [(10.0, 25.0, "INTERMITTENT"), (25.0, 40.0, "PERMANENT")]
    still_active = dataclasses.replace(data.faults[-1], cleared_t_s=None)
    assert _episode_parts(still_active, 60.0)[-1][1] == 60.0


def test_untrusted_text_is_cleaned_and_wrapped() -> None:
    assert clean("a\x00b\tc") == "a\\x00b c"
    assert clean("\u4e2d") == "\\u4e2d"  # DejaVu has no CJK glyphs
    assert clean("\u03c7 \u00d7 \u03a5") == "\u03c7 \u00d7 \u03a5"  # it has the model's symbols
    topic = "/robot/" + "x" * 200
    lines = wrap(topic + " tail", 120.0, 8.0, MONO)
    assert "".join(lines).replace(" ", "") == topic + "tail"  # nothing lost, only broken
    assert all(text_width_pt(line, 8.0, MONO) <= 120.0 for line in lines)
    short = wrap("x" * 500, 50.0, 8.0, MONO, max_lines=3)
    assert len(short) == 3
    assert short[-1].endswith("\N{HORIZONTAL ELLIPSIS}")
    assert all(text_width_pt(line, 8.0, MONO) <= 50.0 for line in short)
