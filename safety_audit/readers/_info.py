"""What is in a recording, like ``mcap info`` and ``ros2 bag info``, with its integrity findings.

Timing comes from the log times alone; no message is deserialised (a mapped topic's type
definition is looked up: one defined nowhere is a finding). A topic's expected period is
the profile's where the profile maps it, else the topic's own median interval, and a silence of
more than ``gap_factor`` periods is a gap.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from safety_audit.profile import Profile, SignalSpec
from safety_audit.readers._decode import ros2_msgtype
from safety_audit.readers._open import open_log
from safety_audit.readers._source import LogSource
from safety_audit.readers._types import IntegrityIssue, IntegrityKind
from safety_audit.readers._usertypes import TypesArg, resolve_types

__all__ = ["RecordingInfo", "TopicInfo", "describe"]


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """Timing of one topic.

    Attributes:
        topic: Topic name (untrusted text from the file).
        msgtype: ROS 2 spelling of its type.
        count: Messages read.
        first_ns: First log time. [ns]
        last_ns: Last log time. [ns]
        rate_hz: Mean rate over its own span; 0 with fewer than two messages. [Hz]
        period_s: Expected period: the profile's, else the median interval; None if unknown. [s]
        max_gap_s: Longest interval between consecutive messages. [s]
        gaps: Intervals longer than ``gap_factor`` expected periods.
        profile_signal: The profile signal mapped to this topic, or ''.
    """

    topic: str
    msgtype: str
    count: int
    first_ns: int
    last_ns: int
    rate_hz: float
    period_s: float | None
    max_gap_s: float
    gaps: int
    profile_signal: str


@dataclass(frozen=True, slots=True)
class RecordingInfo:
    """A recording's summary.

    Attributes:
        path: The recording.
        format: ``mcap``, ``ros2`` or ``ros1``.
        size_bytes: Size on disk (all files of a bag directory). [B]
        start_ns: First message, log time. [ns]
        end_ns: Last message, log time. [ns]
        message_count: Messages read.
        topics: Per topic, sorted by name.
        integrity: Findings: the reader's own (truncation, damage), gaps, and, with a profile,
            topics it needs that the recording lacks.
    """

    path: Path
    format: str
    size_bytes: int
    start_ns: int
    end_ns: int
    message_count: int
    topics: tuple[TopicInfo, ...]
    integrity: tuple[IntegrityIssue, ...]

    @property
    def duration_s(self) -> float:
        """Return the span from the first to the last message, in seconds."""
        return (self.end_ns - self.start_ns) / 1e9


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def describe(
    path: Path | str,
    profile: Profile | None = None,
    *,
    gap_factor: float = 5.0,
    types: TypesArg = None,
) -> RecordingInfo:
    """Summarise a recording without deserialising its messages.

    Args:
        path: An MCAP file, a ROS 2 bag directory or a ROS 1 bag.
        profile: Optional: expected periods of the topics it maps, and its required topics.
        gap_factor: A silence longer than this many expected periods is a gap. [1]
        types: Message definitions for the types the recording carries none of (with the
            profile's ``types:``): a mapped topic whose type is defined nowhere is a
            DECODE_ERROR finding, one whose given definition differs from the recording's a
            TYPE_CONFLICT.

    Raises:
        LogReadError: The recording cannot be read at all.
        ConfigError: A message definition given cannot be read.
    """
    file = Path(path)
    mapped: dict[str, SignalSpec] = {}
    if profile is not None:
        mapped = {spec.topic: spec for spec in profile.signals.values()}
    user = resolve_types(profile.types if profile is not None else (), types)
    with open_log(file, types=user) as source:
        undefined = _undefined(source, mapped)
        times: dict[str, list[int]] = {}
        msgtypes: dict[str, str] = {topic: t for topic, (t, _) in source.topics.items()}
        for raw in source.iter_messages():
            times.setdefault(raw.topic, []).append(raw.log_time_ns)
            msgtypes.setdefault(raw.topic, raw.msgtype)
        issues = [*source.integrity, *undefined]
        fmt = source.format
    all_times = [t for ts in times.values() for t in ts]
    start = min(all_times) if all_times else 0
    end = max(all_times) if all_times else 0
    topics: list[TopicInfo] = []
    for topic in sorted(set(msgtypes) | set(times)):
        stamps = np.sort(np.asarray(times.get(topic, []), dtype=np.int64))
        spec = mapped.get(topic)
        period_s = spec.period_s if spec is not None else _median_period_s(stamps)
        gaps: list[IntegrityIssue] = []
        if period_s is not None and len(stamps):
            # A mapped topic must cover the whole recording, as extract_signals checks it.
            edges = np.concatenate([[start], stamps, [end]]) if spec is not None else stamps
            deltas = np.diff(edges)
            for i in np.flatnonzero(deltas > round(gap_factor * period_s * 1e9)):
                detail = f"silent for {deltas[i] / 1e9:.3f} s (expected period {period_s:.3f} s)"
                gaps.append(
                    IntegrityIssue(
                        IntegrityKind.GAP, topic, int(edges[i]), int(edges[i + 1]), detail
                    )
                )
        issues.extend(gaps)
        topics.append(_topic(topic, msgtypes[topic], stamps, period_s, len(gaps), spec))
    if profile is not None:
        for spec in profile.signals.values():
            if spec.required and spec.topic not in times:
                issues.append(
                    IntegrityIssue(
                        IntegrityKind.MISSING_TOPIC,
                        spec.topic,
                        start,
                        end,
                        f"required signal {spec.name!r} needs this topic; the recording lacks it",
                    )
                )
    order = list(IntegrityKind)
    issues.sort(key=lambda i: (order.index(i.kind), i.start_ns, i.topic))
    return RecordingInfo(
        path=file,
        format=fmt,
        size_bytes=_size(file),
        start_ns=start,
        end_ns=end,
        message_count=len(all_times),
        topics=tuple(topics),
        integrity=tuple(issues),
    )


def _median_period_s(stamps: np.ndarray) -> float | None:
    if len(stamps) < 3:
        return None
    median = float(np.median(np.diff(stamps))) / 1e9
    return median if median > 0 else None


def _topic(
    topic: str,
    msgtype: str,
    stamps: np.ndarray,
    period_s: float | None,
    gaps: int,
    spec: SignalSpec | None,
) -> TopicInfo:
    count = len(stamps)
    deltas = np.diff(stamps) if count > 1 else np.zeros(0, dtype=np.int64)
    span_ns = int(stamps[-1] - stamps[0]) if count > 1 else 0
    return TopicInfo(
        topic=topic,
        msgtype=msgtype,
        count=count,
        first_ns=int(stamps[0]) if count else 0,
        last_ns=int(stamps[-1]) if count else 0,
        rate_hz=(count - 1) / (span_ns / 1e9) if span_ns > 0 else 0.0,
        period_s=period_s,
        max_gap_s=float(deltas.max()) / 1e9 if len(deltas) else 0.0,
        gaps=gaps,
        profile_signal=spec.name if spec is not None else "",
    )


def _undefined(source: LogSource, mapped: Mapping[str, SignalSpec]) -> list[IntegrityIssue]:
    """A DECODE_ERROR for each mapped topic whose type has no definition anywhere.

    Building the decoders also records each TYPE_CONFLICT in the source's integrity.
    """
    out: list[IntegrityIssue] = []
    for topic, spec in mapped.items():
        found = source.topics.get(topic)
        if found is None or found[0] != ros2_msgtype(spec.msgtype):
            continue
        problem = source.missing_definition(topic, found[0])
        if problem is not None:
            detail = f"signal {spec.name!r}: {problem}"
            issue = IntegrityIssue(
                IntegrityKind.DECODE_ERROR, topic, source.start_ns, source.end_ns, detail
            )
            out.append(issue)
    return out
