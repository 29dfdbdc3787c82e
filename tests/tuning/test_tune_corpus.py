"""``safety-audit tune`` on a simulated corpus of every scenario: the issue's done-when.

The tuning starts from a mis-tuned profile (see ``conftest.MISTUNED``). It must recover P1,
P2 and supervisor thresholds that, audited again with the ordinary ``audit`` on the
recordings, abort no mission whose truth does not and every mission whose truth does; its
observed occurrence levels must be those of the faults the simulator injected, counted here
from the simulator's own results; and the report must show a curve per swept parameter.
"""

from __future__ import annotations

import json
import warnings
from html.parser import HTMLParser

import yaml
from tunekit import MISTUNED, SimCorpus, Tuned

from safety_audit.pipeline import audit
from safety_audit.profile import load_profile
from safety_audit.sim import scenario_names

BOUNDS = (5.0, 20.0, 60.0)
"""``model.occurrence_rates_per_h`` of the run (``conftest.MISTUNED``). [1/h]"""


def _level(rate_per_h: float) -> str:
    """The occurrence level of a rate: at most the first bound Very low, and so on."""
    names = ("VERY_LOW", "LOW", "HIGH", "RELATIVELY_HIGH")
    return names[sum(rate_per_h > b for b in BOUNDS)]


def test_corpus_covers_every_scenario_with_several_seeds(sim_corpus: SimCorpus) -> None:
    names = [s.scenario.name for s in sim_corpus.sims]
    assert len(names) >= 40
    assert set(names) == set(scenario_names())
    seeds = {s.seed for s in sim_corpus.sims}
    assert len(seeds) >= 2 * len(scenario_names())
    assert sum(s.expected.replay.aborted for s in sim_corpus.sims) >= 2


def test_the_start_is_mis_tuned_and_the_recommendation_is_better(tuned: Tuned) -> None:
    rows = {row["metric"]: row for row in tuned.document["comparison"]}
    assert rows["wrong_aborts"]["baseline"] > 0
    assert rows["wrong_aborts"]["recommended"] == 0
    assert rows["missed_aborts"]["recommended"] == 0
    assert rows["missed_faults"]["recommended"] < rows["missed_faults"]["baseline"]


def test_recommended_p1_p2_and_thresholds(tuned: Tuned) -> None:
    rec = tuned.document["recommended"]
    assert rec["goto.p1_s"]["profile"] == 8.0
    assert rec["goto.p1_s"]["recommended"] < 8.0
    assert rec["goto.p2_s"]["recommended"] < 4.0
    overlay = yaml.safe_load(tuned.overlay_text)
    # Only changed keys, plus the values the run started from; every one loads as an override.
    assert set(overlay) >= set(MISTUNED)
    assert overlay["goto.p1_s"] == rec["goto.p1_s"]["recommended"]
    unchanged = [k for k, v in rec.items() if v["recommended"] == v["profile"]]
    assert not set(unchanged) & (set(overlay) - set(MISTUNED))
    profile = load_profile(None, overlay)
    assert profile.skills["goto"].params["p1_s"] == rec["goto.p1_s"]["recommended"]
    assert profile.supervisor.zmin == rec["supervisor.zmin"]["recommended"]


