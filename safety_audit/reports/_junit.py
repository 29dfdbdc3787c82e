"""CI-native results: an audit as JUnit XML, a test suite per recording.

A CI system (GitLab, Jenkins, GitHub Actions through a test-report action) shows JUnit XML
natively. Each recording is one ``<testsuite>``; in it one ``<testcase>`` per skill of the
profile, one per task (the supervisor's gate: would it have aborted?), and one for the
recording's verdict, which is exactly the ``--fail-on`` gate the exit code applies.

What a case reports (``--fail-on`` tokens as the CLI takes them):

- **failure**: a finding reached ``--fail-on``: a skill's known worst level is at or above a
  level token, a task aborted under ``abort``; the message carries the guard, the numbers and
  the times (seconds since the recording's first message, log time).
- **error**: the case could not be assessed and ``--fail-on`` asks about exactly that
  (``unknown``), or the recording could not be read or assessed at all (always an error).
- **skipped**: the case could not be (fully) assessed and the gate does not ask about it, or
  the skill never ran. UNKNOWN is never a pass.
- passed: assessed, complete, and nothing reached the gate.

A case fails or errs only where the exit code would be 1 (or 3) for that recording, so the
report and the gate never disagree. Without ``--fail-on`` nothing fails: the levels and aborts
are in the messages and the suite's ``system-out``.

The suites are built from the JSON result (``ci_suite``): the same document ``--json`` writes
and a batch keeps per mission, so nothing is scored again and a resumed batch reports as a
fresh one. The XML is built with :mod:`xml.etree.ElementTree` (which escapes), every string
from a recording (file, topic, skill and robot names, log strings) is length-bounded and
stripped of the characters XML 1.0 cannot carry. The document follows the strictest schema CI
systems document, the Apache Ant JUnit schema (``<testsuites>`` of ``<testsuite package= id=>``
with ``properties``, ``testcase``, ``system-out``, ``system-err`` in that order), which the
Jenkins (xunit junit-10) and GitLab readers accept too.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safety_audit.model.score import Level

__all__ = [
    "LEVEL_NAMES",
    "CiCase",
    "CiSuite",
    "Outcome",
    "bounded",
    "case_outcome",
    "ci_error_suite",
    "ci_suite",
    "junit_xml",
    "suite_reached",
    "write_junit",
    "xml_safe",
]

LEVEL_NAMES = tuple(level.name for level in Level)
"""The levels, best first (``HIGH`` ... ``FATAL``), as ``--fail-on`` ranks them."""

MAX_TEXT = 200
"""Characters a name, reason or log string keeps in a report (then an ellipsis)."""

MAX_LINES = 50
"""Lines (transitions, UNKNOWN intervals, reasons) a case's text lists; then how many more."""

_XML_FORBIDDEN = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")
"""Characters XML 1.0 cannot carry (C0 controls but tab/newline/return, lone surrogates,
U+FFFE/U+FFFF): removed from every string the document holds."""


def xml_safe(text: str) -> str:
    """``text`` without the characters XML 1.0 forbids (a lone surrogate, a NUL, an ESC)."""
    return _XML_FORBIDDEN.sub("", text)


def bounded(text: object, limit: int = MAX_TEXT) -> str:
    """A string from a recording or a result, cut to ``limit`` characters (an ellipsis shows it)."""
    value = str(text)
    return value if len(value) <= limit else value[: limit - 1] + "\N{HORIZONTAL ELLIPSIS}"


