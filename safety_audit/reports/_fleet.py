"""The fleet page of a batch: missions that would have aborted, worst levels, rates and trends.

:func:`safety_audit.batch.run_batch` builds one :class:`~safety_audit.batch.MissionRow` per
mission and one :class:`~safety_audit.batch.PooledPrimitive` per primitive over the fleet; this
module draws them as ``index.html`` (template ``fleet.html.j2``), with the trend of episodes per
hour by recording start time as an inline SVG chart with labelled axes.

The missions table fits a 1,300 px window: a recording is shown by its file name (shortened in
the middle past :data:`PATH_CHARS` characters), its full path in the cell's ``title`` (on hover).
"""

from __future__ import annotations

import dataclasses
import math
import os
import posixpath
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

__all__ = ["FLEET_TEMPLATE", "NAME_CHARS", "PATH_CHARS", "render_fleet_html", "short_path"]

FLEET_TEMPLATE = "fleet.html.j2"
"""The fleet page's template, in ``safety_audit/reports/templates``."""

_LEVELS = ("HIGH", "MEDIUM", "WEAK", "SERIOUS", "FATAL", "UNKNOWN")

PATH_CHARS = 30
"""Most characters a recording's shown name has in the missions table (the title has it all)."""

NAME_CHARS = 30
"""Most characters a mission's shown name has in the fleet page's tables."""

TITLE_CHARS = 1000
"""Most characters of a full path in a title attribute (an untrusted name, length-bounded)."""


def middle(text: str, limit: int) -> str:
    """``text`` shortened in the middle to at most ``limit`` characters, with an ellipsis."""
    if len(text) <= limit:
        return text
    head = (limit - 1) // 2
    return text[:head] + "\N{HORIZONTAL ELLIPSIS}" + text[len(text) - (limit - 1 - head) :]


def short_path(path: str, limit: int = PATH_CHARS) -> str:
    """A recording's path as the missions table shows it: its last part, shortened in the middle.

    Args:
        path: The recording (a file, or a bag directory; a trailing separator is ignored).
        limit: Most characters shown.

    Returns:
        The file or directory name, at most ``limit`` characters.
    """
    trimmed = path.rstrip("/\\") or path
    name = posixpath.basename(trimmed.replace("\\", "/")) or trimmed
    return middle(name, limit)


def utc_label(stamp: str | None) -> str:
    """A start time as the fleet page shows it: ``2026-06-01 10:00:00`` (milliseconds if any)."""
    if not stamp:
        return ""
    text = stamp.removesuffix("Z").replace("T", " ", 1)
    return text.removesuffix(".000")


def nice_scale(top: float) -> list[float]:
    """Axis ticks from 0 to at least ``top``, 3 to 6 of them, at 1, 2 or 5 times a power of ten.

    Args:
        top: The largest value to show (> 0).

    Returns:
        The ticks, ascending from 0; the last is the axis' top.
    """
    rough = top / 4.0
    power = 10.0 ** math.floor(math.log10(rough))
    step = next(m * power for m in (1.0, 2.0, 5.0, 10.0) if m * power >= rough)
    count = math.ceil(top / step - 1e-9)
    return [round(i * step, 10) for i in range(count + 1)]


@dataclass(frozen=True, slots=True)
class _Point:
    """A mission on the trend chart: position in the plot's units, and what it shows."""

    x: float
    y: float
    aborted: bool
    title: str


@dataclass(frozen=True, slots=True)
class _Axes:
    """The trend chart's axes: ticks as (position, label) in the plot's units, and the titles."""

    y_ticks: list[tuple[float, str]]
    x_ticks: list[tuple[float, str]]
    y_title: str
    x_title: str


def _tick_label(value: float) -> str:
    return f"{value:g}"


def _trend(
    rows: Sequence[MissionRow],
) -> tuple[list[MissionRow], list[_Point], float, _Axes | None]:
    """Missions by start time, and their episodes per hour on a 0-1000 x 0-200 plot."""
    timed = sorted(
        # A mission with nothing assessed has no rate: 0 episodes/h would read as a clean one.
        (r for r in rows if r.start_ns is not None and r.duration_s and r.status == "ok"),
        key=lambda r: (r.start_ns or 0, r.mission),
    )
    rates = [
        sum(p.episodes for p in r.primitives) / ((r.duration_s or 1.0) / 3600.0) for r in timed
    ]
    if not timed:
        return timed, [], 1.0, None
    ticks = nice_scale(max(rates, default=0.0) or 1.0)
    top = ticks[-1]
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
    if last > first:
        x_ticks = [(0.0, utc_label(timed[0].start_utc)), (1000.0, utc_label(timed[-1].start_utc))]
        x_title = "recording start time (UTC)"
    else:
        x_ticks = [(points[0].x, "1"), (points[-1].x, str(len(points)))] if points else []
        x_title = (
            f"mission, in name order (all {len(timed)} started at "
            f"{utc_label(timed[0].start_utc)} UTC)"
            if len(timed) > 1
            else f"mission (started at {utc_label(timed[0].start_utc)} UTC)"
        )
    axes = _Axes(
        y_ticks=[(round(200.0 - 200.0 * t / top, 2), _tick_label(t)) for t in ticks],
        x_ticks=x_ticks if len(timed) > 1 else x_ticks[:1],
        y_title="fault episodes per hour [1/h]",
        x_title=x_title,
    )
    return timed, points, top, axes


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
    env.filters["short_path"] = short_path
    env.filters["utc"] = utc_label
    env.filters["short_name"] = lambda name: middle(str(name), NAME_CHARS)
    env.filters["full"] = lambda text: middle(str(text), TITLE_CHARS)
    css = stylesheet()
    levels = dict.fromkeys(_LEVELS, 0)
    for r in rows:
        if r.worst_level is not None:
            levels[r.worst_level] = levels.get(r.worst_level, 0) + 1
    # A mission whose HTML report was not written (a campaign's copy) links to its JSON.
    rows = [
        r if r.html is not None or r.json is None else dataclasses.replace(r, html=r.json)
        for r in rows
    ]
    timed, points, top, axes = _trend(rows)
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
        axes=axes,
        profile=profile,
        tool_version=tool_version(),
        css=css,
    )
    write_bytes(path, text.encode("ascii", "xmlcharrefreplace"))
