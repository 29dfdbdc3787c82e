"""``extract_signals``: the profile's signals as tables, with the record of the data's integrity.

Two paths give the same rows. The fast path (:mod:`._fast`) reads whole topics without a
Python step per message: MCAP chunks through their message indexes, rosbag2 sqlite3 rows and
ROS 1 chunks, with the mapped fields decoded by numpy; it takes the topics and files it can
reproduce exactly and leaves the rest. The library path reads those in one pass over the
remaining mapped topics: each message is decoded once, however many signals read it, field
values go into preallocated per-column lists, and every signal's table is built once at the end,
so no array operation runs per message.

Integrity findings and the time they refer to:

- MISSING_TOPIC: a required signal's topic is absent or empty (interval: the recording span).
- DECODE_ERROR: per topic, messages that do not deserialise, lack a mapped field, or carry a
  type other than the profile's (interval: first to last failing message).
- GAP: a periodic signal silent for longer than ``gap_factor`` periods, counted on the log times
  of the rows its table holds, including the edges of the recording.
- DUPLICATE: per topic, stamps (the table's ``t_ns``: log time, or header stamp) that
  repeat.
- OUT_OF_ORDER, CLOCK_OFFSET, CLOCK_JUMP, ZERO_STAMP: per mapped topic, the reconciliation of
  its clocks (:func:`._clock.reconcile`): log times going backwards in file order, header
  stamps going backwards, the header stamps' offset, drift and jumps against log time, and
  unset (zero, 1970) header stamps. The header stamp is read for every mapped message whose
  type has one, whichever clock its signals use; the file order is known on the fast path for
  MCAP and ROS 1 (one connection per topic), and nowhere else (the libraries yield messages by
  log time, so no log time goes backwards there). The tables are sorted by their ``t_ns``
  whatever the file order.
- UNREADABLE: a topic from which fewer messages could be read than the recording's index lists.
- TRUNCATED / UNREADABLE with topic '': damage the reader met in the file itself.
- TYPE_CONFLICT: per mapped topic, a message definition the user gave (``types=``, the
  profile's ``types:``) whose fields differ from the one the recording carries, which is used
  (interval: the recording span).

A required signal whose topic carries a type defined nowhere (a custom type in a ROS 2 sqlite3
bag from Humble or earlier, without ``--types``) is refused with one line naming the topic and
the type: every reading of it would fail.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from safety_audit.errors import ConfigError, one_line
from safety_audit.profile import Profile, SignalSpec
from safety_audit.readers._clock import in_file_order, reconcile
from safety_audit.readers._decode import memory_budget, ros2_msgtype
from safety_audit.readers._fast import Request, TopicRows, file_log_times, read_fast
from safety_audit.readers._fields import (
    FieldError,
    Getter,
    compile_path,
    describe_failure,
    header_stamp_ns,
    leaf,
)
from safety_audit.readers._gaps import profile_gaps
from safety_audit.readers._open import open_log
from safety_audit.readers._progress import Progress
from safety_audit.readers._source import CAUSE_CHARS, LogSource, MessageDecodeError, read_error
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, RawMessage, Signals
from safety_audit.readers._usertypes import TypesArg, UserTypes, resolve_types
from safety_audit.tables import Table, distinct

__all__ = ["extract_signals"]

_NS_PER_S = 1_000_000_000
_KIND_ORDER = {kind: i for i, kind in enumerate(IntegrityKind)}
_INITIAL_CAPACITY = 64
_ACCESS_ERRORS = (AttributeError, IndexError, KeyError, TypeError, ValueError)
_PROGRESS_EVERY = 4096


@dataclass(frozen=True, slots=True)
class _Plan:
    """A signal's field paths, compiled once."""

    spec: SignalSpec
    msgtype: str
    columns: tuple[str, ...]
    paths: tuple[str, ...]
    getters: tuple[Getter, ...]


