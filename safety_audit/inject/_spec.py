"""Fault specs: the ``SIGNAL[.FIELD]:KIND@START+DURATION[:PARAM...]`` grammar and plan files.

A spec is parsed on its own (`parse_fault`), then checked against a profile and a recording
(`check_fault`): the signal must be one the profile maps, the field one of its mapped fields,
the window inside the recording. Every refusal is a `ConfigError` whose one line names the spec.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from safety_audit.errors import ConfigError, one_line
from safety_audit.profile import Profile
from safety_audit.profile.yamlio import load_yaml, read_integer, read_text

__all__ = [
    "FIELD_KINDS",
    "HEADER_KINDS",
    "KINDS",
    "FaultSpec",
    "Plan",
    "check_fault",
    "parse_fault",
    "read_plan",
]

KINDS: Mapping[str, str] = {
    "dropout": "no messages of the signal's topic in the window",
    "stale": "the last message before START repeated (its payload, or FIELD's value)",
    "stuck": "FIELD held at PARAM (default: its value at START)",
    "bias": "PARAM added to FIELD; bias:B:ramp rises linearly from 0 to B over the window",
    "scale": "FIELD multiplied by PARAM (thruster feedback at 45 %: scale:0.45)",
    "noise": "gaussian noise of sigma PARAM added to FIELD (drawn with --seed)",
    "jump": "FIELD stepped by PARAM for the duration",
    "invalid": "FIELD set to PARAM, default NaN (an integer field, NavSatFix status: -1)",
    "delay": "header stamps lag log time by PARAM seconds",
    "clock_jump": "header stamps stepped by PARAM seconds",
    "reorder": "log times shuffled within bins of PARAM seconds (drawn with --seed)",
}
"""Every fault kind and what it does in its window [START, START+DURATION)."""

FIELD_KINDS = frozenset({"stuck", "bias", "scale", "noise", "jump", "invalid"})
"""Kinds that change field values (on FIELD, or every mapped field when none is given)."""

HEADER_KINDS = frozenset({"delay", "clock_jump"})
"""Kinds that change the header stamp (the signal's message must have a header)."""

_PARAMS: Mapping[str, tuple[int, int]] = {
    "dropout": (0, 0),
    "stale": (0, 0),
    "stuck": (0, 1),
    "bias": (1, 2),
    "scale": (1, 1),
    "noise": (1, 1),
    "jump": (1, 1),
    "invalid": (0, 1),
    "delay": (1, 1),
    "clock_jump": (1, 1),
    "reorder": (1, 1),
}
"""Per kind: the fewest and most PARAMs."""

_POSITIVE = frozenset({"noise", "delay", "reorder"})
"""Kinds whose PARAM must be > 0."""

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_SPEC = re.compile(
    rf"(?P<signal>{_NAME})(?:\.(?P<field>{_NAME}))?:(?P<kind>{_NAME})"
    rf"@(?P<start>{_NUMBER})\+(?P<duration>{_NUMBER})(?P<params>(?::[^:]*)*)",
    flags=re.ASCII,
)
MAX_SPEC_CHARS = 200
"""The longest spec read."""
MAX_FAULTS = 1000
"""The most faults one injection takes."""

GRAMMAR = "SIGNAL[.FIELD]:KIND@START+DURATION[:PARAM...]"


@dataclass(frozen=True, slots=True)
class FaultSpec:
    """One fault to inject.

    Attributes:
        text: The spec as written (``gps1:dropout@30+20``), for messages and the truth file.
        signal: A signal name of the profile.
        field: One of its mapped fields; None for the whole signal.
        kind: One of `KINDS`.
        start_s: Window start, from the recording's first message. [s]
        duration_s: Window length. [s]
        params: The numeric PARAMs.
        ramp: ``bias:B:ramp``: the bias rises linearly over the window.
    """

    text: str
    signal: str
    field: str | None
    kind: str
    start_s: float
    duration_s: float
    params: tuple[float, ...] = ()
    ramp: bool = False

    @property
    def end_s(self) -> float:
        """Window end in seconds from the recording's first message."""
        return self.start_s + self.duration_s

    def error(self, problem: str) -> ConfigError:
        """A one-line error naming this spec."""
        return ConfigError(one_line(f"fault {self.text!r}: {problem}", 400))


@dataclass(frozen=True, slots=True)
class Plan:
    """Faults and a seed read from a plan file.

    Attributes:
        faults: The faults, in file order.
        seed: The plan's seed (None: not given).
    """

    faults: tuple[FaultSpec, ...]
    seed: int | None = None


def _bad(text: str, problem: str) -> ConfigError:
    return ConfigError(one_line(f"fault {text[:MAX_SPEC_CHARS]!r}: {problem}", 400))


def _number(text: str, spec: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise _bad(spec, f"{what} must be a number, got {text[:40]!r}") from None
    if not math.isfinite(value):
        raise _bad(spec, f"{what} must be a finite number, got {text[:40]!r}")
    return value


def parse_fault(text: str) -> FaultSpec:
    """Parse one spec, ``SIGNAL[.FIELD]:KIND@START+DURATION[:PARAM...]``.

    Raises:
        ConfigError: The spec is malformed, its kind unknown, a number or PARAM bad; the
            message names the spec.
    """
    if not isinstance(text, str):
        raise _bad(repr(text), f"a fault is a string {GRAMMAR}")
    spec = text.strip()
    if len(spec) > MAX_SPEC_CHARS:
        raise _bad(spec, f"longer than {MAX_SPEC_CHARS} characters")
    match = _SPEC.fullmatch(spec)
    if match is None:
        raise _bad(spec, f"not {GRAMMAR} (e.g. gps1:dropout@30+20)")
    kind = match["kind"]
    if kind not in KINDS:
        raise _bad(spec, f"unknown kind {kind!r} (kinds: {', '.join(KINDS)})")
    start = _number(match["start"], spec, "START")
    duration = _number(match["duration"], spec, "DURATION")
    if start < 0:
        raise _bad(spec, f"START must be >= 0 s, got {start:g}")
    if not duration > 0:
        raise _bad(spec, f"DURATION must be > 0 s, got {duration:g}")
    words = match["params"].split(":")[1:] if match["params"] else []
    ramp = False
    if kind == "bias" and len(words) == 2 and words[1] in ("ramp", "step"):
        ramp = words.pop() == "ramp"
    fewest, most = _PARAMS[kind]
    if not fewest <= len(words) <= most:
        want = str(fewest) if fewest == most else f"{fewest} to {most}"
        raise _bad(spec, f"{kind} takes {want} PARAM(s), got {len(words)}")
    params = tuple(_number(w, spec, "PARAM") for w in words)
    if kind in _POSITIVE and not params[0] > 0:
        raise _bad(spec, f"{kind}'s PARAM must be > 0, got {params[0]:g}")
    if kind == "clock_jump" and params[0] == 0:
        raise _bad(spec, "clock_jump's PARAM must not be 0")
    return FaultSpec(spec, match["signal"], match["field"], kind, start, duration, params, ramp)


def check_fault(fault: FaultSpec, profile: Profile, duration_s: float) -> None:
    """Refuse a fault the profile or the recording cannot take.

    Args:
        fault: The parsed fault.
        profile: The profile whose signals the fault names.
        duration_s: The recording's span, first to last message. [s]

    Raises:
        ConfigError: The signal is not mapped, the field not one of its fields, the kind
            needs a field the signal lacks, or the window lies outside the recording.
    """
    spec = profile.signals.get(fault.signal)
    if spec is None:
        known = ", ".join(sorted(profile.signals))
        raise fault.error(f"profile {profile.name} maps no signal {fault.signal!r} ({known})")
    if fault.field is not None and fault.field not in spec.fields:
        known = ", ".join(spec.fields)
        raise fault.error(f"signal {fault.signal} maps no field {fault.field!r} ({known})")
    if fault.field is not None and fault.kind in HEADER_KINDS | {"dropout", "reorder"}:
        raise fault.error(f"{fault.kind} applies to the whole signal, not a field")
    slack = 1e-6
    if fault.start_s >= duration_s or fault.end_s > duration_s + slack:
        raise fault.error(
            f"window {fault.start_s:g}-{fault.end_s:g} s is outside the recording "
            f"(0-{duration_s:g} s)"
        )


def read_plan(path: Path) -> Plan:
    """Read a plan file: ``faults:`` a list of specs, and an optional ``seed:``.

    Raises:
        ConfigError: The file cannot be read, is not YAML, or holds a bad key or spec.
    """
    text = read_text(path, "plan")
    doc = load_yaml(text, str(path))
    if not isinstance(doc, dict):
        msg = f"plan {path}: must be a mapping with faults: [SPEC, ...] and optional seed:"
        raise ConfigError(msg)
    unknown = sorted(str(k) for k in doc if k not in ("faults", "seed"))
    if unknown:
        msg = f"plan {path}: unknown key(s) {', '.join(unknown)[:200]} (keys: faults, seed)"
        raise ConfigError(msg)
    faults = doc.get("faults")
    if not isinstance(faults, list) or not faults:
        msg = f"plan {path}: faults must be a non-empty list of {GRAMMAR}"
        raise ConfigError(msg)
    if len(faults) > MAX_FAULTS:
        msg = f"plan {path}: more than {MAX_FAULTS} faults"
        raise ConfigError(msg)
    seed = doc.get("seed")
    if seed is not None:
        seed = read_integer(seed, f"plan {path}: seed")
    return Plan(tuple(parse_fault(f) for f in faults), seed)


def parse_faults(texts: Sequence[str]) -> tuple[FaultSpec, ...]:
    """Parse every spec given on the command line.

    Raises:
        ConfigError: One is malformed (the first, named).
    """
    if len(texts) > MAX_FAULTS:
        msg = f"more than {MAX_FAULTS} faults"
        raise ConfigError(msg)
    return tuple(parse_fault(t) for t in texts)
