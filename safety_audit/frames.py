"""An audit's results as pandas DataFrames, for a notebook: `AuditResult.frames`.

Every frame has the same time axis: the index ``t_s``, seconds since the recording's first
message (log time), and the column ``t_ns``, the same instant as the recording's own
nanoseconds (what a reader or Foxglove shows). The frames read the results the audit already
holds, the signals, the score timeline, the supervisor's replay and the detection, and never
score again. Missing data stays missing: an UNKNOWN score or a skill that never ran is NaN
with level ``UNKNOWN`` or ``NOT_RUN``, never 0 or ``HIGH``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pandas as pd
from pandas.api.extensions import ExtensionArray

from safety_audit.model.score import Level

if TYPE_CHECKING:
    from safety_audit.pipeline import AuditResult

__all__ = ["NOT_RUN", "UNKNOWN", "Frames", "frames"]

UNKNOWN = "UNKNOWN"
"""The level of a score that could not be assessed (inputs missing or stale)."""
NOT_RUN = "NOT_RUN"
"""The level of a skill that never ran: no score, no level."""


@dataclass(frozen=True, slots=True)
class Frames:
    """An audit's results as DataFrames, each indexed by ``t_s`` with a ``t_ns`` column.

    The score frames (``primitives``, ``skills``, ``levels``, ``tasks``) are step functions on
    the score timeline's change points: row k holds from its ``t_s`` until the next row's (the
    last until the recording's end), so plot them with ``drawstyle="steps-post"``. The
    interval frames (``modes``, ``faults``, ``unknown``) have one row per interval, indexed by
    its start, with its end in ``end_t_s`` and ``end_ns`` (a fault's ``cleared_t_s`` and
    ``cleared_ns``).

    Attributes:
        signals: Signal name (``gps``, ``odom``...) to its samples: one column per field of the
            profile, ``t_ns`` the sample's time (log time, or the header stamp where the
            profile asks for it). [ns]
        primitives: R of every ``skill.primitive`` (``goto.line``); NaN where UNKNOWN or where
            its skill never ran.
        skills: R of every skill, the max over its primitives; NaN where UNKNOWN or never run.
        levels: The level name of every skill's R (``HIGH``... ``FATAL``, ``UNKNOWN``, or
            ``NOT_RUN`` for a skill that never ran).
        tasks: S of every task, the sum of its essential skills' R; NaN throughout for a task
            none of whose skills was assessed (an S of 0 on no data is no score).
        modes: The supervisor's mode of every task over time: ``task``, ``mode`` (its name),
            ``end_t_s``, ``end_ns``, and ``assessed`` (False where the replay ran on no
            assessed score: a ``NORMAL`` there is not safety).
        faults: One row per fault record, indexed by when it was raised: ``id``, ``skill``,
            ``primitive``, ``rule``, ``persistence``, ``source``, ``chi``, ``score`` and
            ``level`` at the fault's worst, ``cleared_t_s``/``cleared_ns`` (missing while
            still active at the end), ``permanent_t_s``/``permanent_ns`` (when an intermittent
            fault turned permanent), ``unit``, ``episode`` and ``evidence`` (a dict).
        unknown: One row per UNKNOWN interval: ``skill``, ``primitive``, ``end_t_s``,
            ``end_ns`` and ``reason`` (which input was missing or stale).
    """

    signals: Mapping[str, pd.DataFrame]
    primitives: pd.DataFrame
    skills: pd.DataFrame
    levels: pd.DataFrame
    tasks: pd.DataFrame
    modes: pd.DataFrame
    faults: pd.DataFrame
    unknown: pd.DataFrame


def _seconds(t_ns: npt.ArrayLike, start_ns: int) -> pd.Index:
    offsets = np.asarray(t_ns, dtype=np.int64) - np.int64(start_ns)
    return pd.Index(offsets / 1e9, dtype=np.float64, name="t_s")


def _timed(
    t_ns: npt.ArrayLike, start_ns: int, columns: Mapping[str, object] | pd.DataFrame
) -> pd.DataFrame:
    """A frame indexed by ``t_s`` with ``t_ns`` first, then ``columns`` in their order."""
    stamps = np.asarray(t_ns, dtype=np.int64)
    index = _seconds(stamps, start_ns)
    out = pd.DataFrame({"t_ns": stamps}, index=index)
    body = pd.DataFrame(columns) if isinstance(columns, Mapping) else columns
    body = body.set_axis(index, axis="index")  # positions, not labels: rows are in order
    return pd.concat([out, body], axis="columns")


def _nullable_ns(values: Sequence[int | None]) -> ExtensionArray:
    """Integers with missing values: pandas' nullable ``Int64`` (NaN would turn them float)."""
    return pd.array(values, dtype="Int64")


def _nullable_s(values: Sequence[int | None], start_ns: int) -> list[float]:
    return [np.nan if v is None else (v - start_ns) / 1e9 for v in values]


