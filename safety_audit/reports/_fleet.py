"""The fleet page of a batch: missions that would have aborted, worst levels, rates and trends.

:func:`safety_audit.batch.run_batch` builds one :class:`~safety_audit.batch.MissionRow` per
mission and one :class:`~safety_audit.batch.PooledPrimitive` per primitive over the fleet; this
module draws them as ``index.html`` (template ``fleet.html.j2``), with the trend of episodes per
hour by recording start time as an inline SVG polyline.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

from safety_audit.outputs import write_bytes
from safety_audit.pipeline import tool_version
from safety_audit.reports._templates import environment, stylesheet

if TYPE_CHECKING:
    from safety_audit.batch import MissionRow, PooledPrimitive
    from safety_audit.profile import Profile

__all__ = ["FLEET_TEMPLATE", "render_fleet_html"]

FLEET_TEMPLATE = "fleet.html.j2"
"""The fleet page's template, in ``safety_audit/reports/templates``."""

_LEVELS = ("HIGH", "MEDIUM", "WEAK", "SERIOUS", "FATAL", "UNKNOWN")


@dataclass(frozen=True, slots=True)
class _Point:
    """A mission on the trend chart: position in the plot's units, and what it shows."""

    x: float
    y: float
    aborted: bool
    title: str


def _trend(rows: Sequence[MissionRow]) -> tuple[list[MissionRow], list[_Point], float]:
    """Missions by start time, and their episodes per hour on a 0-1000 x 0-200 plot."""
    timed = sorted(
        # A mission with nothing assessed has no rate: 0 episodes/h would read as a clean one.
        (r for r in rows if r.start_ns is not None and r.duration_s and r.status == "ok"),
        key=lambda r: (r.start_ns or 0, r.mission),
    )
    rates = [
        sum(p.episodes for p in r.primitives) / ((r.duration_s or 1.0) / 3600.0) for r in timed
    ]
    top = max(rates, default=0.0) or 1.0
    if not timed:
        return timed, [], top
    first, last = timed[0].start_ns or 0, timed[-1].start_ns or 0
    points: list[_Point] = []
    for i, (r, rate) in enumerate(zip(timed, rates, strict=True)):
        if last > first:
            x = 1000.0 * ((r.start_ns or 0) - first) / (last - first)
        else:
            x = 1000.0 * (i + 0.5) / len(timed)
        points.append(
            _Point(
                round(x, 2),
                round(200.0 - 200.0 * rate / top, 2),
                bool(r.aborted),
                f"{r.mission} ({r.start_utc}): {rate:.1f} episodes/h"
                + (", ABORT" if r.aborted else ""),
            )
        )
    return timed, points, top


def render_fleet_html(
    rows: Sequence[MissionRow],
    pooled: Sequence[PooledPrimitive],
    profile: Profile,
    path: Path | str,
) -> None:
    """Write the fleet page (``index.html`` of a batch, template ``fleet.html.j2``).

    Args:
        rows: One row per mission, in path order.
        pooled: Each primitive over the whole fleet.
        profile: The profile the batch audited with.
        path: Output file; written atomically.
    """
    env = environment()
    env.filters["href"] = lambda name: quote(os.fsencode(str(name)))  # a name's own bytes
    css = stylesheet()
    levels = dict.fromkeys(_LEVELS, 0)
    for r in rows:
        if r.worst_level is not None:
            levels[r.worst_level] = levels.get(r.worst_level, 0) + 1
    timed, points, top = _trend(rows)
    text = env.get_template(FLEET_TEMPLATE).render(
        rows=rows,
        aborted=[r for r in rows if r.aborted],
        failed=[r for r in rows if r.status != "ok"],
        partial=[r for r in rows if r.status == "ok" and not r.assessable],
        levels=levels,
        pooled=pooled,
        per_mission=[p for r in rows for p in r.primitives if p.episodes or p.faults],
        timed=timed,
        points=points,
        polyline=" ".join(f"{p.x},{p.y}" for p in points),
        top_rate=top,
        profile=profile,
        tool_version=tool_version(),
        css=css,
    )
    write_bytes(path, text.encode("ascii", "xmlcharrefreplace"))
