"""The open-recording interface every format reader implements, and its error helpers."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Literal, Self

from safety_audit.errors import LogReadError, SafetyAuditError, one_line
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, RawMessage

if TYPE_CHECKING:
    from rosbags.interfaces import Connection

    from safety_audit.readers._usertypes import UserTypes

__all__ = [
    "CAUSE_CHARS",
    "NO_MESSAGES_START",
    "LogSource",
    "MessageDecodeError",
    "MissingDefinitionError",
    "RowTally",
    "log_time",
    "read_error",
]

Format = Literal["mcap", "ros2", "ros1"]

CAUSE_CHARS = 300
"""The most characters of a library's error the readers quote in a message."""

NO_MESSAGES_START = 2**63 - 1
"""rosbags' start time of a bag without messages. [ns]"""


def log_time(item: tuple[Connection, int, bytes]) -> int:
    """Return the log time [ns] of a (connection, log time, payload) message."""
    return item[1]


class RowTally:
    """Messages skipped while reading a bag, by topic and cause, to become integrity records.

    rosbag2 writes an INTEGER log time and a BLOB payload in every row; a row holding anything
    else (text, a real number, NULL, an integer payload) is skipped, as is a negative log time
    and a compressed payload that cannot be decompressed within the bound.
    """

    def __init__(self) -> None:
        self.skipped: dict[tuple[str, str], int] = {}

    def add(self, topic: str, why: str) -> None:
        """Count one skipped message of ``topic``."""
        self.skipped[(topic, why)] = self.skipped.get((topic, why), 0) + 1

    def issues(self, start_ns: int, end_ns: int) -> list[IntegrityIssue]:
        """One record per topic and cause counted so far, dated by the bag's span."""
        return [
            IntegrityIssue(
                IntegrityKind.UNREADABLE,
                topic,
                start_ns,
                end_ns,
                f"{count} message{'s' if count != 1 else ''} skipped: {why}",
            )
            for (topic, why), count in sorted(self.skipped.items())
        ]


class MessageDecodeError(SafetyAuditError):
    """One message could not be deserialised (its recording stays readable)."""

    slug = "errors-reading"


class MissingDefinitionError(MessageDecodeError):
    """A message type whose definition neither the recording nor any store nor the user has."""


def read_error(path: Path, cause: object) -> LogReadError:
    """Build the one-line ``LogReadError`` that names the file and the cause."""
    return LogReadError(one_line(f"{path}: {one_line(cause, CAUSE_CHARS)}", 2 * CAUSE_CHARS))


class LogSource(ABC):
    """An open recording: its topics, time span, integrity findings and raw messages.

    Use it as a context manager (``with open_log(path) as src:``); ``close()`` releases the
    file. Reading never raises for damaged data: what cannot be read is recorded in
    ``integrity`` and iteration ends or skips it.

    Attributes:
        path: The recording (file, or directory for a ROS 2 bag).
        format: ``mcap``, ``ros2`` or ``ros1``.
    """

    def __init__(self, path: Path, fmt: Format, types: UserTypes | None = None) -> None:
        self._path = path
        self._user_types = types
        self._missing: dict[tuple[str, str], str] = {}
        self._format: Format = fmt
        self._topics: dict[str, tuple[str, int]] = {}
        self._start_ns = 0
        self._end_ns = 0
        self._issues: list[IntegrityIssue] = []
        self._closed = False
        self._decoders: dict[tuple[str, str], Callable[[bytes], object]] = {}

    @property
    def path(self) -> Path:
        """The recording."""
        return self._path

    @property
    def format(self) -> Format:
        """``mcap``, ``ros2`` or ``ros1``."""
        return self._format

    @property
    def topics(self) -> Mapping[str, tuple[str, int]]:
        """Topic name to (message type in ROS 2 spelling, message count)."""
        return self._topics

    @property
    def user_types(self) -> UserTypes | None:
        """The user's message definitions this recording is decoded with (None: none given)."""
        return self._user_types

    @property
    def start_ns(self) -> int:
        """Log time of the first message in ns (0 for a recording without messages)."""
        return self._start_ns

    @property
    def end_ns(self) -> int:
        """Log time of the last message in ns (0 for a recording without messages)."""
        return self._end_ns

    @property
    def integrity(self) -> tuple[IntegrityIssue, ...]:
        """Issues found so far while opening and reading (reading may add more)."""
        return tuple(self._issues)

    def iter_messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[RawMessage]:
        """Yield undecoded messages in log-time order.

        Args:
            topics: Only these topics; None for all.
            start_ns: Only messages logged at or after this time. [ns]
            stop_ns: Only messages logged before this time. [ns]

        Raises:
            LogReadError: The source is closed.
        """
        if self._closed:
            raise read_error(self._path, "the recording is closed")
        wanted = None if topics is None else frozenset(topics)
        return self._iter(wanted, start_ns, stop_ns)

    @abstractmethod
    def _iter(
        self, topics: frozenset[str] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        """Format-specific iteration behind ``iter_messages``."""

    def deserialize(self, raw: RawMessage) -> object:
        """Decode one message of this recording, with one decoder per (topic, type).

        Raises:
            MessageDecodeError: The payload or its type definition cannot be decoded.
        """
        key = (raw.topic, raw.msgtype)
        decoder = self._decoders.get(key)
        if decoder is None:
            decoder = self._make_decoder(key)
            self._decoders[key] = decoder
        try:
            return decoder(raw.data)
        except MessageDecodeError:
            raise
        except Exception as err:  # deserialisers raise anything on corrupt payloads
            raise MessageDecodeError(one_line(err, CAUSE_CHARS)) from None

    def missing_definition(self, topic: str, msgtype: str) -> str | None:
        """Why messages of ``msgtype`` on ``topic`` cannot be decoded for want of a definition.

        Builds the (topic, type) decoder if it is not built yet, which also records a
        TYPE_CONFLICT finding where the user's definitions differ from the recording's.

        Returns:
            One line naming the type (None: a definition was found, or the type fails for
            another reason, which reading reports).
        """
        key = (topic, msgtype)
        if key not in self._decoders:
            self._decoders[key] = self._make_decoder(key)
        return self._missing.get(key)

    def _definition_failed(self, key: tuple[str, str], err: MessageDecodeError) -> None:
        """Remember a (topic, type) whose definition is missing (for `missing_definition`)."""
        if isinstance(err, MissingDefinitionError):
            self._missing[key] = str(err)

    def _note_conflicts(self, topic: str, conflicts: Iterable[str]) -> None:
        """Record each user definition that differs from the recording's (TYPE_CONFLICT)."""
        for line in conflicts:
            issue = IntegrityIssue(
                IntegrityKind.TYPE_CONFLICT, topic, self._start_ns, self._end_ns, line
            )
            self._note(issue)

    @abstractmethod
    def _make_decoder(self, key: tuple[str, str]) -> Callable[[bytes], object]:
        """Build the decoder of one (topic, type); a failing one when it cannot be decoded."""

    @abstractmethod
    def _release(self) -> None:
        """Close the underlying files."""

    def close(self) -> None:
        """Release the recording; closing twice is harmless."""
        if not self._closed:
            self._closed = True
            self._release()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> None:
        self.close()

    def _note(self, issue: IntegrityIssue) -> None:
        """Record an integrity finding once."""
        if issue not in self._issues:
            self._issues.append(issue)

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self._format} {str(self._path)!r}>"
