"""``--junit``: JUnit XML a CI system reads, validated against the schema CI systems document.

The schema is ``tests/reports/data/junit.xsd``, written for these tests from the Apache Ant
JUnit schema and the Jenkins xunit junit-10 schema (see its header comment). The properties:
every document validates; a failing gate is a failure; UNKNOWN, an unassessable or unreadable
recording is never a pass; a case fails or errs only where the exit code would; hostile names
come out bounded, without the characters XML 1.0 forbids, and parse back.
"""

from __future__ import annotations

import copy
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest
import xmlschema
from hypothesis import given, settings
from hypothesis import strategies as st

from safety_audit.cli import EXIT_FINDING, EXIT_UNASSESSABLE, EXIT_USAGE, EXIT_WRITE, main
from safety_audit.cli._common import FAIL_ON_TOKENS, reached_by
from safety_audit.detectors._records import Unknown
from safety_audit.pipeline import AuditResult, audit
from safety_audit.readers._types import IntegrityIssue, IntegrityKind
from safety_audit.reports import (
    build_report,
    ci_error_suite,
    ci_suite,
    junit_xml,
    report_to_dict,
)
from safety_audit.reports._junit import LEVEL_NAMES, MAX_TEXT, case_outcome, xml_safe

DATA = Path(__file__).resolve().parent / "data"
SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
SCHEMA = xmlschema.XMLSchema(DATA / "junit.xsd")
GATES: tuple[frozenset[str], ...] = (
    frozenset(),
    frozenset({"abort"}),
    frozenset({"abort", "unknown"}),
    frozenset({"serious"}),
    frozenset({"high", "unknown"}),
)


def _suite_doc(result: AuditResult) -> dict[str, Any]:
    return report_to_dict(build_report(result))


def _cases(xml: bytes) -> dict[str, tuple[str, ET.Element]]:
    """Each test case by name: its status and element."""
    root = ET.fromstring(xml)
    out: dict[str, tuple[str, ET.Element]] = {}
    for case in root.iter("testcase"):
        children = [c.tag for c in case]
        status = children[0] if children else "passed"
        out[case.get("name", "")] = (status, case)
    return out


@pytest.fixture(scope="module")
def ok_doc(ok_result: AuditResult) -> dict[str, Any]:
    """The JSON result of a clean mission (a template for generated ones)."""
    return _suite_doc(ok_result)


@pytest.fixture(scope="module")
def thruster() -> AuditResult:
    return audit(SAMPLES / "zarco_thruster_fault.mcap", progress=False)


@pytest.fixture(scope="module")
def no_imu() -> AuditResult:
    return audit(SAMPLES / "zarco_nominal_no_imu.mcap", progress=False)


def test_samples_validate_under_every_gate(thruster: AuditResult, no_imu: AuditResult) -> None:
    suites = [
        ci_suite(_suite_doc(thruster), name="thruster"),
        ci_suite(_suite_doc(no_imu), name="no_imu"),
        ci_error_suite("broken", "broken.mcap", "not an MCAP file", run_at="2026-01-01T00:00:00Z"),
    ]
    for gate in GATES:
        SCHEMA.validate(junit_xml(suites, gate).decode("utf-8"))


def test_a_failing_gate_is_a_failure_with_the_guard_and_times(thruster: AuditResult) -> None:
    suite = ci_suite(_suite_doc(thruster), name="thruster")
    cases = _cases(junit_xml([suite], {"abort"}))
    status, element = cases["task inspection: supervisor gate"]
    assert status == "failure"
    failure = element[0]
    assert failure.get("type") == "abort"
    message = failure.get("message", "")
    assert "ABORT at 122.000 s" in message
    assert "ABORT_SINGLE" in message  # the guard
    assert "-> ABORT by ABORT_SINGLE" in (failure.text or "")  # the transition, with its time
    assert cases["recording: --fail-on gate"][0] == "failure"
    # Without the gate nothing fails: the abort is in the message, the case passes.
    ungated = _cases(junit_xml([suite], ()))
    assert {s for s, _ in ungated.values()} == {"passed"}
    # A level gate fails the skill, with its worst moment.
    level = _cases(junit_xml([suite], {"serious"}))["skill goto"]
    assert level[0] == "failure"
    assert "R 96.000 at 122.000 s" in level[1][0].get("message", "")


