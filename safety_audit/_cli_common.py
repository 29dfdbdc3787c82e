"""What every ``safety-audit`` command shares: the exit codes and the one-line error."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import click

from safety_audit.errors import ConfigError, SafetyAuditError, one_line
from safety_audit.profile import shipped_profiles

_F = TypeVar("_F", bound=Callable[..., object])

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
    "profile_option",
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


def error_exit(err: SafetyAuditError) -> click.exceptions.Exit:
    """The one line and exit code of a library error: 2 for a profile or usage error, else 3."""
    code = EXIT_USAGE if isinstance(err, ConfigError) else EXIT_UNASSESSABLE
    return fail(f"{err} (see {DOCS}{err.slug})", code)


def profile_option(what: str) -> Callable[[_F], _F]:
    """The ``--profile`` option every command takes, into ``profile_path``: ``what`` it is for."""
    shipped = ", ".join(shipped_profiles())
    return click.option(
        "--profile",
        "profile_path",
        type=click.Path(path_type=Path),
        help=f"{what}: a YAML file, or a shipped profile's name ({shipped}); zarco by default.",
    )
