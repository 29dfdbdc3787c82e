"""render_html: one self-contained, deterministic, escaped HTML file."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections.abc import Callable
from datetime import UTC, datetime
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest
from chromium_layout import CHROMIUM, measure_with

from safety_audit.detectors._records import Unknown
from safety_audit.errors import ConfigError
from safety_audit.pipeline import AuditResult
from safety_audit.reports import build_report, render_html, result_to_dict
from safety_audit.reports._data import RunTime, recording_span, run_time

NETWORK = re.compile(r"(?i)\b(?:https?:)?//[a-z0-9.-]+\.[a-z]")


class Page(HTMLParser):
    """Every element with its attributes, the text, the ids and the script bodies of a page."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.ids: list[str] = []
        self.text: list[str] = []
        self.scripts: list[tuple[dict[str, str], str]] = []
        self._script: dict[str, str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        values = {k: v or "" for k, v in attrs}
        self.tags.append((tag, values))
        if "id" in values:
            self.ids.append(values["id"])
        if tag == "script":
            self._script = values

    def handle_startendtag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.handle_starttag(tag, attrs)
        if tag == "script":
            self._script = None

    def handle_data(self, data: str) -> None:
        if self._script is not None:
            self.scripts.append((self._script, data))
        else:
            self.text.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "script":
            self._script = None

    def classes(self, tag: str) -> list[str]:
        return [c for t, a in self.tags if t == tag for c in a.get("class", "").split()]


def parse(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="ascii"))
    page.close()
    return page


@pytest.fixture(scope="module")
def rendered(
    tmp_path_factory: pytest.TempPathFactory,
    abort_result: AuditResult,
    unknown_result: AuditResult,
    ok_result: AuditResult,
    hostile_result: AuditResult,
) -> dict[str, Path]:
    """Each case rendered once (matplotlib is the slow part)."""
    out = tmp_path_factory.mktemp("html")
    paths: dict[str, Path] = {}
    for name, result in (
        ("abort", abort_result),
        ("unknown", unknown_result),
        ("ok", ok_result),
        ("hostile", hostile_result),
    ):
        paths[name] = out / f"{name}.html"
        render_html(build_report(result), paths[name])
    return paths