def _compile(profile: Profile) -> list[_Plan]:
    plans: list[_Plan] = []
    for name, spec in profile.signals.items():
        getters: list[Getter] = []
        for column, path in spec.fields.items():
            try:
                getters.append(compile_path(path))
            except ValueError as err:
                msg = f"{profile.source}: signals.{name}.fields.{column}: {err}"
                raise ConfigError(msg) from None
        plans.append(
            _Plan(
                spec=spec,
                msgtype=ros2_msgtype(spec.msgtype),
                columns=tuple(spec.fields),
                paths=tuple(spec.fields.values()),
                getters=tuple(getters),
            )
        )
    return plans


@dataclass(frozen=True, slots=True)
class _Rows:
    """A signal's rows once read, in the order the messages were logged.

    Attributes:
        log_ns: Log times. [ns]
        stamp_ns: The table's ``t_ns`` (the log times, or the header stamps).
        columns: One array per mapped field (float64, or object for text).
    """

    log_ns: npt.NDArray[np.int64]
    stamp_ns: npt.NDArray[np.int64]
    columns: tuple[npt.NDArray[np.float64] | npt.NDArray[np.object_], ...]

    @property
    def n(self) -> int:
        return len(self.log_ns)


class _Buffer:
    """Rows of one signal, in lists that double when full (library path).

    The lists are made for the expected count on the first row the library path adds, not
    before: a topic the fast path reads never holds them (8 bytes a row and a column).
    """

    __slots__ = (
        "capacity",
        "columns",
        "done",
        "expected",
        "header",
        "log_ns",
        "n",
        "plan",
        "stamp_ns",
    )

    def __init__(self, plan: _Plan, expected: int) -> None:
        self.plan = plan
        self.header = plan.spec.stamp == "header"
        self.expected = max(expected, _INITIAL_CAPACITY)
        self.capacity = 0
        self.n = 0
        self.log_ns: list[int] = []
        self.stamp_ns: list[int] = [] if self.header else self.log_ns
        self.columns: list[list[float | str]] = [[] for _ in plan.getters]
        self.done: _Rows | None = None

    def rows(self) -> _Rows:
        """The rows read (what the fast path adopted, or the lists turned into arrays)."""
        if self.done is None:
            n = self.n
            log_ns = np.asarray(self.log_ns[:n], dtype=np.int64)
            stamps = np.asarray(self.stamp_ns[:n], dtype=np.int64) if self.header else log_ns
            columns = tuple(_column(values[:n]) for values in self.columns)
            self.done = _Rows(log_ns, stamps, columns)
        return self.done

    def adopt(self, topic: TopicRows) -> None:
        """Take the rows the fast path read for this signal's topic."""
        stamps = topic.stamp_ns if self.header else topic.log_ns
        assert stamps is not None  # requested for header-stamped signals
        columns = tuple(topic.columns[path] for path in self.plan.paths)
        self.done = _Rows(topic.log_ns, stamps, columns)
        self.n = topic.read

    def _grow(self) -> None:
        extra = self.capacity or self.expected
        self.log_ns.extend([0] * extra)
        if self.header:
            self.stamp_ns.extend([0] * extra)
        for column in self.columns:
            column.extend([math.nan] * extra)
        self.capacity += extra

    def append(self, message: object, log_ns: int) -> str | None:
        """Add one message's row; return why it cannot be added, or None."""
        i = self.n
        if i == self.capacity:
            self._grow()
        getters = self.plan.getters
        columns = self.columns
        j = 0
        try:
            for j, get in enumerate(getters):  # j names the failing field
                columns[j][i] = leaf(get(message))
            j = len(getters)
            if self.header:
                self.stamp_ns[i] = header_stamp_ns(message)
        except FieldError as err:
            where = "header.stamp" if j == len(getters) else self.plan.paths[j]
            return f"signal {self.plan.spec.name!r}: field {where!r} {err}"
        except _ACCESS_ERRORS as err:
            where = "header.stamp" if j == len(getters) else self.plan.paths[j]
            return f"signal {self.plan.spec.name!r}: {describe_failure(where, err)}"
        self.log_ns[i] = log_ns
        self.n = i + 1
        return None


