"""The fleet's history, read from the database: rates over time, per robot and primitive.

A **configuration** is one tool version with one profile (its SHA-256, overrides included):
the same recordings audited under two configurations are two histories, never pooled, so a
profile change shows as a change between them, not as doubled episodes. Within a
configuration each robot's missions are ordered by recording start time (then path).

The rate of a primitive is its fault episodes per hour of **assessed** skill time: the skill's
running time less the time the primitive was UNKNOWN (a window where a fault could not be
seen does not dilute the rate; a database row from schema 1, with no UNKNOWN time recorded,
uses the running time and says so).

Two change tests (`safety_audit.fleet._change`) flag a rate that departs from its history:

- **recent**: within one robot's configuration, the last ``recent`` missions (by default a
  quarter of them, at least one) against all the missions before them; not made where the
  first recent mission started no later than the last baseline one (recordings of one start
  time have no order, and the path order is no history);
- **configuration**: each configuration against the one audited before it (by first audit
  time), over the same robot and primitive, so a regression after a software or profile change
  is visible.
"""

from __future__ import annotations

import itertools
import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from safety_audit.fleet._change import ALPHA, ChangeTest, poisson_change
from safety_audit.fleet._db import connect_read
from safety_audit.fleet._schema import SCHEMA_VERSION

__all__ = [
    "BY_CHOICES",
    "LEVEL_RANK",
    "Config",
    "FleetHistory",
    "MissionView",
    "PrimitiveHistory",
    "RatePoint",
    "RobotSummary",
    "fleet_history",
]

BY_CHOICES = ("week", "mission")
"""How the rate series are grouped: by ISO week of the recording's start, or per mission."""

LEVEL_RANK = {"HIGH": 1, "MEDIUM": 2, "WEAK": 3, "SERIOUS": 4, "UNKNOWN": 5, "FATAL": 6}
"""How bad a worst level is, for the worst missions (missing data ranks just below FATAL)."""

WORST_SHOWN = 10
"""Missions the worst-missions table lists."""


@dataclass(frozen=True, slots=True)
class Config:
    """A tool version with a profile.

    Attributes:
        tool_version: safety-audit's version.
        profile_sha256: The profile's SHA-256 (overrides included).
        profile_name: The profile's name.
        overrides: The overrides, as recorded (JSON text).
        first_run_at: The earliest audit under it (ISO 8601), or None.
    """

    tool_version: str
    profile_sha256: str
    profile_name: str
    overrides: str
    first_run_at: str | None

    @property
    def label(self) -> str:
        """``<tool version> / <profile name> <first 8 hex digits>``."""
        return f"{self.tool_version} / {self.profile_name} {self.profile_sha256[:8]}"


@dataclass(frozen=True, slots=True)
class MissionView:
    """One audit, as the history shows it.

    Attributes:
        robot: The robot.
        config: The configuration's label.
        path: The recording.
        sha256: The recording's SHA-256.
        start_utc: Its start (ISO 8601 UTC), or None.
        duration_s: Its duration, or None. [s]
        aborted: Whether it would have aborted, or None (nothing assessed).
        abort_reason: The abort's guard, or None.
        worst_level: The worst level (``UNKNOWN`` for missing data).
        episodes: Fault episodes over every primitive.
        fault_mode_entries: Entries into Fault Mode.
        unknown_s: UNKNOWN time, or None (not recorded: schema 1). [s]
    """

    robot: str
    config: str
    path: str
    sha256: str
    start_utc: str | None
    duration_s: float | None
    aborted: bool | None
    abort_reason: str | None
    worst_level: str
    episodes: int
    fault_mode_entries: int
    unknown_s: float | None


@dataclass(frozen=True, slots=True)
class RatePoint:
    """Episodes in one period (a week, or a mission).

    Attributes:
        period: ``2026-W23``, or the mission's index and file name.
        missions: Missions in it.
        episodes: Fault episodes.
        hours: Assessed skill time. [h]
    """

    period: str
    missions: int
    episodes: int
    hours: float

    @property
    def rate_per_h(self) -> float | None:
        """Episodes per hour, or None without assessed time. [1/h]."""
        return self.episodes / self.hours if self.hours > 0 else None


