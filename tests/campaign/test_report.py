"""The coverage report's rendering: JSON, HTML and the Markdown table, from a built Coverage.

No recording is read: the campaign's result is built by hand, with hostile strings where a
recording's name or a reason goes.
"""

from __future__ import annotations

import json
from pathlib import Path

from safety_audit.campaign import Background, Cell, Coverage, Expected, Outcome, Probe, ProbeResult
from safety_audit.campaign._plan import Unplanned, Unseen
from safety_audit.inject import parse_fault
from safety_audit.reports import coverage_document, coverage_markdown, write_coverage_outputs

HOSTILE = "<script>alert(1)</script>|x"


def _coverage(detected: bool) -> Coverage:
    exp = Expected("localization", "gnss", "fix_silent", "watchdog", 1.6)
    status = "detected" if detected else "missed"
    reason = "" if detected else f"raised only elsewhere: {HOSTILE}"
    outcome = Outcome(
        exp, status, 0.8 if detected else None, (), ("hardware",), (), "intermittent", reason
    )
    probe = Probe("r0_000_gps_dropout", parse_fault("gps:dropout@30+5"), (exp,))
    control = Probe("r0_001_gps_delay", parse_fault("gps:delay@40+5:0.05"), ())
    cell = Cell(
        "localization.gnss",
        "dropout",
        ("fix_silent",),
        1,
        int(detected),
        0,
        0,
        0.8 if detected else None,
        1.6,
        ("hardware",) if detected else (),
        True,
        True,
        () if detected else (reason,),
    )
    return Coverage(
        profile="husky",
        profile_source="husky (shipped)",
        backgrounds=(Background(Path(f"/data/{HOSTILE}.bag"), "ros1", 395.3, ()),),
        results=(
            ProbeResult(probe, Path("/x/r0_000_gps_dropout.bag"), (outcome,), ()),
            ProbeResult(control, None, (), (), f"not injected: {HOSTILE}"),
        ),
        cells=(cell,),
        unplanned=(Unplanned("drive", "speed", "odd", "frozen_someday", "", "no expectation"),),
        unseen=(Unseen("imu.wx", "no monitor reads the field or a column derived from it"),),
        primitives=("localization.gnss", "drive.speed"),
        times=1,
        seconds=12.0,
    )


def test_json_and_html_escape_and_say_what_is_blind(tmp_path: Path) -> None:
    cov = _coverage(detected=True)
    assert cov.blind == ("drive.speed",)
    paths = write_coverage_outputs(cov, tmp_path)
    doc = json.loads(paths["json"].read_text(encoding="utf-8"))
    assert doc == json.loads(json.dumps(coverage_document(cov)))
    assert doc["blind_primitives"] == ["drive.speed"]
    assert doc["cells"][0]["status"] == "detected"
    html = paths["report"].read_text(encoding="ascii")
    assert "<script>alert" not in html
    assert "&lt;script&gt;" in html
    assert "No fault kind was detected on" in html
    assert "drive.speed" in html


def test_a_miss_shows_its_reason_and_the_markdown_escapes_pipes() -> None:
    cov = _coverage(detected=False)
    assert set(cov.blind) == {"localization.gnss", "drive.speed"}
    text = coverage_markdown([cov])
    row = next(line for line in text.splitlines() if line.startswith("| `localization.gnss`"))
    assert "| missed |" in row
    assert "raised only elsewhere" in row
    assert "\\|x" in row  # a pipe in a reason does not split the row
    assert "no expectation" in text
    assert "`imu.wx`" in text
    assert "not injected" in text
