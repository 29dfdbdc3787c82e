"""``safety-audit profile``: check a profile, explain its numbers, and what it catches (check)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import click

from safety_audit.cli._common import (
    EXIT_OK,
    EXIT_USAGE,
    EXIT_WRITE,
    error_exit,
    fail,
    name,
    profile_option,
    say,
    shipped_profile_names,
    types_option,
)
from safety_audit.errors import SafetyAuditError

__all__ = ["profile"]

_PATH_HELP = "a YAML file, or a shipped profile's name (" + ", ".join(shipped_profile_names()) + ")"


def _read(path: str) -> tuple[str, str]:
    """The profile's text and source; an unreadable file is one line and exit 2, as in audit."""
    from safety_audit.profile import read_profile_text  # noqa: PLC0415

    try:
        return read_profile_text(path)
    except SafetyAuditError as err:
        raise error_exit(err) from None


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
def profile() -> None:
    """Check a robot profile, explain what its thresholds can do, and what it catches."""


_VALIDATE_HELP = f"""Check the profile PATH and report every problem at once.

PATH is {_PATH_HELP}. Each problem names its key path and what was expected. Exit 0 when the
profile is valid (warnings are printed, but pass), 2 when it has errors or cannot be read (as
every command that reads a profile does).
"""

_EXPLAIN_HELP = f"""Explain the profile PATH: its Table 3 (the paper's), and what its thresholds do.

PATH is {_PATH_HELP}. For every skill and primitive: the factors, the formula filled in, the
scores it can reach per fault source and their levels; for every task, the sums S it can reach
and each supervisor threshold against them; then the findings (a threshold in a gap of
reachable values or that can never fire, a primitive that can never reach Fatal, one fault
counted in several skills...). Exit 2 when the profile is invalid or cannot be read.
"""


@profile.command(
    help=_VALIDATE_HELP, short_help="Check a profile and report every problem at once."
)
@click.argument("path", metavar="PATH")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["text", "json"]),
    default="text",
    show_default=True,
    help="text: one line per problem; json: the problems as a JSON object.",
)
def validate(path: str, fmt: str) -> None:
    """Check a profile and report every problem at once."""
    from safety_audit.profile import validate_profile_text  # noqa: PLC0415

    text, source = _read(path)
    try:
        issues = validate_profile_text(text, source=source)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    errors = sum(1 for i in issues if i.severity == "error")
    warned = len(issues) - errors
    if fmt == "json":
        doc = {
            "source": source,
            "valid": errors == 0,
            "errors": errors,
            "warnings": warned,
            "issues": [
                {"severity": i.severity, "path": i.path, "message": i.message} for i in issues
            ],
        }
        click.echo(json.dumps(doc, indent=2, ensure_ascii=False))
    else:
        for issue in issues:
            say(f"{source}: {issue.severity}: {' '.join(issue.message.split())}")
        if errors:
            summary = f"{errors} error(s)" + (f", {warned} warning(s)" if warned else "")
        else:
            summary = "valid" + (f", {warned} warning(s)" if warned else "")
        say(f"{source}: {summary}")
    raise click.exceptions.Exit(EXIT_USAGE if errors else EXIT_OK)


@profile.command(
    help=_EXPLAIN_HELP, short_help="Explain what a profile's scores and thresholds can do."
)
@click.argument("path", metavar="PATH")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["text", "json"]),
    default="text",
    show_default=True,
    help="text: tables for a terminal; json: the same as a JSON object.",
)
def explain(path: str, fmt: str) -> None:
    """Explain what a profile's scores and thresholds can do."""
    from safety_audit.profile import parse_profile  # noqa: PLC0415
    from safety_audit.reports import explanation_to_dict, format_explanation  # noqa: PLC0415
    from safety_audit.supervisor.explain import explain_profile  # noqa: PLC0415 - keeps --help light

    text, source = _read(path)
    try:
        # The profile's own threshold warnings are among the findings, with percent-mode
        # thresholds resolved, so they are not printed twice.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            parsed = parse_profile(text, source=source)
        explanation = explain_profile(parsed)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    if fmt == "json":
        click.echo(json.dumps(explanation_to_dict(explanation), indent=2, ensure_ascii=False))
    else:
        click.echo(format_explanation(explanation), nl=False)


