"""The fleet page of a batch: a missions table that fits 1,300 px, a trend chart with axes."""

from __future__ import annotations

import itertools
import re
from datetime import UTC, datetime
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest
from chromium_layout import CHROMIUM, measure_with

from safety_audit.batch import MissionRow, PrimitiveRow
from safety_audit.profile import load_profile
from safety_audit.reports import render_fleet_html
from safety_audit.reports._fleet import NAME_CHARS, PATH_CHARS, middle, nice_scale, short_path

ELLIPSIS = "\N{HORIZONTAL ELLIPSIS}"
HOSTILE = '<img src=x onerror=alert(1)>"&'

START = 1_780_308_000_000_000_000  # 2026-06-01T10:00:00Z


def utc(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / 1e9, UTC).strftime("%Y-%m-%dT%H:%M:%S.000Z")


def row(i: int, path: str, *, start_ns: int | None = None, status: str = "ok") -> MissionRow:
    """One mission row, as a batch builds it; every third aborted, every fourth not recorded."""
    name = f"mission_{i:03d}_" + Path(path.rstrip("/")).stem
    if status == "error":
        return MissionRow(name, path, "error", f"{path}: not a recording")
    start = START + i * 3_600_000_000_000 if start_ns is None else start_ns
    episodes = i % 5
    return MissionRow(
        name,
        path,
        status,
        None,
        sha256="ab" * 32,
        format="mcap",
        start_ns=start,
        start_utc=utc(start),
        duration_s=600.0 + i,
        aborted=i % 3 == 0,
        abort_t_s=120.0 if i % 3 == 0 else None,
        abort_reason="ABORT_SINGLE: skill goto reached R = 96 >= Zcrit 61" if i % 3 == 0 else None,
        final_mode="ABORT" if i % 3 == 0 else "NORMAL",
        worst_level="FATAL" if i % 3 == 0 else "WEAK",
        assessable=status == "ok",
        not_assessed=None if status == "ok" else "imu stale",
        faults=episodes,
        transitions=4 * episodes,
        onboard_disagreements=None if i % 4 == 0 else i % 2,
        profile_sha256="cd" * 32,
        json=f"{name}.json",
        html=f"{name}.html",
        primitives=(
            PrimitiveRow(
                name, "goto", "line", episodes, episodes, 600.0 + i, 1.0, "VERY_LOW", "HIGH"
            ),
        ),
    )


LONG_PATHS = [
    "/data/fleet/2026/06/01/boat-zarco-03/mission_recordings/very_long_directory_name_"
    "that_goes_on_and_on/zarco_thruster_fault_truncated_and_then_some_more_words.mcap",
    "relative/zarco_gps_jumps_ros2/",
    "/" + "x" * 300 + "/" + "y" * 200 + ".bag",
    f"/tmp/{HOSTILE}/name {HOSTILE}.mcap",
    "short.mcap",
]


def fleet_rows(*, same_start: bool = False) -> list[MissionRow]:
    rows = [
        row(i, path, start_ns=START if same_start else None) for i, path in enumerate(LONG_PATHS)
    ]
    rows.append(row(len(rows), "/data/a_broken_recording_with_a_long_name.mcap", status="error"))
    rows.append(row(len(rows), "/data/partly/readable_recording.mcap", status="unassessable"))
    return rows


