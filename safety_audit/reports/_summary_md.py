"""CI-native results: a Markdown summary for a CI job page.

GitHub Actions shows ``$GITHUB_STEP_SUMMARY`` on the run's page, GitLab and Jenkins show a
Markdown artifact; the summary holds the verdict, a table of the recordings, a table of each
recording's skills and tasks, and links to the HTML reports. Each line comes from the same
`~safety_audit.reports._junit.CiSuite` and the same `case_outcome` as the JUnit XML, so the
two never disagree.

GitHub renders a job summary as HTML, so every string from a recording (file, topic, skill and
robot names, log strings) is made inert: bounded, control characters and line breaks removed,
``&``, ``<``, ``>`` and ``"`` written as entities (no tag, no ``<script>``), and every other
ASCII punctuation character backslash-escaped (no table cell broken by a ``|``, no code span,
emphasis, link or bare-URL autolink made from a name). A link's target is percent-encoded, so
it is always a relative path, never a ``javascript:`` URL.
"""

from __future__ import annotations

import contextlib
import os
import string
import unicodedata
from collections.abc import Iterable, Sequence
from pathlib import Path
from urllib.parse import quote

from safety_audit.reports._junit import (
    MAX_TEXT,
    CiSuite,
    Outcome,
    bounded,
    case_outcome,
    suite_reached,
)

__all__ = ["md_link", "md_text", "summary_markdown", "write_summary_md"]

MAX_SUITES_DETAILED = 50
"""Recordings whose skills and tasks the summary tables (the rest: in the fleet table only)."""

MAX_ROWS = 500
"""Rows of the recordings' table (then how many more): GitHub caps a summary at 1 MiB."""

_ENTITIES = {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}
_BACKSLASHED = frozenset(string.punctuation) - set(_ENTITIES) - set(",;=%/?'")

_STATUS = {
    "failure": "\N{CROSS MARK} failure",
    "error": "\N{NO ENTRY} error",
    "skipped": "\N{WARNING SIGN}\N{VARIATION SELECTOR-16} not assessed",
    "passed": "\N{WHITE HEAVY CHECK MARK} pass",
}


def md_text(text: object, limit: int = MAX_TEXT) -> str:
    """Text from a recording, inert in GitHub-flavoured Markdown (a table cell, a heading).

    Args:
        text: Any value; shown as its ``str``.
        limit: Characters kept (then an ellipsis).

    Returns:
        One line: no control or format character, no line break, HTML's specials as
        entities, every other ASCII punctuation character backslash-escaped.
    """
    out: list[str] = []
    for ch in bounded(text, limit):
        category = unicodedata.category(ch)
        if ch.isspace() or category.startswith("Z"):
            out.append(" ")  # a line break, a tab, a no-break or other-width space
        elif category in ("Cc", "Cf", "Cs", "Co", "Cn"):
            continue  # controls, bidirectional overrides, lone surrogates: dropped
        elif ch in _ENTITIES:
            out.append(_ENTITIES[ch])
        elif ch in _BACKSLASHED:
            out.append("\\" + ch)
        else:
            out.append(ch)
    return "".join(out).strip() or "\\-"


def md_link(label: object, target: str | os.PathLike[str], base: Path | None) -> str:
    """A Markdown link to a local file, relative to ``base`` (the summary's folder) if given.

    The target is percent-encoded (``/`` kept), so it stays a relative or absolute path
    whatever the file is named; the label is escaped by `md_text`.
    """
    path = os.fspath(target)
    if base is not None:
        with contextlib.suppress(ValueError):  # another drive (Windows): keep it as given
            path = os.path.relpath(os.path.abspath(path), os.path.abspath(base))
    # Only "/" is kept: a ":" is encoded too, so no target can name a scheme (javascript:).
    encoded = quote(path.replace(os.sep, "/"), safe="/", errors="replace")
    return f"[{md_text(label)}]({encoded})"


_NO_GATE = "\N{HEAVY MINUS SIGN} no gate"
_ABORT_NO_GATE = "\N{DOUBLE EXCLAMATION MARK}\N{VARIATION SELECTOR-16} would abort (no gate)"


def _status(outcome: Outcome, tokens: frozenset[str], aborted: bool) -> str:
    """The gate column of a case.

    Without ``--fail-on`` nothing passes a gate: a green tick beside an abort would read as
    safe, so an abort says so, and the rest says there was no gate.
    """
    if outcome.status == "passed" and not tokens:
        return _ABORT_NO_GATE if aborted else _NO_GATE
    return _STATUS[outcome.status]