class _Topic:
    """What one pass learns about one mapped topic."""

    __slots__ = (
        "buffers",
        "clock",
        "clock_log",
        "clock_stamp",
        "fail_first_ns",
        "fail_last_ns",
        "failed",
        "first_error",
        "first_ns",
        "last_ns",
        "read",
    )

    def __init__(self, buffers: list[_Buffer]) -> None:
        self.buffers = buffers
        self.read = 0
        self.first_ns = 0
        self.last_ns = 0
        self.failed = 0
        self.first_error = ""
        self.fail_first_ns = 0
        self.fail_last_ns = 0
        self.clock = True  # header stamps read so far (library path), until one is missing
        self.clock_log = array("q")  # 8 bytes a message, not a Python int's 36
        self.clock_stamp = array("q")

    def note_stamp(self, message: object, log_ns: int) -> None:
        """Keep a decoded message's header stamp for the reconciliation (library path)."""
        try:
            self.clock_stamp.append(header_stamp_ns(message))
        except (FieldError, OverflowError, *_ACCESS_ERRORS):
            # No header on this topic (or a stamp past int64): nothing to reconcile.
            self.clock = False
            self.clock_log = array("q")
            self.clock_stamp = array("q")
            return
        self.clock_log.append(log_ns)

    def fail(self, log_ns: int, reason: str) -> None:
        if not self.failed:
            self.first_error = reason
            self.fail_first_ns = log_ns
        self.failed += 1
        self.fail_last_ns = log_ns


def extract_signals(
    path_or_source: LogSource | Path | str,
    profile: Profile,
    *,
    gap_factor: float = 5.0,
    progress: bool | None = None,
    fast: bool = True,
    max_memory_bytes: int | None = None,
    types: TypesArg = None,
) -> Signals:
    """Extract the profile's signals from a recording.

    Args:
        path_or_source: A recording path (opened and closed here) or an open ``LogSource``
            (left open).
        profile: Which topics and fields carry which signals.
        gap_factor: A periodic signal silent for more than this many periods has a GAP.
        progress: Draw a progress bar on stderr while reading: True always, False never, None
            (the default) when stderr is a terminal. It appears only for reads longer than
            half a second and is erased at the end.
        fast: Use the fast path where it applies (the default). False reads everything
            through the message libraries; the result is the same, only slower.
        max_memory_bytes: Memory budget for reading; one decompressed chunk or message may take
            an eighth of it, and a larger one is skipped as damage (an integrity finding).
            None: the budget in force (``memory_budget``; 1 GiB by default). [bytes]
        types: Message definitions for types the recording carries none of, with the
            profile's ``types:`` (these win over the profile's): parsed ``UserTypes``, or
            folders and files of ``.msg``/``.idl`` definitions (see
            :func:`safety_audit.readers.load_types`). A definition the recording carries wins;
            a given one that differs from it is a TYPE_CONFLICT finding. An open ``LogSource``
            decodes with the definitions ``open_log`` was given, and these must be the same.

    Returns:
        One table per signal found, and every integrity finding, sorted by (start_ns, kind,
        topic).

    Raises:
        LogReadError: The recording cannot be opened, or a required signal's topic carries a
            type whose definition is nowhere (not in the recording, rosbags' store of its
            distribution, nor the definitions given): one line naming the topic and the type.
        ConfigError: A field path in the profile is malformed, ``max_memory_bytes`` is
            below 16 MiB (or not an integer), or a message definition given cannot be read.
        ValueError: ``gap_factor`` is not a positive number.
    """
    if not (math.isfinite(gap_factor) and gap_factor > 0):
        msg = f"gap_factor must be a positive number, got {gap_factor!r}"
        raise ValueError(msg)
    plans = _compile(profile)
    user = resolve_types(profile.types, types)
    with memory_budget(max_memory_bytes):
        if isinstance(path_or_source, LogSource):
            _same_types(path_or_source, user)
            return _extract(path_or_source, plans, gap_factor, progress, fast)
        with open_log(path_or_source, types=user) as source:
            return _extract(source, plans, gap_factor, progress, fast)


def _same_types(source: LogSource, user: UserTypes | None) -> None:
    have = source.user_types
    if (have.digest if have else "") != (user.digest if user else ""):
        msg = (
            f"{source.path}: the recording was opened with other message definitions than "
            "the profile's types: and types= give; pass them to open_log(path, types=...)"
        )
        raise ConfigError(msg)


