"""Field paths (``pose.pose.position.x``, ``data[0]``) compiled once into getters.

This module is the one boundary where decoded messages are touched. Their classes are
generated at run time by rosbags (or are JSON adapters), so nothing about them is known
statically: getters take ``object`` and return ``object``, and :func:`leaf` turns what they
return into the only two value kinds a frame holds, ``float`` and ``str``.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["FieldError", "Getter", "compile_path", "describe_failure", "header_stamp_ns", "leaf"]

Getter = Callable[[object], object]

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_INDEX = r"\[-?[0-9]+\]"
_PATH = re.compile(rf"{_NAME}(?:{_INDEX})*(?:\.{_NAME}(?:{_INDEX})*)*")
_STEP = re.compile(rf"({_NAME})|\[(-?[0-9]+)\]")
_NS_PER_S = 1_000_000_000


class FieldError(Exception):
    """A mapped field is missing from a message or holds no number or text."""


def compile_path(path: str) -> Getter:
    """Compile an attribute path with optional ``[i]`` indexing into a getter.

    Consecutive attribute names become one ``operator.attrgetter`` (a C-level chain), each
    index one ``operator.itemgetter``.

    Raises:
        ValueError: The path is not ``name(.name)*`` with optional ``[int]`` suffixes.
    """
    if not _PATH.fullmatch(path):
        msg = f"invalid field path {path!r}: expected names joined by '.', with optional [index]"
        raise ValueError(msg)
    parts: list[Callable[[Any], Any]] = []
    names: list[str] = []
    for name, index in _STEP.findall(path):
        if name:
            names.append(name)
            continue
        if names:
            parts.append(operator.attrgetter(".".join(names)))
            names = []
        parts.append(operator.itemgetter(int(index)))
    if names:
        parts.append(operator.attrgetter(".".join(names)))
    if len(parts) == 1:
        return parts[0]
    chain = tuple(parts)

    def get(message: object) -> object:
        value: object = message
        for part in chain:
            value = part(value)
        return value

    return get


def describe_failure(path: str, err: Exception) -> str:
    """Say in one line why ``path`` could not be read from a message."""
    if isinstance(err, AttributeError):
        return f"message has no field {path!r} ({err})"
    if isinstance(err, IndexError):
        return f"field {path!r}: index out of range"
    if isinstance(err, TypeError | KeyError):
        return f"field {path!r}: cannot index into a non-array value"
    return f"field {path!r}: {type(err).__name__}: {err}"


def leaf(value: object) -> float | str:
    """Return a field value as ``float`` (numbers, booleans, null as NaN) or ``str``.

    Raises:
        FieldError: The value is a nested message or an array.
    """
    if type(value) is float or type(value) is str:
        return value
    if isinstance(value, int | float | np.integer | np.floating | np.bool_):
        return float(value)
    if isinstance(value, str):
        return str(value)
    if value is None:
        return math.nan
    raise FieldError(f"holds a {type(value).__name__}, not a number or text")


_header = operator.attrgetter("header.stamp")
_stamp = operator.attrgetter("stamp")


def header_stamp_ns(message: object) -> int:
    """Return ``header.stamp`` (or ``stamp`` for a bare Header) in nanoseconds.

    Raises:
        FieldError: The message has no such stamp.
    """
    try:
        stamp = _header(message)
    except AttributeError:
        try:
            stamp = _stamp(message)
        except AttributeError:
            raise FieldError("message has no header.stamp for a header-stamped signal") from None
    try:
        sec = int(stamp.sec)
        nanosec = stamp.nanosec if hasattr(stamp, "nanosec") else stamp.nsec
        return sec * _NS_PER_S + int(nanosec)
    except (AttributeError, TypeError, ValueError) as err:
        raise FieldError(f"header stamp is not sec/nanosec: {err}") from None