def frames(result: AuditResult) -> Frames:
    """Return an audit's results as DataFrames (see `Frames`).

    Args:
        result: The audit result.
    """
    start = result.recording.start_ns
    scores = result.scores
    grid = np.asarray(scores.t_ns, dtype=np.int64)
    ran = scores.ran
    assessed = scores.assessed

    primitives: dict[str, npt.NDArray[np.float64]] = {}
    for name, values in scores.primitives.items():
        column = np.array(values, dtype=np.float64, copy=True)
        if name.partition(".")[0] not in ran:
            column[:] = np.nan
        primitives[name] = column
    skills: dict[str, npt.NDArray[np.float64]] = {}
    levels: dict[str, list[str]] = {}
    names = [Level(code).name for code in range(len(Level))]
    for skill in result.profile.skill_order():
        if skill not in ran:
            skills[skill] = np.full(len(grid), np.nan)
            levels[skill] = [NOT_RUN] * len(grid)
            continue
        skills[skill] = np.array(scores.skills[skill], dtype=np.float64, copy=True)
        codes = np.asarray(scores.level_codes[skill], dtype=np.int64)
        levels[skill] = [UNKNOWN if c < 0 else names[c] for c in codes.tolist()]
    tasks: dict[str, npt.NDArray[np.float64]] = {}
    for task in result.profile.tasks:
        if task.name not in scores.tasks.columns:
            continue
        column = np.array(scores.tasks[task.name], dtype=np.float64, copy=True)
        if not any(s in assessed for s in task.skills):
            column[:] = np.nan
        tasks[task.name] = column

    return Frames(
        signals={
            name: _timed(table.t_ns, start, table.to_pandas().reset_index(drop=True))
            for name, table in result.signals.frames.items()
        },
        primitives=_timed(
            grid,
            start,
            pd.DataFrame(primitives, index=pd.RangeIndex(len(grid)), columns=[*primitives]),
        ),
        skills=_timed(grid, start, skills),
        levels=_timed(grid, start, {k: pd.Series(v, dtype=object) for k, v in levels.items()}),
        tasks=_timed(grid, start, tasks),
        modes=_modes(result),
        faults=_faults(result),
        unknown=_unknown(result),
    )


def _modes(result: AuditResult) -> pd.DataFrame:
    start, end = result.recording.start_ns, result.recording.end_ns
    assessed = result.scores.assessed
    specs = {task.name: task for task in result.profile.tasks}
    rows: list[tuple[int, int, str, str, bool]] = []
    for replay in result.replay.tasks:
        spec = specs.get(replay.task)
        on_data = spec is not None and any(s in assessed for s in spec.skills)
        on_data = on_data and not result.verdict.nothing_assessed
        rows += [(a, b, replay.task, mode.name, on_data) for a, b, mode in replay.modes(start, end)]
    return _timed(
        [r[0] for r in rows],
        start,
        {
            "task": pd.Series([r[2] for r in rows], dtype=object),
            "mode": pd.Series([r[3] for r in rows], dtype=object),
            "end_t_s": pd.Series([(r[1] - start) / 1e9 for r in rows], dtype=np.float64),
            "end_ns": pd.Series([r[1] for r in rows], dtype=np.int64),
            "assessed": pd.Series([r[4] for r in rows], dtype=bool),
        },
    )


def _faults(result: AuditResult) -> pd.DataFrame:
    start = result.recording.start_ns
    records = result.detection.faults
    peaks = result.scores.fault_peaks
    cleared = [f.cleared_ns for f in records]
    permanent = [f.permanent_ns for f in records]
    return _timed(
        [f.raised_ns for f in records],
        start,
        {
            "id": pd.Series([f.id for f in records], dtype=object),
            "skill": pd.Series([f.skill for f in records], dtype=object),
            "primitive": pd.Series([f.primitive for f in records], dtype=object),
            "rule": pd.Series([f.rule for f in records], dtype=object),
            "persistence": pd.Series([f.persistence.name for f in records], dtype=object),
            "source": pd.Series([f.source.value for f in records], dtype=object),
            # At the fault's worst, as the model scored it; missing for a primitive the
            # profile does not have.
            "chi": _nullable_ns([None if p is None else int(p.availability) for p in peaks]),
            "score": pd.Series(
                [np.nan if p is None else float(p.score) for p in peaks], dtype=np.float64
            ),
            "level": pd.Series(
                [UNKNOWN if p is None else p.level.name for p in peaks], dtype=object
            ),
            "cleared_t_s": pd.Series(_nullable_s(cleared, start), dtype=np.float64),
            "cleared_ns": _nullable_ns(cleared),
            "permanent_t_s": pd.Series(_nullable_s(permanent, start), dtype=np.float64),
            "permanent_ns": _nullable_ns(permanent),
            "unit": pd.Series([f.unit for f in records], dtype=object),
            "episode": pd.Series([f.episode for f in records], dtype=np.int64),
            "evidence": pd.Series([dict(f.evidence) for f in records], dtype=object),
        },
    )


def _unknown(result: AuditResult) -> pd.DataFrame:
    start = result.recording.start_ns
    spans = sorted(
        result.detection.unknown,
        key=lambda u: (u.start_ns, u.skill, u.primitive, u.end_ns, u.reason),
    )
    return _timed(
        [u.start_ns for u in spans],
        start,
        {
            "skill": pd.Series([u.skill for u in spans], dtype=object),
            "primitive": pd.Series([u.primitive for u in spans], dtype=object),
            "end_t_s": pd.Series([(u.end_ns - start) / 1e9 for u in spans], dtype=np.float64),
            "end_ns": pd.Series([u.end_ns for u in spans], dtype=np.int64),
            "reason": pd.Series([u.reason for u in spans], dtype=object),
        },
    )
