"""Profile values set by key path (``--set`` of replay and tuning), validated like the file."""

from __future__ import annotations

import pytest

from safety_audit.errors import ConfigError
from safety_audit.profile import load_profile, parse_override


def test_full_and_short_paths_set_the_value() -> None:
    base = load_profile()
    changed = load_profile(
        None,
        {
            "supervisor.xcrit": 30,
            "goto.p1_s": 8.0,
            "goto.line.occurrence": 3,
        },
    )
    assert base.supervisor.xcrit == 20
    assert changed.supervisor.xcrit == 30
    assert changed.skills["goto"].params["p1_s"] == 8.0
    line = {p.name: p for p in changed.skills["goto"].primitives}["line"]
    assert int(line.occurrence) == 3
    # Provenance tells the two apart.
    assert changed.sha256 != base.sha256
    assert "supervisor.xcrit=30" in changed.source


def test_same_overrides_same_profile() -> None:
    a = load_profile(None, {"supervisor.xcrit": 30, "supervisor.ycrit": 12})
    b = load_profile(None, {"supervisor.ycrit": 12, "supervisor.xcrit": 30})
    assert a == b


@pytest.mark.parametrize(
    ("path", "value", "needle"),
    [
        ("supervisor.xcritt", 30, "supervisor.xcritt"),  # the parser rejects the unknown key
        ("nosuch.thing", 1, "nosuch"),
        ("goto.primitives", 1, "is a section"),
        ("goto.line.severity", 3, "severity"),  # validated as the file is: 0, 2 or 6
    ],
)
def test_bad_overrides_name_the_key(path: str, value: object, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        load_profile(None, {path: value})


def test_command_line_assignment_is_yaml() -> None:
    assert parse_override("supervisor.xcrit=30") == ("supervisor.xcrit", 30)
    assert parse_override("supervisor.threshold_mode = percent") == (
        "supervisor.threshold_mode",
        "percent",
    )
    assert parse_override("goto.p1_s=7.5") == ("goto.p1_s", 7.5)
    with pytest.raises(ConfigError, match="PATH=VALUE"):
        parse_override("supervisor.xcrit")


def test_a_list_of_values_is_set_whole() -> None:
    changed = load_profile(None, {"model.cutpoints": [4, 20, 42, 60]})
    assert changed.model.cutpoints == (4, 20, 42, 60)
    _, value = parse_override("model.cutpoints=[4, 20, 42, 60]")
    assert load_profile(None, {"model.cutpoints": value}) == changed
    with pytest.raises(ConfigError, match="is a section"):
        load_profile(None, {"tasks": 1})
