"""One root exception and one subclass per pipeline stage.

Every message says what went wrong and, where it can, what to do. Each class carries a
documentation ``slug`` so the CLI can point at the matching section of the user guide.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "LogReadError",
    "OutputError",
    "ReplayError",
    "ReportError",
    "SafetyAuditError",
    "SafetyAuditWarning",
    "ScoringError",
    "TimelineError",
    "one_line",
]


def one_line(text: object, limit: int | None = None) -> str:
    """Collapse every run of whitespace (newlines too) to one space: an error as one line.

    Library messages can hold whole message definitions with newlines; a report line must not.

    Args:
        text: The text, or an exception (shown as ``TypeName: message``).
        limit: The most characters kept (a longer line ends in ``...``); None keeps all.
    """
    if isinstance(text, BaseException):
        body = str(text).strip()
        text = f"{type(text).__name__}: {body}" if body else type(text).__name__
    flat = " ".join(str(text).split())
    return flat if limit is None or len(flat) <= limit else flat[: limit - 3] + "..."


class SafetyAuditError(Exception):
    """Root of every error that safety-audit raises on purpose."""

    slug = "errors"


class LogReadError(SafetyAuditError):
    """A recording could not be opened or read at all."""

    slug = "errors-reading"


class ConfigError(SafetyAuditError):
    """A profile or option is invalid; the message names the key path."""

    slug = "errors-profile"


class TimelineError(SafetyAuditError):
    """The extracted signals cannot be put on one time axis."""

    slug = "errors-timeline"


class ScoringError(SafetyAuditError):
    """A model input lies outside the paper's domains."""

    slug = "errors-scoring"


class ReplayError(SafetyAuditError):
    """The supervisor replay was given events it cannot process."""

    slug = "errors-replay"


class ReportError(SafetyAuditError):
    """A report could not be built or written."""

    slug = "errors-report"


class OutputError(SafetyAuditError):
    """An output could not be written (or would overwrite an input); the message names it.

    The CLI exits 4 for a write failure and 2 when ``usage`` is set (an output that names an
    input is a usage error): neither is "the recording could not be assessed".
    """

    slug = "errors-output"

    def __init__(self, message: str, *, usage: bool = False) -> None:
        super().__init__(message)
        self.usage = usage


class SafetyAuditWarning(UserWarning):
    """A recoverable oddity worth telling the user about."""
