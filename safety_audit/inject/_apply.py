"""Applying faults to one topic's messages, whatever the recording's format.

A topic's messages are `Entry` records in file order; a fault returns the new list. Payloads
are decoded and encoded again only for the kinds that change values (`Codec`, built by the
format layer from the recording's own message definitions); ``dropout``, ``stale`` of a whole
message and ``reorder`` move or copy payloads as they are.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from safety_audit.inject._spec import FIELD_KINDS, HEADER_KINDS, FaultSpec
from safety_audit.profile import SignalSpec

__all__ = ["Codec", "Entry", "apply_fault"]

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")
_NS = 1_000_000_000


@dataclass(frozen=True, slots=True)
class Entry:
    """One message as the writer gets it back.

    Attributes:
        log_time_ns: Log time. [ns]
        data: Serialised payload.
        publish_time_ns: MCAP publish time (the log time for bags). [ns]
        sequence: MCAP sequence number (0 for bags).
        key: The channel (MCAP) or connection (bags) it belongs to.
        position: Its place in the input's file order (kept by every fault).
    """

    log_time_ns: int
    data: bytes
    publish_time_ns: int = 0
    sequence: int = 0
    key: int = 0
    position: int = 0


@dataclass(frozen=True, slots=True)
class Codec:
    """Decoding and encoding one topic's payloads with the recording's definitions."""

    decode: Callable[[bytes], object]
    encode: Callable[[object], bytes]


_Step = tuple[str, int | None]


def _path(text: str) -> list[_Step]:
    """``pose.pose.position.x`` or ``data[0]`` as (attribute, index) steps."""
    steps: list[_Step] = []
    for part in text.split("."):
        match = _TOKEN.fullmatch(part)
        if match is None:
            raise ValueError(text)
        steps.append((match[1], None))
        steps.extend(("", int(i)) for i in re.findall(r"\[(\d+)\]", match[2]))
    return steps


def _get(msg: object, steps: Sequence[_Step]) -> object:
    value = msg
    for name, index in steps:
        value = getattr(value, name) if index is None else value[index]  # type: ignore[index]
    return value


def _set(msg: object, steps: Sequence[_Step], new: object) -> None:
    parent = _get(msg, steps[:-1])
    name, index = steps[-1]
    if index is None:
        setattr(parent, name, new)
        return
    if isinstance(parent, np.ndarray):
        copy = parent.copy()
        copy[index] = new
        holder = _get(msg, steps[:-2])
        holder_name = steps[-2][0]
        setattr(holder, holder_name, copy)
        return
    parent[index] = new  # type: ignore[index]


def _numeric(value: object) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def _is_int(value: object) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def _window(fault: FaultSpec, entries: Sequence[Entry], t0_ns: int) -> list[int]:
    lo = t0_ns + round(fault.start_s * _NS)
    hi = t0_ns + round(fault.end_s * _NS)
    return [i for i, e in enumerate(entries) if lo <= e.log_time_ns < hi]


def _before(fault: FaultSpec, entries: Sequence[Entry], t0_ns: int) -> int | None:
    """Index of the last message logged before the window (None: there is none)."""
    lo = t0_ns + round(fault.start_s * _NS)
    best: int | None = None
    for i, e in enumerate(entries):
        if e.log_time_ns < lo and (best is None or e.log_time_ns >= entries[best].log_time_ns):
            best = i
    return best


def apply_fault(
    fault: FaultSpec,
    signal: SignalSpec,
    entries: Sequence[Entry],
    codec: Codec | None,
    t0_ns: int,
    rng: np.random.Generator,
) -> list[Entry]:
    """Apply one fault to a topic's messages.

    Args:
        fault: The fault, checked against the profile and the recording.
        signal: The profile's mapping of the fault's signal.
        entries: The topic's messages in file order.
        codec: Decodes and encodes the payloads (None: the topic cannot be decoded).
        t0_ns: The recording's first log time. [ns]
        rng: Draws noise and reorderings.

    Returns:
        The topic's messages after the fault, in file order.

    Raises:
        ConfigError: The fault cannot be applied to these messages (no message in the window,
            no field of a number, no header, nothing before START to repeat); names the spec.
    """
    inside = _window(fault, entries, t0_ns)
    if not inside:
        raise fault.error(f"no message of {signal.topic} lies in the window")
    out = list(entries)
    if fault.kind == "dropout":
        dropped = set(inside)
        return [e for i, e in enumerate(out) if i not in dropped]
    if fault.kind == "reorder":
        return _reorder(fault, out, inside, rng)
    if fault.kind == "stale" and fault.field is None:
        last = _before(fault, out, t0_ns)
        if last is None:
            raise fault.error("no message before START to repeat")
        for i in inside:
            out[i] = dataclasses.replace(out[i], data=out[last].data)
        return out
    if codec is None:
        raise fault.error(f"the messages of {signal.topic} cannot be decoded")
    decoded = {i: _decode(fault, codec, out[i].data) for i in inside}
    if fault.kind in HEADER_KINDS:
        shift = -fault.params[0] if fault.kind == "delay" else fault.params[0]
        for msg in decoded.values():
            _shift_stamp(fault, msg, round(shift * _NS))
    else:
        fields = [fault.field] if fault.field is not None else list(signal.fields)
        for name in fields:
            steps = _path(signal.fields[name])
            _apply_field(fault, name, steps, out, inside, decoded, codec, t0_ns, rng)
    for i, msg in decoded.items():
        try:
            data = codec.encode(msg)
        except Exception as err:  # a value the type cannot hold (a -1 in a uint8)
            raise fault.error(f"cannot serialise the changed message: {err}") from None
        out[i] = dataclasses.replace(out[i], data=data)
    return out


def _decode(fault: FaultSpec, codec: Codec, data: bytes) -> object:
    try:
        return codec.decode(data)
    except Exception as err:  # a corrupt payload
        raise fault.error(f"a message in the window cannot be decoded: {err}") from None


def _value(fault: FaultSpec, name: str, msg: object, steps: Sequence[_Step]) -> object:
    try:
        value = _get(msg, steps)
    except (AttributeError, IndexError, TypeError):
        raise fault.error(f"the message has no field {name}") from None
    if not _numeric(value):
        raise fault.error(f"field {name} is not a number ({type(value).__name__})")
    return value


def _apply_field(
    fault: FaultSpec,
    name: str,
    steps: Sequence[_Step],
    entries: Sequence[Entry],
    inside: Sequence[int],
    decoded: dict[int, object],
    codec: Codec,
    t0_ns: int,
    rng: np.random.Generator,
) -> None:
    """Change one field of every decoded message in the window."""
    kind = fault.kind
    held: object = None
    if kind in ("stuck", "stale"):
        if kind == "stuck" and fault.params:
            held = fault.params[0]
        else:
            last = _before(fault, entries, t0_ns)
            if last is None and kind == "stale":
                raise fault.error("no message before START to repeat")
            ref = decoded[inside[0]] if last is None else _decode(fault, codec, entries[last].data)
            held = _value(fault, name, ref, steps)
    span = max(fault.duration_s, 1e-9)
    lo = t0_ns + round(fault.start_s * _NS)
    for i in inside:
        msg = decoded[i]
        value = _value(fault, name, msg, steps)
        x = float(value)  # type: ignore[arg-type]
        if kind in ("stuck", "stale"):
            new = float(held)  # type: ignore[arg-type]
        elif kind == "bias":
            gain = (entries[i].log_time_ns - lo) / _NS / span if fault.ramp else 1.0
            new = x + fault.params[0] * gain
        elif kind == "jump":
            new = x + fault.params[0]
        elif kind == "scale":
            new = x * fault.params[0]
        elif kind == "noise":
            new = x + float(rng.normal(0.0, fault.params[0]))
        else:  # invalid
            assert kind in FIELD_KINDS
            default = -1.0 if _is_int(value) else math.nan
            new = fault.params[0] if fault.params else default  # a sentinel a driver sends
        if _is_int(value):
            if not math.isfinite(new):
                raise fault.error(f"field {name} is an integer and cannot hold {new}")
            _set(msg, steps, _same_type(value, round(new)))
        else:
            _set(msg, steps, _same_type(value, new))


def _same_type(like: object, value: float) -> object:
    """``value`` as the type of ``like`` (numpy's float32 stays float32)."""
    kind: Callable[[float], object] = type(like)
    return kind(value)


def _shift_stamp(fault: FaultSpec, msg: object, shift_ns: int) -> None:
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None or not hasattr(stamp, "sec"):
        raise fault.error(f"{fault.kind} needs a header stamp, which the message has not")
    nanosec = "nanosec" if hasattr(stamp, "nanosec") else "nsec"
    total = int(stamp.sec) * _NS + int(getattr(stamp, nanosec)) + shift_ns
    if total < 0:
        raise fault.error("the shifted header stamp would be before 1970")
    stamp.sec, rest = divmod(total, _NS)
    setattr(stamp, nanosec, rest)


def _reorder(
    fault: FaultSpec, entries: list[Entry], inside: Sequence[int], rng: np.random.Generator
) -> list[Entry]:
    """Permute log times within bins of PARAM seconds; the messages keep their file order."""
    bin_ns = max(1, round(fault.params[0] * _NS))
    first = entries[inside[0]].log_time_ns
    bins: dict[int, list[int]] = {}
    for i in inside:
        bins.setdefault((entries[i].log_time_ns - first) // bin_ns, []).append(i)
    for members in bins.values():
        times = [entries[i].log_time_ns for i in members]
        order = rng.permutation(len(times))
        for i, j in zip(members, order, strict=True):
            entries[i] = dataclasses.replace(entries[i], log_time_ns=times[int(j)])
    return entries