@dataclass(frozen=True, slots=True)
class PrimitiveHistory:
    """One primitive of one robot under one configuration.

    Attributes:
        robot: The robot.
        config: The configuration's label.
        skill: Skill.
        primitive: Primitive.
        missions: Missions in which the skill ran.
        episodes: Fault episodes over them.
        hours: Assessed skill time over them. [h]
        unknown_h: UNKNOWN time over them. [h]
        unknown_recorded: False where a row (schema 1) has no UNKNOWN time.
        persistence_h: Time in each persistence (``INTERMITTENT``, ``PERMANENT``). [h]
        series: The rate per period.
        recent: The recent window against the missions before it, or None (one mission).
    """

    robot: str
    config: str
    skill: str
    primitive: str
    missions: int
    episodes: int
    hours: float
    unknown_h: float
    unknown_recorded: bool
    persistence_h: tuple[tuple[str, float], ...]
    series: tuple[RatePoint, ...]
    recent: ChangeTest | None

    @property
    def rate_per_h(self) -> float | None:
        """Episodes per hour over the whole history, or None. [1/h]."""
        return self.episodes / self.hours if self.hours > 0 else None


@dataclass(frozen=True, slots=True)
class RobotSummary:
    """One robot under one configuration.

    Attributes:
        robot: The robot.
        config: The configuration's label.
        missions: Missions audited.
        assessed: Missions with something assessed.
        aborted: Missions that would have aborted.
        fault_mode_missions: Missions that entered Fault Mode.
        fault_mode_entries: Entries into Fault Mode.
        mission_h: Recording time. [h]
        unknown_h: UNKNOWN time (recorded rows only). [h]
    """

    robot: str
    config: str
    missions: int
    assessed: int
    aborted: int
    fault_mode_missions: int
    fault_mode_entries: int
    mission_h: float
    unknown_h: float

    @property
    def abort_rate(self) -> float | None:
        """Aborted missions over missions with something assessed, or None."""
        return self.aborted / self.assessed if self.assessed else None

    @property
    def fault_mode_rate(self) -> float | None:
        """Missions that entered Fault Mode over missions assessed, or None."""
        return self.fault_mode_missions / self.assessed if self.assessed else None


@dataclass(frozen=True, slots=True)
class ConfigChange:
    """A primitive's rate under one configuration against the one before it.

    Attributes:
        robot: The robot.
        skill: Skill.
        primitive: Primitive.
        test: The change test (``baseline``, ``recent`` are the configurations' labels).
    """

    robot: str
    skill: str
    primitive: str
    test: ChangeTest


@dataclass(frozen=True, slots=True)
class FleetHistory:
    """Everything ``fleet report`` shows.

    Attributes:
        database: The database's path.
        schema_version: Its schema version.
        by: ``week`` or ``mission``.
        alpha: Significance level of the flags.
        recent: Missions in the recent window, or None (a quarter of each history).
        audits: Audits recorded.
        configs: The configurations, in order of first audit.
        robots: Per robot and configuration.
        primitives: Per robot, configuration and primitive.
        config_changes: Each configuration against the one before it.
        worst: The worst missions, worst first.
    """

    database: str
    schema_version: int
    by: str
    alpha: float
    recent: int | None
    audits: int
    configs: tuple[Config, ...]
    robots: tuple[RobotSummary, ...]
    primitives: tuple[PrimitiveHistory, ...]
    config_changes: tuple[ConfigChange, ...]
    worst: tuple[MissionView, ...]

    @property
    def tests_made(self) -> int:
        """How many change tests could be made (0: the history cannot tell of any change)."""
        return sum(p.recent is not None for p in self.primitives) + len(self.config_changes)

    @property
    def flags(self) -> tuple[tuple[str, str, ChangeTest], ...]:
        """Every flagged change test as (robot, ``skill.primitive``, test).

        The recent windows' first, then the configurations'.
        """
        recent = [
            (p.robot, f"{p.skill}.{p.primitive}", p.recent)
            for p in self.primitives
            if p.recent is not None and p.recent.flagged
        ]
        changed = [
            (c.robot, f"{c.skill}.{c.primitive}", c.test)
            for c in self.config_changes
            if c.test.flagged
        ]
        return (*recent, *changed)


