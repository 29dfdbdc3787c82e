"""``--fail-on``: a comma list of abort, levels and unknown, on audit and batch.

The property tests check the gate against an oracle written from the documented rule, over
every verdict shape; the end-to-end tests check the shipped samples and the exit codes.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from safety_audit.cli import EXIT_FINDING, EXIT_OK, EXIT_UNASSESSABLE, EXIT_USAGE, main
from safety_audit.cli._common import (
    FAIL_ON_TOKENS,
    LEVELS,
    exit_code,
    gate_reached,
    parse_fail_on,
    printable,
)
from safety_audit.errors import ConfigError
from safety_audit.model.score import Level
from safety_audit.pipeline import Verdict
from safety_audit.supervisor.machine import Mode

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_logs"
NOMINAL = SAMPLES / "zarco_nominal.mcap"
THRUSTER = SAMPLES / "zarco_thruster_fault.mcap"
NO_IMU = SAMPLES / "zarco_nominal_no_imu.mcap"
TRUNCATED = SAMPLES / "zarco_thruster_fault_truncated.mcap"

_RANK = {name: i for i, name in enumerate(LEVELS)}


@st.composite
def verdicts(draw: st.DrawFn) -> Verdict:
    """Any verdict the audit can give, and the shapes it should never give too."""
    aborted = draw(st.booleans())
    reasons = draw(st.lists(st.text(max_size=20), max_size=3))
    return Verdict(
        final_mode=Mode.ABORT if aborted else draw(st.sampled_from(list(Mode))),
        aborted=aborted,
        abort_t_ns=draw(st.integers(0, 10**12)) if aborted else None,
        abort_reason="ABORT_SINGLE" if aborted else None,
        worst_level=draw(st.none() | st.sampled_from(list(Level))),
        assessable=draw(st.booleans()),
        not_assessed=tuple(reasons),
        nothing_assessed=draw(st.booleans()),
    )


token_sets = st.frozensets(st.sampled_from(FAIL_ON_TOKENS), min_size=1)


def oracle(verdict: Verdict, tokens: frozenset[str]) -> set[str]:
    """The rule as docs/ci.md states it."""
    out = set()
    worst = verdict.worst_level
    if "abort" in tokens and verdict.aborted:
        out.add("abort")
    if "unknown" in tokens and (
        worst is None or not verdict.assessable or verdict.nothing_assessed
    ):
        out.add("unknown")
    for token in tokens - {"abort", "unknown"}:
        if worst is None or _RANK[worst.name] >= _RANK[token.upper()]:
            out.add(token)
    return out


@given(verdicts(), token_sets)
def test_exit_1_iff_some_token_is_reached(verdict: Verdict, tokens: frozenset[str]) -> None:
    reached = gate_reached(verdict, tokens)
    assert reached == oracle(verdict, tokens)
    assert reached <= tokens
    assert (exit_code(verdict, tokens) == EXIT_FINDING) == bool(reached)
    if not reached:
        expected = EXIT_UNASSESSABLE if verdict.nothing_assessed else EXIT_OK
        assert exit_code(verdict, tokens) == expected


@given(verdicts(), token_sets)
def test_unknown_is_reached_whenever_the_worst_level_is_unknown(
    verdict: Verdict, tokens: frozenset[str]
) -> None:
    if verdict.worst_level is None:
        assert "unknown" in gate_reached(verdict, tokens | {"unknown"})
        # ... and UNKNOWN reaches every level too: missing data is not safety.
        levels = {t for t in tokens if t.upper() in LEVELS}
        assert levels <= gate_reached(verdict, tokens)
    if verdict.nothing_assessed or not verdict.assessable:
        assert "unknown" in gate_reached(verdict, frozenset({"unknown"}))


@given(verdicts(), token_sets, token_sets)
def test_more_tokens_never_pass_what_fewer_failed(
    verdict: Verdict, a: frozenset[str], b: frozenset[str]
) -> None:
    assert gate_reached(verdict, a) | gate_reached(verdict, b) == gate_reached(verdict, a | b)


@given(verdicts())
def test_no_tokens_is_no_gate(verdict: Verdict) -> None:
    assert gate_reached(verdict, frozenset()) == frozenset()
    assert exit_code(verdict, frozenset()) in {EXIT_OK, EXIT_UNASSESSABLE}


@given(
    st.lists(st.sampled_from(FAIL_ON_TOKENS), min_size=1, max_size=8),
    st.data(),
)
def test_a_comma_list_parses_in_any_case_and_spacing(
    tokens: list[str], data: st.DataObject
) -> None:
    typed = [
        data.draw(st.sampled_from([t, t.upper(), t.title(), f" {t} "]), label=t) for t in tokens
    ]
    assert parse_fail_on(",".join(typed)) == frozenset(tokens)


@given(
    st.lists(st.sampled_from(FAIL_ON_TOKENS), max_size=3),
    st.text(min_size=1, max_size=12).filter(
        lambda t: t.strip().lower() not in FAIL_ON_TOKENS and "," not in t
    ),
)
def test_a_bad_token_is_refused_by_name(good: list[str], bad: str) -> None:
    with pytest.raises(ConfigError, match=r"is not one of|empty item") as caught:
        parse_fail_on(",".join([*good, bad]))
    if bad.strip():
        assert printable(repr(bad.strip().lower())) in str(caught.value)


# --- end to end ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("recording", "fail_on", "code"),
    [
        (TRUNCATED, "unknown", EXIT_FINDING),
        (NO_IMU, "unknown", EXIT_FINDING),
        (NOMINAL, "unknown", EXIT_OK),
        (TRUNCATED, "abort", EXIT_OK),  # the half that could be read does not abort ...
        (TRUNCATED, "abort,unknown", EXIT_FINDING),  # ... so the CI gate refuses it
        (NOMINAL, "abort,unknown", EXIT_OK),
        (THRUSTER, "abort,unknown", EXIT_FINDING),
        (THRUSTER, "ABORT", EXIT_FINDING),
        (NOMINAL, "medium,serious", EXIT_OK),
        (NOMINAL, "high", EXIT_FINDING),
    ],
)
def test_samples(recording: Path, fail_on: str, code: int) -> None:
    assert main(["audit", str(recording), "-q", "--fail-on", fail_on]) == code


@pytest.mark.parametrize("value", ["abort,purple", "abort,,unknown", "severe", "abort;unknown"])
def test_a_bad_value_exits_2_naming_it(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["audit", str(NOMINAL), "-q", "--fail-on", value]) == EXIT_USAGE
    err = capsys.readouterr().err
    bad = next(t.strip() for t in value.split(",") if t.strip().lower() not in FAIL_ON_TOKENS)
    assert (repr(bad) if bad else "an empty item") in err
    assert "Traceback" not in err


def test_nothing_assessed_reaches_unknown_but_exits_3_without_it(tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(NOMINAL.read_bytes()[:5000])
    assert main(["audit", str(cut), "-q"]) == EXIT_UNASSESSABLE
    assert main(["audit", str(cut), "-q", "--fail-on", "abort"]) == EXIT_UNASSESSABLE
    assert main(["audit", str(cut), "-q", "--fail-on", "abort,unknown"]) == EXIT_FINDING


def test_batch_fails_on_any_mission_reaching_it(tmp_path: Path) -> None:
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    shutil.copy(NOMINAL, fleet / "nominal.mcap")
    shutil.copy(TRUNCATED, fleet / "truncated.mcap")
    out = tmp_path / "out"
    args = ["batch", str(fleet), "-o", str(out), "-j", "1", "-q"]
    assert main([*args, "--fail-on", "abort"]) == EXIT_OK  # neither aborts ...
    resumed = [*args, "--resume"]  # the verdicts again, from the outputs just written
    assert main([*resumed, "--fail-on", "abort,unknown"]) == EXIT_FINDING  # ... one is cut
    assert main([*resumed, "--fail-on", "unknown"]) == EXIT_FINDING
    assert main([*resumed, "--fail-on", "high"]) == EXIT_FINDING
    assert main([*resumed, "--fail-on", "fatal"]) == EXIT_OK
    assert main([*resumed, "--fail-on", "bogus"]) == EXIT_USAGE


def test_batch_counts_an_unreadable_mission_as_unknown(tmp_path: Path) -> None:
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    shutil.copy(NOMINAL, fleet / "nominal.mcap")
    (fleet / "broken.mcap").write_bytes(b"not a recording")
    out = tmp_path / "out"
    args = ["batch", str(fleet), "-o", str(out), "-j", "1", "-q"]
    assert main(args) == EXIT_UNASSESSABLE
    assert main([*args, "--resume", "--fail-on", "abort"]) == EXIT_UNASSESSABLE
    assert main([*args, "--resume", "--fail-on", "unknown"]) == EXIT_FINDING
    fleet_rows = (out / "fleet.csv").read_text().splitlines()
    assert any("broken" in row for row in fleet_rows)
