"""``profile explain``: the paper's Table 3 per primitive, and what the thresholds can do.

Expected values come from the paper (Table 3, section 4), from MODEL.md (SC-04 to SC-06, E2/E3,
the 26-value level set and its gaps) and from the arithmetic written in the shipped profiles'
comments, not from the code under test.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from safety_audit.cli import EXIT_OK, EXIT_USAGE, main
from safety_audit.profile import load_profile, parse_profile, read_profile_text, shipped_profiles
from safety_audit.reports import explanation_to_dict, format_explanation
from safety_audit.supervisor.explain import PrimitiveTable, ProfileExplanation, explain_profile

ZARCO = read_profile_text("zarco")[0]
HUSKY = read_profile_text("husky")[0]


def edited(text: str, *edits: tuple[str, str]) -> str:
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def explain(text: str) -> ProfileExplanation:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return explain_profile(parse_profile(text))


def prim(e: ProfileExplanation, skill: str, name: str) -> PrimitiveTable:
    table = next(s for s in e.skills if s.name == skill)
    return next(p for p in table.primitives if p.name == name)


def codes(e: ProfileExplanation) -> list[str]:
    return [f.code for f in e.findings]


@pytest.fixture(scope="module")
def zarco() -> ProfileExplanation:
    return explain_profile(load_profile("zarco"))


# Table 3 of the paper, with χ free in {0, 1, 2} and P in {1, 2} (MODEL.md SC-04 to SC-06).
TABLE3 = {
    "line": ("(6 × 2) × [Availability + (Persistence × 1)]", 12, 48, {12, 24, 36, 48}),
    "rotation": ("(2 × 2) × [Availability + (Persistence × 2)]", 8, 24, {8, 12, 16, 20, 24}),
    "acceleration_control": (
        "(6 × 2) × [Availability + (Persistence × 3)]",
        36,
        96,
        {36, 48, 60, 72, 84, 96},
    ),
}


@pytest.mark.parametrize("name", sorted(TABLE3))
def test_zarco_reproduces_table_3(zarco: ProfileExplanation, name: str) -> None:
    formula, low, high, values = TABLE3[name]
    p = prim(zarco, "goto", name)
    assert p.formula == formula
    assert (p.table3[0], p.table3[-1]) == (low, high)
    assert set(p.table3) == values


def test_zarco_with_its_own_chi_narrows_table_3(zarco: ProfileExplanation) -> None:
    # MODEL.md E2/E3: under the example's fixed χ, Line ∈ {36, 48}, Rotation ∈ {12, 16, 20, 24}
    # and AccCtrl ∈ {36, 60, 72, 96}; 0 is "no active fault" (E8).
    assert set(prim(zarco, "goto", "line").reachable) == {0, 36, 48}
    assert set(prim(zarco, "goto", "rotation").reachable) == {0, 12, 16, 20, 24}
    assert set(prim(zarco, "goto", "acceleration_control").reachable) == {0, 36, 60, 72, 96}
    goto = next(s for s in zarco.skills if s.name == "goto")
    assert set(goto.reachable) == {0, 12, 16, 20, 24, 36, 48, 60, 72, 96}
    assert goto.levels == ("HIGH", "MEDIUM", "WEAK", "SERIOUS", "FATAL")
    rotation = {r.source: r for r in prim(zarco, "goto", "rotation").sources}
    assert (rotation["software"].chi, rotation["software"].scores) == ((1,), (12, 20))
    assert rotation["unknown"].chi_from == "not listed: Singular"


def test_zarco_flags_the_61_to_71_gap_at_zcrit(zarco: ProfileExplanation) -> None:
    (task,) = zarco.tasks
    zcrit = next(c for c in task.thresholds if c.key == "zcrit")
    assert (zcrit.resolved, zcrit.gap, zcrit.first, zcrit.acts_as) == (61, (60, 72), 72, 72)
    gap = next(f for f in zarco.findings if f.code == "zcrit_gap")
    assert gap.path == "supervisor.zcrit"
    assert "between 61 and 71" in gap.message
    assert "acts as 72" in gap.message


def test_zarco_other_thresholds(zarco: ProfileExplanation) -> None:
    (task,) = zarco.tasks
    by_key = {c.key: c for c in task.thresholds}
    # w > 20 first holds at 24 and 20 itself is reachable (Rotation software, permanent).
    assert (by_key["xcrit"].gap, by_key["xcrit"].first) == (None, 24)
    # Nothing lies between 0 and 12: the return to Normal (R < 11) needs every fault cleared.
    assert (by_key["ycrit"].gap, by_key["ycrit"].first) == ((0, 12), 0)
    # GoTo cannot produce 42 (MODEL.md E6): S > 42 first holds at 48.
    assert (by_key["zmin"].gap, by_key["zmin"].first) == ((36, 48), 48)
    assert "zzcrit_gap" in codes(zarco)


def test_line_and_rotation_can_never_reach_fatal(zarco: ProfileExplanation) -> None:
    never = [f.path for f in zarco.findings if f.code == "never_fatal"]
    assert never == ["skills.goto.primitives.line", "skills.goto.primitives.rotation"]


def test_cli_text_shows_table_3_and_the_gap(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["profile", "explain", "zarco"]) == EXIT_OK
    out = capsys.readouterr().out
    for row in ("12 ≤ w ≤ 48", "8 ≤ w ≤ 24", "36 ≤ w ≤ 96"):
        assert row in out
    assert "no value lies between 61 and 71" in out
    assert "Zcrit = 61 acts as 72" in out


def test_cli_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["profile", "explain", "zarco", "--format", "json"]) == EXIT_OK
    doc = json.loads(capsys.readouterr().out)
    (goto,) = doc["skills"]
    line = next(p for p in goto["primitives"] if p["name"] == "line")
    assert (line["table3"]["min"], line["table3"]["max"]) == (12, 48)
    (task,) = doc["tasks"]
    zcrit = next(c for c in task["thresholds"] if c["key"] == "zcrit")
    assert zcrit["gap"] == [60, 72]


@pytest.mark.parametrize("name", shipped_profiles())
@pytest.mark.parametrize("fmt", ["text", "json"])
def test_every_shipped_profile_explains(
    name: str, fmt: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["profile", "explain", name, "--format", fmt]) == EXIT_OK
    first = capsys.readouterr()
    assert first.err == ""
    assert main(["profile", "explain", name, "--format", fmt]) == EXIT_OK
    assert capsys.readouterr().out == first.out  # deterministic


def test_an_invalid_profile_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(edited(ZARCO, ("        severity: 6\n", "        severity: 3\n")))
    assert main(["profile", "explain", str(path)]) == EXIT_USAGE
    assert "skills.goto.primitives.line.severity" in capsys.readouterr().err


def test_husky_never_aborts(capsys: pytest.CaptureFixture[str]) -> None:
    # husky.yaml's own arithmetic: GNSS 16 or 28, heading rate 12 (Eminent only: no monitor
    # takes a yaw_rate unit out), speed 36 or 48; no skill reaches Fatal, S tops at 76.
    e = explain_profile(load_profile("husky"))
    assert set(prim(e, "localization", "gnss").reachable) == {0, 16, 28}
    assert set(prim(e, "localization", "heading_rate").reachable) == {0, 12}
    assert set(prim(e, "drive", "speed").reachable) == {0, 36, 48}
    (task,) = e.tasks
    assert task.sums[-1] == 76
    assert {"zcrit_never", "zzcrit_never"} <= set(codes(e))


def test_mission_profile_resources_and_feeds() -> None:
    e = explain_profile(load_profile("zarco_mission"))
    # zarco_mission.yaml: one receiver lost is Eminent (36), both lost Singular (48), 72 once
    # permanent; 60 is Eminent and permanent.
    assert set(prim(e, "localization", "gnss").reachable) == {0, 36, 48, 60, 72}
    shared = [f for f in e.findings if f.code == "shared_resource"]
    assert [f.path for f in shared] == ["resources.drives"]
    assert "energy, goto" in shared[0].message
    feeds = {f.path: f.message for f in e.findings if f.code == "feeds_double_count"}
    gnss = "skills.localization.primitives.gnss.feeds[0]"
    assert gnss in feeds
    # Both receivers lost (Singular): 48, 72 permanent; Line impaired: 12 × (2 + P × 1).
    assert "localization ({48, 72})" in feeds[gnss]
    assert "goto.line ({36, 48})" in feeds[gnss]


def test_percent_thresholds_are_resolved_before_they_are_judged() -> None:
    # 20 % and 11 % of 120 (one counted skill) are 24 and 13.2.
    e = explain(edited(ZARCO, ("  threshold_mode: absolute\n", "  threshold_mode: percent\n")))
    (task,) = e.tasks
    by_key = {c.key: c for c in task.thresholds}
    assert task.percent_reference == 120
    assert (by_key["xcrit"].resolved, by_key["xcrit"].gap) == (24, None)
    assert by_key["ycrit"].resolved == pytest.approx(13.2)
    assert (by_key["ycrit"].gap, by_key["ycrit"].acts_as) == ((12, 16), 16)


def test_percent_xcrit_above_zzcrit_is_found() -> None:
    # 55 % of 120 is 66: legal as written (55 < zzcrit 61), but Fault Mode would need S > 66,
    # and every such S reachable here (72, 96) has aborted first.
    e = explain(
        edited(
            ZARCO,
            ("  threshold_mode: absolute\n", "  threshold_mode: percent\n"),
            ("  xcrit: 20\n", "  xcrit: 55\n"),
        )
    )
    assert "xcrit_above_zzcrit" in codes(e)
    assert "zmin_below_xcrit" in codes(e)  # 42 < 66


def test_hysteresis_band_without_a_reachable_value() -> None:
    e = explain(
        edited(ZARCO, ("  xcrit: 20\n", "  xcrit: 23\n"), ("  ycrit: 11\n", "  ycrit: 21\n"))
    )
    assert "hysteresis_empty" in codes(e)
    assert "hysteresis_empty" not in codes(explain(ZARCO))


def test_zmin_below_xcrit() -> None:
    e = explain(edited(ZARCO, ("  zmin: 42\n", "  zmin: 15\n")))
    assert [f.path for f in e.findings if f.code == "zmin_below_xcrit"] == ["supervisor.zmin"]


def test_a_primitive_nothing_raises() -> None:
    text = edited(
        HUSKY,
        (
            "  drive:\n    essential: true\n    active: always\n    primitives:\n",
            "  drive:\n    essential: true\n    active: always\n    primitives:\n"
            "      brakes: {severity: 6, extent: 2, occurrence: 1}\n",
        ),
    )
    e = explain(text)
    assert [f.path for f in e.findings if f.code == "no_rules"] == [
        "skills.drive.primitives.brakes"
    ]
    assert prim(e, "drive", "brakes").reachable == (0,)


def test_unknown_worst_enters_what_the_supervisor_sees() -> None:
    e = explain(edited(HUSKY, ("  unknown_policy: hold\n", "  unknown_policy: worst\n")))
    # Singular and permanent: GNSS 4 × (2 + 2 × 3) = 32, heading rate 4 × (2 + 2 × 2) = 24.
    assert prim(e, "localization", "gnss").unknown_worst == 32
    local = next(s for s in e.skills if s.name == "localization")
    assert set(local.supervisor_view) - set(local.reachable) == {24, 32}


def test_observed_occurrence_takes_every_level() -> None:
    e = explain(
        edited(ZARCO, ("  timeout_scope: all\n", "  timeout_scope: all\n  occurrence: observed\n"))
    )
    line = prim(e, "goto", "line")
    # 12 × (χ + P × O) for χ 0-2, P 1-2, O 1-4: 12 to 12 × (2 + 8) = 120.
    assert (line.table3[0], line.table3[-1]) == (12, 120)
    assert line.formula == "(6 × 2) × [Availability + (Persistence × Occurrence)]"
    assert "occurrence_observed" in codes(e)


def test_coefficients_scale_the_table() -> None:
    e = explain(
        edited(
            ZARCO,
            ("  timeout_scope: all\n", "  timeout_scope: all\n  coefficients: {severity: 1.5}\n"),
        )
    )
    line = prim(e, "goto", "line")
    # (1.5 × 6) × 2 = 18: 18 × (0 + 1) to 18 × (2 + 2).
    assert (line.table3[0], line.table3[-1]) == (18, 72)
    assert line.formula.startswith("(1.5·6 × 2)")


def test_text_and_dict_agree(zarco: ProfileExplanation) -> None:
    doc = explanation_to_dict(zarco)
    text = format_explanation(zarco)
    for finding in doc["findings"]:  # type: ignore[attr-defined]
        assert finding["message"] in text


def test_a_skill_in_no_task_is_found() -> None:
    e = explain(edited(HUSKY, ("    skills: [localization, drive]\n", "    skills: [drive]\n")))
    assert [f.path for f in e.findings if f.code == "unwatched_skill"] == ["skills.localization"]
    (task,) = e.tasks
    assert task.sums[-1] == 48  # the drive alone