def _refuse_undefined(source: LogSource, states: Mapping[str, _Topic]) -> None:
    """Refuse a required signal whose topic's type has no definition anywhere (one line)."""
    for topic, state in states.items():
        msgtype = source.topics[topic][0]
        for buf in state.buffers:
            if not (buf.plan.spec.required and buf.plan.msgtype == msgtype):
                continue
            problem = source.missing_definition(topic, msgtype)
            if problem is not None:
                cause = f"signal {buf.plan.spec.name!r} on topic {topic!r}: {problem}"
                raise read_error(source.path, cause)


def _requests(states: Mapping[str, _Topic]) -> dict[str, Request]:
    out: dict[str, Request] = {}
    for topic, state in states.items():
        paths: dict[str, None] = {}
        for buf in state.buffers:
            paths.update(dict.fromkeys(buf.plan.paths))
        out[topic] = Request(
            msgtypes=frozenset(buf.plan.msgtype for buf in state.buffers),
            paths=tuple(paths),
            stamp=any(buf.header for buf in state.buffers),
            clock=True,
        )
    return out


def _extract(
    source: LogSource,
    plans: list[_Plan],
    gap_factor: float,
    progress: bool | None,
    fast: bool,
) -> Signals:
    present = source.topics
    states: dict[str, _Topic] = {}
    issues: list[IntegrityIssue] = []
    for plan in plans:
        topic = plan.spec.topic
        declared = present.get(topic)
        if declared is None or declared[1] == 0:
            if plan.spec.required:
                issues.append(_missing(source, plan, declared is not None))
            continue
        states.setdefault(topic, _Topic([])).buffers.append(_Buffer(plan, declared[1]))

    clocks: dict[str, _Clock] = {}
    if states:
        total = sum(present[topic][1] for topic in states)
        with Progress(total, f"reading {source.path.name}", progress) as bar:
            # The fast read first: an MCAP file's first chunks decompress while it builds the
            # decoders, which the refusal of an undefined type builds too (it then finds them
            # built). The library reads nothing before that refusal.
            done = read_fast(source, _requests(states), bar) if fast else {}
            _refuse_undefined(source, states)
            for topic, rows in done.items():
                clocks[topic] = _fast_clock(rows)
                state = states[topic]
                state.read = rows.read
                if rows.read:
                    state.first_ns = int(rows.log_ns[0])
                    state.last_ns = int(rows.log_ns[-1])
                for buf in state.buffers:
                    buf.adopt(rows)
            rest = {topic: state for topic, state in states.items() if topic not in done}
            if rest:
                _read(source, rest, bar)
            order = file_log_times(source, rest) if rest else {}
            for topic, state in rest.items():
                clocks[topic] = _library_clock(state, order.get(topic))

    for topic in states:  # the decoders built: a TYPE_CONFLICT is known for every topic read
        source.missing_definition(topic, present[topic][0])
    frames: dict[str, Table] = {}
    damaged = any(i.topic == "" for i in source.integrity)
    for topic, state in states.items():
        if state.failed:
            issues.append(_decode_issue(topic, state))
        declared_count = present[topic][1]
        if not damaged and state.read < declared_count:
            issues.append(_short_read(source, topic, state, declared_count))
        for buf in state.buffers:
            if buf.n == 0:
                continue
            frames[buf.plan.spec.name] = _frame(buf)
            issues.extend(_stamp_issues(topic, buf))
            if buf.plan.spec.period_s is not None:
                issues.extend(_gaps(source, topic, buf, gap_factor))
        issues.extend(_reconcile(topic, state, clocks[topic]))
    issues.extend(source.integrity)
    ordered = {p.spec.name: frames[p.spec.name] for p in plans if p.spec.name in frames}
    return Signals(
        path=source.path,
        format=source.format,
        start_ns=source.start_ns,
        end_ns=source.end_ns,
        frames=ordered,
        integrity=_sorted_unique(issues),
        topics=dict(source.topics),
    )


