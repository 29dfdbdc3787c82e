"""``safety-audit info``: what a recording holds, before any audit."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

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
from safety_audit.errors import SafetyAuditError

if TYPE_CHECKING:
    from safety_audit.readers import RecordingInfo

__all__ = ["info"]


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
@max_memory_option()
@types_option()
def info(
    recording: Path, profile_path: Path | None, fmt: str, types_paths: tuple[Path, ...]
) -> None:
    """Show what RECORDING holds: format, duration, topics, rates, gaps and integrity."""
    import json  # noqa: PLC0415

    from safety_audit.profile import load_profile  # noqa: PLC0415
    from safety_audit.readers import describe  # noqa: PLC0415

    try:
        with warnings_to_stderr():
            profile = load_profile(profile_path) if profile_path is not None else None
            summary = describe(recording, profile, types=list(types_paths) or None)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        where = err.filename or recording
        raise fail(f"{where}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    start = summary.start_ns
    if fmt == "json":
        doc = {
            "schema": "safety-audit/info",
            "schema_version": 1,
            "path": str(summary.path),
            "format": summary.format,
            "size_bytes": summary.size_bytes,
            "start_ns": summary.start_ns,
            "end_ns": summary.end_ns,
            "duration_s": round(summary.duration_s, 9),
            "message_count": summary.message_count,
            "topics": [
                {
                    "topic": t.topic,
                    "type": t.msgtype,
                    "count": t.count,
                    "rate_hz": round(t.rate_hz, 6),
                    "period_s": t.period_s,
                    "first_t_s": round((t.first_ns - start) / 1e9, 9) if t.count else None,
                    "last_t_s": round((t.last_ns - start) / 1e9, 9) if t.count else None,
                    "max_gap_s": round(t.max_gap_s, 9),
                    "gaps": t.gaps,
                    "profile_signal": t.profile_signal or None,
                }
                for t in summary.topics
            ],
            "integrity": [
                {
                    "kind": i.kind.value,
                    "topic": i.topic,
                    "start_t_s": round((i.start_ns - start) / 1e9, 9),
                    "end_t_s": round((i.end_ns - start) / 1e9, 9),
                    "detail": i.detail,
                }
                for i in summary.integrity
            ],
        }
        click.echo(json.dumps(doc, indent=2))
        return
    _echo_info(summary)


def _echo_info(summary: RecordingInfo) -> None:
    start = summary.start_ns
    size_mib = summary.size_bytes / 2**20
    click.echo(f"recording: {name(summary.path)}")
    click.echo(f"format:    {summary.format}")
    click.echo(f"size:      {size_mib:.2f} MiB ({summary.size_bytes} B)")
    click.echo(f"duration:  {summary.duration_s:.3f} s")
    click.echo(f"messages:  {summary.message_count}")
    click.echo(f"topics:    {len(summary.topics)}")
    rows = [("topic", "type", "count", "rate [Hz]", "max gap [s]", "gaps", "signal")]
    rows += [
        (
            printable(t.topic),
            printable(t.msgtype),
            str(t.count),
            f"{t.rate_hz:.2f}",
            f"{t.max_gap_s:.3f}",
            str(t.gaps),
            t.profile_signal or "-",
        )
        for t in summary.topics
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for row in rows:
        cells = [
            c.ljust(w) if i < 2 or i == 6 else c.rjust(w)
            for i, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        click.echo("  " + "  ".join(cells).rstrip())
    if not summary.integrity:
        click.echo("integrity: no findings")
        return
    click.echo(f"integrity: {len(summary.integrity)} finding(s)")
    for issue in summary.integrity:
        span = f"{(issue.start_ns - start) / 1e9:.3f}-{(issue.end_ns - start) / 1e9:.3f} s"
        where = f" {printable(issue.topic)}" if issue.topic else ""
        click.echo(f"  {issue.kind.value}{where} [{span}]: {printable(issue.detail)}")