def test_suite_counts_match_the_cases(thruster: AuditResult, no_imu: AuditResult) -> None:
    suites = [ci_suite(_suite_doc(r), name=n) for r, n in ((thruster, "a"), (no_imu, "b"))]
    root = ET.fromstring(junit_xml(suites, {"abort", "unknown"}))
    for element in root.iter("testsuite"):
        kinds = [c[0].tag if len(c) else "passed" for c in element.iter("testcase")]
        assert element.get("tests") == str(len(kinds))
        assert element.get("failures") == str(kinds.count("failure"))
        assert element.get("errors") == str(kinds.count("error"))
        assert element.get("skipped") == str(kinds.count("skipped"))


def test_unknown_is_never_a_pass(no_imu: AuditResult) -> None:
    suite = ci_suite(_suite_doc(no_imu), name="no_imu")
    for gate in GATES:
        cases = _cases(junit_xml([suite], gate))
        # The IMU is missing: the skill, its task and the recording are never a pass.
        for name in ("skill goto", "task inspection: supervisor gate", "recording: --fail-on gate"):
            assert cases[name][0] != "passed", (gate, name)
        if "unknown" in gate:
            assert cases["skill goto"][0] == "error"


def test_partial_unknown_and_lossy_are_never_a_pass(cases: Any) -> None:
    at = cases.at
    partial = cases.make_result(unknown=[Unknown("goto", "line", at(10.0), at(20.0), "no odom")])
    lossy = cases.make_result(
        integrity=[IntegrityIssue(IntegrityKind.TRUNCATED, "", at(50.0), at(60.0), "cut")]
    )
    for result in (partial, lossy):
        suite = ci_suite(_suite_doc(result), name="m")
        for gate in GATES:
            xml = junit_xml([suite], gate)
            SCHEMA.validate(xml.decode("utf-8"))
            statuses = {name: s for name, (s, _) in _cases(xml).items()}
            assert statuses["skill goto"] != "passed"
            assert statuses["recording: --fail-on gate"] != "passed"


def test_an_unreadable_recording_is_an_error() -> None:
    suite = ci_error_suite("m", "m.mcap", "not an MCAP file", run_at="2026-01-01T00:00:00Z")
    for gate in GATES:
        xml = junit_xml([suite], gate)
        SCHEMA.validate(xml.decode("utf-8"))
        ((status, element),) = _cases(xml).values()
        assert status == "error"
        assert element[0].get("type") == "unreadable"


def test_a_json_result_missing_keys_is_an_error_not_a_pass() -> None:
    suite = ci_suite({"verdict": {"aborted": False}}, name="m")
    ((status, _),) = _cases(junit_xml([suite], ())).values()
    assert status == "error"


# --- the gate agrees with the exit code, over generated results -----------------------------

_LEVEL = st.sampled_from([*LEVEL_NAMES, "UNKNOWN", "NOT_RUN"])


@st.composite
def _docs(draw: st.DrawFn) -> dict[str, Any]:
    """A JSON result whose verdict follows its skills and tasks as `pipeline.judge` makes it."""
    n_skills = draw(st.integers(1, 3))
    lossy = draw(st.booleans())
    skills, unknown = [], []
    for i in range(n_skills):
        level = draw(_LEVEL)
        gap = level != "NOT_RUN" and draw(st.booleans())
        skills.append(
            {
                "name": f"s{i}",
                "ran": level != "NOT_RUN",
                "worst_level": level,
                "worst": None,
                "timeline": [{"t_s": 0.0, "score": None if level == "UNKNOWN" else 1.0}],
            }
        )
        if gap:
            unknown.append({"skill": f"s{i}", "primitive": "p", "start_t_s": 1, "end_t_s": 2})
    tasks = []
    for i in range(draw(st.integers(1, 2))):
        aborted = draw(st.booleans())
        tasks.append(
            {
                "name": f"t{i}",
                "assessed": draw(st.booleans()),
                "final_mode": "ABORT" if aborted else "NORMAL",
                "abort_t_s": 5.0 if aborted else None,
                "abort_reason": "ABORT_SINGLE: R >= Zcrit" if aborted else None,
                "unknown_intervals": [{"start_t_s": 1, "end_t_s": 2}] if unknown else [],
            }
        )
    ran = [s for s in skills if s["ran"]]
    known = [s["worst_level"] for s in ran if s["worst_level"] in LEVEL_NAMES]
    worst = max(known, key=LEVEL_NAMES.index) if known else None
    if (lossy or any(s["worst_level"] == "UNKNOWN" for s in ran)) and worst in (None, "HIGH"):
        worst = None
    nothing = not known
    assessable = not lossy and not unknown and all(s["worst_level"] != "UNKNOWN" for s in ran)
    return {
        "recording": {"path": "m.mcap", "duration_s": 10.0},
        "audit": {"run_at": "2026-01-01T00:00:00Z"},
        "integrity": [{"kind": "truncated"}] if lossy else [],
        "skills": skills,
        "unknown": unknown,
        "tasks": tasks,
        "transitions": [],
        "verdict": {
            "aborted": any(t["abort_t_s"] is not None for t in tasks),
            "abort_t_s": 5.0 if any(t["abort_t_s"] for t in tasks) else None,
            "abort_reason": "ABORT_SINGLE",
            "final_mode": "NORMAL",
            "worst_level": worst or "UNKNOWN",
            "assessable": assessable and not nothing,
            "nothing_assessed": nothing,
            "not_assessed": [] if assessable else ["something UNKNOWN"],
        },
    }