def _headline(suites: Sequence[CiSuite], tokens: frozenset[str]) -> str:
    outcomes = [case_outcome(s.verdict, tokens, s) for s in suites]
    aborted = sum(1 for s in suites if s.verdict.aborted)
    unreadable = sum(1 for s in suites if s.verdict.unreadable)
    gaps = sum(1 for s in suites if not s.verdict.complete and not s.verdict.unreadable)
    reached = sum(1 for s in suites if suite_reached(s, tokens))
    if any(o.status == "failure" for o in outcomes):
        head = "\N{CROSS MARK} **FAIL**"
    elif any(o.status == "error" for o in outcomes):
        head = "\N{NO ENTRY} **NOT ASSESSED**"
    elif not tokens and aborted:
        head = "\N{DOUBLE EXCLAMATION MARK}\N{VARIATION SELECTOR-16} **WOULD ABORT, NO GATE**"
    elif any(o.status == "skipped" for o in outcomes):
        head = "\N{WARNING SIGN}\N{VARIATION SELECTOR-16} **PASS, NOT FULLY ASSESSED**"
        if not tokens:
            head = "\N{WARNING SIGN}\N{VARIATION SELECTOR-16} **NOT FULLY ASSESSED, NO GATE**"
    elif not tokens:
        head = "\N{HEAVY MINUS SIGN} **NO GATE**"
    else:
        head = "\N{WHITE HEAVY CHECK MARK} **PASS**"
    gate = (
        f"`--fail-on {','.join(sorted(tokens))}` reached by {reached}"
        if tokens
        else "no `--fail-on` gate"
    )
    return (
        f"{head}: {len(suites)} recording(s), {aborted} would have aborted, "
        f"{unreadable} could not be assessed, {gaps} not fully assessed; {gate}"
    )


def summary_markdown(
    suites: Sequence[CiSuite],
    fail_on: Iterable[str] = (),
    *,
    base: Path | None = None,
    title: str = "safety-audit",
) -> str:
    """The Markdown summary of ``suites`` under ``fail_on``.

    Args:
        suites: One per recording.
        fail_on: The ``--fail-on`` tokens (empty: no gate).
        base: The summary's folder: report links are made relative to it.
        title: The heading.

    Returns:
        The document, ending with a newline.
    """
    tokens = frozenset(fail_on)
    lines = [f"## {md_text(title)}", "", _headline(suites, tokens), ""]
    lines += [
        "| recording | verdict | worst level | gate | report |",
        "|---|---|---|---|---|",
    ]
    for suite in suites[:MAX_ROWS]:
        outcome = case_outcome(suite.verdict, tokens, suite)
        level = suite.verdict.level or "UNKNOWN"
        report = md_link("report", suite.html, base) if suite.html else "\N{EM DASH}"
        verdict = suite.verdict.summary.split("; worst level", 1)[0]
        lines.append(
            f"| {md_text(suite.name)} | {md_text(verdict)} | {level} | "
            f"{_status(outcome, tokens, suite.verdict.aborted)} | "
            f"{report} |"
        )
    if len(suites) > MAX_ROWS:
        lines.append(f"| \N{HORIZONTAL ELLIPSIS} and {len(suites) - MAX_ROWS} more | | | | |")
    for suite in suites[:MAX_SUITES_DETAILED]:
        if not suite.cases:
            continue
        lines += ["", f"### {md_text(suite.name)}", ""]
        lines += ["| skill or task | result | gate |", "|---|---|---|"]
        for case in suite.cases:
            outcome = case_outcome(case, tokens, suite)
            label = f"{case.kind} {md_text(case.name)}"
            gate = _status(outcome, tokens, case.aborted)
            lines.append(f"| {label} | {md_text(case.summary, 300)} | {gate} |")
    if len(suites) > MAX_SUITES_DETAILED:
        more = len(suites) - MAX_SUITES_DETAILED
        lines += ["", f"\N{HORIZONTAL ELLIPSIS} {more} more recording(s): see the fleet page."]
    lines += [
        "",
        "Times are seconds since each recording's first message (log time). UNKNOWN is never "
        "a pass: it is listed as not assessed, or as an error under `--fail-on unknown`.",
    ]
    return "\n".join(lines) + "\n"


def write_summary_md(
    suites: Sequence[CiSuite],
    path: Path | str,
    fail_on: Iterable[str] = (),
    *,
    title: str = "safety-audit",
) -> None:
    """Write the Markdown summary atomically (`safety_audit.outputs`); links relative to it.

    Raises:
        OutputError: The file could not be written.
    """
    from safety_audit.outputs import write_text  # noqa: PLC0415 - atomic, never truncated

    target = Path(path)
    write_text(target, summary_markdown(suites, fail_on, base=target.parent, title=title))