def _read(source: LogSource, states: Mapping[str, _Topic], bar: Progress) -> None:
    count = 0
    for raw in source.iter_messages(topics=states):
        state = states[raw.topic]
        log_ns = raw.log_time_ns
        if not state.read:
            state.first_ns = log_ns
        state.read += 1
        state.last_ns = log_ns
        failure = _rows(source, raw, state)
        if failure is not None:
            state.fail(log_ns, failure)
        count += 1
        if count == _PROGRESS_EVERY:
            bar.advance(count)
            count = 0


def _rows(source: LogSource, raw: RawMessage, state: _Topic) -> str | None:
    """Add the message's row to each buffer; return the first failure, if any."""
    failure: str | None = None
    message: object = None
    decoded = False
    for buf in state.buffers:
        expected = buf.plan.msgtype
        if raw.msgtype != expected:
            failure = failure or (
                f"topic carries {raw.msgtype or 'untyped messages'!r}, but signal "
                f"{buf.plan.spec.name!r} expects {expected!r}"
            )
            continue
        if not decoded:
            decoded = True
            try:
                message = source.deserialize(raw)
            except MessageDecodeError as err:
                return failure or f"cannot deserialise: {one_line(err, CAUSE_CHARS)}"
            if state.clock:
                state.note_stamp(message, raw.log_time_ns)
        problem = buf.append(message, raw.log_time_ns)
        if problem is not None:
            failure = failure or problem
    return failure


# --- tables -------------------------------------------------------------------------------


def _column(values: list[float | str]) -> npt.NDArray[np.float64] | npt.NDArray[np.object_]:
    if all(type(v) is float for v in values):
        return np.asarray(values, dtype=np.float64)
    column = np.empty(len(values), dtype=object)
    column[:] = values
    return column


def _frame(buf: _Buffer) -> Table:
    rows = buf.rows()
    n = rows.n
    stamps = rows.stamp_ns
    order: npt.NDArray[np.intp] | None = None
    if n > 1 and bool(np.any(stamps[1:] < stamps[:-1])):
        order = np.argsort(stamps, kind="stable")
        stamps = stamps[order]
    data: dict[str, npt.NDArray[Any]] = {}
    for name, values in zip(buf.plan.columns, rows.columns, strict=True):
        data[name] = values if order is None else values[order]
    return Table(stamps, data)


# --- integrity ------------------------------------------------------------------------------


def _missing(source: LogSource, plan: _Plan, declared: bool) -> IntegrityIssue:
    spec = plan.spec
    why = "has no messages on it" if declared else "does not have it"
    detail = (
        f"required signal {spec.name!r} needs topic {spec.topic!r} ({plan.msgtype}); "
        f"the recording {why}"
    )
    return IntegrityIssue(
        IntegrityKind.MISSING_TOPIC, spec.topic, source.start_ns, source.end_ns, detail
    )


def _decode_issue(topic: str, state: _Topic) -> IntegrityIssue:
    detail = (
        f"{state.failed} of {state.read} messages could not be used; "
        f"first error: {one_line(state.first_error, CAUSE_CHARS)}"
    )
    return IntegrityIssue(
        IntegrityKind.DECODE_ERROR, topic, state.fail_first_ns, state.fail_last_ns, detail
    )


def _short_read(source: LogSource, topic: str, state: _Topic, declared: int) -> IntegrityIssue:
    detail = (
        f"the recording's index lists {declared} messages on this topic, "
        f"but only {state.read} could be read"
    )
    start = state.last_ns if state.read else source.start_ns
    return IntegrityIssue(IntegrityKind.UNREADABLE, topic, start, source.end_ns, detail)