@settings(max_examples=150, deadline=None)
@given(doc=_docs(), gate=st.frozensets(st.sampled_from(FAIL_ON_TOKENS)))
def test_cases_fail_exactly_where_the_exit_code_does(
    doc: dict[str, Any], gate: frozenset[str]
) -> None:
    verdict = doc["verdict"]
    worst = verdict["worst_level"]
    reached = reached_by(
        gate,
        aborted=verdict["aborted"],
        worst=None if worst == "UNKNOWN" else worst,
        complete=verdict["assessable"] and not verdict["nothing_assessed"],
    )
    code = EXIT_FINDING if reached else EXIT_UNASSESSABLE if verdict["nothing_assessed"] else 0
    suite = ci_suite(doc, name="m")
    xml = junit_xml([suite], gate)
    SCHEMA.validate(xml.decode("utf-8"))
    statuses = {name: s for name, (s, _) in _cases(xml).items()}
    red = {n for n, s in statuses.items() if s in ("failure", "error")}
    if code == 0:
        assert not red, statuses  # a red case with a green exit would disagree
    else:
        assert "recording: --fail-on gate" in red
    # UNKNOWN, a gap or a lossy file is never a pass, whatever the gate.
    for skill in doc["skills"]:
        name = f"skill {skill['name']}"
        incomplete = (
            skill["worst_level"] in ("UNKNOWN", "NOT_RUN")
            or any(u["skill"] == skill["name"] for u in doc["unknown"])
            or bool(doc["integrity"])
        )
        if incomplete:
            assert statuses[name] != "passed", (name, skill)
    if not verdict["assessable"] or verdict["nothing_assessed"]:
        assert statuses["recording: --fail-on gate"] != "passed"


# --- hostile names ------------------------------------------------------------------------------

_HOSTILE = st.text(
    alphabet=st.characters(codec=None, exclude_categories=()),  # every code point, surrogates too
    max_size=400,
) | st.sampled_from(
    [
        "</testsuite><testcase name='x'/>",
        "]]><script>alert(1)</script>",
        "a\x00b\x1bc\x7fd\ud800e\ufffe",
        '"quoted" & <tagged>',
        "\u202eevil\u2066",
        " ",
        "",
        "x" * 5000,
    ]
)


@settings(max_examples=120, deadline=None)
@given(name=_HOSTILE, topic=_HOSTILE, reason=_HOSTILE)
def test_hostile_strings_are_bounded_and_parse_back(
    ok_doc: dict[str, Any], name: str, topic: str, reason: str
) -> None:
    doc = copy.deepcopy(ok_doc)
    doc["skills"][0]["name"] = name
    doc["tasks"][0]["abort_reason"] = reason
    doc["tasks"][0]["abort_t_s"] = 12.5
    doc["unknown"] = [
        {"skill": name, "primitive": topic, "start_t_s": 1, "end_t_s": 2, "reason": reason}
    ]
    doc["recording"]["path"] = topic
    suites = [ci_suite(doc, name=name), ci_error_suite(topic, topic, reason)]
    xml = junit_xml(suites, {"abort", "unknown"})
    text = xml.decode("utf-8")  # surrogates removed: the document encodes
    SCHEMA.validate(text)
    root = ET.fromstring(xml)
    assert len(root) == 2
    for element in root.iter():
        for value in (element.text or "", *element.attrib.values()):
            assert value == xml_safe(value)
        assert len(element.get("name", "")) <= MAX_TEXT + len("task : supervisor gate")
    skill_case = root[0].findall("testcase")[1]
    cut = name if len(name) <= MAX_TEXT else name[: MAX_TEXT - 1] + "\N{HORIZONTAL ELLIPSIS}"
    expected = xml_safe(cut)
    assert skill_case.get("name") == (f"skill {expected}" if expected.strip() else "skill -")


