"""The profile loader: the shipped Zarco profile, strict validation, MODEL.md 4.7 checks."""

from __future__ import annotations

import pytest

from safety_audit.domains import Availability, FaultSource, Occurrence, Severity
from safety_audit.errors import ConfigError, SafetyAuditWarning
from safety_audit.profile import default_profile_path, load_profile, parse_profile

ZARCO = default_profile_path().read_text()


def edited(old: str, new: str) -> str:
    assert old in ZARCO, old
    return ZARCO.replace(old, new, 1)


def test_zarco_has_the_papers_factors() -> None:
    profile = load_profile()
    goto = profile.skills["goto"]
    assert [p.name for p in goto.primitives] == ["acceleration_control", "line", "rotation"]
    line, rot, acc = (goto.primitive(n) for n in ("line", "rotation", "acceleration_control"))
    assert (line.severity, line.occurrence) == (Severity.CATASTROPHIC, Occurrence.VERY_LOW)
    assert (rot.severity, rot.occurrence) == (Severity.MINOR, Occurrence.LOW)
    assert (acc.severity, acc.occurrence) == (Severity.CATASTROPHIC, Occurrence.HIGH)
    assert rot.chi_by_source[FaultSource.SOFTWARE] is Availability.EMINENT
    assert acc.chi_by_source[FaultSource.SOFTWARE] is Availability.REDUNDANT
    s = profile.supervisor
    assert (s.zcrit, s.zzcrit, s.zmin, s.xcrit, s.ycrit, s.w) == (61, 61, 42, 20, 11, 1)
    assert goto.params["timeout_s"] == 120


def test_unknown_key_is_rejected_with_its_path() -> None:
    text = edited("    essential: true\n", "    essential: true\n    esential: true\n")
    with pytest.raises(ConfigError, match=r"unknown key skills\.goto\.esential"):
        parse_profile(text)


def test_out_of_domain_factor_names_the_key() -> None:
    text = edited("        severity: 6\n", "        severity: 3\n")
    with pytest.raises(
        ConfigError,
        match=r"skills\.goto\.primitives\.line\.severity must be one of 0, 2, 6, got 3",
    ):
        parse_profile(text)


def test_inverted_hysteresis_is_an_error() -> None:
    with pytest.raises(ConfigError, match=r"ycrit .* must be <= xcrit"):
        parse_profile(edited("  ycrit: 11\n", "  ycrit: 25\n"))


def test_input_must_name_a_declared_signal() -> None:
    text = edited("        inputs: [imu]\n", "        inputs: [lidar]\n")
    with pytest.raises(ConfigError, match="inputs\\[0\\] names signal 'lidar'"):
        parse_profile(text)


def test_cutpoints_must_increase() -> None:
    with pytest.raises(ConfigError, match=r"model\.cutpoints must be four strictly increasing"):
        parse_profile(edited("cutpoints: [5, 20, 42, 60]", "cutpoints: [5, 42, 20, 60]"))


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("  zmin: 42\n", "  zmin: 15\n", "zmin .* < xcrit"),
        ("  zzcrit: 61\n", "  zzcrit: 80\n", "single-skill"),
    ],
)
def test_suspicious_thresholds_warn(old: str, new: str, needle: str) -> None:
    with pytest.warns(SafetyAuditWarning, match=needle):
        parse_profile(edited(old, new))


def test_not_yaml_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="not valid YAML"):
        parse_profile("name: [unclosed")


def test_missing_file_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="cannot read profile"):
        load_profile("/nonexistent/profile.yaml")
