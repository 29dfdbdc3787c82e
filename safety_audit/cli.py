"""The ``safety-audit`` command: a thin shell over the library, with named exit codes."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import click

from safety_audit._cli_common import (
    EXIT_FINDING,
    EXIT_OK,
    EXIT_UNASSESSABLE,
    EXIT_USAGE,
    LEVELS,
    profile_option,
)
from safety_audit._cli_common import error_exit as _error
from safety_audit._cli_common import fail as _fail
from safety_audit._cli_common import one_line as _one_line
from safety_audit._cli_memory import max_memory_option
from safety_audit.errors import SafetyAuditError

if TYPE_CHECKING:
    from safety_audit.audit import AuditResult
    from safety_audit.readers import RecordingInfo

__all__ = ["EXIT_FINDING", "EXIT_OK", "EXIT_UNASSESSABLE", "EXIT_USAGE", "main"]

_F = TypeVar("_F", bound=Callable[..., object])


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="safety-audit")
def cli() -> None:
    """Audit mobile-robot recordings with the Leite-Pinto-Matos (2018) safety model."""


def _fail_on(_ctx: click.Context, _param: click.Parameter, value: str | None) -> str | None:
    if value is None:
        return None
    upper = value.upper()
    if upper != "ABORT" and upper not in LEVELS:
        choices = ", ".join(level.lower() for level in LEVELS)
        msg = f"must be one of {choices} or abort, got {value!r}"
        raise click.BadParameter(msg)
    return upper


@cli.command()
@click.argument("recording", type=click.Path(path_type=Path))
@profile_option("Robot profile")
@click.option(
    "-o",
    "--output",
    "html_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write the HTML report here.",
)
@click.option(
    "--pdf",
    "pdf_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write the report as a paginated PDF here (the HTML report's sections and figures).",
)
@click.option(
    "--json", "json_path", type=click.Path(path_type=Path, dir_okay=False), help="Write JSON here."
)
@click.option(
    "--mcap-out",
    "mcap_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write an MCAP overlay here (scores, modes, faults in the recording's log time), to "
    "open beside the recording in Foxglove or PlotJuggler.",
)
@click.option(
    "--export",
    "export_dir",
    type=click.Path(path_type=Path, file_okay=False),
    help="Write the timelines as CSV into this directory (and as Parquet with pyarrow).",
)
@click.option(
    "--fail-on",
    callback=_fail_on,
    metavar="LEVEL|abort",
    help="Exit 1 when the worst level reaches LEVEL (UNKNOWN counts as reaching it), or when "
    "the supervisor would have aborted (abort).",
)
@max_memory_option()
@click.option("-q", "--quiet", is_flag=True, help="No progress bar while reading.")
def audit(
    recording: Path,
    profile_path: Path | None,
    html_path: Path | None,
    pdf_path: Path | None,
    json_path: Path | None,
    mcap_path: Path | None,
    export_dir: Path | None,
    fail_on: str | None,
    quiet: bool,
) -> None:
    """Audit RECORDING (an MCAP file, a ROS 2 bag directory or a ROS 1 bag)."""
    from safety_audit.audit import audit as run_audit  # noqa: PLC0415 - keeps --help light
    from safety_audit.profile import load_profile  # noqa: PLC0415

    outputs = _Outputs(html_path, json_path, mcap_path, export_dir, pdf_path)
    if mcap_path is not None and _same_file(mcap_path, recording):
        raise _fail(f"--mcap-out {mcap_path} would overwrite the recording", EXIT_USAGE)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            profile = load_profile(profile_path)
            result = run_audit(recording, profile, progress=False if quiet else None)
        for warning in caught:
            click.echo(f"safety-audit: warning: {_one_line(str(warning.message))}", err=True)
        parquet = _write_outputs(result, outputs)
    except SafetyAuditError as err:
        raise _error(err) from None
    except OSError as err:
        where = err.filename or recording
        raise _fail(f"{where}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    _summarise(result, outputs)
    if not parquet:
        from safety_audit.reports import PARQUET_HINT  # noqa: PLC0415

        click.echo(f"safety-audit: {PARQUET_HINT} (the CSV files are written)", err=True)
    if result.verdict.nothing_assessed:
        reason = result.verdict.not_assessed[0] if result.verdict.not_assessed else "no data"
        raise _fail(f"{recording}: could not be assessed: {reason}", EXIT_UNASSESSABLE)
    if _reached(result, fail_on):
        raise click.exceptions.Exit(EXIT_FINDING)


@dataclass(frozen=True, slots=True)
class _Outputs:
    """Where the audit command writes: each None when not asked for."""

    html: Path | None
    json: Path | None
    mcap: Path | None
    export: Path | None
    pdf: Path | None = None


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name the same existing file."""
    try:
        return a.exists() and b.exists() and a.samefile(b)
    except OSError:
        return False