def test_overlay_applied_back_aborts_exactly_where_the_truth_does(
    sim_corpus: SimCorpus, tuned: Tuned
) -> None:
    overlay = yaml.safe_load(tuned.overlay_text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # threshold advice of the profile, not under test
        profile = load_profile(None, overlay)
        start = load_profile(None, {k: yaml.safe_load(v) for k, v in MISTUNED.items()})
    missions = {m["recording"]: m for m in tuned.document["missions"]}
    wrongly_aborted_before = {
        name for name, m in missions.items() if m["baseline"]["aborted"] and not m["truth_abort"]
    }
    assert wrongly_aborted_before
    # Every nominal mission (no fault in its truth), every one the truth aborts, and a few of
    # those the start aborted wrongly: the audit of each, with the overlay, aborts as its truth.
    nominal = [s for s in sim_corpus.sims if not s.expected.faults]
    must_abort = [s for s in sim_corpus.sims if s.expected.replay.aborted]
    wrong = [s for s in sim_corpus.sims if str(s.path) in wrongly_aborted_before][:5]
    assert len(nominal) >= 8
    assert len(must_abort) >= 2
    assert wrong
    for sim in (*nominal, *must_abort, *wrong):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = audit(sim.path, profile, progress=False)
        assert result.verdict.aborted == sim.expected.replay.aborted, (sim.scenario.name, sim.seed)
    # And the audit itself, with the start profile, aborts one of the missions it should not.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert audit(wrong[0].path, start, progress=False).verdict.aborted


def test_occurrence_levels_are_the_injected_ones(sim_corpus: SimCorpus, tuned: Tuned) -> None:
    hours = sum((g.end_ns - g.start_ns) / 3.6e12 for s in sim_corpus.sims for g in s.gotos)
    injected: dict[str, int] = {}
    for sim in sim_corpus.sims:
        for fault in sim.expected.faults:
            if fault.cause != "timeout":
                injected[fault.primitive] = injected.get(fault.primitive, 0) + 1
    rows = {r["primitive"]: r for r in tuned.document["occurrence"]["primitives"]}
    assert set(rows) == {"line", "rotation", "acceleration_control"}
    for primitive, row in rows.items():
        rate = injected.get(primitive, 0) / hours
        assert abs(row["truth_rate_per_h"] - rate) < 1e-3 * max(rate, 1.0), primitive
        assert row["truth_level"] == _level(rate)
        assert row["observed"] == _level(rate), (primitive, row["rate_per_h"], rate)
        # The detectors miss a few (the compass bias) and split none: within a third.
        assert abs(row["rate_per_h"] - rate) <= rate / 3, (primitive, row["rate_per_h"], rate)


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.hrefs: list[str] = []
        self.figures = 0
        self.svgs_in_figures = 0
        self._in_figure = False
        self._in_json = False
        self.json_text = ""

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(str(a["id"]))
        if tag == "a" and a.get("href"):
            self.hrefs.append(str(a["href"]))
        if tag == "figure":
            self.figures += 1
            self._in_figure = True
        if tag == "svg" and self._in_figure:
            self.svgs_in_figures += 1
        if tag == "script" and a.get("type") == "application/json":
            self._in_json = True

    def handle_endtag(self, tag: str) -> None:
        if tag == "figure":
            self._in_figure = False
        if tag == "script":
            self._in_json = False

    def handle_data(self, data: str) -> None:
        if self._in_json:
            self.json_text += data


def test_report_shows_a_curve_per_swept_parameter(tuned: Tuned) -> None:
    html = (tuned.out / "tune.html").read_text(encoding="ascii")
    page = _Page()
    page.feed(html)
    sweeps = tuned.document["sweeps"]
    assert len(sweeps) == 8
    assert page.figures == len(sweeps)
    assert page.svgs_in_figures == len(sweeps)
    assert html.count("<path") > 50 * len(sweeps)  # curves, markers, axes and their text
    for href in page.hrefs:
        assert href.startswith("#"), href
        assert href[1:] in page.ids, href
    assert "http://" not in html
    assert "https://" not in html
    assert json.loads(page.json_text) == tuned.document
    for sweep in sweeps:
        values = [p["value"] for p in sweep["points"]]
        assert values == sorted(values)
        assert sweep["recommended_value"] in values
        assert all(p["metrics"] is not None or p["error"] for p in sweep["points"])
    keys = [s["key"] for s in tuned.document["sensitivity"]]
    assert sorted(keys) == sorted(s["key"] for s in sweeps)
    per_step = [s["changes_per_step"] for s in tuned.document["sensitivity"]]
    assert per_step == sorted(per_step, reverse=True)
    assert per_step[0] > 0
