"""Faults injected into a real recording: a new recording in the same format, and its truth.

`inject` reads a recording (MCAP, ROS 2 bag, ROS 1 bag), applies each fault (`FaultSpec`,
parsed by `parse_fault` from ``SIGNAL[.FIELD]:KIND@START+DURATION[:PARAM...]`` or read from a
plan by `read_plan`) to the topic of the profile's signal, and writes the result: every other
message byte-identical, at the same log time, in the same order; the changed messages
serialised again with the recording's own definitions. Beside it, a label CSV
(``OUT.truth.csv``, the format ``tune --truth`` reads) names each fault. The same inputs and
seed give the same bytes. Everything is checked before anything is written: a bad fault is a
`ConfigError` naming it, and nothing is written.
"""

from __future__ import annotations

import csv
import io
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from safety_audit.errors import (
    ConfigError,
    LogReadError,
    OutputError,
    SafetyAuditError,
    SafetyAuditWarning,
    one_line,
)
from safety_audit.inject._apply import Codec, Entry, apply_fault
from safety_audit.inject._formats import read_recording
from safety_audit.inject._spec import (
    GRAMMAR,
    KINDS,
    FaultSpec,
    Plan,
    check_fault,
    parse_fault,
    parse_faults,
    read_plan,
)
from safety_audit.outputs import check_not_input, write_text
from safety_audit.profile import DERIVED_COLUMNS, Profile
from safety_audit.readers import IntegrityKind, UserTypes, open_log

__all__ = [
    "GRAMMAR",
    "KINDS",
    "FaultSpec",
    "Injection",
    "Plan",
    "fault_targets",
    "inject",
    "parse_fault",
    "parse_faults",
    "read_plan",
    "truth_csv",
    "truth_path",
]


@dataclass(frozen=True, slots=True)
class Injection:
    """What `inject` wrote.

    Attributes:
        output: The new recording.
        truth: The label CSV beside it.
        faults: The faults injected, in order.
        changed: Per fault, the messages it removed or changed.
        format: ``mcap``, ``ros2`` or ``ros1``.
        unseen: The signals of faults no primitive of the profile reads (``none`` in the truth).
    """

    output: Path
    truth: Path
    faults: tuple[FaultSpec, ...]
    changed: tuple[int, ...]
    format: str
    unseen: tuple[str, ...] = ()


