"""Time-base reconciliation: a topic's header stamps against its log times, and its log order.

A recording carries two clocks per message: the log time (when the recorder wrote it) and,
for most sensor messages, the header stamp (when the publisher says the data was taken). A
check that reads one or the other sees a different latency, so each disagreement between them
is recorded, with its size, as an integrity finding. :func:`reconcile` is a pure function over
one topic's arrays, used by ``extract_signals`` (the mapped topics) and by ``info --clocks``
(every topic). It reports:

- OUT_OF_ORDER: log times that go backwards in file order (the count, and the largest step
  back); and header stamps that go backwards in log-time order.
- ZERO_STAMP: header stamps of zero, or before :data:`EPOCH_FLOOR_NS` while log time is not
  (an unset clock, or simulated time recorded against the wall clock). These messages are left
  out of the offset, drift and jumps.
- CLOCK_OFFSET: the median of header stamp minus log time beyond :data:`OFFSET_LIMIT_S` (or one
  expected period, whichever is larger); and a drift of that difference over the recording
  beyond :data:`DRIFT_LIMIT_S`.
- CLOCK_JUMP: a lasting step in header stamp minus log time beyond :data:`JUMP_LIMIT_S`,
  saying which clock stepped (the one whose own step between the two messages is not about
  one period).

These are information about the recording's clocks, not lost data: they never make a
recording unassessable. The frames the detectors read are always sorted by their index stamps.

Every statistic is a median over blocks of messages, so transport jitter and a queue that
stalls for a moment (latency that rises and falls back) are not offsets, drifts or jumps.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from safety_audit.readers._types import IntegrityIssue, IntegrityKind

if TYPE_CHECKING:
    from safety_audit.profile import Profile
    from safety_audit.readers._source import LogSource
    from safety_audit.readers._usertypes import TypesArg

__all__ = [
    "CLOCK_KINDS",
    "DRIFT_LIMIT_S",
    "EPOCH_FLOOR_NS",
    "JUMP_LIMIT_S",
    "OFFSET_LIMIT_S",
    "check_clocks",
    "in_file_order",
    "reconcile",
]

CLOCK_KINDS = frozenset(
    {
        IntegrityKind.OUT_OF_ORDER,
        IntegrityKind.CLOCK_OFFSET,
        IntegrityKind.CLOCK_JUMP,
        IntegrityKind.ZERO_STAMP,
    }
)
"""The kinds :func:`reconcile` gives."""

Int64Array = npt.NDArray[np.int64]

_NS_PER_S = 1_000_000_000

OFFSET_LIMIT_S = 0.1
"""Header stamps further than this from log time (median) are a CLOCK_OFFSET. [s]

