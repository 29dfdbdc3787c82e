"""``safety-audit info``: what a recording holds, before any audit; a folder, one line each.

A RECORDING that is one recording (a file, a ROS 2 bag directory: see
:func:`safety_audit.readers.is_recording`) is described topic by topic. Any other folder is
searched for recordings exactly as ``batch`` searches it (:func:`safety_audit.batch.find_missions`)
and listed one line per recording. A folder holding none is refused as before (exit 3).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from safety_audit.cli._common import (
    EXIT_UNASSESSABLE,
    error_exit,
    fail,
    max_memory_option,
    name,
    printable,
    types_option,
    warnings_to_stderr,
)
from safety_audit.errors import SafetyAuditError, one_line

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping

    import numpy as np
    import numpy.typing as npt

    from safety_audit.profile import Profile
    from safety_audit.readers import IntegrityIssue, LogSource, RecordingInfo

    Check = Callable[[LogSource, Mapping[str, npt.NDArray[np.int64]]], Iterable[IntegrityIssue]]
    """An extra check ``describe`` runs on the open recording (``readers.describe``'s checks)."""

__all__ = ["info"]

_TOPIC_CHARS = 80
"""Most characters of a topic or type name a text line shows (JSON keeps them whole)."""
_DETAIL_CHARS = 300
"""Most characters of a finding's detail a text line shows."""
_SHOWN_PER_TOPIC = 5
"""Findings of one kind on one topic a text listing shows; the rest are counted."""
_JSON_FINDINGS = 1000
"""Most findings a JSON document lists (``integrity_total`` counts them all)."""


_LOOKED = ("profile", "periodic")
"""Timings under which gaps are looked for."""
_GAPS_BY = {
    "profile": "profile period",
    "periodic": "median period",
    "event": "none: events",
    "few": "none: few msgs",
    "irregular": "none: irregular",
    "bursty": "none: bursts",
}
"""The "gaps by" column: what a topic's gaps are measured against, or why they are not."""


def _short(text: str, limit: int) -> str:
    """Escaped for a terminal and cut to ``limit`` characters (marked with ``...``)."""
    shown = printable(text)
    return shown if len(shown) <= limit else shown[: limit - 3] + "..."


@click.command()
@click.argument("recording", type=click.Path(path_type=Path))
@click.option(
    "--profile",
    "profile_path",
    type=click.Path(path_type=Path),
    help="Also check the topics a robot profile needs, with its expected periods (a YAML file "
    "or a shipped profile's name).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["text", "json"]),
    default="text",
    show_default=True,
    help="Output format.",
)
@click.option(
    "--clocks",
    is_flag=True,
    help="Also reconcile each topic's header stamps with its log times (offset, drift, jumps, "
    "log times out of order, zero and 1970 stamps). Decodes every message's header stamp, with "
    "a progress bar on a terminal; always done, on the mapped topics, with --profile.",
)
@max_memory_option()
@types_option()
def info(
    recording: Path,
    profile_path: Path | None,
    fmt: str,
    clocks: bool,
    types_paths: tuple[Path, ...],
) -> None:
    """Show what RECORDING holds: format, duration, topics, rates, gaps and integrity.

    Log times come from the recording's index where it has one (MCAP summary, ROS 1 bag
    index, rosbag2 metadata); otherwise every message is read, with a progress bar on a
    terminal. A folder that is not itself a bag is listed one line per recording found in it
    (as batch finds them).
    """
    from safety_audit.readers import is_recording  # noqa: PLC0415

    checks: list[Check] = []  # extra producers of findings (describe's ``checks``) go here
    try:
        with warnings_to_stderr():
            profile = None
            types = list(types_paths) or None
            if profile_path is not None:
                from safety_audit.profile import load_profile  # noqa: PLC0415

                profile = load_profile(profile_path)
            if recording.is_dir() and not is_recording(recording):
                listed = _folder(recording, profile, fmt, checks, types)
                if listed:
                    return
            summary = _describe(recording, profile, checks, types)
            clock = _clocks(recording, profile, types) if clocks or profile is not None else None
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        where = err.filename or recording
        raise fail(f"{where}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    if fmt == "json":
        import json  # noqa: PLC0415

        doc = _doc(summary)
        if isinstance(clock, str):
            doc["clocks_not_checked"] = clock
        elif clock is not None:
            doc["clocks"] = [_clock_json(i, summary.start_ns) for i in clock]
        click.echo(json.dumps(doc, indent=2))
        return
    _echo_info(summary)
    if isinstance(clock, str):
        # The reason is a finding above already (an undefined type); the JSON keeps it whole.
        click.echo("clocks: not checked: the audit could not read the mapped signals (above)")
    elif clock is not None:
        _echo_clocks(clock, summary.start_ns)
    else:
        click.echo("clocks: not checked (--clocks reconciles header stamps with log times)")


# --- clocks (info --clocks; with --profile always) ----------------------------------------------


def _clocks(
    recording: Path, profile: Profile | None, types: list[Path] | None
) -> tuple[IntegrityIssue, ...] | str:
    """The clock findings, or why the clocks could not be checked (the rest of info stands).

    With a profile the check reads the mapped signals as the audit does, and so refuses what
    the audit refuses (a required signal whose type is defined nowhere, already a finding).
    """
    from safety_audit.errors import LogReadError  # noqa: PLC0415
    from safety_audit.readers import check_clocks  # noqa: PLC0415

    try:
        return check_clocks(recording, profile, types=types)
    except LogReadError as err:
        return one_line(str(err), _DETAIL_CHARS)


def _clock_json(issue: IntegrityIssue, start: int) -> dict[str, object]:
    return {**_issue_doc(issue, start), "size": issue.size, "unit": issue.unit}


def _echo_clocks(found: tuple[IntegrityIssue, ...], start: int) -> None:
    if not found:
        click.echo("clocks: header stamps and log times agree")
        return
    click.echo(f"clocks: {len(found)} finding(s)")
    for issue in found:
        span = f"{(issue.start_ns - start) / 1e9:.3f}-{(issue.end_ns - start) / 1e9:.3f} s"
        topic, detail = _short(issue.topic, _TOPIC_CHARS), _short(issue.detail, _DETAIL_CHARS)
        click.echo(f"  {issue.kind.value} {topic} [{span}]: {detail}")


def _describe(
    recording: Path, profile: Profile | None, checks: list[Check], types: list[Path] | None
) -> RecordingInfo:
    from safety_audit.readers import describe  # noqa: PLC0415

    return describe(recording, profile, checks=checks, types=types)


def _seconds(ns: int, start: int) -> float:
    return round((ns - start) / 1e9, 9)


def _issue_doc(issue: IntegrityIssue, start: int) -> dict[str, Any]:
    return {
        "kind": issue.kind.value,
        "topic": issue.topic,
        "start_t_s": _seconds(issue.start_ns, start),
        "end_t_s": _seconds(issue.end_ns, start),
        "detail": issue.detail,
    }


def _doc(summary: RecordingInfo) -> dict[str, Any]:
    """The JSON document of one recording (``schema_version`` 2: rates may be null)."""
    start = summary.start_ns
    return {
        "schema": "safety-audit/info",
        "schema_version": 2,
        "path": str(summary.path),
        "format": summary.format,
        "size_bytes": summary.size_bytes,
        "start_ns": summary.start_ns,
        "end_ns": summary.end_ns,
        "duration_s": round(summary.duration_s, 9),
        "message_count": summary.message_count,
        "timing_source": summary.timing_source,
        "topics": [
            {
                "topic": t.topic,
                "type": t.msgtype,
                "count": t.count,
                "rate_hz": None if t.rate_hz is None else round(t.rate_hz, 6),
                "period_s": t.period_s,
                "first_t_s": _seconds(t.first_ns, start) if t.count else None,
                "last_t_s": _seconds(t.last_ns, start) if t.count else None,
                "max_gap_s": round(t.max_gap_s, 9),
                "gaps": t.gaps,
                "timing": t.timing,
                "profile_signal": t.profile_signal or None,
            }
            for t in summary.topics
        ],
        "integrity_total": len(summary.integrity),
        "integrity": [_issue_doc(i, start) for i in summary.integrity[:_JSON_FINDINGS]],
    }


def _echo_info(summary: RecordingInfo) -> None:
    size_mib = summary.size_bytes / 2**20
    click.echo(f"recording: {name(summary.path)}")
    click.echo(f"format:    {summary.format}")
    click.echo(f"size:      {size_mib:.2f} MiB ({summary.size_bytes} B)")
    click.echo(f"duration:  {summary.duration_s:.3f} s")
    click.echo(f"messages:  {summary.message_count}")
    click.echo(f"timing:    from the {summary.timing_source}")
    click.echo(f"topics:    {len(summary.topics)}")
    rows = [("topic", "type", "count", "rate [Hz]", "max gap [s]", "gaps", "gaps by", "signal")]
    rows += [
        (
            _short(t.topic, _TOPIC_CHARS),
            _short(t.msgtype, _TOPIC_CHARS),
            str(t.count),
            "-" if t.rate_hz is None else f"{t.rate_hz:.2f}",
            f"{t.max_gap_s:.3f}",
            str(t.gaps) if t.timing in _LOOKED else "-",
            _GAPS_BY.get(t.timing, t.timing),
            t.profile_signal or "-",
        )
        for t in summary.topics
    ]
    _table(rows, left=(0, 1, 6, 7))
    _echo_findings(summary.integrity, summary.start_ns)


def _table(rows: Sequence[Sequence[str]], left: tuple[int, ...]) -> None:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for row in rows:
        cells = [
            c.ljust(w) if i in left else c.rjust(w)
            for i, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        click.echo("  " + "  ".join(cells).rstrip())


def _echo_findings(issues: tuple[IntegrityIssue, ...], start: int) -> None:
    if not issues:
        click.echo("integrity: no findings")
        return
    click.echo(f"integrity: {len(issues)} finding(s)")
    shown: dict[tuple[str, str], int] = {}
    for issue in issues:
        key = (issue.kind.value, issue.topic)
        shown[key] = shown.get(key, 0) + 1
        if shown[key] > _SHOWN_PER_TOPIC:
            continue
        span = f"{(issue.start_ns - start) / 1e9:.3f}-{(issue.end_ns - start) / 1e9:.3f} s"
        where = f" {_short(issue.topic, _TOPIC_CHARS)}" if issue.topic else ""
        click.echo(f"  {issue.kind.value}{where} [{span}]: {_short(issue.detail, _DETAIL_CHARS)}")
    for (kind, topic), count in shown.items():
        if count > _SHOWN_PER_TOPIC:
            where = f" on {_short(topic, _TOPIC_CHARS)}" if topic else ""
            click.echo(f"  ... and {count - _SHOWN_PER_TOPIC} more {kind} finding(s){where}")


# --- a folder of recordings ------------------------------------------------------------------


def _findings_text(summary: RecordingInfo) -> str:
    """A short count of findings: ``0``, ``3 (gap 2, truncated 1)``."""
    if not summary.integrity:
        return "0"
    kinds: dict[str, int] = {}
    for issue in summary.integrity:
        kinds[issue.kind.value] = kinds.get(issue.kind.value, 0) + 1
    parts = ", ".join(f"{kind} {n}" for kind, n in kinds.items())
    return f"{len(summary.integrity)} ({parts})"


def _folder(
    folder: Path,
    profile: Profile | None,
    fmt: str,
    checks: list[Check],
    types: list[Path] | None = None,
) -> bool:
    """List each recording of a folder on one line; False when it holds none.

    Raises:
        click.exceptions.Exit: Some recording could not be read (exit 3, after the listing).
    """
    from safety_audit.batch import find_missions  # noqa: PLC0415

    missions = find_missions([folder])
    if not missions:
        return False
    base = folder.resolve()
    described: list[tuple[str, RecordingInfo | str]] = []
    for mission in missions:
        path = Path(mission.path)
        try:
            shown = str(path.relative_to(base))
        except ValueError:  # reached through a symlink out of the folder
            shown = str(path)
        try:
            described.append((shown, _describe(path, profile, checks, types)))
        except SafetyAuditError as err:
            described.append((shown, one_line(str(err))))
        except OSError as err:
            described.append((shown, one_line(f"{path}: {err.strerror or err}")))
    failed = sum(isinstance(d, str) for _, d in described)
    if fmt == "json":
        import json  # noqa: PLC0415

        click.echo(json.dumps(_folder_doc(folder, described), indent=2))
    else:
        _echo_folder(folder, described)
    if failed:
        what = "recording" if len(described) == 1 else "recordings"
        raise fail(
            f"{folder}: {failed} of {len(described)} {what} could not be read",
            EXIT_UNASSESSABLE,
        )
    return True


def _folder_doc(folder: Path, described: list[tuple[str, RecordingInfo | str]]) -> dict[str, Any]:
    recordings: list[dict[str, Any]] = []
    for shown, d in described:
        if isinstance(d, str):
            recordings.append({"recording": shown, "error": d})
            continue
        kinds: dict[str, int] = {}
        for issue in d.integrity:
            kinds[issue.kind.value] = kinds.get(issue.kind.value, 0) + 1
        recordings.append(
            {
                "recording": shown,
                "path": str(d.path),
                "format": d.format,
                "duration_s": round(d.duration_s, 9),
                "message_count": d.message_count,
                "topic_count": len(d.topics),
                "size_bytes": d.size_bytes,
                "findings": len(d.integrity),
                "findings_by_kind": kinds,
                "timing_source": d.timing_source,
                "error": None,
            }
        )
    return {
        "schema": "safety-audit/info-folder",
        "schema_version": 1,
        "path": str(folder),
        "recordings": recordings,
    }


def _echo_folder(folder: Path, described: list[tuple[str, RecordingInfo | str]]) -> None:
    what = "recording" if len(described) == 1 else "recordings"
    click.echo(f"folder:    {name(folder)} ({len(described)} {what}, as batch finds them)")
    rows = [("recording", "format", "duration [s]", "messages", "topics", "size [MiB]", "findings")]
    for shown, d in described:
        label = _short(shown, _TOPIC_CHARS)
        if isinstance(d, str):
            rows.append((label, "-", "-", "-", "-", "-", f"unreadable: {_short(d, _DETAIL_CHARS)}"))
            continue
        rows.append(
            (
                label,
                d.format,
                f"{d.duration_s:.3f}",
                str(d.message_count),
                str(len(d.topics)),
                f"{d.size_bytes / 2**20:.2f}",
                _findings_text(d),
            )
        )
    _table(rows, left=(0, 1, 6))
