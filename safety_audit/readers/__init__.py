"""Readers: open MCAP files and ROS 1/ROS 2 bags, and extract a profile's signals.

``open_log`` detects the format from the content and returns a ``LogSource``;
``extract_signals`` turns a recording and a profile into ``Signals`` (frames plus integrity
findings); ``is_recording`` says what a recording is (for the folder searches of ``batch`` and
``tune``); ``load_types`` reads the message definitions a user gives (``--types``, a profile's
``types:``) for the types a recording carries none of. Every decompression is bounded by a
memory budget (``memory_budget``, ``--max-memory``; 1 GiB by default): one chunk or message
may take an eighth of it.
"""

from safety_audit.readers._decode import (
    DEFAULT_MAX_MEMORY_BYTES,
    check_budget,
    max_memory,
    memory_budget,
    parse_size,
)
from safety_audit.readers._extract import extract_signals
from safety_audit.readers._info import RecordingInfo, TopicInfo, describe
from safety_audit.readers._open import open_log
from safety_audit.readers._recording import RECORDING_SUFFIXES, is_recording
from safety_audit.readers._source import LogSource, MessageDecodeError
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, RawMessage, Signals
from safety_audit.readers._usertypes import (
    MAX_DEPTH,
    MAX_ENTRIES,
    MAX_FIELDS,
    MAX_FILE_BYTES,
    MAX_FILES,
    MAX_TOTAL_BYTES,
    TypesArg,
    UserTypes,
    load_types,
    resolve_types,
)

__all__ = [
    "DEFAULT_MAX_MEMORY_BYTES",
    "MAX_DEPTH",
    "MAX_ENTRIES",
    "MAX_FIELDS",
    "MAX_FILES",
    "MAX_FILE_BYTES",
    "MAX_TOTAL_BYTES",
    "RECORDING_SUFFIXES",
    "IntegrityIssue",
    "IntegrityKind",
    "LogSource",
    "MessageDecodeError",
    "RawMessage",
    "RecordingInfo",
    "Signals",
    "TopicInfo",
    "TypesArg",
    "UserTypes",
    "check_budget",
    "describe",
    "extract_signals",
    "is_recording",
    "load_types",
    "max_memory",
    "memory_budget",
    "open_log",
    "parse_size",
    "resolve_types",
]
