"""``safety-audit profile``: check a robot profile, and explain what its numbers can do."""

from __future__ import annotations

import json
import warnings

import click

from safety_audit.cli._common import EXIT_OK, EXIT_USAGE, error_exit, say, shipped_profile_names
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
    """Check a robot profile, and explain what its scores and thresholds can do."""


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