_CHECK_HELP = """Check what a profile catches on your own nominal RECORDINGs: an injection campaign.

For every primitive and monitor of the profile, the fault kinds that should raise it are
injected into copies of each RECORDING at --times start times (and, per signal, a kind no
monitor expects, as a control); every copy is audited on the batch's pool (or a Dask cluster
with --scheduler) and judged against its truth. Writes into DIR: coverage.html and
coverage.json (per primitive and fault kind: detected or missed and why, the delay against the
rule's window, the source and persistence given; false alarms on the untouched recordings; what
the profile cannot see), recordings/ (the copies and their truth CSVs: a corpus tune reads) and
audits/ (each copy's result). Exit 0 when the report is written (1 with --strict when a
primitive has no fault kind detected), 2 for a bad profile or option, 3 when a recording
cannot be read, 4 when an output cannot be written. See docs/coverage.md.
"""


@profile.command(
    help=_CHECK_HELP, short_help="Inject faults into recordings: what a profile catches."
)
@click.argument("recordings", nargs=-1, required=True, type=click.Path(path_type=Path))
@profile_option("The profile to check")
@click.option(
    "-o",
    "--output",
    "out_dir",
    required=True,
    type=click.Path(path_type=Path, file_okay=False),
    help="The campaign's folder: coverage.html, coverage.json, recordings/, audits/.",
)
@click.option(
    "--times",
    type=click.IntRange(1, 10),
    default=2,
    show_default=True,
    help="Start times per fault kind and monitor, spread over the recording (or the skill's run).",
)
@click.option(
    "--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Injection seed."
)
@click.option("--jobs", "-j", type=click.IntRange(min=1), help="Local worker processes.")
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    help="Audit the copies on a Dask distributed cluster (tcp://host:8786) instead.",
)
@click.option("--strict", is_flag=True, help="Exit 1 when a primitive has no fault kind detected.")
@types_option()
@click.option("-q", "--quiet", is_flag=True, help="No progress lines on stderr.")
def check(
    recordings: tuple[Path, ...],
    profile_path: Path | None,
    out_dir: Path,
    times: int,
    seed: int,
    jobs: int | None,
    scheduler: str | None,
    strict: bool,
    types_paths: tuple[Path, ...],
    quiet: bool,
) -> None:
    """Inject faults into RECORDINGs and report what the profile catches."""
    from safety_audit.campaign import run_campaign  # noqa: PLC0415 - keeps --help light
    from safety_audit.cli._common import check_outputs, load_types_option  # noqa: PLC0415
    from safety_audit.profile import load_profile  # noqa: PLC0415
    from safety_audit.reports import write_coverage_outputs  # noqa: PLC0415

    if scheduler is not None and jobs is not None:
        raise fail("--jobs sets local processes; with --scheduler the cluster decides", EXIT_USAGE)

    def progress(line: str) -> None:
        if not quiet:
            say(f"safety-audit: {line}", err=True)

    try:
        profile_file = profile_path if profile_path is not None and profile_path.is_file() else None
        check_outputs(
            [("-o/--output", out_dir)]
            + [("-o/--output", out_dir / f) for f in ("coverage.html", "coverage.json")],
            [*recordings, profile_file],
        )
        for path in recordings:
            if not path.exists():
                raise fail(f"{path}: no such file or directory", EXIT_USAGE)
        profile_obj = load_profile(profile_path)
        user_types = load_types_option(types_paths, profile_obj)
        coverage = run_campaign(
            list(recordings),
            profile_obj,
            out_dir,
            times=times,
            seed=seed,
            jobs=jobs,
            scheduler=scheduler,
            progress=progress,
            types=user_types,
        )
        paths = write_coverage_outputs(coverage, out_dir)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        where = err.filename or out_dir
        raise fail(f"{where}: could not write: {err.strerror or err}", EXIT_WRITE) from None
    cells = coverage.cells
    detected = sum(1 for c in cells if c.detected)
    say(
        f"checked {coverage.profile} on {len(coverage.backgrounds)} recording(s): "
        f"{len(coverage.results)} probe(s), {detected} of {len(cells)} primitive x kind "
        f"detected, {sum(len(b.false_alarms) for b in coverage.backgrounds)} false alarm(s) "
        f"untouched, {coverage.seconds:.0f} s"
    )
    for cell in cells:
        if cell.status != "detected":
            why = "; ".join(cell.reasons)[:200]
            say(f"  {cell.status}: {cell.target} {cell.kind}: {why}")
    if coverage.blind:
        say(f"  no fault kind detected on: {', '.join(coverage.blind)}")
    say(f"  report: {name(paths['report'])}")
    say(f"  json: {name(paths['json'])}")
    say(f"  corpus: {name(out_dir / 'recordings')} (tune it with --truth on the same folder)")
    if strict and coverage.blind:
        raise click.exceptions.Exit(1)
