"""``fleet occurrence``: a simulated corpus gives back the occurrence levels injected into it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from safety_audit.domains import Occurrence
from safety_audit.fleet import fleet_occurrence, overlay_yaml, record_result
from safety_audit.model.occurrence import level_of_rate
from safety_audit.pipeline import audit
from safety_audit.profile import load_profile, read_overrides
from safety_audit.reports import result_to_dict

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
CORPUS = ("zarco_nominal", "zarco_gps_jumps", "zarco_thruster_fault", "zarco_onboard_misconfigured")
"""Simulated missions, each with its truth: the faults injected, episode by episode."""


@pytest.fixture(scope="module")
def corpus_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    db = tmp_path_factory.mktemp("occurrence") / "fleet.sqlite"
    for name in CORPUS:
        record_result(db, result_to_dict(audit(SAMPLES / f"{name}.mcap", progress=False)))
    return db


def _injected(bounds: tuple[float, float, float]) -> dict[str, Occurrence]:
    """Each GoTo primitive's level from the truth: injected episodes per hour of GoTo."""
    episodes: dict[str, int] = {"line": 0, "rotation": 0, "acceleration_control": 0}
    seconds = 0.0
    for name in CORPUS:
        truth = json.loads((SAMPLES / f"{name}.truth.json").read_text())
        seconds += sum(g["end_s"] - g["start_s"] for g in truth["gotos"])
        for f in truth["expected"]["faults"]:
            if f["cause"] != "timeout":  # a promotion, not an episode
                episodes[f["primitive"]] += 1
    return {p: level_of_rate(n / (seconds / 3600.0), bounds) for p, n in episodes.items()}


@pytest.mark.parametrize("bounds", [None, (5.0, 20.0, 50.0)])
def test_the_injected_levels_come_back(
    corpus_db: Path, bounds: tuple[float, float, float] | None
) -> None:
    overrides = None if bounds is None else {"model.occurrence_rates_per_h": list(bounds)}
    profile = load_profile("zarco", overrides=overrides)
    injected = _injected(profile.model.occurrence_rates_per_h)
    if bounds is not None:  # these bounds give the three primitives three different levels
        assert len(set(injected.values())) == 3
    result = fleet_occurrence(corpus_db, profile)
    assert result.recordings == len(CORPUS)
    assert result.same_profile == (bounds is None)
    levels = {r.primitive: r.level for r in result.rows}
    assert levels == injected
    line = next(r for r in result.rows if r.primitive == "line")
    assert line.episodes == 9  # the counts behind the level
    assert line.missions == len(CORPUS)


def test_the_overlay_is_what_overrides_reads(corpus_db: Path, tmp_path: Path) -> None:
    profile = load_profile("zarco", overrides={"model.occurrence_rates_per_h": [5, 20, 50]})
    result = fleet_occurrence(corpus_db, profile)
    path = tmp_path / "occurrence.yaml"
    text = overlay_yaml(result)
    path.write_text(text)
    overrides = read_overrides(path)
    assert overrides == result.overlay
    revised = load_profile("zarco", overrides=overrides)
    for row in result.rows:
        assert revised.skills[row.skill].primitive(row.primitive).occurrence == row.level
    assert "9 episode(s)" in text  # the counts, in the comments
    assert yaml.safe_load(text) == result.overlay


def test_a_skill_that_never_ran_gets_no_level(tmp_path: Path, corpus_db: Path) -> None:
    profile = load_profile("zarco_mission")
    result = fleet_occurrence(corpus_db, profile)
    ran = {r.skill for r in result.rows if r.level is not None}
    assert ran <= {"goto"}
    never = [r for r in result.rows if r.skill not in ran]
    assert never
    assert all(r.level is None and r.key not in result.overlay for r in never)
    assert "no level, the skill never ran" in overlay_yaml(result)


def test_one_robot_only(corpus_db: Path) -> None:
    profile = load_profile("zarco")
    assert fleet_occurrence(corpus_db, profile, robot="someone else").recordings == 0
    assert fleet_occurrence(corpus_db, profile, robot="zarco").recordings == len(CORPUS)
