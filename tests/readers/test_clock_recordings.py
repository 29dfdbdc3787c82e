"""Clock defects in whole recordings (MCAP, rosbag2, ROS 1), through the extraction and ``info``.

The recordings are a shipped sample rewritten by :mod:`clock_recordings`: a constant header
lag on odometry, log times stepping back on the IMU, a drift on the battery, a jump on the
heartbeat, zero stamps on one GNSS receiver and 1970 stamps on the other; the unmodified
sample in the same format is the control. Both reading paths must find exactly these, with
their sizes, and nothing on the control, on the shipped samples, or absurd on real recordings.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from safety_audit.cli import cli
from safety_audit.profile import load_profile
from safety_audit.readers import IntegrityKind, check_clocks, extract_signals, is_recording
from safety_audit.readers._clock import CLOCK_KINDS


def _load_generator():  # tests run with --import-mode=importlib: no sibling imports
    name = "clock_recordings"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
        assert spec is not None
        assert spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


cr = _load_generator()
K = IntegrityKind
ZARCO = load_profile()
DEFECTS = (
    cr.Defect("/zarco/odom", offset_s=-0.3),
    cr.Defect("/zarco/imu/data", back=650, back_ms=41.0),
    cr.Defect("/zarco/battery", drift_s_per_h=-3.0),
    cr.Defect("/zarco/gcs/heartbeat", jump_s=1.0),
    cr.Defect("/zarco/gps2/fix", zero=5),
    cr.Defect("/zarco/gps1/fix", zero=7, epoch=1000.0),
)
# The samples' own latencies (header - log): odometry 20 ms.
EXPECTED = {
    (K.CLOCK_OFFSET, "/zarco/odom"): (-0.32, "s"),
    (K.OUT_OF_ORDER, "/zarco/imu/data"): (0.041, "s"),
    (K.CLOCK_OFFSET, "/zarco/battery"): (-3.0, "s/h"),
    (K.CLOCK_JUMP, "/zarco/gcs/heartbeat"): (1.0, "s"),
    (K.ZERO_STAMP, "/zarco/gps2/fix"): (5.0, "messages"),
    (K.ZERO_STAMP, "/zarco/gps1/fix"): (7.0, "messages"),
}
FORMATS = ("mcap", "ros2", "ros1")


def clock_findings(found) -> dict[tuple[IntegrityKind, str], tuple[float, str]]:
    out: dict[tuple[IntegrityKind, str], tuple[float, str]] = {}
    for issue in found:
        if issue.kind in CLOCK_KINDS:
            key = (issue.kind, issue.topic)
            assert key not in out, f"two {key} findings"
            assert issue.size is not None
            out[key] = (issue.size, issue.unit)
    return out


def expected_for(fmt: str) -> dict[tuple[IntegrityKind, str], tuple[float, str]]:
    expected = dict(EXPECTED)
    if fmt == "ros2":
        # rosbag2 sqlite3 rows are read by log time, their file order is not known: the
        # messages logged early come early, and the header stamps after them step back
        # instead: by up to 50 ms (41 ms before the message before it in the file is 51 ms
        # before its own place: past five 10 ms periods).
        expected[(K.OUT_OF_ORDER, "/zarco/imu/data")] = (0.05, "s")
    return expected


def assert_matches(found, expected) -> None:
    got = clock_findings(found)
    assert set(got) == set(expected)
    for key, (size, unit) in expected.items():
        assert got[key][1] == unit, key
        assert got[key][0] == pytest.approx(size, rel=0.02, abs=1e-3), key


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    tmp = tmp_path_factory.mktemp("clock")
    out: dict[tuple[str, str], Path] = {}
    for fmt in FORMATS:
        out[(fmt, "defects")] = cr.make(tmp, fmt, DEFECTS, "defects")
        out[(fmt, "control")] = cr.make(tmp, fmt, (), "control")
    return out


@pytest.mark.parametrize("fast", [True, False], ids=["fast", "library"])
@pytest.mark.parametrize("fmt", FORMATS)
def test_each_defect_is_found_with_its_size(recordings, fmt: str, fast: bool) -> None:
    signals = extract_signals(recordings[(fmt, "defects")], ZARCO, progress=False, fast=fast)
    assert_matches(signals.integrity, expected_for(fmt))
    offset = next(i for i in signals.integrity if i.topic == "/zarco/odom")
    assert offset.detail.startswith("header stamps lag log time by 0.320 s")
    assert offset.detail.endswith("signal 'odom' uses log time")
    (back,) = [i for i in signals.integrity if i.topic == "/zarco/imu/data"]
    if fmt != "ros2":
        assert back.detail.startswith("log time steps back 650 times in file order")
    else:
        assert back.detail.startswith("header stamps step back 650 times in log-time order")
    # Information, not lost data: the frames are whole and sorted.
    imu = signals.frames["imu"]
    assert bool(np.all(np.diff(imu.t_ns) >= 0))
    assert len(imu) == signals.topics["/zarco/imu/data"][1]


@pytest.mark.parametrize("fast", [True, False], ids=["fast", "library"])
@pytest.mark.parametrize("fmt", FORMATS)
def test_the_control_has_no_clock_findings(recordings, fmt: str, fast: bool) -> None:
    signals = extract_signals(recordings[(fmt, "control")], ZARCO, progress=False, fast=fast)
    assert clock_findings(signals.integrity) == {}


@pytest.mark.parametrize("fmt", FORMATS)
def test_check_clocks_scans_every_topic(recordings, fmt: str) -> None:
    assert_matches(check_clocks(recordings[(fmt, "defects")]), expected_for(fmt))
    assert check_clocks(recordings[(fmt, "control")]) == ()
    assert_matches(check_clocks(recordings[(fmt, "defects")], ZARCO), expected_for(fmt))


def test_the_shipped_samples_have_no_clock_findings() -> None:
    samples = sorted(p for p in cr.SAMPLES.iterdir() if is_recording(p))
    assert len(samples) >= 8
    for path in samples:
        assert check_clocks(path, progress=False) == (), path.name
        found = extract_signals(path, ZARCO, progress=False).integrity
        assert clock_findings(found) == {}, path.name


def test_info_shows_the_lag_and_the_reordering(recordings) -> None:
    path = str(recordings[("mcap", "defects")])
    runner = CliRunner()
    plain = runner.invoke(cli, ["info", path])
    assert plain.exit_code == 0, plain.output
    assert "clocks: not checked" in plain.output  # opt-in without a profile, and said so
    for args in (["--clocks"], ["--profile", "zarco"]):
        result = runner.invoke(cli, ["info", path, *args])
        assert result.exit_code == 0, result.output
        clocks = result.output[result.output.index("clocks: ") :]
        assert "clock_offset /zarco/odom" in clocks
        assert "header stamps lag log time by 0.320 s" in clocks
        assert "out_of_order /zarco/imu/data" in clocks
        assert "log time steps back 650 times in file order" in clocks
    doc = json.loads(runner.invoke(cli, ["info", path, "--clocks", "--format", "json"]).output)
    kinds = {(c["kind"], c["topic"]): (c["size"], c["unit"]) for c in doc["clocks"]}
    assert kinds[("clock_offset", "/zarco/odom")] == (pytest.approx(-0.32), "s")
    assert kinds[("out_of_order", "/zarco/imu/data")] == (pytest.approx(0.041), "s")
    control = runner.invoke(cli, ["info", str(recordings[("mcap", "control")]), "--clocks"])
    assert "clocks: header stamps and log times agree" in control.output


def test_realdata_clock_findings_are_sane(realdata: Path) -> None:
    for sub in ("ros1", "ros2", "mcap"):
        for path in sorted((realdata / sub).rglob("*")):
            if not is_recording(path) or path.stat().st_size == 0:
                continue
            try:
                found = check_clocks(path, progress=False)
            except Exception:  # unreadable files are the readers' tests' business
                continue
            for issue in found:
                assert issue.kind in CLOCK_KINDS
                assert issue.size is not None, issue
                assert math.isfinite(issue.size), issue
                assert issue.start_ns <= issue.end_ns
                assert "\n" not in issue.detail
                if issue.unit == "s":
                    assert abs(issue.size) < 86_400, issue  # under a day
                if issue.unit == "s/h":
                    assert abs(issue.size) < 3_600, issue  # slower than real time


def test_the_husky_profile_on_its_realdata_has_no_clock_findings(realdata: Path) -> None:
    husky = load_profile("husky")
    found = extract_signals(realdata / "ros1/robot_localization/test1.bag", husky).integrity
    assert clock_findings(found) == {}


def test_the_audit_reports_both_and_stays_assessable(recordings) -> None:
    import jsonschema  # noqa: PLC0415

    from safety_audit.pipeline import audit  # noqa: PLC0415
    from safety_audit.reports import (  # noqa: PLC0415
        build_report,
        render_html_text,
        result_to_dict,
        schema_path,
    )

    result = audit(recordings[("mcap", "defects")], ZARCO)
    assert result.verdict.assessable
    assert not result.verdict.not_assessed
    doc = result_to_dict(result)
    jsonschema.validate(doc, json.loads(Path(schema_path()).read_text()))
    found = {(i["kind"], i["topic"]): i for i in doc["integrity"]}
    assert found[("clock_offset", "/zarco/odom")]["size"] == pytest.approx(-0.32)
    assert found[("out_of_order", "/zarco/imu/data")]["unit"] == "s"
    clocks = {c["signal"]: (c["topic"], c["stamp"]) for c in doc["clocks"]}
    assert clocks["odom"] == ("/zarco/odom", "log")
    assert set(clocks) == set(ZARCO.signals)
    html = render_html_text(build_report(result))
    start = html.index('<section id="integrity">')
    section = html[start : html.index("</section>", start)]
    assert "header stamps lag log time by 0.320 s" in section
    assert "log time steps back 650 times in file order" in section
    assert "<h3>Clocks</h3>" in section
    assert "/zarco/odom" in section
