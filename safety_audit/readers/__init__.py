"""Readers: open MCAP files and ROS 1/ROS 2 bags, and extract a profile's signals.

``open_log`` detects the format from the content and returns a ``LogSource``;
``extract_signals`` turns a recording and a profile into ``Signals`` (frames plus integrity
findings).
"""

from safety_audit.readers._extract import extract_signals
from safety_audit.readers._info import RecordingInfo, TopicInfo, describe
from safety_audit.readers._open import open_log
from safety_audit.readers._source import LogSource, MessageDecodeError
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, RawMessage, Signals

__all__ = [
    "IntegrityIssue",
    "IntegrityKind",
    "LogSource",
    "MessageDecodeError",
    "RawMessage",
    "RecordingInfo",
    "Signals",
    "TopicInfo",
    "describe",
    "extract_signals",
    "open_log",
]