@dataclass(frozen=True, slots=True)
class CiCase:
    """One test case: a skill, a task's supervisor gate, or the recording's verdict.

    Attributes:
        kind: ``skill``, ``task`` or ``recording``.
        name: The skill's or task's name (the recording's file name for ``recording``).
        level: The known worst level (``HIGH`` ... ``FATAL``), or None: UNKNOWN, not run, or
            not a level case (a task).
        complete: Assessed all the time it ran, from a file that lost no data.
        ran: False for a skill that never ran (no score, no level: skipped).
        aborted: A task (or the recording) the supervisor would have aborted.
        unreadable: The recording could not be read or assessed at all (always an error).
        summary: One line: the level or mode with its time and numbers.
        details: Further lines (the guard and times of each transition, UNKNOWN intervals).
    """

    kind: str
    name: str
    level: str | None
    complete: bool
    ran: bool = True
    aborted: bool = False
    unreadable: bool = False
    summary: str = ""
    details: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class CiSuite:
    """One recording's test suite, read from its JSON result (or its one-line error).

    Attributes:
        name: The suite's name: the mission's output name, or the recording's file name.
        path: The recording as given.
        duration_s: The recording's duration, log time (the suite's ``time``). [s]
        run_at: When the audit ran, ISO 8601 UTC without the zone (``2026-06-01T10:02:12``).
        verdict: The recording's case (the ``--fail-on`` gate over the whole recording).
        cases: The skill and task cases, in profile order.
        properties: Provenance: ``(name, value)`` pairs (SHA-256, profile, tool version).
        html: The HTML report's location for a link, or None.
        lines: The verdict as the terminal shows it, for the suite's ``system-out``.
    """

    name: str
    path: str
    duration_s: float
    run_at: str
    verdict: CiCase
    cases: tuple[CiCase, ...]
    properties: tuple[tuple[str, str], ...] = ()
    html: str | None = None
    lines: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Outcome:
    """What a case reports under a ``--fail-on``: its status, type and message.

    Attributes:
        status: ``passed``, ``failure``, ``error`` or ``skipped``.
        type: The failure's or error's type (``level``, ``abort``, ``unknown``, ``unreadable``,
            ``not_run``), empty when passed.
        message: One line: what reached the gate, or why the case is not a pass.
    """

    status: str
    type: str
    message: str


# --- the gate -----------------------------------------------------------------------------------


def _rank(level: str) -> int:
    return LEVEL_NAMES.index(level)


def _level_tokens(tokens: Iterable[str]) -> list[str]:
    return sorted((t.upper() for t in tokens if t.upper() in LEVEL_NAMES), key=_rank)


def suite_reached(suite: CiSuite, fail_on: Iterable[str]) -> frozenset[str]:
    """The ``--fail-on`` tokens the recording reaches: the exit code's own rule.

    ``abort``: the supervisor would have aborted. A level: the worst level is that or worse, or
    is UNKNOWN. ``unknown``: not fully assessable (or unknown worst). A recording that could
    not be read reaches every token but ``abort``.
    """
    case = suite.verdict
    known = None if case.unreadable else case.level
    reached: set[str] = set()
    for token in fail_on:
        if token == "abort":
            hit = case.aborted
        elif token == "unknown":
            hit = known is None or not case.complete
        else:
            hit = known is None or _rank(known) >= _rank(token.upper())
        if hit:
            reached.add(token)
    return frozenset(reached)


def case_outcome(case: CiCase, fail_on: Iterable[str], suite: CiSuite | None = None) -> Outcome:
    """What ``case`` reports under ``fail_on`` (see the module's docstring).

    Args:
        case: A skill, task or recording case.
        fail_on: The ``--fail-on`` tokens (lower case; empty: no gate).
        suite: The case's suite; needed for the recording case (its gate is the suite's).
    """
    tokens = frozenset(fail_on)
    if case.kind == "recording":
        return _recording_outcome(case, tokens, suite)
    if not case.ran:
        return Outcome("skipped", "not_run", f"not run: {case.summary}")
    if case.kind == "task":
        if case.aborted and "abort" in tokens:
            return Outcome("failure", "abort", f"--fail-on abort: {case.summary}")
    elif case.level is not None:
        hits = [t for t in _level_tokens(tokens) if _rank(case.level) >= _rank(t)]
        if hits:
            shown = hits[-1].lower()
            return Outcome("failure", "level", f"--fail-on {shown}: {case.summary}")
    if (case.level is None and case.kind == "skill") or not case.complete:
        why = f"not fully assessed: {case.summary}"
        if "unknown" in tokens:
            return Outcome("error", "unknown", f"--fail-on unknown: {why}")
        return Outcome("skipped", "unknown", why)
    return Outcome("passed", "", case.summary)


