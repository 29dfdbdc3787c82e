"""What a reader hands downstream: signal frames and the record of the data's integrity."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import NamedTuple

from safety_audit.tables import Table

__all__ = ["IntegrityIssue", "IntegrityKind", "RawMessage", "Signals"]


class IntegrityKind(Enum):
    """Kinds of data-integrity finding, in the order a report lists them."""

    UNREADABLE = "unreadable"
    """Part of the file could not be read at all."""
    TRUNCATED = "truncated"
    """The file ends early (a crash or a full disk); what came before is kept."""
    MISSING_TOPIC = "missing_topic"
    """A topic the profile needs is not in the recording."""
    DECODE_ERROR = "decode_error"
    """Messages that could not be deserialised, or lack a mapped field."""
    GAP = "gap"
    """A topic silent for longer than its expected period allows."""
    OUT_OF_ORDER = "out_of_order"
    """Stamps that go backwards: log times in file order, or header stamps in log-time order."""
    DUPLICATE = "duplicate"
    """Repeated stamps on one topic."""
    CLOCK_OFFSET = "clock_offset"
    """Header stamps that sit away from log time (a constant lag), or drift against it."""
    CLOCK_JUMP = "clock_jump"
    """A step in header stamp minus log time: one of the two clocks jumped."""
    ZERO_STAMP = "zero_stamp"
    """Header stamps of zero, or in 1970 while log time is not (an unset clock)."""
    TYPE_CONFLICT = "type_conflict"
    """A message definition given by the user differs from the one the recording carries
    (the recording's is used)."""


class RawMessage(NamedTuple):
    """One undecoded message, as a reader yields it.

    Attributes:
        topic: Topic name.
        msgtype: ROS 2 spelling of the message type.
        log_time_ns: Recording log time. [ns]
        data: Serialised payload.
    """

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass(frozen=True, slots=True)
class IntegrityIssue:
    """One integrity finding.

    Attributes:
        kind: What is wrong.
        topic: The topic concerned ('' for the whole file).
        start_ns: Start of the affected interval, recording log time. [ns]
        end_ns: End of the affected interval. [ns]
        detail: Human-readable detail (untrusted text from the file is kept verbatim; renderers
            escape it).
        size: How large the finding is, in ``unit`` (the clock findings give one: the offset,
            the drift, the jump, the largest step back, the count of zero stamps); None when
            the detail says it all.
        unit: The unit of ``size``: ``s``, ``s/h`` or ``messages`` ('' without a size).
    """

    kind: IntegrityKind
    topic: str
    start_ns: int
    end_ns: int
    detail: str
    size: float | None = None
    unit: str = ""


@dataclass(frozen=True, slots=True)
class Signals:
    """The profile's signals extracted from one recording.

    Attributes:
        path: The recording.
        format: ``mcap``, ``ros2`` or ``ros1``.
        start_ns: Log time of the recording's first message. [ns]
        end_ns: Log time of its last message. [ns]
        frames: Canonical signal name to a `Table` of its samples: ``t_ns`` int64 nanoseconds
            (sorted, log time unless the profile asks for header stamps) and one column per
            mapped field. Numeric fields are float64; text fields are object. A signal absent
            from the recording has no entry here and a MISSING_TOPIC issue instead.
        integrity: Findings, sorted by (start_ns, kind, topic).
        topics: Every topic in the recording with its message type and count.
    """

    path: Path
    format: str
    start_ns: int
    end_ns: int
    frames: Mapping[str, Table]
    integrity: tuple[IntegrityIssue, ...] = ()
    topics: Mapping[str, tuple[str, int]] = field(default_factory=dict)