def _write_outputs(result: AuditResult, outputs: _Outputs) -> bool:
    """Write every output asked for; return False when the export lacked Parquet."""
    from safety_audit.reports import (  # noqa: PLC0415
        build_report,
        export_tables,
        render_html,
        render_pdf,
        write_json,
        write_overlay,
    )

    if outputs.json is not None:
        write_json(result, outputs.json)
    if outputs.html is not None or outputs.pdf is not None:
        data = build_report(result)
        if outputs.html is not None:
            render_html(data, outputs.html)
        if outputs.pdf is not None:
            render_pdf(data, outputs.pdf)
    if outputs.mcap is not None:
        write_overlay(result, outputs.mcap)
    if outputs.export is not None:
        return export_tables(result, outputs.export).parquet
    return True


def _reached(result: AuditResult, fail_on: str | None) -> bool:
    if fail_on is None:
        return False
    verdict = result.verdict
    if fail_on == "ABORT":
        return verdict.aborted
    if verdict.worst_level is None:
        return True  # missing data is not safety
    return LEVELS.index(verdict.worst_level.name) >= LEVELS.index(fail_on)


def _summarise(result: AuditResult, outputs: _Outputs) -> None:
    v = result.verdict
    start = result.recording.start_ns
    name = click.format_filename(result.recording.path)
    if v.aborted and v.abort_t_ns is not None:
        head = f"ABORT at {(v.abort_t_ns - start) / 1e9:.1f} s: {v.abort_reason}"
    elif v.nothing_assessed:
        head = f"nothing could be assessed (final mode {v.final_mode.value}, on no data)"
    else:
        head = f"no abort, final mode {v.final_mode.value}"
    worst = v.worst_level.name if v.worst_level is not None else "UNKNOWN"
    click.echo(f"{name}: {head}")
    n_tr = sum(len(t.transitions) for t in result.replay.tasks)
    facts = f"worst level {worst}, {len(result.detection.faults)} fault(s), {n_tr} transition(s)"
    click.echo(f"  {facts}, {'assessable' if v.assessable else 'NOT fully assessable'}")
    # Part of the summary, on stdout: stderr keeps the one error line of an unassessable file.
    for reason in v.not_assessed[:_REASONS_SHOWN]:
        click.echo(f"  not assessed: {_one_line(reason)}")
    if len(v.not_assessed) > _REASONS_SHOWN:
        more = len(v.not_assessed) - _REASONS_SHOWN
        click.echo(f"  not assessed: ... and {more} more (see the report)")
    labelled = (
        ("report", outputs.html),
        ("pdf", outputs.pdf),
        ("json", outputs.json),
        ("mcap", outputs.mcap),
        ("tables", outputs.export),
    )
    for label, path in labelled:
        if path is not None:
            click.echo(f"  {label}: {click.format_filename(path)}")


_REASONS_SHOWN = 5
"""Not-assessed reasons the summary lists; the report and the JSON have them all."""


def _printable(text: str) -> str:
    """Text from a recording, safe for a terminal: control characters become escapes."""
    return "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode() for ch in text)


