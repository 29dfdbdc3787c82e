"""The occurrence level each primitive's fleet history supports, as a profile overlay.

A primitive's episodes are pooled over the fleet's missions and divided by the pooled assessed
skill time (running time less UNKNOWN time); the rate maps onto the four levels by the
profile's ``model.occurrence_rates_per_h`` (the model's `level_of_rate`), as one recording's
observed occurrence does. Each recording counts once: where it was audited under several
configurations, its latest audit is taken. A primitive whose skill never ran gets no level
(nothing was observed), and is listed as such.

The overlay is YAML of ``<skill>.<primitive>.occurrence: <level 1-4>`` key paths, which
``--overrides`` reads, with the counts behind each level in its comments.
"""

from __future__ import annotations

import re
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.domains import Occurrence
from safety_audit.fleet._db import FleetDBRefusedError, connect_read

if TYPE_CHECKING:
    from safety_audit.profile import Profile

__all__ = ["FleetOccurrence", "OccurrenceRow", "fleet_occurrence", "overlay_yaml"]

_NAME = re.compile(r"[a-z][a-z0-9_]{0,63}")
"""A skill or primitive id as profiles spell them (a database could hold anything)."""


@dataclass(frozen=True, slots=True)
class OccurrenceRow:
    """One primitive over the fleet.

    Attributes:
        skill: Skill.
        primitive: Primitive.
        missions: Recordings in which the skill ran.
        episodes: Fault episodes over them.
        skill_h: Running time. [h]
        unknown_h: UNKNOWN time. [h]
        assessed_h: ``skill_h - unknown_h``, the exposure of the rate. [h]
        declared: The profile's declared level.
        level: The level the fleet's rate supports, or None (the skill never ran).
    """

    skill: str
    primitive: str
    missions: int
    episodes: int
    skill_h: float
    unknown_h: float
    assessed_h: float
    declared: Occurrence
    level: Occurrence | None

    @property
    def rate_per_h(self) -> float | None:
        """Episodes per hour of assessed skill time, or None. [1/h]."""
        return self.episodes / self.assessed_h if self.assessed_h > 0 else None

    @property
    def key(self) -> str:
        """The overlay's key path."""
        return f"{self.skill}.{self.primitive}.occurrence"


@dataclass(frozen=True, slots=True)
class FleetOccurrence:
    """The fleet's occurrence levels.

    Attributes:
        database: The database.
        profile: The profile's name (its primitives and rate bounds).
        profile_sha256: Its SHA-256.
        same_profile: Whether the audits counted were made under this very profile (True
            wherever any was); else each recording's latest audit, under any profile.
        bounds: ``model.occurrence_rates_per_h``. [1/h]
        robot: The robot the history was taken from, or None (every robot).
        recordings: Recordings counted.
        rows: One per primitive of the profile, in its order.
    """

    database: str
    profile: str
    profile_sha256: str
    same_profile: bool
    bounds: tuple[float, float, float]
    robot: str | None
    recordings: int
    rows: tuple[OccurrenceRow, ...]

    @property
    def overlay(self) -> dict[str, int]:
        """The overlay: each primitive with a level, its key path to the level's number."""
        return {r.key: int(r.level) for r in self.rows if r.level is not None}


_LATEST = (
    "SELECT a.id FROM audits a WHERE (:robot IS NULL OR a.robot = :robot) "
    "AND (:sha IS NULL OR a.profile_sha256 = :sha) AND a.id = ("
    "SELECT b.id FROM audits b WHERE b.recording_sha256 = a.recording_sha256 "
    "AND b.robot = a.robot AND (:sha IS NULL OR b.profile_sha256 = :sha) "
    "ORDER BY COALESCE(b.run_at, '') DESC, b.id DESC LIMIT 1)"
)
"""Each recording's latest audit (of the robot, under the profile when ``:sha`` is set)."""


