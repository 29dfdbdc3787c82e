"""Readers: open MCAP files and ROS 1/ROS 2 bags, and extract a profile's signals.

``open_log`` detects the format from the content and returns a ``LogSource``;
``extract_signals`` turns a recording and a profile into ``Signals`` (frames plus integrity
findings); ``is_recording`` says what a recording is (for the folder searches of ``batch`` and
``tune``); ``check_clocks`` reconciles each topic's header stamps with its log times (for
``info``); ``load_types`` reads the message definitions a user gives (``--types``, a profile's
``types:``) for the types a recording carries none of. Every decompression is bounded by a
memory budget (``memory_budget``, ``--max-memory``; 1 GiB by default): one chunk or message may
take an eighth of it.

Each name is imported on first use (PEP 562): ``safety-audit info`` reads a summary without
loading pandas or the decoders of the extraction.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # what mypy sees; at run time __getattr__ imports each on first use
    from safety_audit.readers._clock import check_clocks as check_clocks
    from safety_audit.readers._decode import DEFAULT_MAX_MEMORY_BYTES as DEFAULT_MAX_MEMORY_BYTES
    from safety_audit.readers._decode import MAX_DEFINITION_CHARS as MAX_DEFINITION_CHARS
    from safety_audit.readers._decode import MAX_DEFINITION_FIELDS as MAX_DEFINITION_FIELDS
    from safety_audit.readers._decode import check_budget as check_budget
    from safety_audit.readers._decode import definition_problem as definition_problem
    from safety_audit.readers._decode import max_memory as max_memory
    from safety_audit.readers._decode import memory_budget as memory_budget
    from safety_audit.readers._decode import parse_size as parse_size
    from safety_audit.readers._extract import extract_signals as extract_signals
    from safety_audit.readers._info import RecordingInfo as RecordingInfo
    from safety_audit.readers._info import TopicInfo as TopicInfo
    from safety_audit.readers._info import describe as describe
    from safety_audit.readers._open import open_log as open_log
    from safety_audit.readers._progress import Progress as Progress
    from safety_audit.readers._recording import RECORDING_SUFFIXES as RECORDING_SUFFIXES
    from safety_audit.readers._recording import is_recording as is_recording
    from safety_audit.readers._source import LogSource as LogSource
    from safety_audit.readers._source import MessageDecodeError as MessageDecodeError
    from safety_audit.readers._types import IntegrityIssue as IntegrityIssue
    from safety_audit.readers._types import IntegrityKind as IntegrityKind
    from safety_audit.readers._types import RawMessage as RawMessage
    from safety_audit.readers._types import Signals as Signals
    from safety_audit.readers._usertypes import MAX_DEPTH as MAX_DEPTH
    from safety_audit.readers._usertypes import MAX_ENTRIES as MAX_ENTRIES
    from safety_audit.readers._usertypes import MAX_FIELDS as MAX_FIELDS
    from safety_audit.readers._usertypes import MAX_FILE_BYTES as MAX_FILE_BYTES
    from safety_audit.readers._usertypes import MAX_FILES as MAX_FILES
    from safety_audit.readers._usertypes import MAX_TOTAL_BYTES as MAX_TOTAL_BYTES
    from safety_audit.readers._usertypes import TypesArg as TypesArg
    from safety_audit.readers._usertypes import UserTypes as UserTypes
    from safety_audit.readers._usertypes import load_types as load_types
    from safety_audit.readers._usertypes import resolve_types as resolve_types

__all__ = [
    "DEFAULT_MAX_MEMORY_BYTES",
    "MAX_DEFINITION_CHARS",
    "MAX_DEFINITION_FIELDS",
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
    "Progress",
    "RawMessage",
    "RecordingInfo",
    "Signals",
    "TopicInfo",
    "TypesArg",
    "UserTypes",
    "check_budget",
    "check_clocks",
    "definition_problem",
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

_LAZY = {
    "MAX_DEPTH": "safety_audit.readers._usertypes",
    "MAX_ENTRIES": "safety_audit.readers._usertypes",
    "MAX_FIELDS": "safety_audit.readers._usertypes",
    "MAX_FILE_BYTES": "safety_audit.readers._usertypes",
    "MAX_FILES": "safety_audit.readers._usertypes",
    "MAX_TOTAL_BYTES": "safety_audit.readers._usertypes",
    "TypesArg": "safety_audit.readers._usertypes",
    "UserTypes": "safety_audit.readers._usertypes",
    "load_types": "safety_audit.readers._usertypes",
    "resolve_types": "safety_audit.readers._usertypes",
    "check_clocks": "safety_audit.readers._clock",
    "DEFAULT_MAX_MEMORY_BYTES": "safety_audit.readers._decode",
    "IntegrityIssue": "safety_audit.readers._types",
    "IntegrityKind": "safety_audit.readers._types",
    "LogSource": "safety_audit.readers._source",
    "MessageDecodeError": "safety_audit.readers._source",
    "Progress": "safety_audit.readers._progress",
    "RECORDING_SUFFIXES": "safety_audit.readers._recording",
    "RawMessage": "safety_audit.readers._types",
    "RecordingInfo": "safety_audit.readers._info",
    "Signals": "safety_audit.readers._types",
    "TopicInfo": "safety_audit.readers._info",
    "MAX_DEFINITION_CHARS": "safety_audit.readers._decode",
    "MAX_DEFINITION_FIELDS": "safety_audit.readers._decode",
    "check_budget": "safety_audit.readers._decode",
    "definition_problem": "safety_audit.readers._decode",
    "describe": "safety_audit.readers._info",
    "extract_signals": "safety_audit.readers._extract",
    "is_recording": "safety_audit.readers._recording",
    "max_memory": "safety_audit.readers._decode",
    "memory_budget": "safety_audit.readers._decode",
    "open_log": "safety_audit.readers._open",
    "parse_size": "safety_audit.readers._decode",
}
"""Each public name, and the module it is imported from on first use."""


if not TYPE_CHECKING:  # hidden from mypy, which would otherwise accept any name of the package

    def __getattr__(name: str) -> object:
        """Import a public name on first use (PEP 562), and keep it for the next."""
        module = _LAZY.get(name)
        if module is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