class Page(HTMLParser):
    """The missions table's cells (text and title), and the trend chart's texts."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.section = ""
        self.rows: list[list[tuple[str, dict[str, str]]]] = []
        self.heads: list[str] = []
        self.svg_text: list[str] = []
        self._cell: tuple[list[str], dict[str, str]] | None = None
        self._in: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = {k: v or "" for k, v in attrs}
        if tag == "section":
            self.section = values.get("id", "")
        self._in.append(tag)
        if self.section == "missions":
            if tag == "tr":
                self.rows.append([])
            if tag in {"td", "th"}:
                self._cell = ([], values)

    def handle_endtag(self, tag: str) -> None:
        if self._in:
            self._in.pop()
        if tag in {"td", "th"} and self._cell is not None:
            text = "".join(self._cell[0])
            if tag == "th":
                self.heads.append(text)
            else:
                self.rows[-1].append((text, self._cell[1]))
            self._cell = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell[0].append(data)
        if self.section == "trends" and "svg" in self._in and self._in[-1] == "text":
            self.svg_text.append(data)


def render(tmp_path: Path, rows: list[MissionRow], name: str = "index.html") -> Path:
    path = tmp_path / name
    render_fleet_html(rows, [], load_profile(), path)
    return path


def parse(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="ascii"))
    return page


def test_middle_and_short_path() -> None:
    assert middle("abcdef", 6) == "abcdef"
    assert middle("abcdefgh", 5) == f"ab{ELLIPSIS}gh"
    assert short_path("/a/b/zarco_nominal.mcap") == "zarco_nominal.mcap"
    assert short_path("bags/zarco_gps_jumps_ros2/") == "zarco_gps_jumps_ros2"
    assert short_path("C:\\logs\\run.bag") == "run.bag"
    for path in [*LONG_PATHS, "/", "", "a" * 1000, "/x/" + "é" * 80]:
        for limit in (5, 12, PATH_CHARS):
            shown = short_path(path, limit)
            assert len(shown) <= limit, (path, limit)
            if len(shown) == limit and ELLIPSIS in shown:  # the two ends are the name's own
                head, tail = shown.split(ELLIPSIS)
                name = path.rstrip("/").rsplit("/", 1)[-1]
                assert name.startswith(head)
                assert name.endswith(tail)


@pytest.mark.parametrize("top", [1e-3, 0.5, 0.99, 1.0, 3.7, 9.9, 10.0, 274.558, 1000.0, 12345.0])
def test_nice_scale_covers_the_top_in_a_few_round_steps(top: float) -> None:
    ticks = nice_scale(top)
    assert ticks[0] == 0.0
    assert ticks[-1] >= top
    assert 3 <= len(ticks) <= 6
    step = ticks[1]
    assert all(abs((b - a) - step) < 1e-9 * max(1.0, step) for a, b in itertools.pairwise(ticks))
    mantissa = step / 10 ** (len(str(int(step))) - 1) if step >= 1 else step * 10**6
    assert f"{mantissa:g}"[0] in "125", step


def test_the_missions_table_shows_short_names_and_the_full_path_on_hover(
    tmp_path: Path,
) -> None:
    rows = fleet_rows()
    page = parse(render(tmp_path, rows))
    assert page.heads[:10] == [
        "Mission",
        "Recording",
        "Start (UTC)",
        "Duration [s]",
        "Verdict",
        "Worst level",
        "Faults",
        "Transitions",
        "Onboard disagreements",
        "Assessable",
    ]
    body = [cells for cells in page.rows if cells]
    assert len(body) == len(rows)
    for r, cells in zip(rows, body, strict=True):
        assert len(cells) == (3 if r.status == "error" else 10)
        (mission, mission_attrs), (shown, attrs) = cells[0], cells[1]
        assert len(shown) <= PATH_CHARS, shown
        assert attrs["title"] == r.path  # the full path, escaped in the file, whole on hover
        assert shown == short_path(r.path)
        assert mission_attrs["title"] == r.mission
        assert len(mission.removesuffix(" json")) <= NAME_CHARS
    raw = (tmp_path / "index.html").read_text(encoding="ascii")
    assert "<img" not in raw
    assert "&lt;img src=x onerror=alert(1)&gt;" in raw


def test_a_title_is_length_bounded(tmp_path: Path) -> None:
    path = "/" + "z" * 5000 + ".mcap"
    page = parse(render(tmp_path, [row(1, path)]))
    title = page.rows[-1][1][1]["title"]
    assert len(title) <= 1000
    assert ELLIPSIS in title


@pytest.mark.parametrize("same_start", [False, True])
def test_the_trend_chart_has_labelled_axes(tmp_path: Path, same_start: bool) -> None:
    page = parse(render(tmp_path, fleet_rows(same_start=same_start)))
    texts = page.svg_text
    assert "fault episodes per hour [1/h]" in texts  # the y axis, with its unit
    assert "0" in texts  # the y axis starts at 0
    ticks = [float(t) for t in texts if re.fullmatch(r"[0-9.]+", t)]
    assert len(ticks) >= 3
    if same_start:
        assert any(
            t.startswith("mission, in name order (all 5 started at 2026-06-01") for t in texts
        )
    else:
        assert "recording start time (UTC)" in texts
        assert "2026-06-01 10:00:00" in texts
        assert "2026-06-01 14:00:00" in texts  # the last assessed mission started 4 h later


_HARNESS = """<!DOCTYPE html><html><body style="margin:0">
<iframe id="f" src="{src}" style="width:{width}px;height:900px;border:0"></iframe>
<pre id="out"></pre>
<script>
document.getElementById("f").addEventListener("load", function () {{
  var d = this.contentDocument, wrap = d.querySelector("#missions .table-wrap");
  var table = wrap.querySelector("table");
  document.getElementById("out").textContent = JSON.stringify({{
    page: d.documentElement.scrollWidth, view: d.documentElement.clientWidth,
    wrap: wrap.clientWidth, table: table.scrollWidth
  }});
}});
</script></body></html>
"""


def measure(page: Path, width: int) -> dict[str, Any]:
    """The fleet page laid out by headless Chromium at ``width`` px: widths [px]."""
    return measure_with(page, _HARNESS.format(src=page.name, width=width), str(width))


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_the_missions_table_fits_a_1300_px_window(tmp_path: Path) -> None:
    page = render(tmp_path, fleet_rows())
    sizes = measure(page, 1300)
    assert sizes["table"] <= sizes["wrap"], sizes  # no column cut off or scrolled away
    assert sizes["page"] <= sizes["view"], sizes  # and no sideways scrolling of the page