def fleet_occurrence(
    path: Path | str, profile: Profile, *, robot: str | None = None
) -> FleetOccurrence:
    """The occurrence level each primitive of ``profile`` has over the fleet's history.

    Args:
        path: The fleet database.
        profile: The profile whose primitives and ``model.occurrence_rates_per_h`` are used.
        robot: Only this robot's missions; None: every robot's.

    Raises:
        FleetDBError: The database cannot be read.
    """
    from safety_audit.model.occurrence import level_of_rate  # noqa: PLC0415 - loads pandas

    conn = connect_read(path)
    try:
        ids = [r[0] for r in conn.execute(_LATEST, {"robot": robot, "sha": profile.sha256})]
        same_profile = bool(ids)
        if not ids:  # no audit under this very profile: each recording's latest audit
            ids = [r[0] for r in conn.execute(_LATEST, {"robot": robot, "sha": None})]
        totals: dict[tuple[str, str], list[float]] = {}
        if ids:
            marks = ", ".join("?" for _ in ids)
            query = (
                "SELECT skill, primitive, COUNT(*), SUM(episodes), SUM(skill_s), "
                "SUM(COALESCE(unknown_s, 0)) FROM primitives WHERE skill_s > 0 "
                f"AND audit_id IN ({marks}) GROUP BY skill, primitive"
            )
            for s, p, n, e, t, u in conn.execute(query, ids):
                totals[(s, p)] = [float(n), float(e), float(t), float(u)]
    except sqlite3.DatabaseError as err:
        raise FleetDBRefusedError(f"fleet database {str(path)!r}: corrupt: {err}") from None
    finally:
        conn.close()
    bounds = profile.model.occurrence_rates_per_h
    rows = []
    for skill_name in profile.skill_order():
        for prim in profile.skills[skill_name].primitives:
            if not (_NAME.fullmatch(skill_name) and _NAME.fullmatch(prim.name)):
                continue
            n, e, t, u = totals.get((skill_name, prim.name), [0.0, 0.0, 0.0, 0.0])
            assessed = max(t - u, 0.0) / 3600.0
            level = None if assessed <= 0 else level_of_rate(e / assessed, bounds)
            rows.append(
                OccurrenceRow(
                    skill=skill_name,
                    primitive=prim.name,
                    missions=int(n),
                    episodes=int(e),
                    skill_h=t / 3600.0,
                    unknown_h=u / 3600.0,
                    assessed_h=assessed,
                    declared=prim.occurrence,
                    level=level,
                )
            )
    return FleetOccurrence(
        str(path), profile.name, profile.sha256, same_profile, bounds, robot, len(ids), tuple(rows)
    )


def overlay_yaml(result: FleetOccurrence) -> str:
    """The overlay as YAML, the counts behind each level in comments (``--overrides`` reads it)."""
    b = result.bounds
    lines = [
        "# safety-audit fleet occurrence: the occurrence level each primitive's fleet history",
        "# supports. Use it as overrides: safety-audit audit REC --overrides THIS_FILE",
        f"# profile: {_comment(result.profile)}; rate bounds (episodes per assessed hour): "
        f"VERY_LOW <= {b[0]:g} < LOW <= {b[1]:g} < HIGH <= {b[2]:g} < RELATIVELY_HIGH",
        f"# history: {result.recordings} recording(s)"
        + (f" of robot {_comment(result.robot)}" if result.robot is not None else "")
        + (
            f", each its latest audit under this profile ({result.profile_sha256[:12]})"
            if result.same_profile
            else ", each its latest audit (none was audited under this profile's SHA-256 "
            f"{result.profile_sha256[:12]})"
        ),
    ]
    body = []
    for r in result.rows:
        if r.level is None:
            lines.append(f"# {r.key}: no level, the skill never ran in the history")
            continue
        rate = r.rate_per_h or 0.0
        body.append(
            f"# {r.episodes} episode(s) in {r.assessed_h:.3f} h assessed ({r.skill_h:.3f} h run, "
            f"{r.unknown_h:.3f} h UNKNOWN) over {r.missions} mission(s): {rate:.3g}/h -> "
            f"{r.level.name}, declared {r.declared.name}"
        )
        body.append(f"{r.key}: {int(r.level)}")
    if not body:
        body.append("{}")
    return "\n".join(lines + body) + "\n"


def _comment(text: str | None) -> str:
    """Untrusted text as one printable line of a YAML comment."""
    flat = " ".join(str(text).split())
    clean = "".join(ch if ch.isprintable() else "?" for ch in flat)
    return clean[:200]
