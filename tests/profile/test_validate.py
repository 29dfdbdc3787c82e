"""``profile validate``: every error of a profile at once, each with its key path."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from safety_audit.cli import EXIT_OK, EXIT_USAGE, main
from safety_audit.errors import ConfigError
from safety_audit.profile import (
    default_profile_path,
    parse_profile,
    read_profile_text,
    shipped_profiles,
    validate_profile_text,
)

ZARCO = default_profile_path().read_text()
HUSKY = read_profile_text("husky")[0]


def edited(text: str, *edits: tuple[str, str]) -> str:
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


# Five mistakes in five places: a signal, a primitive's factor, a skill's key, a task and the
# supervisor. Each with the key path it must be reported at and what the message must expect.
FIVE = edited(
    ZARCO,
    ("    period_s: 0.01\n", "    period_s: -1\n"),  # signals.imu
    ("        severity: 6\n", "        severity: 3\n"),  # the first primitive, line
    ("    essential: true\n", "    essential: true\n    esential: true\n"),
    ("    skills: [goto]\n", "    skills: [goto, gotoo]\n"),
    ("  unknown_policy: hold\n", "  unknown_policy: maybe\n"),
)
FIVE_EXPECTED = {
    "signals.imu.period_s": "must be a number > 0, got -1",
    "skills.goto.primitives.line.severity": "must be one of 0, 2, 6, got 3",
    "skills.goto.esential": "(allowed here: active, essential, params, primitives)",
    "tasks[0].skills[1]": "names skill 'gotoo', not declared",
    "supervisor.unknown_policy": "must be one of hold, worst, got 'maybe'",
}


def test_five_mistakes_are_all_reported_with_their_key_paths() -> None:
    issues = validate_profile_text(FIVE)
    assert all(i.severity == "error" for i in issues)
    assert {i.path: i.message for i in issues}.keys() == FIVE_EXPECTED.keys()
    for issue in issues:
        assert issue.path in issue.message
        assert FIVE_EXPECTED[issue.path] in issue.message


def test_the_cli_reports_all_five_and_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "five.yaml"
    path.write_text(FIVE)
    assert main(["profile", "validate", str(path)]) == EXIT_USAGE
    out = capsys.readouterr().out.splitlines()
    errors = [line for line in out if ": error: " in line]
    assert len(errors) == 5
    for key, expected in FIVE_EXPECTED.items():
        assert any(key in line and expected in line for line in errors), key
    assert all(line.startswith(f"{path}: error: ") for line in errors)
    assert out[-1] == f"{path}: 5 error(s)"


def test_json_format_lists_the_same_issues(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "five.yaml"
    path.write_text(FIVE)
    assert main(["profile", "validate", str(path), "--format", "json"]) == EXIT_USAGE
    doc = json.loads(capsys.readouterr().out)
    assert doc["valid"] is False
    assert doc["errors"] == 5
    assert {i["path"] for i in doc["issues"]} == FIVE_EXPECTED.keys()


def test_parse_profile_still_raises_and_names_every_error() -> None:
    with pytest.raises(ConfigError) as caught:
        parse_profile(FIVE, source="five.yaml")
    message = str(caught.value)
    assert message.startswith("five.yaml: 5 errors: ")
    for key, expected in FIVE_EXPECTED.items():
        assert key in message
        assert expected in message


def test_a_single_error_keeps_its_one_line_message() -> None:
    with pytest.raises(ConfigError) as caught:
        parse_profile(edited(ZARCO, ("        severity: 6\n", "        severity: 3\n")), "z.yaml")
    assert str(caught.value) == (
        "z.yaml: skills.goto.primitives.line.severity must be one of 0, 2, 6, got 3"
    )


@pytest.mark.parametrize("name", shipped_profiles())
def test_every_shipped_profile_is_valid(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert validate_profile_text(read_profile_text(name)[0]) == ()
    assert main(["profile", "validate", name]) == EXIT_OK
    assert capsys.readouterr().out == f"safety_audit/profiles/{name}.yaml (shipped): valid\n"


def test_warnings_are_printed_but_pass(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "low_zmin.yaml"
    path.write_text(edited(ZARCO, ("  zmin: 42\n", "  zmin: 15\n")))
    assert main(["profile", "validate", str(path)]) == EXIT_OK
    out = capsys.readouterr().out.splitlines()
    assert out[0] == (
        f"{path}: warning: supervisor.zmin (15) < xcrit (20): every Fault Mode entry reconfigures"
    )
    assert out[-1] == f"{path}: valid, 1 warning(s)"


def test_an_error_in_a_referenced_signal_is_not_reported_twice() -> None:
    # acceleration_control lists imu in its inputs: imu is declared, only its period is wrong.
    issues = validate_profile_text(edited(ZARCO, ("    period_s: 0.01\n", "    period_s: 0\n")))
    assert [i.path for i in issues] == ["signals.imu.period_s"]


def test_every_bad_key_of_one_monitor_is_reported() -> None:
    text = edited(
        HUSKY,
        (
            "tolerance: 0.2, max_age_s: 0.1, confirm_s: 1.0",
            "tolerance: -1, max_age_s: 0.1, confirm_s: -2",
        ),
    )
    where = "skills.localization.primitives.heading_rate.monitors[0]"
    assert [i.path for i in validate_profile_text(text)] == [
        f"{where}.tolerance",
        f"{where}.confirm_s",
    ]


def test_missing_top_level_keys_do_not_hide_the_rest() -> None:
    text = edited(ZARCO, ("name: zarco\n", ""), ("        extent: 2\n", "        extent: 5\n"))
    paths = [i.path for i in validate_profile_text(text)]
    assert paths == ["name", "skills.goto.primitives.line.extent"]


def test_not_yaml_is_one_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("name: [unclosed\n")
    assert main(["profile", "validate", str(path)]) == EXIT_USAGE
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"{path}: error: not valid YAML: ")
    assert out[-1] == f"{path}: 1 error(s)"


def test_an_unreadable_file_is_one_line_and_exit_2_as_in_audit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nowhere.yaml"
    assert main(["profile", "validate", str(missing)]) == EXIT_USAGE
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1
    assert str(missing) in lines[0]
    assert "No such file or directory" in lines[0]


def test_a_blank_string_is_refused_as_a_scenario_refuses_it() -> None:
    """One node reader for profiles and scenarios (issue 15): a blank name is no name."""
    text = edited(ZARCO, ("    topic: /zarco/gps1/fix\n", "    topic: '   '\n"))
    messages = [i.message for i in validate_profile_text(text) if i.severity == "error"]
    assert messages == ["signals.gps1.topic must be a non-empty string, got '   '"]
