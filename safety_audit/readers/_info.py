"""What is in a recording, like ``mcap info`` and ``ros2 bag info``, with its integrity findings.

Timing comes from the log times alone; no message is deserialised. Where the recording indexes
its messages (an MCAP summary with message indexes, a ROS 1 bag's index, a rosbag2 bag's
metadata and uncompressed storage), the log times are read from the index
(:mod:`._summary`); otherwise every message is read, with a progress bar on a terminal.

Each topic is timed by :mod:`._gaps`: with a profile that maps it, the profile's period and the
audit's GAP rule; otherwise its own median period, a gap needing both a large ratio and a
minimum length, collapsed into one finding per topic, and none for event-like or irregular
publishers.

Other producers add findings through ``checks``: callables given the open recording and the
per-topic log times, whose integrity records join the list (``info``'s command line passes
them; see :data:`Check`). A mapped topic's type definition is looked up (no message is
decoded): one defined nowhere is a finding, as is a user definition that differs from the
recording's.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from safety_audit.readers._decode import ros2_msgtype
from safety_audit.readers._gaps import time_topic
from safety_audit.readers._open import open_log
from safety_audit.readers._progress import Progress
from safety_audit.readers._source import LogSource
from safety_audit.readers._summary import indexed_times
from safety_audit.readers._types import IntegrityIssue, IntegrityKind
from safety_audit.readers._usertypes import TypesArg, resolve_types

if TYPE_CHECKING:  # without --profile, info never loads the profile package
    from safety_audit.profile import Profile, SignalSpec

__all__ = ["SCANNED", "Check", "RecordingInfo", "TopicInfo", "describe"]

Int64Array = npt.NDArray[np.int64]

SCANNED = "every message read"
"""``RecordingInfo.timing_source`` when the recording had no usable index."""

Check = Callable[[LogSource, Mapping[str, Int64Array]], Iterable[IntegrityIssue]]
"""An extra check ``describe`` runs on the open recording, given each topic's sorted log
times [ns]; what it returns joins the integrity findings."""

_PROGRESS_STEP = 4096


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """Timing of one topic.

    Attributes:
        topic: Topic name (untrusted text from the file).
        msgtype: ROS 2 spelling of its type.
        count: Messages.
        first_ns: First log time (0 without messages). [ns]
        last_ns: Last log time (0 without messages). [ns]
        rate_hz: Mean rate over its own span; None with fewer than two messages or a span of
            zero. [Hz]
        period_s: Expected period: the profile's, else the median interval; None if unknown. [s]
        max_gap_s: Longest interval between consecutive messages. [s]
        gaps: Silences found (see ``timing``).
        profile_signal: The profile signal mapped to this topic, or ''.
        timing: How its gaps were looked for: ``profile`` (the profile's period), ``periodic``
            (its own median period), or why not at all: ``event``, ``few``, ``irregular``,
            ``bursty``.
    """

    topic: str
    msgtype: str
    count: int
    first_ns: int
    last_ns: int
    rate_hz: float | None
    period_s: float | None
    max_gap_s: float
    gaps: int
    profile_signal: str
    timing: str = "periodic"


@dataclass(frozen=True, slots=True)
class RecordingInfo:
    """A recording's summary.

    Attributes:
        path: The recording.
        format: ``mcap``, ``ros2`` or ``ros1``.
        size_bytes: Size on disk (all files of a bag directory). [B]
        start_ns: First message, log time. [ns]
        end_ns: Last message, log time. [ns]
        message_count: Messages.
        topics: Per topic, sorted by name.
        integrity: Findings: the reader's own (truncation, damage), gaps, and, with a profile,
            topics it needs that the recording lacks.
        timing_source: Where the log times came from: the index (``MCAP summary and message
            indexes``, ``ROS 1 bag index``...) or :data:`SCANNED`.
    """

    path: Path
    format: str
    size_bytes: int
    start_ns: int
    end_ns: int
    message_count: int
    topics: tuple[TopicInfo, ...]
    integrity: tuple[IntegrityIssue, ...]
    timing_source: str = SCANNED

    @property
    def duration_s(self) -> float:
        """Return the span from the first to the last message, in seconds."""
        return (self.end_ns - self.start_ns) / 1e9


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def _scan(source: LogSource, progress: bool | None) -> dict[str, Int64Array]:
    """Every message's log time, read message by message."""
    total = sum(count for _, count in source.topics.values())
    times: dict[str, list[int]] = {}
    with Progress(total, f"reading {source.path.name[:40]!r}", enabled=progress) as bar:
        pending = 0
        for raw in source.iter_messages():
            times.setdefault(raw.topic, []).append(raw.log_time_ns)
            pending += 1
            if pending == _PROGRESS_STEP:
                bar.advance(pending)
                pending = 0
        bar.advance(pending)
    return {topic: np.sort(np.asarray(ts, dtype=np.int64)) for topic, ts in times.items()}


def describe(
    path: Path | str,
    profile: Profile | None = None,
    *,
    gap_factor: float = 5.0,
    progress: bool | None = None,
    checks: Sequence[Check] = (),
    types: TypesArg = None,
) -> RecordingInfo:
    """Summarise a recording without deserialising its messages.

    Args:
        path: An MCAP file, a ROS 2 bag directory or a ROS 1 bag.
        profile: Optional: expected periods of the topics it maps, and its required topics.
        gap_factor: A mapped topic silent for more than this many profile periods has a gap,
            as in the audit. [1]
        progress: When every message must be read: True to draw a progress bar on stderr,
            False never, None only on a terminal.
        checks: Extra checks run on the open recording (see :data:`Check`).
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
        undefined = _undefined(source, mapped)  # before the integrity: it adds TYPE_CONFLICTs
        indexed = indexed_times(source)
        if indexed is not None:
            times, how = dict(indexed.times), indexed.source
        else:
            times, how = _scan(source, progress), SCANNED
        msgtypes = {topic: t for topic, (t, _) in source.topics.items()}
        extra = [issue for check in checks for issue in check(source, times)]
        issues = [*source.integrity, *undefined, *extra]
        fmt = source.format
    nonempty = [ts for ts in times.values() if len(ts)]
    start = min(int(ts[0]) for ts in nonempty) if nonempty else 0
    end = max(int(ts[-1]) for ts in nonempty) if nonempty else 0
    empty = np.zeros(0, dtype=np.int64)
    topics: list[TopicInfo] = []
    for topic in sorted(set(msgtypes) | set(times)):
        stamps = times.get(topic, empty)
        spec = mapped.get(topic)
        timing = time_topic(topic, msgtypes.get(topic, ""), stamps, start, end, spec, gap_factor)
        issues.extend(timing.findings)
        count = len(stamps)
        topics.append(
            TopicInfo(
                topic=topic,
                msgtype=msgtypes.get(topic, ""),
                count=count,
                first_ns=int(stamps[0]) if count else 0,
                last_ns=int(stamps[-1]) if count else 0,
                rate_hz=timing.rate_hz,
                period_s=timing.period_s,
                max_gap_s=timing.max_gap_s,
                gaps=timing.gaps,
                profile_signal=spec.name if spec is not None else "",
                timing=timing.regular,
            )
        )
    if profile is not None:
        for spec in profile.signals.values():
            if spec.required and not len(times.get(spec.topic, empty)):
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
        message_count=sum(len(ts) for ts in times.values()),
        topics=tuple(topics),
        integrity=tuple(issues),
        timing_source=how,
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