def test_importing_reports_loads_neither_matplotlib_nor_jinja2() -> None:
    code = (
        "import sys, safety_audit.reports; "
        "print(','.join(m for m in ('matplotlib', 'jinja2') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


@pytest.mark.parametrize("case", ["abort", "unknown", "ok", "hostile"])
def test_one_file_and_nothing_from_the_network(rendered: dict[str, Path], case: str) -> None:
    path = rendered[case]
    assert sorted(p.name for p in path.parent.iterdir()) == [
        "abort.html",
        "hostile.html",
        "ok.html",
        "unknown.html",
    ]
    raw = path.read_bytes()
    raw.decode("ascii")  # written as ASCII with character references
    text = raw.decode("ascii")
    assert "http://" not in text
    assert "https://" not in text
    assert not NETWORK.search(text)
    page = parse(path)
    loaders = {"link", "img", "iframe", "object", "embed", "video", "audio", "source", "base"}
    assert [t for t, _ in page.tags if t in loaders] == []
    for tag, attrs in page.tags:
        for name in ("src", "href", "xlink:href", "action", "srcset", "poster", "data"):
            if name in attrs:
                assert attrs[name].startswith("#"), (tag, name, attrs[name])
        if tag == "script":
            assert attrs.get("type") == "application/json"
            assert "src" not in attrs
        assert not any(name.startswith("on") for name in attrs), (tag, attrs)
    for ref in re.findall(r"url\(([^)]*)\)", text):
        assert ref.startswith("#"), ref


@pytest.mark.parametrize("case", ["abort", "unknown", "ok"])
def test_anchors_resolve_and_ids_are_unique(rendered: dict[str, Path], case: str) -> None:
    page = parse(rendered[case])
    assert len(page.ids) == len(set(page.ids)), "duplicate ids (several inline SVGs?)"
    targets = set(page.ids)
    for _, attrs in page.tags:
        for name in ("href", "xlink:href"):
            if name in attrs:
                assert attrs[name][1:] in targets, attrs[name]
    for ref in re.findall(r"url\(#([^)]*)\)", rendered[case].read_text()):
        assert ref in targets


def test_renders_byte_identically(tmp_path: Path, abort_result: AuditResult) -> None:
    data = build_report(abort_result)
    render_html(data, tmp_path / "a.html")
    render_html(build_report(abort_result), tmp_path / "b.html")
    assert (tmp_path / "a.html").read_bytes() == (tmp_path / "b.html").read_bytes()


def test_run_time_is_the_clock_unless_pinned(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    before = datetime.now(UTC).replace(microsecond=0)
    run = run_time()
    assert run.source == "clock"
    assert before <= run.at <= datetime.now(UTC)
    assert run.at.microsecond == 0
    given = datetime(2030, 1, 2, 3, 4, 5, 678, tzinfo=UTC)
    assert run_time(given) == RunTime(given.replace(microsecond=0), "given")
    assert run_time(datetime(2030, 1, 2, 3, 4, 5)).at == given.replace(microsecond=0)  # naive: UTC
    monkeypatch.setenv("SOURCE_DATE_EPOCH", " 1000000000 ")
    pinned = run_time()
    assert pinned == RunTime(datetime(2001, 9, 9, 1, 46, 40, tzinfo=UTC), "SOURCE_DATE_EPOCH")
    assert pinned.iso == "2001-09-09T01:46:40Z"
    assert pinned.label == "2001-09-09 01:46:40 UTC (SOURCE_DATE_EPOCH)"


@pytest.mark.parametrize("bad", ["yesterday", "-1", "1.5", "", "1e9", "99999999999999999999"])
def test_a_malformed_source_date_epoch_is_an_error(
    bad: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", bad)
    with pytest.raises(ConfigError, match="SOURCE_DATE_EPOCH must be a non-negative integer"):
        run_time()


def test_the_report_shows_the_run_and_the_recording_apart(
    tmp_path: Path, abort_result: AuditResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = build_report(abort_result)
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    render_html(data, tmp_path / "now.html")
    text = " ".join(" ".join(parse(tmp_path / "now.html").text).split())
    today = datetime.now(UTC).strftime("%Y-%m-%d")
    assert f"Audit run {today}" in text
    assert "UTC (wall clock)" in text
    span = "2023-11-14 22:13:20 \N{EN DASH} 22:14:20 UTC (log time)"
    assert recording_span(data.provenance) == span
    assert f"Recording time {span}" in text
    assert "2023-11-14T22:14:20Z" not in text  # the recording's end is not the run time
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1000000000")
    render_html(data, tmp_path / "epoch.html")
    text = " ".join(" ".join(parse(tmp_path / "epoch.html").text).split())
    assert "Audit run 2001-09-09 01:46:40 UTC (SOURCE_DATE_EPOCH)" in text
    assert f"Recording: {span}" in text  # the footer says both


def test_recording_span_is_labelled_for_odd_log_times(abort_result: AuditResult) -> None:
    import dataclasses  # noqa: PLC0415

    prov = build_report(abort_result).provenance
    day = 86_400 * 10**9
    crossing = dataclasses.replace(prov, start_ns=day - 10**9, end_ns=day + 10**9)
    assert recording_span(crossing) == (
        "1970-01-01 23:59:59 \N{EN DASH} 1970-01-02 00:00:01 UTC (log time)"
    )
    empty = dataclasses.replace(prov, start_ns=0, end_ns=0)
    assert recording_span(empty) == "no message (no log time)"
    huge = dataclasses.replace(prov, start_ns=0, end_ns=10**30)
    assert "not a calendar date" in recording_span(huge)


def test_hostile_text_is_escaped(rendered: dict[str, Path], cases: Any) -> None:
    hostile = cases.hostile
    path = rendered["hostile"]
    page = parse(path)
    assert [t for t, _ in page.tags if t == "img"] == []
    assert [t for t, _ in page.tags if t == "script"] == ["script"]
    text = "".join(page.text)
    assert hostile in text  # shown as text, in the integrity table and the fault evidence
    assert text.count(hostile) >= 3
    raw = path.read_text()
    assert raw.count("</script") == 1  # the JSON result's own closing tag only
    ((attrs, body),) = page.scripts
    assert attrs == {"type": "application/json", "id": "result"}
    assert "<" not in body
    embedded = json.loads(body)
    assert embedded["integrity"][0]["topic"] == hostile
    assert embedded["faults"][0]["evidence"]["why"] == hostile


def test_embedded_json_is_the_result(
    rendered: dict[str, Path], abort_result: AuditResult, validate: Callable[[object], list[str]]
) -> None:
    ((_, body),) = parse(rendered["abort"]).scripts
    embedded = json.loads(body)
    assert validate(embedded) == []
    report = embedded.pop("report")
    assert report == {"generated_at": embedded["audit"]["run_at"]}
    assert embedded == json.loads(json.dumps(result_to_dict(abort_result)))


def test_the_verdict_comes_first_and_looks_different(rendered: dict[str, Path]) -> None:
    looks = {}
    for case in ("abort", "unknown", "ok"):
        page = parse(rendered[case])
        first = page.tags.index(next(t for t in page.tags if t[0] == "header"))
        integrity = page.tags.index(next(t for t in page.tags if t[1].get("id") == "integrity"))
        assert first < integrity  # the banner precedes every section
        looks[case] = (page.classes("body"), page.classes("header"))
    assert looks["abort"] == (["status-abort"], ["banner", "banner-abort"])
    assert looks["ok"] == (["status-ok"], ["banner", "banner-ok"])
    assert looks["unknown"] == (
        ["status-unassessable", "not-assessable"],
        ["banner", "banner-unassessable"],
    )


def test_not_assessable_reasons_are_listed_at_the_top(rendered: dict[str, Path]) -> None:
    html = rendered["unknown"].read_text()
    banner = html[html.index("<body") : html.index('<section id="integrity">')]
    assert "NOT FULLY ASSESSABLE" in banner
    assert "goto.acceleration_control UNKNOWN for 10.0 s" in banner
    assert "banner-ok" not in banner


def test_abort_banner_states_when_and_why(rendered: dict[str, Path]) -> None:
    html = rendered["abort"].read_text()
    banner = html[html.index("<body") : html.index("<nav")]
    assert "ABORT at 40.000 s" in banner
    assert "ABORT_SINGLE: skill goto reached R = 96 &gt;= Zcrit 61 (Fatal)" in banner


def test_sections_in_order(rendered: dict[str, Path]) -> None:
    html = rendered["abort"].read_text()
    order = [
        'id="verdict"',
        'id="integrity"',
        'id="timelines"',
        "<svg",
        'id="transitions"',
        'id="faults"',
        'id="reconfiguration"',
        'id="provenance"',
        'id="result"',
    ]
    positions = [html.index(marker) for marker in order]
    assert positions == sorted(positions)


def test_figure_is_labelled(rendered: dict[str, Path]) -> None:
    # Text is drawn as paths; matplotlib keeps each string as a comment beside its glyphs.
    svg = rendered["abort"].read_text()
    for label in (
        "mission time [s]",
        "safety state R of the skill [score]",
        "Fatal 61-120",
        "High 0-5",
        "Zcrit = ZZcrit = 61",
        "Zmin = 42",
        "Xcrit = 20",
        "Ycrit = 11",
        "supervisor mode",
        "Reconfiguring",
        "ABORT at 40.000 s",
        "R UNKNOWN",
    ):
        assert label in svg, label


def test_several_skills_and_tasks(tmp_path: Path, multi_result: AuditResult) -> None:
    data = build_report(multi_result)
    assert [s.name for s in data.skills] == ["dock", "goto", "survey"]
    assert [t.name for t in data.tasks] == ["inspection", "docking"]
    assert data.tasks[0].counted == ("goto", "survey")
    assert data.transitions[0].s == 120.0  # 60 + 60: S sums the essential skills
    assert data.verdict.abort_reason is not None
    assert data.verdict.abort_reason.startswith("ABORT_CUM")
    render_html(data, tmp_path / "multi.html")
    page = parse(tmp_path / "multi.html")
    assert len(page.ids) == len(set(page.ids))  # three inline SVGs, no clashing ids
    assert sum(1 for t, _ in page.tags if t == "svg") == 3
    svg = (tmp_path / "multi.html").read_text()
    assert "Xcrit on S = 20" in svg  # S is not R when two skills add up
    assert "not essential" in svg


def test_nothing_assessed(tmp_path: Path, cases: Any) -> None:
    at = cases.at
    unknown = [
        Unknown("goto", prim, at(0.0), at(60.0), "no odometry, no IMU")
        for prim in ("acceleration_control", "line", "rotation")
    ]
    result = cases.make_result(unknown=unknown, runs=())
    data = build_report(result)
    assert data.verdict.nothing_assessed
    assert data.verdict.status == "unassessable"
    assert data.skills[0].max_score is None
    render_html(data, tmp_path / "none.html")
    html = (tmp_path / "none.html").read_text()
    assert "No skill could be assessed at any time" in html
    assert "no skill execution found" in html


# --- long missions: the runs table folds past 20 rows, so the plots stay near the top ---------

_HARNESS = """<!DOCTYPE html><html><body style="margin:0">
<iframe id="f" src="{src}" style="width:{width}px;height:900px;border:0"></iframe>
<pre id="out"></pre>
<script>
document.getElementById("f").addEventListener("load", function () {{
  var d = this.contentDocument, out = {{width: d.documentElement.scrollWidth}};
  {ids}.forEach(function (id) {{
    var e = d.getElementById(id);
    out[id] = e ? e.getBoundingClientRect().top + d.defaultView.scrollY : null;
  }});
  document.getElementById("out").textContent = JSON.stringify(out);
}});
</script></body></html>
"""


def measure(page: Path, ids: list[str], width: int = 1300) -> dict[str, Any]:
    """Lay a page out in headless Chromium at ``width`` px; return its scroll width and the
    top of each element by id [px]. The page is framed by a harness whose script measures it
    (the report itself runs no script)."""
    harness = _HARNESS.format(src=page.name, width=width, ids=json.dumps(ids))
    return measure_with(page, harness, "measure")


def long_mission(cases: Any, count: int) -> AuditResult:
    """A mission of ``count`` GoTo runs, 10 s apart, one of them aborted."""
    from safety_audit.detectors._records import SkillRun  # noqa: PLC0415
    from safety_audit.profile import load_profile  # noqa: PLC0415

    params = dict(load_profile().skills["goto"].params)
    at = cases.at
    runs = [
        SkillRun(
            "goto",
            "inspection",
            i,
            at(2.0 + 10 * i),
            at(10.0 + 10 * i),
            params,
            "aborted" if i == count // 2 else "success",
        )
        for i in range(count)
    ]
    return cases.make_result(
        runs=runs, duration_s=10.0 * count + 20.0, faults=cases.thruster_faults()
    )


def runs_tables(path: Path) -> tuple[list[int], list[int]]:
    """The skill-run numbers shown in view and those folded into the details element."""
    raw = path.read_text(encoding="ascii")
    section = raw[raw.index('<section id="mission">') : raw.index('<section id="trajectory">')]
    folded = section.split('<details id="runs-rest">', 1)
    rows = re.compile(r'<tr><td>goto</td><td>inspection</td><td class="num">(\d+)</td>')
    shown = [int(n) for n in rows.findall(folded[0])]
    rest = (
        [int(n) for n in rows.findall(folded[1].split("</details>", 1)[0])]
        if len(folded) > 1
        else []
    )
    return shown, rest


@pytest.mark.parametrize("count", [1, 20, 21, 120])
def test_the_runs_table_folds_past_20_rows(cases: Any, tmp_path: Path, count: int) -> None:
    path = tmp_path / "long.html"
    render_html(build_report(long_mission(cases, count)), path)
    shown, rest = runs_tables(path)
    assert shown + rest == list(range(count))  # every run, once, in order
    if count <= 20:
        assert rest == []
    else:
        assert shown == list(range(10))
        text = " ".join(" ".join(parse(path).text).split())
        assert f"{count} skill runs. Results: success {count - 1}, aborted 1." in text
        assert f"The other {count - 10} skill runs" in text


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_a_long_missions_plots_stay_near_the_top(cases: Any, tmp_path: Path) -> None:
    short, long = tmp_path / "short.html", tmp_path / "long.html"
    render_html(build_report(long_mission(cases, 1)), short)
    render_html(build_report(long_mission(cases, 120)), long)
    ids = ["timelines", "trajectory"]
    a, b = measure(short, ids), measure(long, ids)
    assert a["timelines"] is not None
    assert b["timelines"] is not None
    # Ten rows in view (plus a line and a fold) instead of 120: well under 1,000 px further down.
    assert b["timelines"] - a["timelines"] < 700, (a, b)
    assert b["width"] <= 1300
