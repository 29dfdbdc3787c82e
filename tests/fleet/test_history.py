"""The fleet's history: a simulated rate step is flagged, a steady fleet is not, and the page."""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest

from safety_audit.fleet import fleet_history, record_audits, record_of
from safety_audit.reports import fleet_history_to_dict, render_fleet_history_html

Fleet = Callable[[Sequence[str]], list[dict[str, Any]]]

LINE_FAULTS = ("thruster_intermittent", "software_line", "gps_jumps")


def _steady(n: int) -> list[str]:
    """Every fourth mission has a fault (Line, or AccelerationControl), all along."""
    kinds = (*LINE_FAULTS, "imu_spikes")
    return [kinds[(i // 4) % 4] if i % 4 == 3 else "nominal" for i in range(n)]


def _step(baseline: int, recent: int) -> list[str]:
    """The steady fleet, then a step: every recent mission has a Line fault."""
    return [*_steady(baseline), *(LINE_FAULTS[i % 3] for i in range(recent))]


def _db(tmp_path: Path, docs: Sequence[dict[str, Any]], robot: str = "zarco-1") -> Path:
    db = tmp_path / "fleet.sqlite"
    record_audits(db, [record_of(d, robot=robot) for d in docs])
    return db


def test_a_rate_step_is_flagged(tmp_path: Path, make_fleet: Fleet) -> None:
    db = _db(tmp_path, make_fleet(_step(48, 16)))
    history = fleet_history(db)
    line = next(p for p in history.primitives if p.primitive == "line")
    assert line.recent is not None
    assert line.recent.flagged
    assert line.recent.direction == "up"
    assert line.recent.recent_episodes == 16  # the counts behind the flag
    assert line.recent.baseline_episodes == 9
    assert line.recent.recent == "missions 49-64"
    assert line.missions == 64
    # By week: one point per mission here (a week apart).
    assert len(line.series) == 64
    assert all(re.fullmatch(r"\d{4}-W\d\d", s.period) for s in line.series)
    assert history.flags


@pytest.mark.parametrize("n", [8, 24, 64])
def test_a_steady_fleet_is_not_flagged(tmp_path: Path, make_fleet: Fleet, n: int) -> None:
    db = _db(tmp_path, make_fleet(_steady(n)))
    history = fleet_history(db)
    assert history.primitives
    assert history.flags == ()
    for p in history.primitives:
        assert p.recent is not None
        assert not p.recent.flagged


def test_a_step_too_small_to_tell_is_not_flagged(tmp_path: Path, make_fleet: Fleet) -> None:
    # Two faulty missions after six clean ones: a rise, but not one a test can tell from luck.
    db = _db(tmp_path, make_fleet(["nominal"] * 6 + ["gps_jumps"] * 2))
    line = next(p for p in fleet_history(db).primitives if p.primitive == "line")
    assert line.recent is not None
    assert line.recent.recent_episodes == 2
    assert not line.recent.flagged


def test_recordings_of_one_start_time_have_no_recent_window(
    tmp_path: Path, make_fleet: Fleet
) -> None:
    docs = make_fleet(_step(12, 4))
    for d in docs:
        span = d["recording"]["end_ns"] - d["recording"]["start_ns"]
        d["recording"]["start_ns"] = docs[0]["recording"]["start_ns"]
        d["recording"]["end_ns"] = d["recording"]["start_ns"] + span
    history = fleet_history(_db(tmp_path, docs))
    assert all(p.recent is None for p in history.primitives)  # path order is no history
    # Nothing could be tested, so the page must not read as "no change".
    assert history.tests_made == 0
    render_fleet_history_html(history, tmp_path / "h.html")
    page = (tmp_path / "h.html").read_text(encoding="utf-8")
    assert "No change could be tested" in page
    assert "No rate departed" not in page
    assert fleet_history_to_dict(history)["tests_made"] == 0


def test_a_steady_ordered_fleet_says_no_rate_departed(tmp_path: Path, make_fleet: Fleet) -> None:
    history = fleet_history(_db(tmp_path, make_fleet(_steady(8))))
    assert history.tests_made == len(history.primitives)
    render_fleet_history_html(history, tmp_path / "h.html")
    page = (tmp_path / "h.html").read_text(encoding="utf-8")
    assert "No rate departed from its history" in page
    assert "No change could be tested" not in page


def test_a_profile_change_is_flagged_between_configurations(
    tmp_path: Path, make_fleet: Fleet
) -> None:
    before = make_fleet(_steady(32))
    after = make_fleet(_step(0, 32))  # the same missions' identities, audited under another
    for d in after:
        d["profile"]["sha256"] = "f" * 64
    db = _db(tmp_path, [*before, *after])
    history = fleet_history(db, recent=4)
    assert len(history.configs) == 2
    line = [c for c in history.config_changes if c.primitive == "line"]
    assert len(line) == 1
    assert line[0].test.flagged
    assert line[0].test.direction == "up"
    assert line[0].test.baseline.endswith(before[0]["profile"]["sha256"][:8])
    assert line[0].test.recent.endswith("ffffffff")
    # Each configuration is its own history: nothing is counted twice.
    assert {p.missions for p in history.primitives} == {32}


def test_abort_and_fault_mode_rates(tmp_path: Path, make_fleet: Fleet) -> None:
    docs = make_fleet(_steady(8))
    robot = fleet_history(_db(tmp_path, docs)).robots[0]
    assert robot.missions == 8
    assert robot.assessed == 8
    assert robot.aborted == sum(1 for d in docs if d["verdict"]["aborted"])
    entered = sum(1 for d in docs if any(t["to"] == "FAULT" for t in d["transitions"]))
    assert robot.fault_mode_missions == entered
    assert robot.fault_mode_rate == pytest.approx(entered / 8)


def test_by_mission_and_the_json(tmp_path: Path, make_fleet: Fleet) -> None:
    db = _db(tmp_path, make_fleet(_step(12, 4)))
    history = fleet_history(db, by="mission", recent=4)
    line = next(p for p in history.primitives if p.primitive == "line")
    assert [s.period for s in line.series][:2] == ["1. mission_000.mcap", "2. mission_001.mcap"]
    doc = fleet_history_to_dict(history)
    text = json.dumps(doc, allow_nan=False)  # no NaN anywhere
    assert json.loads(text)["schema"] == "safety-audit/fleet-history"
    assert doc["audits"] == 16
    assert len(doc["worst"]) == 10  # type: ignore[arg-type]


def test_the_page_escapes_names_and_is_self_contained(tmp_path: Path, make_fleet: Fleet) -> None:
    hostile = '<script>alert(1)</script>"&\x1b[31m'
    docs = make_fleet(_step(48, 16))
    for d in docs:
        d["recording"]["path"] = f"/fleet/<img src=x onerror=alert(1)>{d['recording']['path']}"
    db = _db(tmp_path, docs, robot=hostile)
    out = tmp_path / "fleet.html"
    render_fleet_history_html(fleet_history(db), out)
    page = out.read_text("ascii")  # every non-ASCII character as a reference
    assert "<script>alert" not in page
    assert "<img src=x" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "\x1b" not in page
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)  # nothing fetched
    assert "<svg" in page  # the figures, inline
    assert "missions 49-64" in page  # the flag's window and its counts