def _recording_outcome(case: CiCase, tokens: frozenset[str], suite: CiSuite | None) -> Outcome:
    if case.unreadable:
        return Outcome("error", "unreadable", f"could not be assessed: {case.summary}")
    reached = suite_reached(suite, tokens) if suite is not None else frozenset()
    if reached:
        shown = ",".join(sorted(reached))
        by_finding = "abort" in reached or (
            case.level is not None and any(t.upper() in LEVEL_NAMES for t in reached)
        )
        kind = "abort" if "abort" in reached else "level" if by_finding else "unknown"
        return Outcome(
            "failure" if by_finding else "error", kind, f"--fail-on reached {shown}: {case.summary}"
        )
    if not case.complete:
        return Outcome("skipped", "unknown", f"not fully assessable: {case.summary}")
    return Outcome("passed", "", case.summary)


# --- from the JSON result -----------------------------------------------------------------------


def _get(doc: object, key: str, kind: type, default: Any) -> Any:
    """``doc[key]`` when ``doc`` is a mapping and the value is a ``kind``, else ``default``."""
    value = doc.get(key, default) if isinstance(doc, Mapping) else default
    return value if isinstance(value, kind) else default


def _num(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def _t(value: object) -> str:
    number = _num(value)
    return "?" if number is None else f"{number:.3f} s"


def _score(value: object) -> str:
    number = _num(value)
    return "UNKNOWN" if number is None else f"{number:.3f}"


def _listed(lines: Sequence[str], limit: int = MAX_LINES) -> tuple[str, ...]:
    if len(lines) <= limit:
        return tuple(lines)
    return (*lines[:limit], f"... and {len(lines) - limit} more (see the report)")


_LOSSY = frozenset({"unreadable", "truncated", "decode_error"})
"""Integrity kinds that lose data: a level over what was read is then a lower bound."""


def ci_suite(doc: Mapping[str, Any], *, name: str, html: str | None = None) -> CiSuite:
    """Read one recording's test suite from its JSON result (``safety-audit/result``).

    Args:
        doc: The JSON result as ``report_to_dict`` returns it (or as read back from disk).
        name: The suite's name (the mission's output name, or the recording's file name).
        html: The HTML report's location, for the summary's link.

    Returns:
        The suite. A document missing what a suite needs becomes an unreadable suite, never a
        pass.
    """
    try:
        return _suite(doc, name, html)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as err:
        path = str(_get(_get(doc, "recording", dict, {}), "path", str, name))
        return ci_error_suite(name, path, f"the JSON result is not readable ({type(err).__name__})")


def ci_error_suite(
    name: str, path: str, error: str, *, run_at: str = "", html: str | None = None
) -> CiSuite:
    """The suite of a recording that could not be read: one case, an error.

    Args:
        name: The suite's name.
        path: The recording as given.
        error: The one-line error.
        run_at: When the batch ran, ISO 8601 UTC (a trailing ``Z`` is dropped).
        html: A report to link, if any.
    """
    verdict = CiCase("recording", name, None, complete=False, unreadable=True, summary=error)
    when = run_at.removesuffix("Z")
    return CiSuite(name, path, 0.0, when, verdict, (), html=html, lines=(f"error: {error}",))


def _suite(doc: Mapping[str, Any], name: str, html: str | None) -> CiSuite:
    verdict = doc["verdict"]
    recording = _get(doc, "recording", dict, {})
    lossy = any(
        isinstance(i, Mapping) and i.get("kind") in _LOSSY for i in _get(doc, "integrity", list, [])
    )
    unknown_by: dict[str, list[str]] = {}
    for u in _get(doc, "unknown", list, []):
        unknown_by.setdefault(str(u.get("skill")), []).append(
            f"UNKNOWN {u.get('primitive')} {_t(u.get('start_t_s'))} to {_t(u.get('end_t_s'))}: "
            f"{bounded(u.get('reason'))}"
        )
    cases = [_skill_case(s, unknown_by.get(str(s.get("name")), []), lossy) for s in doc["skills"]]
    transitions: dict[str, list[str]] = {}
    for t in _get(doc, "transitions", list, []):
        transitions.setdefault(str(t.get("task")), []).append(
            f"{_t(t.get('t_s'))}: {t.get('from')} -> {t.get('to')} by {t.get('guard')} "
            f"(S {_score(t.get('S'))}, max R {_score(t.get('max_R'))}, skill {t.get('skill')})"
        )
    nothing = verdict.get("nothing_assessed") is True
    complete = verdict.get("assessable") is True and not nothing
    cases += [
        _task_case(t, transitions.get(str(t.get("name")), []), lossy, complete)
        for t in doc["tasks"]
    ]
    worst = verdict.get("worst_level")
    level = worst if worst in LEVEL_NAMES else None
    aborted = verdict.get("aborted") is True
    reasons = [bounded(r) for r in _get(verdict, "not_assessed", list, [])]
    if aborted:
        head = f"ABORT at {_t(verdict.get('abort_t_s'))}: {bounded(verdict.get('abort_reason'))}"
    elif nothing:
        head = f"nothing could be assessed ({reasons[0] if reasons else 'no data'})"
    else:
        head = f"no abort, final mode {verdict.get('final_mode')}"
    summary = f"{head}; worst level {worst}"
    if reasons and not nothing:
        summary += f"; not assessed: {reasons[0]}"
    verdict_case = CiCase(
        "recording",
        name,
        level,
        complete=complete,
        aborted=aborted,
        unreadable=nothing,
        summary=summary,
        details=_listed([f"not assessed: {r}" for r in reasons[1:]]),
    )
    profile = _get(doc, "profile", dict, {})
    props = (
        ("recording.path", str(recording.get("path", ""))),
        ("recording.sha256", str(recording.get("sha256", ""))),
        ("recording.format", str(recording.get("format", ""))),
        ("profile.name", str(profile.get("name", ""))),
        ("profile.sha256", str(profile.get("sha256", ""))),
        ("tool_version", str(doc.get("tool_version", ""))),
    )
    run_at = str(_get(_get(doc, "audit", dict, {}), "run_at", str, "")).removesuffix("Z")
    duration = _num(recording.get("duration_s")) or 0.0
    lines = (summary, *verdict_case.details)
    return CiSuite(
        name=name,
        path=str(recording.get("path", name)),
        duration_s=max(0.0, duration),
        run_at=run_at,
        verdict=verdict_case,
        cases=tuple(cases),
        properties=props,
        html=html,
        lines=lines,
    )


def _skill_case(skill: Mapping[str, Any], unknown: list[str], lossy: bool) -> CiCase:
    name = str(skill["name"])
    if skill.get("ran") is False:
        return CiCase("skill", name, None, complete=False, ran=False, summary="no score, no level")
    worst = skill.get("worst_level")
    level = worst if worst in LEVEL_NAMES else None
    steps = _get(skill, "timeline", list, [])
    gaps = any(s.get("score") is None or s.get("partial_unknown") is True for s in steps)
    complete = level is not None and not gaps and not unknown and not lossy
    moment = skill.get("worst")
    if level is None:
        summary = "worst level UNKNOWN: not assessed while it ran"
    elif isinstance(moment, Mapping):
        summary = (
            f"worst level {level}: R {_score(moment.get('score'))} at {_t(moment.get('t_s'))} "
            f"({moment.get('primitive')}, fault {moment.get('fault')} by {moment.get('rule')})"
        )
    else:
        summary = f"worst level {level}: R stayed 0"
    if level is not None and not complete:
        summary += " (a lower bound: part of the run was UNKNOWN or the file lost data)"
    details = _listed(unknown)
    return CiCase("skill", name, level, complete=complete, summary=summary, details=details)


def _task_case(
    task: Mapping[str, Any], transitions: list[str], lossy: bool, recording_complete: bool
) -> CiCase:
    name = str(task["name"])
    assessed = task.get("assessed") is not False
    gaps = bool(_get(task, "unknown_intervals", list, []))
    if not assessed and recording_complete and not gaps:
        # Nothing of the recording is UNKNOWN, so none of the task's skills ran: not run
        # (skipped), as a skill that never ran is, and as the exit code counts it.
        return CiCase(
            "task",
            name,
            None,
            complete=False,
            ran=False,
            summary="none of its skills ran: no abort found on no data",
            details=_listed(transitions),
        )
    aborted = _num(task.get("abort_t_s")) is not None
    if aborted:
        summary = f"ABORT at {_t(task.get('abort_t_s'))}: {bounded(task.get('abort_reason'))}"
    elif not assessed:
        summary = "none of its skills was assessed: no abort found on no data"
    else:
        summary = f"no abort, final mode {task.get('final_mode')}"
    if gaps and assessed and not aborted:
        summary += " (part of the mission was UNKNOWN)"
    return CiCase(
        "task",
        name,
        None,
        complete=assessed and not gaps and not lossy,
        aborted=aborted,
        summary=summary,
        details=_listed(transitions),
    )


# --- the XML ------------------------------------------------------------------------------------


def _text(value: object, limit: int = MAX_TEXT) -> str:
    text = xml_safe(bounded(value, limit))
    return text if text.strip() else "-"


def _classname(suite: str, kind: str) -> str:
    # Jenkins splits a class name at its dots into package and class: one level per suite.
    return f"{_text(suite).replace('.', '_')}.{kind}"


def _case_element(
    parent: ET.Element, suite: CiSuite, case: CiCase, tokens: frozenset[str]
) -> Outcome:
    label = {"skill": "skill", "task": "task", "recording": "recording"}[case.kind]
    title = (
        f"{label} {_text(case.name)}"
        if case.kind != "task"
        else f"task {_text(case.name)}: supervisor gate"
    )
    if case.kind == "recording":
        title = "recording: --fail-on gate"
    element = ET.SubElement(
        parent, "testcase", name=title, classname=_classname(suite.name, label), time="0"
    )
    outcome = case_outcome(case, tokens, suite)
    body = "\n".join(xml_safe(line) for line in (case.summary, *case.details))
    if outcome.status in ("failure", "error"):
        child = ET.SubElement(
            element, outcome.status, type=outcome.type, message=_text(outcome.message, 500)
        )
        child.text = body
    elif outcome.status == "skipped":
        child = ET.SubElement(element, "skipped", message=_text(outcome.message, 500))
        child.text = body
    return outcome


def junit_xml(suites: Sequence[CiSuite], fail_on: Iterable[str] = ()) -> bytes:
    """The JUnit XML document of ``suites`` under ``fail_on`` (UTF-8, with its declaration).

    Args:
        suites: One per recording, in the order the document lists them.
        fail_on: The ``--fail-on`` tokens (empty: no gate, nothing fails).

    Returns:
        The document's bytes.
    """
    tokens = frozenset(fail_on)
    root = ET.Element("testsuites")
    for index, suite in enumerate(suites):
        element = ET.SubElement(
            root,
            "testsuite",
            name=_text(suite.name),
            package="safety_audit",
            id=str(index),
            timestamp=suite.run_at or "1970-01-01T00:00:00",
            hostname="localhost",
            tests="0",
            failures="0",
            errors="0",
            skipped="0",
            time=f"{suite.duration_s:.3f}",
        )
        props = ET.SubElement(element, "properties")
        shown = (*suite.properties, ("fail_on", ",".join(sorted(tokens)) or "none"))
        for key, value in shown:
            ET.SubElement(props, "property", name=key, value=_text(value, 1000))
        counts = {"failure": 0, "error": 0, "skipped": 0, "passed": 0}
        for case in (suite.verdict, *suite.cases):
            counts[_case_element(element, suite, case, tokens).status] += 1
        element.set("tests", str(sum(counts.values())))
        element.set("failures", str(counts["failure"]))
        element.set("errors", str(counts["error"]))
        element.set("skipped", str(counts["skipped"]))
        out = ET.SubElement(element, "system-out")
        out.text = "\n".join(xml_safe(line) for line in suite.lines)
        ET.SubElement(element, "system-err").text = ""
    ET.indent(root)
    document: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return document + b"\n"


def write_junit(suites: Sequence[CiSuite], path: Path | str, fail_on: Iterable[str] = ()) -> None:
    """Write the JUnit XML of ``suites`` atomically (`safety_audit.outputs`).

    Raises:
        OutputError: The file could not be written.
    """
    from safety_audit.outputs import write_bytes  # noqa: PLC0415 - atomic, never truncated

    write_bytes(path, junit_xml(suites, fail_on))