def iso_week(start_ns: int | None) -> str:
    """The ISO week of a start time (``2026-W23``), or ``unknown``."""
    if start_ns is None:
        return "unknown"
    year, week, _ = datetime.fromtimestamp(start_ns // 1_000_000_000, UTC).isocalendar()
    return f"{year}-W{week:02d}"


def utc_text(start_ns: int | None) -> str | None:
    """A start time as ISO 8601 UTC text, to the second, or None."""
    if start_ns is None:
        return None
    stamp = datetime.fromtimestamp(start_ns // 1_000_000_000, UTC)
    return stamp.isoformat().replace("+00:00", "Z")


def _name(path: str) -> str:
    return path.rstrip("/").rsplit("/", 1)[-1] or path


def fleet_history(
    path: Path | str, *, by: str = "week", recent: int | None = None, alpha: float = ALPHA
) -> FleetHistory:
    """Read the fleet database and compute its trends and change flags.

    Args:
        path: The fleet database.
        by: ``week`` or ``mission``: how each rate series is grouped.
        recent: Missions in each history's recent window; None: a quarter (at least one).
        alpha: Significance level of a change flag, ``0 < alpha < 1``.

    Raises:
        FleetDBError: The database cannot be read (see `connect_read`).
        ValueError: ``by``, ``recent`` or ``alpha`` out of range.
    """
    if by not in BY_CHOICES:
        msg = f"by must be one of {', '.join(BY_CHOICES)}, got {by!r}"
        raise ValueError(msg)
    if recent is not None and recent < 1:
        msg = f"recent must be at least 1, got {recent}"
        raise ValueError(msg)
    if not 0.0 < alpha < 1.0:
        msg = f"alpha must be in (0, 1), got {alpha}"
        raise ValueError(msg)
    conn = connect_read(path)
    try:
        return _history(conn, str(path), by, recent, alpha)
    except sqlite3.DatabaseError as err:
        from safety_audit.fleet._db import FleetDBRefusedError  # noqa: PLC0415

        raise FleetDBRefusedError(f"fleet database {str(path)!r}: corrupt: {err}") from None
    finally:
        conn.close()


def _configs(conn: sqlite3.Connection) -> list[Config]:
    rows = conn.execute(
        "SELECT tool_version, profile_sha256, MIN(COALESCE(profile_name, '')) AS name, "
        "MIN(overrides) AS overrides, MIN(run_at) AS first, MIN(id) AS first_id FROM audits "
        "GROUP BY tool_version, profile_sha256 ORDER BY first, first_id"
    ).fetchall()
    return [Config(r[0], r[1], r[2], r[3], r[4]) for r in rows]


def _history(
    conn: sqlite3.Connection, path: str, by: str, recent: int | None, alpha: float
) -> FleetHistory:
    configs = _configs(conn)
    label = {(c.tool_version, c.profile_sha256): c.label for c in configs}
    audits = conn.execute(
        "SELECT a.*, (SELECT COALESCE(SUM(episodes), 0) FROM primitives p "
        "WHERE p.audit_id = a.id) AS episodes FROM audits a "
        "ORDER BY robot, start_ns, path, id"
    ).fetchall()
    missions = [
        (
            a,
            MissionView(
                robot=a["robot"],
                config=label[(a["tool_version"], a["profile_sha256"])],
                path=a["path"],
                sha256=a["recording_sha256"],
                start_utc=utc_text(a["start_ns"]),
                duration_s=a["duration_s"],
                aborted=None if a["aborted"] is None else bool(a["aborted"]),
                abort_reason=a["abort_reason"],
                worst_level=a["worst_level"],
                episodes=int(a["episodes"]),
                fault_mode_entries=int(a["fault_mode_entries"]),
                unknown_s=a["unknown_s"],
            ),
        )
        for a in audits
    ]
    robots = _robots(missions, [c.label for c in configs])
    primitives = _primitives(conn, label, by, recent, alpha)
    changes = _config_changes(conn, configs, alpha)
    worst = sorted(
        (m for _, m in missions),
        key=lambda m: (
            -(m.aborted is True),
            -LEVEL_RANK.get(m.worst_level, 5),
            -m.episodes,
            m.path,
        ),
    )[:WORST_SHOWN]
    return FleetHistory(
        database=path,
        schema_version=SCHEMA_VERSION,
        by=by,
        alpha=alpha,
        recent=recent,
        audits=len(audits),
        configs=tuple(configs),
        robots=robots,
        primitives=primitives,
        config_changes=changes,
        worst=tuple(worst),
    )


def _robots(
    missions: Sequence[tuple[sqlite3.Row, MissionView]], order: Sequence[str]
) -> tuple[RobotSummary, ...]:
    groups: dict[tuple[str, str], list[tuple[sqlite3.Row, MissionView]]] = {}
    for a, m in missions:
        groups.setdefault((m.robot, m.config), []).append((a, m))
    out = []
    rank = {label: i for i, label in enumerate(order)}
    for (robot, config), items in sorted(groups.items(), key=lambda g: (g[0][0], rank[g[0][1]])):
        assessed = [(a, m) for a, m in items if not a["nothing_assessed"] or m.aborted]
        out.append(
            RobotSummary(
                robot=robot,
                config=config,
                missions=len(items),
                assessed=len(assessed),
                aborted=sum(1 for _, m in assessed if m.aborted),
                fault_mode_missions=sum(1 for _, m in assessed if m.fault_mode_entries > 0),
                fault_mode_entries=sum(m.fault_mode_entries for _, m in items),
                mission_h=sum(m.duration_s or 0.0 for _, m in items) / 3600.0,
                unknown_h=sum(m.unknown_s or 0.0 for _, m in items) / 3600.0,
            )
        )
    return tuple(out)


_PRIMITIVE_ROWS = (
    "SELECT a.id, a.robot, a.tool_version, a.profile_sha256, a.start_ns, a.path, "
    "p.skill, p.primitive, p.episodes, p.skill_s, p.unknown_s "
    "FROM primitives p JOIN audits a ON a.id = p.audit_id "
    "WHERE p.skill_s > 0 ORDER BY a.robot, a.start_ns, a.path, a.id"
)


def _assessed_h(skill_s: float, unknown_s: float | None) -> float:
    """Assessed skill time: running time less UNKNOWN time (none recorded: running time). [h]."""
    return max(skill_s - (unknown_s or 0.0), 0.0) / 3600.0


def _primitives(
    conn: sqlite3.Connection,
    label: dict[tuple[str, str], str],
    by: str,
    recent: int | None,
    alpha: float,
) -> tuple[PrimitiveHistory, ...]:
    persistence: dict[tuple[int, str, str], dict[str, float]] = {}
    for r in conn.execute(
        "SELECT audit_id, skill, primitive, persistence, time_s FROM persistence"
    ):
        persistence.setdefault((r[0], r[1], r[2]), {})[r[3]] = float(r[4])
    groups: dict[tuple[str, str, str, str], list[sqlite3.Row]] = {}
    for r in conn.execute(_PRIMITIVE_ROWS):
        key = (
            r["robot"],
            label[(r["tool_version"], r["profile_sha256"])],
            r["skill"],
            r["primitive"],
        )
        groups.setdefault(key, []).append(r)
    out = []
    rank = {name: i for i, name in enumerate(dict.fromkeys(label.values()))}
    ordered = sorted(groups.items(), key=lambda g: (g[0][0], rank[g[0][1]], g[0][2], g[0][3]))
    for (robot, config, skill, prim), rows in ordered:
        series: dict[str, list[tuple[int, float]]] = {}
        for i, r in enumerate(rows):
            period = iso_week(r["start_ns"]) if by == "week" else f"{i + 1}. {_name(r['path'])}"
            series.setdefault(period, []).append(
                (int(r["episodes"]), _assessed_h(r["skill_s"], r["unknown_s"]))
            )
        points = tuple(
            RatePoint(period, len(v), sum(n for n, _ in v), sum(h for _, h in v))
            for period, v in series.items()
        )
        per_h: dict[str, float] = {}
        for r in rows:
            for kind, seconds in persistence.get((r["id"], skill, prim), {}).items():
                per_h[kind] = per_h.get(kind, 0.0) + seconds / 3600.0
        out.append(
            PrimitiveHistory(
                robot=robot,
                config=config,
                skill=skill,
                primitive=prim,
                missions=len(rows),
                episodes=sum(int(r["episodes"]) for r in rows),
                hours=sum(_assessed_h(r["skill_s"], r["unknown_s"]) for r in rows),
                unknown_h=sum((r["unknown_s"] or 0.0) for r in rows) / 3600.0,
                unknown_recorded=all(r["unknown_s"] is not None for r in rows),
                persistence_h=tuple(sorted(per_h.items())),
                series=points,
                recent=_recent_test(rows, recent, alpha),
            )
        )
    return tuple(out)


def _recent_test(
    rows: Sequence[sqlite3.Row], recent: int | None, alpha: float
) -> ChangeTest | None:
    """The last missions against those before them; None for a history of one mission."""
    n = len(rows)
    if n < 2:
        return None
    k = recent if recent is not None else max(1, n // 4)
    k = min(k, n - 1)
    base, last = rows[: n - k], rows[n - k :]
    if base[-1]["start_ns"] is None or last[0]["start_ns"] is None:
        return None  # no start time: no order in time
    if last[0]["start_ns"] <= base[-1]["start_ns"]:
        return None  # the windows share a start time: "recent" would be the path order

    def window(items: Sequence[sqlite3.Row], first: int) -> tuple[str, int, float]:
        span = (
            f"mission {first}" if len(items) == 1 else f"missions {first}-{first + len(items) - 1}"
        )
        episodes = sum(int(r["episodes"]) for r in items)
        return span, episodes, sum(_assessed_h(r["skill_s"], r["unknown_s"]) for r in items)

    return poisson_change(window(base, 1), window(last, n - k + 1), alpha)


def _config_changes(
    conn: sqlite3.Connection, configs: Sequence[Config], alpha: float
) -> tuple[ConfigChange, ...]:
    """Each configuration against the one before it, per robot and primitive."""
    totals: dict[tuple[str, str, str, str, str], tuple[int, float]] = {}
    for r in conn.execute(_PRIMITIVE_ROWS):
        key = (r["robot"], r["skill"], r["primitive"], r["tool_version"], r["profile_sha256"])
        n, h = totals.get(key, (0, 0.0))
        totals[key] = (n + int(r["episodes"]), h + _assessed_h(r["skill_s"], r["unknown_s"]))
    subjects = sorted({k[:3] for k in totals})
    out = []
    for robot, skill, prim in subjects:
        seen = [
            c for c in configs if (robot, skill, prim, c.tool_version, c.profile_sha256) in totals
        ]
        for before, after in itertools.pairwise(seen):
            nb, hb = totals[(robot, skill, prim, before.tool_version, before.profile_sha256)]
            na, ha = totals[(robot, skill, prim, after.tool_version, after.profile_sha256)]
            test = poisson_change((before.label, nb, hb), (after.label, na, ha), alpha)
            out.append(ConfigChange(robot, skill, prim, test))
    return tuple(out)
