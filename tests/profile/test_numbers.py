"""Every numeric field of a profile is a finite number, however it is given (issue 14).

One field of each kind the profile has (an integer, a float, an optional float, a list of cut
points, a supervisor threshold, a monitor parameter) gets NaN, +inf, -inf and a huge integer,
in the file, as a ``--set`` value and as a Python override; each is refused with its key path.
NaN matters most: ``zcrit: .nan`` compares false with every score, so before this check the
thruster-fault sample ended NORMAL instead of aborted.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from safety_audit.errors import ConfigError
from safety_audit.profile import (
    default_profile_path,
    load_profile,
    parse_override,
    parse_profile,
    read_overrides,
    validate_profile_text,
)
from safety_audit.profile.yamlio import read_integer, read_number

ZARCO = default_profile_path().read_text(encoding="utf-8")

FIELDS = {
    # kind: (line of the shipped profile, its text with {v} for the value, key path)
    "threshold": ("  zcrit: 61\n", "  zcrit: {v}\n", "supervisor.zcrit"),
    "abort threshold": ("  zzcrit: 61\n", "  zzcrit: {v}\n", "supervisor.zzcrit"),
    "float": ("  settle_s: 10.0\n", "  settle_s: {v}\n", "supervisor.settle_s"),
    "integer": ("  w: 1\n", "  w: {v}\n", "supervisor.w"),
    "cut points": (
        "  cutpoints: [5, 20, 42, 60]\n",
        "  cutpoints: [5, 20, {v}, 60]\n",
        "model.cutpoints[2]",
    ),
    "skill parameter": ("      p1_s: 5.0\n", "      p1_s: {v}\n", "skills.goto.params.p1_s"),
    "detector setting": (
        "    thrust_tolerance: 0.2\n",
        "    thrust_tolerance: {v}\n",
        "detectors.goto.thrust_tolerance",
    ),
}
"""One field of each numeric kind in the shipped Zarco profile."""

OPTIONAL = ("  settle_s: 10.0\n", "  settle_s: 10.0\n  percent_reference: {v}\n")
"""An optional float the shipped profile leaves out (None by default)."""

NON_FINITE = {".nan": ".nan", ".inf": ".inf", "-.inf": "-.inf", "1e400": "1e400"}
"""YAML spellings of a value that is not a finite number, and how a message shows it."""

HUGE = "9" * 5000
"""An integer Python 3.11 refuses to convert from text (more than 4300 digits)."""


def edited(old: str, new: str) -> str:
    assert old in ZARCO, old
    return ZARCO.replace(old, new, 1)


def test_every_field_of_the_table_is_in_the_shipped_profile() -> None:
    for old, _, _ in FIELDS.values():
        assert old in ZARCO
    assert OPTIONAL[0] in ZARCO


@pytest.mark.parametrize("kind", FIELDS)
@pytest.mark.parametrize("spelled", NON_FINITE)
def test_a_non_finite_number_in_the_file_is_refused_with_its_key_path(
    kind: str, spelled: str
) -> None:
    old, new, path = FIELDS[kind]
    text = edited(old, new.format(v=spelled))
    with pytest.raises(ConfigError) as caught:
        parse_profile(text)
    message = str(caught.value)
    assert path in message
    if kind == "integer":
        assert f"{path} must be an integer" in message
    else:
        assert f"{path} must be a finite number" in message
    # validate finds the same, as an issue with the path.
    issues = [i for i in validate_profile_text(text) if i.severity == "error"]
    assert [i.path for i in issues] == [path]


@pytest.mark.parametrize("kind", FIELDS)
@pytest.mark.parametrize("digits", [31, 5000, 100_000])
def test_a_huge_integer_in_the_file_is_refused_with_its_key_path(kind: str, digits: int) -> None:
    old, new, path = FIELDS[kind]
    text = edited(old, new.format(v="9" * digits))
    with pytest.raises(ConfigError, match=f"an integer of {digits} digits") as caught:
        parse_profile(text)
    message = str(caught.value)
    assert path in message
    assert len(message) < 400


@pytest.mark.parametrize("spelled", [*NON_FINITE, HUGE])
def test_an_optional_float_is_refused_too(spelled: str) -> None:
    text = edited(OPTIONAL[0], OPTIONAL[1].format(v=spelled))
    with pytest.raises(ConfigError, match=r"supervisor\.percent_reference"):
        parse_profile(text)


def test_thirty_digits_are_still_a_number() -> None:
    text = edited(*(s.format(v="9" * 30) for s in FIELDS["float"][:2]))
    assert parse_profile(text).supervisor.settle_s == float("9" * 30)


def test_an_exponent_without_a_point_is_a_number_as_in_yaml_1_2() -> None:
    # YAML 1.1 reads 1e3 as the string "1e3"; the product reads it as 1000.0.
    profile = parse_profile(edited(FIELDS["float"][0], "  settle_s: 1e1\n"))
    assert profile.supervisor.settle_s == 10.0


@pytest.mark.parametrize("kind", FIELDS)
@pytest.mark.parametrize("spelled", NON_FINITE)
def test_a_non_finite_set_value_is_refused_with_its_key_path(kind: str, spelled: str) -> None:
    path = FIELDS[kind][2]
    if "[" in path:  # a list is set whole
        path, assignment = "model.cutpoints", f"model.cutpoints=[5, 20, {spelled}, 60]"
    else:
        assignment = f"{path}={spelled}"
    with pytest.raises(ConfigError) as caught:
        parse_override(assignment)
    message = str(caught.value)
    assert message.startswith(f"--set {path}")
    assert "must be a finite number" in message


@pytest.mark.parametrize("kind", FIELDS)
@pytest.mark.parametrize(
    "value", [math.nan, math.inf, -math.inf, 10**400, "inf", ".nan", "1e400"], ids=repr
)
def test_a_non_finite_python_override_is_refused_with_its_key_path(
    kind: str, value: object
) -> None:
    path = FIELDS[kind][2]
    if "[" in path:
        path, value = "model.cutpoints", [5, 20, value, 60]
    with pytest.raises(ConfigError) as caught:
        load_profile(None, {path: value})
    message = str(caught.value)
    assert FIELDS[kind][2] in message
    assert "must be" in message
    assert len(message) < 600


@pytest.mark.parametrize("spelled", NON_FINITE)
def test_an_overrides_file_is_read_as_a_profile_is(tmp_path: Path, spelled: str) -> None:
    good = tmp_path / "good.yaml"
    good.write_text("supervisor.xcrit: 30\nmodel.cutpoints: [5, 20, 42, 60]\n", encoding="utf-8")
    assert read_overrides(good) == {"supervisor.xcrit": 30, "model.cutpoints": [5, 20, 42, 60]}
    assert load_profile(None, read_overrides(good)).supervisor.xcrit == 30
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"supervisor.xcrit: {spelled}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"supervisor\.xcrit must be a finite number"):
        read_overrides(bad)
    cut = tmp_path / "cut.yaml"
    cut.write_text(f"model.cutpoints: [5, {spelled}, 42, 60]\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"model\.cutpoints\[1\] must be a finite number"):
        read_overrides(cut)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("supervisor.xcrit: 1\nsupervisor.xcrit: 2\n", "duplicate key 'supervisor.xcrit'"),
        ("[1, 2]\n", "mapping of key paths"),
        ("\xff", None),
    ],
)
def test_a_bad_overrides_file_is_one_config_error(
    tmp_path: Path, text: str, needle: str | None
) -> None:
    file = tmp_path / "o.yaml"
    if needle is None:
        file.write_bytes(b"supervisor.xcrit: \xff\n")
        needle = "not UTF-8"
    else:
        file.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=needle):
        read_overrides(file)


def test_the_number_reader_itself() -> None:
    assert read_number(3, "k") == 3.0
    assert read_number(-2.5, "k") == -2.5
    for value in (math.nan, math.inf, -math.inf, 10**400, "inf", "-Infinity", ".NaN", "1e400"):
        with pytest.raises(ConfigError, match="k must be a finite number"):
            read_number(value, "k")
    for value in (True, None, "five", [1], {"a": 1}):
        with pytest.raises(ConfigError, match="k must be a number"):
            read_number(value, "k")
    with pytest.raises(ConfigError, match="k must be a number > 0, got 0"):
        read_number(0, "k", positive=True)
    with pytest.raises(ConfigError, match="k must be a number <= 2"):
        read_number(3, "k", maximum=2)
    assert read_integer(7, "w") == 7
    for value in (1.5, math.nan, True, "1"):
        with pytest.raises(ConfigError, match="w must be an integer"):
            read_integer(value, "w")
    with pytest.raises(ConfigError, match="at most 30 digits"):
        read_integer(10**40, "w")


def test_nan_no_longer_hides_the_thruster_fault_abort() -> None:
    """The reproduction: with ``zcrit: .nan`` the profile does not load at all."""
    for key in ("zcrit", "zzcrit"):
        old = f"  {key}: 61\n"
        with pytest.raises(ConfigError, match=f"supervisor.{key} must be a finite number"):
            parse_profile(edited(old, f"  {key}: .nan\n"))