@cli.command()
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
def info(recording: Path, profile_path: Path | None, fmt: str) -> None:
    """Show what RECORDING holds: format, duration, topics, rates, gaps and integrity."""
    import json  # noqa: PLC0415

    from safety_audit.profile import load_profile  # noqa: PLC0415
    from safety_audit.readers import describe  # noqa: PLC0415

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            profile = load_profile(profile_path) if profile_path is not None else None
            summary = describe(recording, profile)
        for warning in caught:
            click.echo(f"safety-audit: warning: {_one_line(str(warning.message))}", err=True)
    except SafetyAuditError as err:
        raise _error(err) from None
    except OSError as err:
        where = err.filename or recording
        raise _fail(f"{where}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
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
    click.echo(f"recording: {_printable(click.format_filename(summary.path))}")
    click.echo(f"format:    {summary.format}")
    click.echo(f"size:      {size_mib:.2f} MiB ({summary.size_bytes} B)")
    click.echo(f"duration:  {summary.duration_s:.3f} s")
    click.echo(f"messages:  {summary.message_count}")
    click.echo(f"topics:    {len(summary.topics)}")
    rows = [("topic", "type", "count", "rate [Hz]", "max gap [s]", "gaps", "signal")]
    rows += [
        (
            _printable(t.topic),
            _printable(t.msgtype),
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
        where = f" {_printable(issue.topic)}" if issue.topic else ""
        click.echo(f"  {issue.kind.value}{where} [{span}]: {_printable(issue.detail)}")


@cli.command()
@click.argument("scenario", required=False)
@click.option(
    "-o", "--output", "out", type=click.Path(path_type=Path), help="Output path (unless --list)."
)
@click.option("--seed", type=click.IntRange(min=0), help="Random seed [default: the scenario's].")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["mcap", "ros2", "ros1"]),
    default="mcap",
    show_default=True,
    help="An MCAP file, a ROS 2 bag directory (sqlite3) or a ROS 1 bag.",
)
@click.option(
    "--compress",
    is_flag=True,
    help="Compress a bag as the ROS tools do: zstd per file (ROS 2), LZ4 chunks (ROS 1).",
)
@click.option(
    "--truth/--no-truth",
    default=True,
    show_default=True,
    help="Also write the ground truth beside the recording, as <name>.truth.json.",
)
@click.option("--list", "list_", is_flag=True, help="List the shipped scenarios and exit.")
def simulate(
    scenario: str | None,
    out: Path | None,
    seed: int | None,
    fmt: str,
    compress: bool,
    truth: bool,
    list_: bool,
) -> None:
    """Simulate a Zarco mission in SCENARIO (a shipped name or a YAML file) as a recording."""
    from safety_audit import sim  # noqa: PLC0415

    try:
        if list_:
            entries = sim.list_scenarios()
            width = max(len(name) for name, _ in entries)
            for name, description in entries:
                click.echo(f"{name.ljust(width)}  {description}")
            return
        if scenario is None or out is None:
            missing = "a SCENARIO" if scenario is None else "-o/--output"
            raise _fail(f"simulate needs {missing} (or --list to see the scenarios)", EXIT_USAGE)
        chosen = next(f for f in sim.FORMATS if f == fmt)
        result = sim.simulate(scenario, out, seed=seed, fmt=chosen, compress=compress)
        if truth:
            sim.write_truth(result, sim.truth_path(out))
    except SafetyAuditError as err:
        raise _error(err) from None
    except OSError as err:
        raise _fail(f"{err.filename or out}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    name = result.scenario.name
    click.echo(f"wrote {click.format_filename(out)} ({name}, seed {result.seed}, {fmt})")
    if truth:
        click.echo(f"  truth: {click.format_filename(sim.truth_path(out))}")


# Commands that live in modules of their own (one line each, so that work on one command does
# not touch another's).
# --- registered commands (keep this block at the end of the commands) ---
from safety_audit._cli_tune import tune  # noqa: E402

cli.add_command(tune)
from safety_audit._cli_replay import replay  # noqa: E402

cli.add_command(replay)
from safety_audit._cli_batch import batch  # noqa: E402

cli.add_command(batch)
from safety_audit._cli_profile import profile  # noqa: E402

cli.add_command(profile)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code instead of exiting when ``argv`` is given."""
    try:
        # Without standalone mode click returns an Exit's code instead of raising it.
        code = cli.main(args=list(argv) if argv is not None else None, standalone_mode=False)
    except click.exceptions.Exit as exit_:
        return int(exit_.exit_code)
    except click.ClickException as err:
        err.show()
        return err.exit_code
    except click.exceptions.Abort:
        click.echo("Aborted!", err=True)
        return 1
    return code if isinstance(code, int) else EXIT_OK
