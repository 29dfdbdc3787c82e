"""``safety-audit audit``: one recording through the whole pipeline, into its reports."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import click

from safety_audit.cli._common import (
    EXIT_FINDING,
    EXIT_UNASSESSABLE,
    EXIT_WRITE,
    check_outputs,
    db_options,
    error_exit,
    exit_code,
    fail,
    fail_on_option,
    fail_on_text,
    gate_reached,
    load_overridden_profile,
    max_memory_option,
    name,
    one_line,
    overrides_options,
    profile_option,
    read_overrides,
    say,
    types_option,
    warnings_to_stderr,
)
from safety_audit.errors import SafetyAuditError

if TYPE_CHECKING:
    from safety_audit.pipeline import AuditResult
    from safety_audit.reports import CiSuite, ReportData, RunTime

__all__ = ["audit"]


@click.command()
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
@click.option(
    "--foxglove-layout",
    "layout_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write a Foxglove layout JSON here: plots of each skill's R and each task's S, the "
    "modes, the log and the faults' raw signals, for the recording opened with --mcap-out's "
    "overlay.",
)
@click.option(
    "--junit",
    "junit_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write JUnit XML here for a CI system: a test case per skill, per task's supervisor "
    "gate and for the recording; failures where --fail-on is reached, UNKNOWN never a pass.",
)
@click.option(
    "--summary-md",
    "summary_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write a Markdown summary here for a CI job page ($GITHUB_STEP_SUMMARY): the verdict, "
    "the skills and tasks, a link to the HTML report.",
)
@fail_on_option("the audit")
@max_memory_option()
@types_option()
@db_options()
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
    layout_path: Path | None,
    junit_path: Path | None,
    summary_path: Path | None,
    fail_on: frozenset[str] | None,
    types_paths: tuple[Path, ...],
    db_path: Path | None,
    robot: str | None,
    quiet: bool,
) -> None:
    """Audit RECORDING (an MCAP file, a ROS 2 bag directory or a ROS 1 bag)."""
    from safety_audit.pipeline import audit as run_audit  # noqa: PLC0415 - keeps --help light

    to_stdout = json_path is not None and str(json_path) == "-"
    outputs = _Outputs(
        html_path,
        None if to_stdout else json_path,
        mcap_path,
        export_dir,
        pdf_path,
        to_stdout,
        _CiOutputs(junit_path, summary_path, layout_path, fail_on or frozenset()),
    )
    try:
        check_outputs(
            [*outputs.named(), ("--db", db_path)],
            (recording, _profile_file(profile_path), overrides_path),
        )
        overrides = read_overrides(assignments, overrides_path)
        if db_path is not None or robot is not None:  # before the audit: a refused database
            from safety_audit.cli.fleet import check_db_option  # noqa: PLC0415 - fails at once

            check_db_option(db_path, robot)
        profile = load_overridden_profile(profile_path, overrides)
        run_at = _run_at()  # when the audit ran, one time for every output
        with warnings_to_stderr():
            result = run_audit(
                recording,
                profile,
                progress=False if quiet else None,
                types=list(types_paths) or None,
            )
    except SafetyAuditError as err:
        _unreadable_ci(outputs.ci, recording, err)
        raise error_exit(err) from None
    except OSError as err:
        where = err.filename or recording
        _unreadable_ci(outputs.ci, recording, err)
        raise fail(f"{where}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    try:
        parquet, doc = _write_outputs(result, outputs, run_at, want_doc=db_path is not None)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:  # a folder that could not be made: the output's fault, not the input's
        where = err.filename or "an output"
        raise fail(f"{where}: could not write: {err.strerror or err}", EXIT_WRITE) from None
    if db_path is not None and doc is not None:
        from safety_audit.cli.fleet import record_doc  # noqa: PLC0415

        record_doc(db_path, [doc], robot, overrides)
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
        fail(f"{recording}: could not be assessed: {reason}", code)
    return code


_EXPORT_TABLES = ("skills", "primitives", "tasks", "modes", "faults", "unknown")
"""The tables ``--export`` writes (``<name>.csv``, ``<name>.parquet``)."""


@dataclass(frozen=True, slots=True)
class _CiOutputs:
    """The CI files (each None when not asked for) and the gate they report."""

    junit: Path | None = None
    summary: Path | None = None
    layout: Path | None = None
    fail_on: frozenset[str] = frozenset()


@dataclass(frozen=True, slots=True)
class _Outputs:
    """Where the audit command writes: each None when not asked for."""

    html: Path | None
    json: Path | None
    mcap: Path | None
    export: Path | None
    pdf: Path | None = None
    json_stdout: bool = False
    ci: _CiOutputs = _CiOutputs()

    def named(self) -> list[tuple[str, Path | None]]:
        """Each output file with its option, for `check_outputs` (the export's tables too)."""
        pairs: list[tuple[str, Path | None]] = [
            ("-o/--output", self.html),
            ("--pdf", self.pdf),
            ("--json", self.json),
            ("--mcap-out", self.mcap),
            ("--export", self.export),
            ("--junit", self.ci.junit),
            ("--summary-md", self.ci.summary),
            ("--foxglove-layout", self.ci.layout),
        ]
        if self.export is not None:
            pairs += [
                ("--export", self.export / f"{table}.{ext}")
                for table in _EXPORT_TABLES
                for ext in ("csv", "parquet")
            ]
        return pairs


def _run_at() -> RunTime:
    """When the audit runs: ``SOURCE_DATE_EPOCH`` if set, else the wall clock (ConfigError)."""
    from safety_audit.reports import run_time  # noqa: PLC0415

    return run_time()


def _write_outputs(
    result: AuditResult, outputs: _Outputs, run_at: RunTime, *, want_doc: bool = False
) -> tuple[bool, dict[str, object] | None]:
    """Write every output asked for.

    Each writer is imported only when its output is asked for (``--json`` alone loads neither
    the HTML nor the PDF renderer). The JSON document is built once, for every output that
    reads it (``--json -``, the CI files, ``--db`` when ``want_doc``).

    Returns:
        False when the export lacked Parquet; the JSON document, when one was built.
    """
    ci = outputs.ci
    reports = (outputs.json, outputs.html, outputs.pdf, ci.junit, ci.summary, ci.layout)
    doc: dict[str, object] | None = None
    if want_doc or outputs.json_stdout or any(o is not None for o in reports):
        from safety_audit.reports import build_report, report_to_dict  # noqa: PLC0415

        data = build_report(result)
        if want_doc or outputs.json_stdout or ci.junit is not None or ci.summary is not None:
            doc = report_to_dict(data, run_at=run_at)
        if outputs.json_stdout and doc is not None:
            from safety_audit.reports import dumps  # noqa: PLC0415

            click.echo(dumps(doc), nl=False)
        if outputs.json is not None:
            from safety_audit.reports import write_json  # noqa: PLC0415

            write_json(data, outputs.json, run_at=run_at)
        if outputs.html is not None:
            from safety_audit.reports import render_html  # noqa: PLC0415

            render_html(data, outputs.html, generated_at=run_at)
        if outputs.pdf is not None:
            from safety_audit.reports import render_pdf  # noqa: PLC0415

            render_pdf(data, outputs.pdf, generated_at=run_at)
        _write_ci(result, data, outputs, doc)
    if outputs.mcap is not None:
        from safety_audit.reports import write_overlay  # noqa: PLC0415

        write_overlay(result, outputs.mcap)
    if outputs.export is not None:
        from safety_audit.reports import export_tables  # noqa: PLC0415

        return export_tables(result, outputs.export).parquet, doc
    return True, doc


def _write_ci(
    result: AuditResult, data: ReportData, outputs: _Outputs, doc: dict[str, object] | None
) -> None:
    """The CI files asked for: JUnit XML, the Markdown summary, the Foxglove layout.

    ``doc`` is the JSON document, built when JUnit or the summary is asked for.
    """
    ci = outputs.ci
    if ci.layout is not None:
        from safety_audit.reports import write_foxglove_layout  # noqa: PLC0415

        write_foxglove_layout(result, ci.layout, data)
    if doc is None or (ci.junit is None and ci.summary is None):
        return
    from safety_audit.reports import ci_suite  # noqa: PLC0415

    html = None if outputs.html is None else str(outputs.html)
    suite = ci_suite(doc, name=_suite_name(result.recording.path), html=html)
    _write_suites([suite], ci)


def _suite_name(recording: Path) -> str:
    """The recording's test suite name: its file (or bag directory) name."""
    return Path(recording).name or str(recording)


def _write_suites(suites: list[CiSuite], ci: _CiOutputs) -> None:
    if ci.junit is not None:
        from safety_audit.reports import write_junit  # noqa: PLC0415

        write_junit(suites, ci.junit, ci.fail_on)
    if ci.summary is not None:
        from safety_audit.reports import write_summary_md  # noqa: PLC0415

        write_summary_md(suites, ci.summary, ci.fail_on)


def _unreadable_ci(ci: _CiOutputs, recording: Path, err: Exception) -> None:
    """A recording that could not be read is an error in the CI files, never a missing file.

    Only for an input's error: a profile or usage error (exit 2) or an output that cannot be
    written writes nothing. A CI file that cannot be written either is left to the one line.
    """
    from safety_audit.errors import ConfigError, OutputError  # noqa: PLC0415

    if isinstance(err, ConfigError | OutputError) or (ci.junit is None and ci.summary is None):
        return
    from safety_audit.reports import ci_error_suite, run_time  # noqa: PLC0415

    try:
        when = run_time().iso
    except ConfigError:
        when = ""
    message = one_line(str(err.strerror or err) if isinstance(err, OSError) else str(err))
    suite = ci_error_suite(_suite_name(recording), str(recording), message, run_at=when)
    with contextlib.suppress(SafetyAuditError):
        _write_suites([suite], ci)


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
        say(f"  not assessed: {one_line(reason)}", err=err)
    if len(v.not_assessed) > _REASONS_SHOWN:
        more = len(v.not_assessed) - _REASONS_SHOWN
        say(f"  not assessed: ... and {more} more (see the report)", err=err)
    labelled = (
        ("report", outputs.html),
        ("pdf", outputs.pdf),
        ("json", outputs.json),
        ("mcap", outputs.mcap),
        ("tables", outputs.export),
        ("junit", outputs.ci.junit),
        ("summary", outputs.ci.summary),
        ("layout", outputs.ci.layout),
    )
    for label, path in labelled:
        if path is not None:
            say(f"  {label}: {name(path)}", err=err)
    if outputs.json_stdout:
        say("  json: stdout", err=err)


_REASONS_SHOWN = 5
"""Not-assessed reasons the summary lists; the report and the JSON have them all."""
