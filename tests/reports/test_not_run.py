"""A skill that never ran is "not run", and nothing assessed is UNKNOWN: never 0, never High.

MODEL.md 4.6: the 0 a skill that has not run contributes to S is the sum's arithmetic only; in
the verdict and every report it has no score and no level.
"""

from __future__ import annotations

from typing import Any

from safety_audit.detectors._records import SkillRun, Unknown
from safety_audit.model.score import Level
from safety_audit.readers._types import IntegrityIssue, IntegrityKind
from safety_audit.reports import build_report, result_to_dict


def _run(cases: Any, skill: str, task: str, start_s: float, end_s: float | None) -> SkillRun:
    params = dict(cases.multi_skill_profile().skills["goto"].params)
    end = None if end_s is None else cases.at(end_s)
    return SkillRun(skill, task, 0, cases.at(start_s), end, params, None)


def test_no_run_at_all_is_not_run_and_unknown(cases: Any, validate: Any) -> None:
    result = cases.make_result(runs=())
    v = result.verdict
    assert v.worst_level is None
    assert v.nothing_assessed
    assert v.not_run == ("goto",)
    doc = result_to_dict(result)
    assert validate(doc) == []
    assert doc["verdict"]["worst_level"] == "UNKNOWN"
    (skill,) = doc["skills"]
    assert (skill["ran"], skill["max_score"], skill["worst_level"]) == (False, None, "NOT_RUN")
    assert [s["score"] for s in skill["timeline"]] == [None]
    assert doc["tasks"][0]["assessed"] is False
    assert {a["level"] for a in doc["advisory"]} == {"NOT_RUN"}
    assert build_report(result).tasks[0].s_steps == ()  # no S of 0 on no data


def test_skills_that_did_not_run_beside_one_that_did(cases: Any, validate: Any) -> None:
    profile = cases.multi_skill_profile()
    result = cases.make_result(profile=profile, runs=(_run(cases, "goto", "inspection", 2, 55),))
    v = result.verdict
    assert v.worst_level is Level.HIGH  # goto was assessed over its run and had no fault
    assert not v.nothing_assessed
    assert v.not_run == tuple(s for s in profile.skill_order() if s != "goto")
    assert set(v.not_run) == {"survey", "dock"}
    doc = result_to_dict(result)
    assert validate(doc) == []
    skills = {s["name"]: s for s in doc["skills"]}
    assert skills["goto"]["worst_level"] == "HIGH"
    assert skills["goto"]["max_score"] == 0.0
    for name in ("survey", "dock"):
        assert (skills[name]["ran"], skills[name]["max_score"]) == (False, None)
        assert skills[name]["worst_level"] == "NOT_RUN"
    tasks = {t["name"]: t for t in doc["tasks"]}
    assert tasks["inspection"]["assessed"] is True
    assert tasks["docking"]["assessed"] is False
    assert {a["level"] for a in doc["advisory"] if a["task"] == "docking"} == {"NOT_RUN"}
    data = build_report(result)
    assert next(t for t in data.tasks if t.name == "docking").s_steps == ()


def test_a_skill_that_ran_with_every_primitive_unknown_is_unknown(cases: Any) -> None:
    gaps = [
        Unknown("goto", p, cases.at(2.0), cases.at(55.0), "no odom")
        for p in ("acceleration_control", "line", "rotation")
    ]
    result = cases.make_result(unknown=gaps)
    assert result.verdict.worst_level is None
    assert result.verdict.nothing_assessed
    assert result.verdict.not_run == ()
    (skill,) = result_to_dict(result)["skills"]
    assert skill["ran"] is True
    assert skill["worst_level"] == "UNKNOWN"  # ran, but never assessed: not High, not "not run"


def test_one_primitive_known_is_assessed_in_part(cases: Any) -> None:
    gaps = [Unknown("goto", "acceleration_control", cases.at(2.0), cases.at(55.0), "no imu")]
    result = cases.make_result(unknown=gaps)
    assert result.verdict.worst_level is None  # only High, with a gap: UNKNOWN
    assert not result.verdict.nothing_assessed


def test_a_run_that_lasted_no_time_is_no_run(cases: Any) -> None:
    result = cases.make_result(runs=(_run(cases, "goto", "inspection", 5, 5),))
    assert result.verdict.not_run == ("goto",)
    assert result.verdict.worst_level is None
    assert result.verdict.nothing_assessed


def test_a_lossy_file_is_not_high(cases: Any) -> None:
    lost = IntegrityIssue(IntegrityKind.TRUNCATED, "", cases.at(60.0), cases.at(60.0), "cut")
    result = cases.make_result(integrity=[lost])
    assert result.verdict.worst_level is None
    (skill,) = result_to_dict(result)["skills"]
    assert skill["worst_level"] == "UNKNOWN"


def test_a_known_fault_is_never_hidden_by_missing_runs(cases: Any) -> None:
    result = cases.make_result(faults=cases.thruster_faults(), runs=())
    assert result.verdict.worst_level is Level.FATAL
    assert result.verdict.not_run == ()


def test_the_report_labels_skills_that_did_not_run(cases: Any) -> None:
    from safety_audit.reports._html import render_html_text  # noqa: PLC0415

    profile = cases.multi_skill_profile()
    result = cases.make_result(profile=profile, runs=(_run(cases, "goto", "inspection", 2, 55),))
    html = render_html_text(build_report(result))
    header = html[html.index('id="verdict"') : html.index("</header>")]
    assert "survey: not run" in header
    assert "dock: not run" in header
    assert html.count("This skill never ran in the recording") == 2
    assert html.count('chip lvl-HIGH">HIGH') >= 1  # goto ran, was assessed and had no fault
    docking = html[html.index("Task <b>docking</b>") :]
    assert docking.startswith('Task <b>docking</b>: final mode <span class="chip mode-unassessed">')


def test_an_advisory_of_high_while_a_score_is_unknown_is_unknown(cases: Any) -> None:
    gap = Unknown("goto", "acceleration_control", cases.at(0.0), cases.at(20.0), "no imu")
    result = cases.make_result(unknown=[gap])
    first = build_report(result).advisory[0]
    assert first.t_s == 0.0
    assert first.level == "UNKNOWN"  # the replay held 0 there: not a finding of High