def _stamp_issues(topic: str, buf: _Buffer) -> list[IntegrityIssue]:
    """Repeated stamps of ``t_ns`` (stamps going backwards are the reconciliation's)."""
    rows = buf.rows()
    n = rows.n
    if n < 2:
        return []
    stamps = rows.stamp_ns
    log_ns = rows.log_ns
    which = "header" if buf.header else "log-time"
    order = np.argsort(stamps, kind="stable")
    ordered = stamps[order]
    same = ordered[1:] == ordered[:-1]
    repeats = order[1:][same]
    if not repeats.size:
        return []
    when = log_ns[repeats]
    values = int(distinct(ordered[1:][same]).size)
    detail = f"{repeats.size} of {n} {which} stamps repeat an earlier one ({values} values)"
    return [
        IntegrityIssue(
            IntegrityKind.DUPLICATE,
            topic,
            int(when.min()),
            int(when.max()),
            detail,
            size=float(repeats.size),
            unit="messages",
        )
    ]


@dataclass(frozen=True, slots=True)
class _Clock:
    """A topic's two clocks, message by message, for the reconciliation.

    Attributes:
        log_ns: Log times, in file order when ``file_order``, else in log-time order. [ns]
        stamp_ns: The header stamps of the same messages; None when the type has none. [ns]
        file_order: Whether ``log_ns`` is in file order.
    """

    log_ns: npt.NDArray[np.int64]
    stamp_ns: npt.NDArray[np.int64] | None
    file_order: bool


def _fast_clock(rows: TopicRows) -> _Clock:
    where = rows.file_rows
    log_ns = rows.log_ns if where is None else rows.log_ns[where]
    stamps = rows.stamp_ns
    if stamps is not None and where is not None:
        stamps = stamps[where]
    return _Clock(log_ns, stamps, rows.file_known)


def _library_clock(state: _Topic, file_log: npt.NDArray[np.int64] | None) -> _Clock:
    """The library's messages (by log time) put back in file order where it is known."""
    if state.clock and state.clock_log:
        log_ns = np.frombuffer(state.clock_log, dtype=np.int64).copy()
        stamps = np.frombuffer(state.clock_stamp, dtype=np.int64).copy()
        return _Clock(*in_file_order(log_ns, stamps, file_log))
    if file_log is not None:
        return _Clock(file_log, None, file_order=True)  # no header: the log order only
    return _Clock(np.empty(0, dtype=np.int64), None, file_order=False)


def _reconcile(topic: str, state: _Topic, clock: _Clock) -> list[IntegrityIssue]:
    specs = [buf.plan.spec for buf in state.buffers]
    periods = [spec.period_s for spec in specs if spec.period_s is not None]
    uses: list[str] = []
    for stamp, label in (("log", "log time"), ("header", "the header stamp")):
        names = [repr(spec.name) for spec in specs if spec.stamp == stamp]
        if names:
            uses.append(f"{', '.join(names)} {'uses' if len(names) == 1 else 'use'} {label}")
    note = "signal " + "; ".join(uses) if uses else ""
    return reconcile(
        topic,
        clock.log_ns,
        clock.stamp_ns,
        min(periods) if periods else None,
        file_order=clock.file_order,
        clock_note=note,
    )


def _gaps(source: LogSource, topic: str, buf: _Buffer, gap_factor: float) -> list[IntegrityIssue]:
    """The GAP records of a periodic signal: the rule ``info --profile`` applies too."""
    assert buf.plan.spec.period_s is not None  # only periodic signals come here
    log_ns = buf.rows().log_ns
    return profile_gaps(topic, buf.plan.spec, log_ns, source.start_ns, source.end_ns, gap_factor)


def _sorted_unique(issues: list[IntegrityIssue]) -> tuple[IntegrityIssue, ...]:
    seen: set[tuple[IntegrityKind, str, int, int]] = set()
    once: set[tuple[IntegrityKind, str, str]] = set()
    kept: list[IntegrityIssue] = []
    for issue in issues:
        key = (issue.kind, issue.topic, issue.start_ns, issue.end_ns)
        per_topic = issue.kind is IntegrityKind.DUPLICATE  # once per topic, not per signal
        if key in seen or (per_topic and (issue.kind, issue.topic, issue.detail) in once):
            continue
        seen.add(key)
        if per_topic:
            once.add((issue.kind, issue.topic, issue.detail))
        kept.append(issue)
    kept.sort(key=lambda i: (i.start_ns, _KIND_ORDER[i.kind], i.topic))
    return tuple(kept)