def test_outcome_of_a_not_run_skill_is_skipped(ok_doc: dict[str, Any]) -> None:
    doc = copy.deepcopy(ok_doc)
    doc["skills"][0]["ran"] = False
    suite = ci_suite(doc, name="m")
    outcome = case_outcome(suite.cases[0], {"abort", "unknown", "high"}, suite)
    assert outcome.status == "skipped"
    assert outcome.type == "not_run"


# --- the command --------------------------------------------------------------------------------


def test_audit_writes_junit_and_the_gate_exit_code(tmp_path: Path) -> None:
    junit = tmp_path / "junit.xml"
    code = main(
        [
            "audit",
            str(SAMPLES / "zarco_thruster_fault.mcap"),
            "-q",
            "--junit",
            str(junit),
            "--fail-on",
            "abort",
        ]
    )
    assert code == EXIT_FINDING
    SCHEMA.validate(str(junit))
    assert _cases(junit.read_bytes())["task inspection: supervisor gate"][0] == "failure"


def test_audit_of_an_unreadable_recording_writes_an_error(tmp_path: Path) -> None:
    bad = tmp_path / "broken.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n not really")
    junit = tmp_path / "junit.xml"
    assert main(["audit", str(bad), "-q", "--junit", str(junit)]) == EXIT_UNASSESSABLE
    SCHEMA.validate(str(junit))
    ((status, _),) = _cases(junit.read_bytes()).values()
    assert status == "error"


def test_an_unwritable_junit_is_exit_4_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "missing" / "junit.xml"
    code = main(["audit", str(SAMPLES / "zarco_nominal.mcap"), "-q", "--junit", str(target)])
    assert code == EXIT_WRITE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "junit.xml" in err[0]
    assert "Traceback" not in err[0]


def test_batch_one_suite_per_mission_and_an_unreadable_one_is_an_error(tmp_path: Path) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "good.mcap").write_bytes((SAMPLES / "zarco_nominal.mcap").read_bytes())
    (folder / "broken.mcap").write_bytes(b"\x89MCAP0\r\n not really")
    junit = tmp_path / "junit.xml"
    summary = tmp_path / "summary.md"
    out = tmp_path / "out"
    args = ["batch", str(folder), "-o", str(out), "-j", "1", "-q", "--junit", str(junit)]
    assert main([*args, "--summary-md", str(summary)]) == EXIT_UNASSESSABLE
    text = summary.read_text(encoding="utf-8")
    assert "[report](out/good.html)" in text  # relative to the summary's folder
    broken_row = next(line for line in text.splitlines() if line.startswith("| broken |"))
    assert "error" in broken_row
    SCHEMA.validate(str(junit))
    root = ET.fromstring(junit.read_bytes())
    suites = {s.get("name"): s for s in root.iter("testsuite")}
    assert set(suites) == {"good", "broken"}
    assert suites["broken"].get("errors") == "1"
    assert suites["good"].get("errors") == "0"
    assert suites["good"].get("failures") == "0"


def test_a_resumed_batch_reports_as_a_fresh_one(tmp_path: Path) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "jumps.mcap").write_bytes((SAMPLES / "zarco_gps_jumps.mcap").read_bytes())
    out = tmp_path / "out"
    written = []
    for i, extra in enumerate(([], ["--resume"])):
        junit = tmp_path / f"junit{i}.xml"
        args = ["batch", str(folder), "-o", str(out), "-j", "1", "-q", "--junit", str(junit)]
        assert main([*args, "--fail-on", "medium", *extra]) == EXIT_FINDING
        SCHEMA.validate(str(junit))
        written.append(junit.read_text(encoding="utf-8"))
    fresh, resumed = (re.sub(r'timestamp="[^"]*"', "", text) for text in written)
    assert resumed == fresh
    assert 'failures="2"' in fresh  # the skill's level WEAK and the recording's gate


def test_a_junit_over_the_recording_is_refused(tmp_path: Path) -> None:
    recording = tmp_path / "m.mcap"
    recording.write_bytes((SAMPLES / "zarco_nominal.mcap").read_bytes())
    before = recording.read_bytes()
    assert main(["audit", str(recording), "-q", "--junit", str(recording)]) == EXIT_USAGE
    assert recording.read_bytes() == before


def test_a_profile_error_writes_no_junit(tmp_path: Path) -> None:
    junit = tmp_path / "junit.xml"
    args = ["audit", str(SAMPLES / "zarco_nominal.mcap"), "-q", "--junit", str(junit)]
    assert main([*args, "--set", "supervisor.nope=1"]) == EXIT_USAGE
    assert not junit.exists()  # a usage error is the command's, not the recording's
