"""What every ``safety-audit`` command shares: the exit codes and the one-line error."""

from __future__ import annotations

import click

from safety_audit.errors import ConfigError, SafetyAuditError

__all__ = [
    "DOCS",
    "EXIT_FINDING",
    "EXIT_OK",
    "EXIT_UNASSESSABLE",
    "EXIT_USAGE",
    "LEVELS",
    "error_exit",
    "fail",
    "one_line",
]

EXIT_OK = 0
"""The audit ran and nothing reached ``--fail-on``."""
EXIT_FINDING = 1
"""A finding reached ``--fail-on`` (for example: the supervisor would have aborted)."""
EXIT_USAGE = 2
"""Usage or profile error (click's own convention)."""
EXIT_UNASSESSABLE = 3
"""The recording could not be assessed: unreadable, or nothing in it could be scored."""

LEVELS = ("HIGH", "MEDIUM", "WEAK", "SERIOUS", "FATAL")
DOCS = "docs/errors.md#"


def fail(message: str, code: int) -> click.exceptions.Exit:
    """Print one line to stderr and return the exit to raise."""
    click.echo(f"safety-audit: {one_line(message)}", err=True)
    return click.exceptions.Exit(code)


def one_line(text: str) -> str:
    """Collapse every run of whitespace (newlines too) to one space."""
    return " ".join(text.split())


def error_exit(err: SafetyAuditError) -> click.exceptions.Exit:
    """The one line and exit code of a library error: 2 for a profile or usage error, else 3."""
    code = EXIT_USAGE if isinstance(err, ConfigError) else EXIT_UNASSESSABLE
    return fail(f"{err} (see {DOCS}{err.slug})", code)
