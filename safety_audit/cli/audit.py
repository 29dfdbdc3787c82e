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
    EXIT_WRITE,
    check_outputs,
    echo_warnings,
    exit_code,
    fail_on_option,
    fail_on_text,
    gate_reached,
    load_overridden_profile,
    name,
    overrides_options,
    printable,
    profile_option,
    read_overrides,
    say,
)
from safety_audit._cli_common import error_exit as _error
from safety_audit._cli_common import fail as _fail
from safety_audit._cli_common import one_line as _one_line
from safety_audit._cli_memory import max_memory_option
from safety_audit.errors import SafetyAuditError

if TYPE_CHECKING:
    from safety_audit.audit import AuditResult
    from safety_audit.readers import RecordingInfo

__all__ = [
    "EXIT_FINDING",
    "EXIT_OK",
    "EXIT_UNASSESSABLE",
    "EXIT_USAGE",
    "EXIT_WRITE",
    "main",
]

_F = TypeVar("_F", bound=Callable[..., object])


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="safety-audit")
def cli() -> None:
    """Audit mobile-robot recordings with the Leite-Pinto-Matos (2018) safety model."""


@cli.command()
@click.argument("recording", type=click.Path(path_type=Path))
@profile_option("Robot profile")
@overrides_options()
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
    "--json",
    "json_path",
    type=click.Path(path_type=Path, dir_okay=False, allow_dash=True),
    help="Write JSON here; - prints it on stdout (and the summary on stderr).",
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
@fail_on_option("the audit")
@max_memory_option()
@click.option("-q", "--quiet", is_flag=True, help="No progress bar while reading.")
def audit(
    recording: Path,
    profile_path: Path | None,
    assignments: tuple[str, ...],
    overrides_path: Path | None,
    html_path: Path | None,
    pdf_path: Path | None,
    json_path: Path | None,
    mcap_path: Path | None,
    export_dir: Path | None,
    fail_on: frozenset[str] | None,
    quiet: bool,
) -> None:
    """Audit RECORDING (an MCAP file, a ROS 2 bag directory or a ROS 1 bag)."""
    from safety_audit.audit import audit as run_audit  # noqa: PLC0415 - keeps --help light

    to_stdout = json_path is not None and str(json_path) == "-"
    outputs = _Outputs(
        html_path, None if to_stdout else json_path, mcap_path, export_dir, pdf_path, to_stdout
    )
    try:
        check_outputs(outputs.named(), (recording, _profile_file(profile_path), overrides_path))
        overrides = read_overrides(assignments, overrides_path)
        profile, caught = load_overridden_profile(profile_path, overrides)
        echo_warnings(caught)
        with warnings.catch_warnings(record=True) as caught_audit:
            warnings.simplefilter("always")
            result = run_audit(recording, profile, progress=False if quiet else None)
        echo_warnings(caught_audit)
    except SafetyAuditError as err:
        raise _error(err) from None
    except OSError as err:
        where = err.filename or recording
        raise _fail(f"{where}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    try:
        parquet = _write_outputs(result, outputs)
    except SafetyAuditError as err:
        raise _error(err) from None
    except OSError as err:  # a folder that could not be made: the output's fault, not the input's
        where = err.filename or "an output"
        raise _fail(f"{where}: could not write: {err.strerror or err}", EXIT_WRITE) from None
    _summarise(result, outputs, err=to_stdout)
    if not parquet:
        from safety_audit.reports import PARQUET_HINT  # noqa: PLC0415

        click.echo(f"safety-audit: {PARQUET_HINT} (the CSV files are written)", err=True)
    raise click.exceptions.Exit(_gate(result, fail_on, recording))


def _profile_file(profile_path: Path | None) -> Path | None:
    """The profile as an input file to protect (None for a shipped profile's name)."""
    return profile_path if profile_path is not None and profile_path.is_file() else None


def _gate(result: AuditResult, fail_on: frozenset[str] | None, recording: Path) -> int:
    """Say what the gate reached, or why nothing was assessed, and return the exit code."""
    verdict = result.verdict
    tokens = fail_on or frozenset()
    code = exit_code(verdict, tokens)
    if code == EXIT_FINDING:
        reached = fail_on_text(gate_reached(verdict, tokens))
        click.echo(f"safety-audit: --fail-on {fail_on_text(tokens)}: reached {reached}", err=True)
    if verdict.nothing_assessed:
        reason = verdict.not_assessed[0] if verdict.not_assessed else "no data"
        _fail(f"{recording}: could not be assessed: {reason}", code)
    return code


_EXPORT_TABLES = ("skills", "primitives", "tasks", "modes", "faults", "unknown")
"""The tables ``--export`` writes (``<name>.csv``, ``<name>.parquet``)."""


@dataclass(frozen=True, slots=True)
class _Outputs:
    """Where the audit command writes: each None when not asked for."""

    html: Path | None
    json: Path | None
    mcap: Path | None
    export: Path | None
    pdf: Path | None = None
    json_stdout: bool = False

    def named(self) -> list[tuple[str, Path | None]]:
        """Each output file with its option, for `check_outputs` (the export's tables too)."""
        pairs: list[tuple[str, Path | None]] = [
            ("-o/--output", self.html),
            ("--pdf", self.pdf),
            ("--json", self.json),
            ("--mcap-out", self.mcap),
            ("--export", self.export),
        ]
        if self.export is not None:
            pairs += [
                ("--export", self.export / f"{table}.{ext}")
                for table in _EXPORT_TABLES
                for ext in ("csv", "parquet")
            ]
        return pairs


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

    if outputs.json_stdout:
        from safety_audit.reports._json import dumps, result_to_dict  # noqa: PLC0415

        click.echo(dumps(result_to_dict(result)), nl=False)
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


def _summarise(result: AuditResult, outputs: _Outputs, *, err: bool = False) -> None:
    """The human summary: on stdout, or on stderr with ``err`` (the JSON took stdout)."""
    v = result.verdict
    start = result.recording.start_ns
    if v.aborted and v.abort_t_ns is not None:
        head = f"ABORT at {(v.abort_t_ns - start) / 1e9:.1f} s: {v.abort_reason}"
    elif v.nothing_assessed:
        head = f"nothing could be assessed (final mode {v.final_mode.value}, on no data)"
    else:
        head = f"no abort, final mode {v.final_mode.value}"
    worst = v.worst_level.name if v.worst_level is not None else "UNKNOWN"
    say(f"{name(result.recording.path)}: {head}", err=err)
    n_tr = sum(len(t.transitions) for t in result.replay.tasks)
    facts = f"worst level {worst}, {len(result.detection.faults)} fault(s), {n_tr} transition(s)"
    say(f"  {facts}, {'assessable' if v.assessable else 'NOT fully assessable'}", err=err)
    if v.not_run:
        say(f"  not run: {', '.join(v.not_run)} (no score, no level)", err=err)
    # Part of the summary, on stdout: stderr keeps the one error line of an unassessable file.
    for reason in v.not_assessed[:_REASONS_SHOWN]:
        say(f"  not assessed: {_one_line(reason)}", err=err)
    if len(v.not_assessed) > _REASONS_SHOWN:
        more = len(v.not_assessed) - _REASONS_SHOWN
        say(f"  not assessed: ... and {more} more (see the report)", err=err)
    labelled = (
        ("report", outputs.html),
        ("pdf", outputs.pdf),
        ("json", outputs.json),
        ("mcap", outputs.mcap),
        ("tables", outputs.export),
    )
    for label, path in labelled:
        if path is not None:
            say(f"  {label}: {name(path)}", err=err)
    if outputs.json_stdout:
        say("  json: stdout", err=err)


_REASONS_SHOWN = 5
"""Not-assessed reasons the summary lists; the report and the JSON have them all."""


_printable = printable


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
        echo_warnings(caught)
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
    click.echo(f"recording: {name(summary.path)}")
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
            width = max(len(entry) for entry, _ in entries)
            for entry, description in entries:
                say(f"{entry.ljust(width)}  {description}")
            return
        if scenario is None or out is None:
            missing = "a SCENARIO" if scenario is None else "-o/--output"
            raise _fail(f"simulate needs {missing} (or --list to see the scenarios)", EXIT_USAGE)
        scenario_file = Path(scenario)
        inputs = [scenario_file] if scenario_file.is_file() else []
        check_outputs(
            [("-o/--output", out), ("--truth", sim.truth_path(out) if truth else None)], inputs
        )
        chosen = next(f for f in sim.FORMATS if f == fmt)
        result = sim.simulate(scenario, out, seed=seed, fmt=chosen, compress=compress)
        if truth:
            sim.write_truth(result, sim.truth_path(out))
    except SafetyAuditError as err:
        raise _error(err) from None
    except OSError as err:  # the scenario file is read first; the writes raise OutputError
        raise _fail(f"{err.filename or out}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    title = result.scenario.name
    say(f"wrote {name(out)} ({title}, seed {result.seed}, {fmt})")
    if truth:
        say(f"  truth: {name(sim.truth_path(out))}")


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
        vars(err)["message"] = printable(err.message)  # an option or value may hold controls
        err.show()
        return err.exit_code
    except click.exceptions.Abort:
        click.echo("Aborted!", err=True)
        return 1
    return code if isinstance(code, int) else EXIT_OK
