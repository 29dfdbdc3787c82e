"""``--summary-md``: a Markdown job summary that no recorded string can break or inject into.

GitHub renders a job summary as HTML. A file, topic, skill or log string holding ``|``,
backticks, ``<script>``, a newline or a control character must not add a table column, open a
code span, start a tag or a new line; a link's target must stay a relative path.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safety_audit.cli import EXIT_FINDING, EXIT_WRITE, main
from safety_audit.pipeline import AuditResult, audit
from safety_audit.reports import (
    build_report,
    ci_error_suite,
    ci_suite,
    report_to_dict,
    summary_markdown,
)
from safety_audit.reports._summary_md import md_link, md_text

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"

_HOSTILE = st.text(alphabet=st.characters(codec=None), max_size=300) | st.sampled_from(
    [
        "a|b||c",
        "`code` ``more``",
        "<script>alert(1)</script>",
        "line one\nline two\r\nthree\u2028four",
        "[click](javascript:alert(1))",
        "![img](http://x/y.png)",
        "**bold** _em_ ~~s~~",
        "\x1b[31mred\x07",
        "\u202eevil\u2066",
        "&lt;already&gt; &amp;",
        "\\|\\`",
        "# heading",
        "x" * 5000,
    ]
)


def _unescaped(text: str, char: str) -> int:
    """Occurrences of ``char`` not preceded by an odd number of backslashes."""
    count = 0
    for match in re.finditer(re.escape(char), text):
        slashes = len(text[: match.start()]) - len(text[: match.start()].rstrip("\\"))
        if slashes % 2 == 0:
            count += 1
    return count


def _assert_inert(cell: str) -> None:
    assert "\n" not in cell
    assert "\r" not in cell
    assert "<" not in cell
    assert ">" not in cell
    assert _unescaped(cell, "|") == 0
    assert _unescaped(cell, "`") == 0
    assert _unescaped(cell, "[") == 0
    assert _unescaped(cell, "]") == 0
    assert not any(ch.isprintable() is False and ch != " " for ch in cell)


@settings(max_examples=300, deadline=None)
@given(text=_HOSTILE)
def test_md_text_is_inert(text: str) -> None:
    cell = md_text(text)
    _assert_inert(cell)
    assert len(cell) <= 2 * 200 + 8  # bounded: 200 characters, each escaped at most once


def _table_rows(document: str) -> list[str]:
    return [line for line in document.splitlines() if line.startswith("|")]


@pytest.fixture(scope="module")
def ok_doc(ok_result: AuditResult) -> dict[str, Any]:
    return report_to_dict(build_report(ok_result))


@settings(max_examples=80, deadline=None)
@given(name=_HOSTILE, reason=_HOSTILE, path=_HOSTILE)
def test_hostile_names_keep_every_table_whole(
    ok_doc: dict[str, Any], name: str, reason: str, path: str
) -> None:
    doc = copy.deepcopy(ok_doc)
    doc["skills"][0]["name"] = name
    doc["tasks"][0]["name"] = name
    doc["tasks"][0]["abort_t_s"] = 3.0
    doc["tasks"][0]["abort_reason"] = reason
    suites = [
        ci_suite(doc, name=name, html=f"out/{path}.html"),
        ci_error_suite(path, path, reason),
    ]
    document = summary_markdown(suites, {"abort", "unknown"})
    assert "<" not in document
    assert ">" not in document
    for line in document.splitlines():
        assert line.isprintable() or not line, line
    for row in _table_rows(document):
        # Every row of both tables has the columns of its header: no cell was split.
        assert _unescaped(row, "|") in (4, 6), row
    assert "](javascript" not in document  # as text, escaped, it is never a link
    for target in re.findall(r"\]\(([^)]*)\)", document):
        assert ":" not in target
        assert " " not in target
        assert "(" not in target


def test_link_targets_are_percent_encoded_and_relative(tmp_path: Path) -> None:
    link = md_link("report", tmp_path / "out" / "a b)(x:y.html", tmp_path)
    assert link == "[report](out/a%20b%29%28x%3Ay.html)"
    assert md_link("r", "javascript:alert(1)", None) == "[r](javascript%3Aalert%281%29)"


def test_verdict_table_and_links_for_the_samples(tmp_path: Path) -> None:
    thruster = audit(SAMPLES / "zarco_thruster_fault.mcap", progress=False)
    no_imu = audit(SAMPLES / "zarco_nominal_no_imu.mcap", progress=False)
    suites = [
        ci_suite(report_to_dict(build_report(thruster)), name="thruster", html="r/t.html"),
        ci_suite(report_to_dict(build_report(no_imu)), name="no_imu", html="r/n.html"),
    ]
    document = summary_markdown(suites, {"abort", "unknown"}, base=Path())
    assert "**FAIL**" in document
    assert "| thruster | ABORT at 122\\.000 s" in document
    assert "[report](r/t.html)" in document
    assert "| no\\_imu |" in document
    no_imu_row = next(r for r in _table_rows(document) if r.startswith("| no\\_imu |"))
    assert "error" in no_imu_row
    assert "pass" not in no_imu_row
    # Without a gate: nothing fails, but UNKNOWN still is not a pass.
    ungated = summary_markdown(suites[1:], ())
    assert "**PASS**" not in ungated
    assert "not assessed" in ungated
    assert "**NOT FULLY ASSESSED, NO GATE**" in ungated
    # Without a gate an abort is never shown as a pass (no green tick beside it).
    aborted = summary_markdown(suites[:1], ())
    assert "**WOULD ABORT, NO GATE**" in aborted
    assert "\N{WHITE HEAVY CHECK MARK}" not in aborted
    thruster_row = next(r for r in _table_rows(aborted) if r.startswith("| thruster |"))
    assert "would abort (no gate)" in thruster_row
    assert "pass" not in thruster_row


def test_an_unreadable_recording_is_not_a_pass() -> None:
    document = summary_markdown([ci_error_suite("m", "m.mcap", "not an MCAP file")], ())
    assert "**NOT ASSESSED**" in document
    assert "\N{WHITE HEAVY CHECK MARK}" not in document


def test_audit_writes_the_summary_with_a_relative_link(tmp_path: Path) -> None:
    summary = tmp_path / "ci" / "summary.md"
    summary.parent.mkdir()
    html = tmp_path / "report.html"
    code = main(
        [
            "audit",
            str(SAMPLES / "zarco_thruster_fault.mcap"),
            "-q",
            "-o",
            str(html),
            "--summary-md",
            str(summary),
            "--fail-on",
            "abort",
        ]
    )
    assert code == EXIT_FINDING
    text = summary.read_text(encoding="utf-8")
    assert "[report](../report.html)" in text
    assert "**FAIL**" in text


def test_an_unwritable_summary_is_exit_4(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "missing" / "summary.md"
    code = main(["audit", str(SAMPLES / "zarco_nominal.mcap"), "-q", "--summary-md", str(target)])
    assert code == EXIT_WRITE
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
