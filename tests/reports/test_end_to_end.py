"""Reports of a real audit: a sample log with faults when there is one, else a simulated one.

One recording only, to keep the suite fast; the CLI tests audit every sample log.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from safety_audit.pipeline import AuditResult, audit
from safety_audit.reports import build_report, render_html, write_json
from safety_audit.sim import simulate

SAMPLES = sorted((Path(__file__).resolve().parents[2] / "sample_logs").glob("*.mcap"))


@pytest.fixture(scope="module")
def audited(tmp_path_factory: pytest.TempPathFactory) -> list[AuditResult]:
    """Audit a thruster-fault sample log, or a simulated thruster fault when there is none."""
    paths = [p for p in SAMPLES if "thruster" in p.name][:1]
    if not paths:
        out = tmp_path_factory.mktemp("sim") / "thruster_intermittent.mcap"
        simulate("thruster_intermittent", out, seed=0)
        paths = [out]
    return [audit(path) for path in paths]


def test_reports_of_real_recordings(
    audited: list[AuditResult], tmp_path: Path, validate: Callable[[object], list[str]]
) -> None:
    for n, result in enumerate(audited):
        data = build_report(result)
        html, js = tmp_path / f"{n}.html", tmp_path / f"{n}.json"
        render_html(data, html)
        write_json(result, js)
        doc = json.loads(js.read_text(encoding="utf-8"))
        assert validate(doc) == [], result.recording.path
        text = html.read_text(encoding="ascii")
        assert "http://" not in text
        assert "https://" not in text
        assert f"banner-{data.verdict.status}" in text
        assert doc["verdict"]["aborted"] == result.verdict.aborted
        duration = (result.recording.end_ns - result.recording.start_ns) / 1e9
        for skill in doc["skills"]:
            times = [p["t_s"] for p in skill["timeline"]]
            assert times == sorted(times)
            assert times[0] == 0.0
            assert times[-1] <= duration
        for fault in doc["faults"]:
            assert 0.0 <= fault["raised_t_s"] <= duration