def truth_path(output: Path) -> Path:
    """The truth file beside ``output``: ``x.truth.csv`` for ``x.mcap`` or a bag folder ``x``."""
    name = output.name
    for suffix in (".mcap", ".bag", ".db3"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    return output.with_name(name + ".truth.csv")


def fault_targets(profile: Profile, signal: str, field: str | None = None) -> tuple[str, ...]:
    """The ``skill.primitive`` labels a fault on ``signal`` (or its ``field``) should raise.

    A primitive is a target when the signal is one of its ``inputs``, or one of its monitors
    reads it: the whole signal (a watchdog, a distance check), or, for a fault on ``field``,
    that column or a column derived from it (``east_m`` from ``lat_deg``). A frozen monitor's
    ``reference`` is a gate, not a reading: a fault on it leaves the rule blind (UNKNOWN), it
    does not raise it. An empty tuple: no primitive of the profile reads it.
    """
    found: list[str] = []
    for skill_name in profile.skill_order():
        for prim in profile.skills[skill_name].primitives:
            refs = [r for m in prim.monitors for role, r in m.refs.items() if role != "reference"]
            reads = signal in prim.inputs or any(
                name == signal
                and (
                    field is None
                    or column in ("", field)
                    or field in DERIVED_COLUMNS.get(column, ())
                )
                for name, column in refs
            )
            if reads:
                found.append(f"{skill_name}.{prim.name}")
    return tuple(found)


def truth_csv(recording: str, faults: Sequence[FaultSpec], profile: Profile) -> str:
    """The label CSV of an injected recording (``docs/tuning.md``'s columns).

    One row per fault and primitive it targets, source hardware; a fault no primitive reads
    is a ``none`` row (the profile is not expected to raise it), its note saying so.
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(("recording", "target", "start_s", "end_s", "persistence", "source", "note"))
    for fault in faults:
        targets = fault_targets(profile, fault.signal, fault.field)
        note = f"injected {fault.text}"
        if not targets:
            note += f" (no primitive of profile {profile.name} reads {fault.signal})"
            writer.writerow((recording, "none", "", "", "", "", note))
            continue
        for target in targets:
            row = (recording, target, f"{fault.start_s:g}", f"{fault.end_s:g}", "", "hardware")
            writer.writerow((*row, note))
    return buffer.getvalue()


def inject(
    recording: Path,
    output: Path,
    faults: Sequence[FaultSpec],
    profile: Profile,
    *,
    seed: int = 0,
    types: UserTypes | None = None,
) -> Injection:
    """Write ``recording`` with ``faults`` injected to ``output``, and its truth beside it.

    Args:
        recording: An MCAP file, a ROS 2 bag directory or a ROS 1 bag.
        output: The new recording (same format); its folder must exist.
        faults: The faults, applied in order (two on one topic compose).
        profile: Maps each fault's signal to a topic and fields.
        seed: Seeds the noise and reorder draws (one generator per fault).
        types: The user's definitions (``--types``) for types the recording carries none of.

    Raises:
        ConfigError: A fault the profile or recording cannot take (named); no faults.
        OutputError: ``output`` or its truth would overwrite the input, or cannot be written.
        LogReadError: The recording cannot be read.
    """
    recording, output = Path(recording), Path(output)
    if not faults:
        msg = f"no fault given (--fault {GRAMMAR}, or --plan FILE.yaml)"
        raise ConfigError(msg)
    truth = truth_path(output)
    check_not_input([("-o", output), ("truth", truth)], [recording])
    with open_log(recording, types=types) as source:
        fmt = source.format
        span_s = (source.end_ns - source.start_ns) / 1e9
        damage = [i for i in source.integrity if i.kind in _DAMAGE]
        counts = {topic: count for topic, (_, count) in source.topics.items()}
    if damage:
        # A copy would be whole where the recording is not: the damage would be hidden.
        first = damage[0]
        msg = f"{recording}: damaged ({first.kind.value}: {first.detail}); inject needs it whole"
        raise LogReadError(one_line(msg, 400))
    _check_output_name(output, fmt)
    for fault in faults:
        check_fault(fault, profile, span_s)
    rec = read_recording(recording, fmt, types)
    read = Counter(rec.topics[m.key] for m in rec.messages)
    differ = sorted(t for t in counts.keys() | read.keys() if counts.get(t, 0) != read.get(t, 0))
    if differ:
        msg = (
            f"{recording}: the messages read for the copy differ from the recording's index on "
            f"{len(differ)} topic(s) ({', '.join(differ[:3])[:200]}); the copy holds those read"
        )
        warnings.warn(one_line(msg, 400), SafetyAuditWarning, stacklevel=2)
    t0 = rec.start_ns
    by_topic: dict[str, list[Entry]] = {}
    for item in rec.messages:
        by_topic.setdefault(rec.topics[item.key], []).append(item)
    changed: list[int] = []
    for index, fault in enumerate(faults):
        signal = profile.signals[fault.signal]
        items = by_topic.get(signal.topic, [])
        if not items:
            raise fault.error(f"the recording has no topic {signal.topic}")
        keys = {i.key for i in items}
        msgtypes = {rec.types.get(k) for k in keys}
        codec: Codec | None = rec.codecs.get(next(iter(keys))) if len(msgtypes) == 1 else None
        rng = np.random.default_rng([seed, index])
        after = apply_fault(fault, signal, items, codec, t0, rng)
        changed.append(_count_changed(items, after))
        by_topic[signal.topic] = after
    out = sorted((i for items in by_topic.values() for i in items), key=_position)
    try:
        rec.write(output, out)
    except SafetyAuditError:
        raise
    except Exception as err:  # the writers raise anything on a value they cannot store
        raise OutputError(one_line(f"{output}: could not write: {err}", 400)) from None
    write_text(truth, truth_csv(output.name, faults, profile))
    unseen = tuple(
        sorted({f.signal for f in faults if not fault_targets(profile, f.signal, f.field)})
    )
    return Injection(output, truth, tuple(faults), tuple(changed), fmt, unseen)


_DAMAGE = frozenset({IntegrityKind.UNREADABLE, IntegrityKind.TRUNCATED})
"""Integrity findings that make a recording unfit to copy."""

_SUFFIXES = {"mcap": (".mcap",), "ros1": (".bag",), "ros2": ()}
"""The output suffixes each format takes (a ROS 2 bag is a directory: any name but these)."""


def _check_output_name(output: Path, fmt: str) -> None:
    """Refuse an output named as another format, and a bag directory that exists already.

    Raises:
        OutputError: With ``usage``: the name says another format, or the directory exists.
    """
    suffix = output.suffix.lower()
    taken = {s for suffixes in _SUFFIXES.values() for s in suffixes}
    if suffix in taken and suffix not in _SUFFIXES[fmt]:
        what = {"mcap": "an MCAP file", "ros1": "a ROS 1 bag", "ros2": "a ROS 2 bag directory"}
        msg = f"-o {output}: the output is {what[fmt]}, as the recording; {suffix} says otherwise"
        raise OutputError(msg, usage=True)
    if output.is_dir():
        msg = f"-o {output}: a directory is there already (remove it, or choose another -o)"
        raise OutputError(msg, usage=True)


def _position(entry: Entry) -> int:
    return entry.position


def _count_changed(before: Sequence[Entry], after: Sequence[Entry]) -> int:
    kept = {i.position: i for i in after}
    removed = len(before) - len(after)
    differ = sum(
        1
        for i in before
        if i.position in kept
        and (kept[i.position].data, kept[i.position].log_time_ns) != (i.data, i.log_time_ns)
    )
    return removed + differ