Transport and recorder latency is milliseconds to a few tens of them; 0.1 s is what a latency
check starts to feel (the Zarco profile's tightest staleness limit is 0.2 s), and more than the
usual lag of a scan stamped at its start. When the signal's expected period is longer, one
period is the limit: an offset under one sample moves a reading by less than the sampling."""

DRIFT_LIMIT_S = 0.05
"""Header stamp minus log time changing by more than this over the recording is a drift. [s]

Half the offset limit: two clocks that drift apart by this much over a mission are not
synchronised (NTP keeps clocks within milliseconds), and a longer mission would reach the
offset limit."""

JUMP_LIMIT_S = 0.1
"""A lasting step in header stamp minus log time larger than this is a CLOCK_JUMP. [s]

The same scale as the offset limit: a step that large changes which clock a check should
trust. Smaller steps are latency changing with load."""

EPOCH_FLOOR_NS = 946_684_800 * _NS_PER_S
"""2000-01-01T00:00:00Z: a header stamp before it, when log time is after it, is a 1970 stamp
(the clock was not set, or the publisher ran on simulated time). [ns]"""

_BLOCKS = 64
"""The differences are summarised as the medians of this many blocks of messages."""
_MIN_BLOCK = 8
"""A block holds at least this many messages (fewer messages: no jump or drift is looked for)."""
_LOG_TYPES = frozenset({"rcl_interfaces/msg/Log", "rosgraph_msgs/msg/Log"})
"""Log records (``/rosout``) are stamped by each node's clock when it logged: ``info --clocks``
leaves them out (a profile that maps one has them reconciled like any topic)."""
_CANDIDATES = 8
"""Where a step between two blocks is, among this many of their largest single changes."""
_MIN_SPAN_S = 10.0
"""No drift is estimated over less than this much log time. [s]"""


def reconcile(
    topic: str,
    log_ns: Int64Array,
    stamp_ns: Int64Array | None,
    expected_period_s: float | None = None,
    *,
    file_order: bool = True,
    clock_note: str = "",
) -> list[IntegrityIssue]:
    """Reconcile one topic's header stamps with its log times.

    Args:
        topic: The topic (kept verbatim in the findings; renderers escape it).
        log_ns: Log times, one per message, in file order (or log-time order when the file
            order is not known: then no log time goes backwards). [ns]
        stamp_ns: Header stamps of the same messages, in the same order; None when the type
            has no header. [ns]
        expected_period_s: The topic's expected period (the profile's); None: the median of its
            observed periods. [s]
        file_order: Whether ``log_ns`` is in file order (so that log times going backwards are
            reported).
        clock_note: Appended to the offset's detail, e.g. which clock the topic's signals use.

    Returns:
        The findings, at most one per kind and clock.
    """
    log_ns = np.asarray(log_ns, dtype=np.int64)
    n = len(log_ns)
    out: list[IntegrityIssue] = []
    if n < 2:
        return out
    if file_order:
        out.extend(_log_order(topic, log_ns))
    if stamp_ns is None:
        return out
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    valid = _zero_stamps(topic, log_ns, stamp_ns, out)
    # In file order when known: a log time that steps back does not make its stamp step back.
    # Stamps all in 1970 (simulated time) are in order or not like any other; zero stamps, and
    # 1970 stamps among real ones, are unset.
    ordered = valid if valid is None or valid.any() else stamp_ns != 0
    if ordered is None:
        out.extend(_stamp_order(topic, log_ns, stamp_ns, file_order))
    else:
        out.extend(_stamp_order(topic, log_ns[ordered], stamp_ns[ordered], file_order))
    if valid is not None:
        log_ns, stamp_ns = log_ns[valid], stamp_ns[valid]
    if len(log_ns) < 2:
        return out
    order = np.argsort(log_ns, kind="stable")
    log_sorted = log_ns[order]
    stamps = stamp_ns[order]
    period_s = expected_period_s if expected_period_s else _observed_period_s(log_sorted)
    diff = stamps - log_sorted
    out.extend(_offset(topic, log_sorted, diff, period_s, clock_note))
    jumps = _jumps(topic, log_sorted, stamps, diff, period_s)
    out.extend(jumps)
    out.extend(_drift(topic, log_sorted, diff, jumps))
    return out


def in_file_order(
    log_ns: Int64Array, stamp_ns: Int64Array, file_log: Int64Array | None
) -> tuple[Int64Array, Int64Array, bool]:
    """Put messages read by log time (ties in file order) back in file order.

    Args:
        log_ns: Log times, sorted, as a library yields them. [ns]
        stamp_ns: Their header stamps. [ns]
        file_log: The same messages' log times in file order (from the file's index), or None.

    Returns:
        (log times, stamps, whether in file order): in file order when ``file_log`` is the
        same messages, else as given.
    """
    if file_log is None or len(file_log) != len(log_ns):
        return log_ns, stamp_ns, False
    order = np.argsort(file_log, kind="stable")
    if not np.array_equal(file_log[order], log_ns):
        return log_ns, stamp_ns, False
    in_file = np.empty_like(stamp_ns)
    in_file[order] = stamp_ns
    return file_log, in_file, True


# --- order ------------------------------------------------------------------------------------


def _steps_back(
    topic: str, series: Int64Array, log_ns: Int64Array, what: str
) -> list[IntegrityIssue]:
    """One OUT_OF_ORDER record for the places where ``series`` steps back, if any.

    Args:
        topic: The topic the series is of.
        series: The times stepped through, in the order ``what`` names [ns].
        log_ns: The log times of the same messages, in the same order [ns]: where it happened.
        what: The detail's opening, e.g. "log time steps back ... in file order".
    """
    step = np.diff(series)
    back = np.flatnonzero(step < 0) + 1
    if not back.size:
        return []
    worst_s = float(-step.min()) / _NS_PER_S
    when = log_ns[back]
    detail = what.format(times=_times(back.size), n=len(series), by=_ms(worst_s))
    return [
        IntegrityIssue(
            IntegrityKind.OUT_OF_ORDER,
            topic,
            int(when.min()),
            int(when.max()),
            detail,
            size=worst_s,
            unit="s",
        )
    ]


def _log_order(topic: str, log_ns: Int64Array) -> list[IntegrityIssue]:
    return _steps_back(
        topic,
        log_ns,
        log_ns,
        "log time steps back {times} in file order (of {n} messages), by up to {by}; "
        "the frames are sorted by time before detection",
    )


def _stamp_order(
    topic: str, log_ns: Int64Array, stamps: Int64Array, file_order: bool
) -> list[IntegrityIssue]:
    if len(stamps) < 2:
        return []
    if not file_order:
        order = np.argsort(log_ns, kind="stable")
        log_ns, stamps = log_ns[order], stamps[order]
    which = "file" if file_order else "log-time"
    return _steps_back(
        topic,
        stamps,
        log_ns,
        f"header stamps step back {{times}} in {which} order (of {{n}} messages), by up to {{by}}",
    )


# --- zero and 1970 stamps -----------------------------------------------------------------------


def _zero_stamps(
    topic: str, log_ns: Int64Array, stamps: Int64Array, out: list[IntegrityIssue]
) -> npt.NDArray[np.bool_] | None:
    """Record zero and 1970 stamps; return the mask of the others (None: all are fine)."""
    zero = stamps == 0
    early = (stamps < EPOCH_FLOOR_NS) & (log_ns >= EPOCH_FLOOR_NS) & ~zero
    bad = zero | early
    count = int(bad.sum())
    if not count:
        return None
    n_zero, n_early = int(zero.sum()), int(early.sum())
    parts = []
    if n_zero:
        parts.append(f"{n_zero} are zero")
    if n_early:
        latest_s = float(stamps[early].max()) / _NS_PER_S
        parts.append(f"{n_early} are in 1970 (up to {latest_s:.6g} s after the epoch)")
    detail = (
        f"{count} of {len(stamps)} header stamps are unset: {' and '.join(parts)}; "
        "they are left out of the clock offset"
    )
    when = log_ns[bad]
    out.append(
        IntegrityIssue(
            IntegrityKind.ZERO_STAMP,
            topic,
            int(when.min()),
            int(when.max()),
            detail,
            size=float(count),
            unit="messages",
        )
    )
    good: npt.NDArray[np.bool_] = ~bad
    return good


# --- offset, drift and jumps --------------------------------------------------------------------


def _observed_period_s(log_ns: Int64Array) -> float:
    step = np.diff(log_ns)
    step = step[step > 0]
    return float(np.median(step)) / _NS_PER_S if step.size else 0.0


def _offset(
    topic: str, log_ns: Int64Array, diff: Int64Array, period_s: float, note: str
) -> list[IntegrityIssue]:
    median_s = float(np.median(diff)) / _NS_PER_S
    limit_s = max(OFFSET_LIMIT_S, period_s)
    if abs(median_s) <= limit_s:
        return []
    low, high = (float(v) / _NS_PER_S for v in np.percentile(diff, [5, 95]))
    if median_s < 0:
        what = f"header stamps lag log time by {_s(-median_s)}"
    else:
        what = f"header stamps lead log time by {_s(median_s)}"
    detail = (
        f"{what} (median of header - log over {len(diff)} messages; 5-95 % "
        f"{low:+.3f} to {high:+.3f} s; limit {_s(limit_s)})"
    )
    if note:
        detail += f"; {note}"
    return [
        IntegrityIssue(
            IntegrityKind.CLOCK_OFFSET,
            topic,
            int(log_ns[0]),
            int(log_ns[-1]),
            detail,
            size=median_s,
            unit="s",
        )
    ]


def _blocks(n: int) -> int:
    """How many messages each block holds (0: too few messages for blocks)."""
    if n < 4 * _MIN_BLOCK:
        return 0
    return max(_MIN_BLOCK, n // _BLOCKS)


def _block_medians(values: Int64Array, size: int) -> npt.NDArray[np.float64]:
    whole = len(values) // size * size
    medians: npt.NDArray[np.float64] = np.median(values[:whole].reshape(-1, size), axis=1)
    return medians


def _jumps(
    topic: str, log_ns: Int64Array, stamps: Int64Array, diff: Int64Array, period_s: float
) -> list[IntegrityIssue]:
    """The lasting steps in ``diff`` (header minus log, in log-time order)."""
    size = _blocks(len(diff))
    if not size:
        return []
    limit_ns = JUMP_LIMIT_S * _NS_PER_S
    medians = _block_medians(diff, size)
    steps = np.diff(medians)
    found: list[tuple[int, float]] = []
    for b in np.flatnonzero(np.abs(steps) > limit_ns):
        # The step lies in block b or b + 1, at one of the largest single changes of diff there
        # (a stalled queue makes others): the one with the largest step between the medians.
        lo, hi = int(b) * size, min(len(diff), (int(b) + 2) * size)
        local = np.abs(np.diff(diff[lo:hi]))
        best: tuple[float, int, float, float] | None = None
        for i in np.argsort(local)[-_CANDIDATES:]:
            at = lo + int(i) + 1
            before = float(np.median(diff[max(0, at - size) : at]))
            after = float(np.median(diff[at : at + size]))
            if best is None or abs(after - before) > abs(best[0]):
                best = (after - before, at, before, after)
        assert best is not None
        jump_ns, at, before, after = best
        if found and at - found[-1][0] < size:
            continue  # the same step, seen from the next block pair
        if abs(jump_ns) <= limit_ns:
            continue
        # It lasts (latency that rises while a queue stalls falls back, or a recorder that
        # catches up): the blocks on either side stay on their own level.
        first, last = at // size + 1, at // size - 1
        span = max(2, len(medians) // 8)
        later = medians[first : first + span]
        earlier = medians[max(0, last - span) : max(0, last)]
        if later.size and abs(float(np.median(later)) - after) > abs(jump_ns) / 2:
            continue
        if earlier.size and abs(float(np.median(earlier)) - before) > abs(jump_ns) / 2:
            continue
        found.append((at, jump_ns / _NS_PER_S))
    out: list[IntegrityIssue] = []
    period_ns = max(period_s, 1e-9) * _NS_PER_S
    for at, jump_s in found:
        log_step = int(log_ns[at] - log_ns[at - 1])
        stamp_step = int(stamps[at] - stamps[at - 1])
        if abs(log_step - period_ns) > abs(stamp_step - period_ns) + period_ns / 2:
            which = f"log time stepped {_signed(log_step / _NS_PER_S)} while header stamps"
            which += f" moved {_signed(stamp_step / _NS_PER_S)}"
        else:
            which = f"header stamps stepped {_signed(stamp_step / _NS_PER_S)} while log time"
            which += f" moved {_signed(log_step / _NS_PER_S)}"
        detail = f"header - log steps by {_signed(jump_s)} and stays there ({which})"
        out.append(
            IntegrityIssue(
                IntegrityKind.CLOCK_JUMP,
                topic,
                int(log_ns[at - 1]),
                int(log_ns[at]),
                detail,
                size=jump_s,
                unit="s",
            )
        )
    return out


def _drift(
    topic: str, log_ns: Int64Array, diff: Int64Array, jumps: list[IntegrityIssue]
) -> list[IntegrityIssue]:
    span_s = float(log_ns[-1] - log_ns[0]) / _NS_PER_S
    size = _blocks(len(diff))
    if not size or span_s < _MIN_SPAN_S:
        return []
    level = diff.astype(np.float64)
    for jump in jumps:  # take the steps out: a jump is not a drift
        assert jump.size is not None
        at = int(np.searchsorted(log_ns, jump.end_ns, side="left"))
        level[at:] -= jump.size * _NS_PER_S
    medians = _block_medians(level.astype(np.int64), size)
    centres = _block_medians(log_ns - log_ns[0], size) / _NS_PER_S
    slope, intercept = (float(v) for v in np.polyfit(centres, medians / _NS_PER_S, 1))
    total_s = slope * span_s  # slope: [s/s]
    if abs(total_s) <= DRIFT_LIMIT_S:
        return []
    values = medians / _NS_PER_S
    scatter_s = float(np.mean(np.abs(values - (slope * centres + intercept))))
    if scatter_s > DRIFT_LIMIT_S / 2:
        return []  # not a line: latency that wanders (several publishers, a stalling queue)
    if _step_scatter_s(values) < scatter_s:
        return []  # one step (smaller than a jump) fits better than a line: not a drift
    way = "gain on" if slope > 0 else "fall behind"
    detail = (
        f"header stamps {way} log time by {_s(abs(total_s))} over {span_s:.0f} s "
        f"(drift {slope * 3600:+.3g} s/h, {slope * 1e6:+.0f} ppm; limit {_s(DRIFT_LIMIT_S)})"
    )
    return [
        IntegrityIssue(
            IntegrityKind.CLOCK_OFFSET,
            topic,
            int(log_ns[0]),
            int(log_ns[-1]),
            detail,
            size=slope * 3600,
            unit="s/h",
        )
    ]


# --- every topic of a recording (info --clocks) --------------------------------------------------


def check_clocks(
    path: Path | str,
    profile: Profile | None = None,
    *,
    progress: bool | None = None,
    types: TypesArg = None,
) -> tuple[IntegrityIssue, ...]:
    """Reconcile the clocks of a recording's topics.

    Args:
        path: The recording.
        profile: With a profile, its mapped topics, through ``extract_signals`` (its periods
            set the offset limits, and the details say which clock each signal uses); without,
            every topic, each against its own median period.
        progress: Draw a progress bar on stderr: True, False, or None (when it is a terminal).
        types: Message definitions for the types the recording carries none of (``--types``;
            see :func:`safety_audit.readers.extract_signals`).

    Returns:
        The clock findings (:data:`CLOCK_KINDS`), sorted by (start, topic).

    Raises:
        LogReadError: The recording cannot be opened.
        ConfigError: A message definition given cannot be read.
    """
    from safety_audit.readers._open import open_log  # noqa: PLC0415
    from safety_audit.readers._usertypes import resolve_types  # noqa: PLC0415

    if profile is not None:
        from safety_audit.readers._extract import extract_signals  # noqa: PLC0415

        found = extract_signals(path, profile, progress=progress, types=types).integrity
    else:
        with open_log(path, types=resolve_types((), types)) as source:
            found = tuple(_scan(source, progress))
    clock = [issue for issue in found if issue.kind in CLOCK_KINDS]
    return tuple(sorted(clock, key=lambda i: (i.start_ns, i.topic, i.kind.value)))


def _scan(source: LogSource, progress: bool | None) -> list[IntegrityIssue]:
    """Read every topic's log times and header stamps (fast path first, then the library)."""
    from safety_audit.readers._fast import Request, file_log_times, read_fast  # noqa: PLC0415
    from safety_audit.readers._fields import header_stamp_ns  # noqa: PLC0415
    from safety_audit.readers._progress import Progress  # noqa: PLC0415
    from safety_audit.readers._source import MessageDecodeError  # noqa: PLC0415

    topics = {
        topic: (msgtype, n)
        for topic, (msgtype, n) in source.topics.items()
        if n and msgtype not in _LOG_TYPES
    }
    requests = {
        topic: Request(frozenset({msgtype}), (), stamp=False, clock=True)
        for topic, (msgtype, _) in topics.items()
    }
    out: list[IntegrityIssue] = []
    total = sum(n for _, n in topics.values())
    with Progress(total, f"clocks of {source.path.name}", progress) as bar:
        done = read_fast(source, requests, bar)
        for topic, rows in done.items():
            where = rows.file_rows
            log_ns = rows.log_ns if where is None else rows.log_ns[where]
            stamps = rows.stamp_ns
            if stamps is not None and where is not None:
                stamps = stamps[where]
            out.extend(reconcile(topic, log_ns, stamps, file_order=rows.file_known))
        rest = [topic for topic in topics if topic not in done]
        if not rest:
            return out
        logs: dict[str, list[int]] = {topic: [] for topic in rest}
        stamps_of: dict[str, list[int] | None] = {topic: [] for topic in rest}
        count = 0
        for raw in source.iter_messages(topics=rest):
            count += 1
            if count == 4096:
                bar.advance(count)
                count = 0
            kept = stamps_of[raw.topic]
            if kept is None:
                continue
            try:
                stamp = header_stamp_ns(source.deserialize(raw))
            except (MessageDecodeError, Exception):
                stamps_of[raw.topic] = None  # no header (or undecodable): nothing to reconcile
                continue
            logs[raw.topic].append(raw.log_time_ns)
            kept.append(stamp)
        order = file_log_times(source, rest)
        for topic in rest:
            kept = stamps_of[topic]
            file_log = order.get(topic)
            if kept:
                log_ns = np.asarray(logs[topic], dtype=np.int64)
                stamp_ns = np.asarray(kept, dtype=np.int64)
                log_ns, stamp_ns, known = in_file_order(log_ns, stamp_ns, file_log)
                out.extend(reconcile(topic, log_ns, stamp_ns, file_order=known))
            elif file_log is not None:
                out.extend(reconcile(topic, file_log, None))
    return out


def _step_scatter_s(values: npt.NDArray[np.float64]) -> float:
    """The mean distance of ``values`` from the best single step (a level, then another)."""
    best = float("inf")
    for b in range(1, len(values)):
        left, right = values[:b], values[b:]
        spread = float(
            np.abs(left - np.median(left)).sum() + np.abs(right - np.median(right)).sum()
        )
        best = min(best, spread / len(values))
    return best


# --- formatting ---------------------------------------------------------------------------------


def _s(seconds: float) -> str:
    return f"{seconds:.3f} s" if seconds >= 0.1 else _ms(seconds)


def _ms(seconds: float) -> str:
    if seconds >= 1:
        return f"{seconds:.3f} s"
    if seconds >= 1e-3:
        return f"{seconds * 1e3:.3g} ms"
    if seconds >= 1e-6:
        return f"{seconds * 1e6:.3g} us"
    return f"{seconds * 1e9:.0f} ns"


def _times(count: int) -> str:
    return "once" if count == 1 else f"{count} times"


def _signed(seconds: float) -> str:
    return f"{seconds:+.3f} s"
