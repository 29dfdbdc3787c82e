"""``safety-audit inject``: faults written into real recordings, and everything else untouched.

The issue's reproduction on the shipped MCAP sample and on its ROS 2 and ROS 1 siblings: the
output decodes with the libraries users read recordings with (mcap-ros2-support, rosbags),
every message the faults do not touch is byte-identical at the same log time, the audit finds
what was injected where it was not before, and the truth loads as ``tune --truth`` reads it.
Every fault kind is checked on the values it should change; every malformed spec or plan is one
line, exit 2, and nothing written.
"""

from __future__ import annotations

import json
import math
import re
import sqlite3
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Ros2Reader
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

import safety_audit
from safety_audit.cli import main
from safety_audit.errors import ConfigError, LogReadError
from safety_audit.inject import (
    KINDS,
    fault_targets,
    inject,
    parse_fault,
    truth_csv,
    truth_path,
)
from safety_audit.inject._apply import Entry, apply_fault
from safety_audit.inject._formats import read_recording
from safety_audit.inject._spec import check_fault
from safety_audit.profile import default_profile_path, load_profile
from safety_audit.tuning import load_truths

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
NOMINAL = SAMPLES / "zarco_nominal.mcap"
ROS2 = SAMPLES / "zarco_gps_jumps_ros2"
ROS1 = SAMPLES / "zarco_gps_jumps_ros1.bag"
T0 = 1780308000000000000
NS = 1_000_000_000
GPS1 = "/zarco/gps1/fix"
FB = "/zarco/thrusters/feedback"
REPRO = ["--fault", "gps1:dropout@30+20", "--fault", "thrust_fb.right:scale@50+40:0.45"]

# The shipped Zarco profile (the paper's GoTo) reads neither gps1 nor the thruster feedback with
# a monitor (the feedback only decides a GoTo fault's source); the whole mission's does.
MISSION = "zarco_mission"


@pytest.fixture(scope="module")
def nominal_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The nominal mission as a ROS 2 bag and a ROS 1 bag (the simulator's, seed 0)."""
    folder = tmp_path_factory.mktemp("nominal")
    bags = {"ros2": folder / "nominal_ros2", "ros1": folder / "nominal.bag"}
    for fmt, path in bags.items():
        args = ["simulate", "nominal", "--format", fmt, "--no-truth", "-o", str(path)]
        assert main(args) == 0
    return bags


def _mcap_messages(path: Path) -> list[tuple[str, int, bytes, int, int]]:
    with path.open("rb") as stream:
        reader = make_reader(stream)
        return [
            (channel.topic, m.log_time, m.data, m.publish_time, m.sequence)
            for _, channel, m in reader.iter_messages(log_time_order=False)
        ]


def _bag_messages(path: Path) -> list[tuple[str, int, bytes]]:
    with AnyReader([path]) as reader:
        return [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]


def _decoded(path: Path, topic: str) -> Iterator[tuple[int, object]]:
    """Every message of ``topic`` decoded with rosbags' own reader (its recorded definitions)."""
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, t, data in reader.messages(connections=conns):
            yield t, reader.deserialize(data, conn.msgtype)


def _in(t_ns: int, lo: float, hi: float, t0: int = T0) -> bool:
    return lo * NS <= t_ns - t0 < hi * NS


# --- the reproduction --------------------------------------------------------------------


def test_mcap_reproduction_decodes_and_leaves_the_rest_byte_identical(tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    assert main(["inject", str(NOMINAL), "-o", str(out), *REPRO]) == 0
    with out.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages())
    assert decoded, "no message decoded"

    def layout(path: Path) -> tuple[object, ...]:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            assert summary is not None
            return (
                reader.get_header(),
                sorted(summary.schemas.values(), key=lambda s: s.id),
                sorted(summary.channels.values(), key=lambda c: c.id),
                list(reader.iter_metadata()),
                list(reader.iter_attachments()),
            )

    assert layout(out) == layout(NOMINAL)
    before, after = _mcap_messages(NOMINAL), _mcap_messages(out)
    untouched = {GPS1, FB}
    assert [m for m in before if m[0] not in untouched] == [
        m for m in after if m[0] not in untouched
    ]
    gps_before = [m for m in before if m[0] == GPS1]
    gps_after = [m for m in after if m[0] == GPS1]
    assert gps_after == [m for m in gps_before if not _in(m[1], 30, 50)]
    assert len(gps_after) < len(gps_before)
    # The feedback: right scaled to 45 % inside 50-90 s, left and the rest as they were.
    fb_before = {m[1]: m for m in before if m[0] == FB}
    fb_after = [m for m in after if m[0] == FB]
    assert [m[1] for m in fb_after] == sorted(fb_before)
    old = dict(_decoded(NOMINAL, FB))
    new = dict(_decoded(out, FB))
    scaled = 0
    for _, t, data, _, _ in fb_after:
        if not _in(t, 50, 90):
            assert data == fb_before[t][2]
            continue
        assert new[t].data[0] == old[t].data[0]  # type: ignore[attr-defined]
        assert new[t].data[1] == pytest.approx(0.45 * old[t].data[1])  # type: ignore[attr-defined]
        scaled += 1
    assert scaled > 700  # 20 Hz over 40 s


def _faults(profile: str, path: Path) -> set[tuple[str, str | None, str, float, float]]:
    """(rule, unit, source, raised, cleared) of every fault the audit raises, from the start."""
    with safety_audit.readers.open_log(path) as src:
        t0 = src.start_ns
    result = safety_audit.audit(path, profile=profile)
    return {
        (
            f.rule,
            f.unit,
            f.source.value,
            round((f.raised_ns - t0) / NS, 2),
            math.inf if f.cleared_ns is None else round((f.cleared_ns - t0) / NS, 2),
        )
        for f in result.detection.faults
    }


def _new_faults(
    profile: str, before: Path, after: Path
) -> set[tuple[str, str | None, str, float, float]]:
    return _faults(profile, after) - _faults(profile, before)


@pytest.mark.parametrize("fmt", ["mcap", "ros2", "ros1"])
def test_the_audit_finds_both_injected_faults(
    fmt: str, tmp_path: Path, nominal_bags: dict[str, Path]
) -> None:
    recording = NOMINAL if fmt == "mcap" else nominal_bags[fmt]
    out = tmp_path / ("x" + (recording.suffix or ""))
    assert main(["inject", str(recording), "-o", str(out), *REPRO]) == 0
    # The shipped profile: the dropout is a gap of gps1 over the window, absent before.
    gaps = [
        i
        for i in safety_audit.audit(out).signals.integrity
        if i.kind.value == "gap" and i.topic == GPS1
    ]
    assert not [
        i
        for i in safety_audit.audit(recording).signals.integrity
        if i.kind.value == "gap" and i.topic == GPS1
    ]
    with safety_audit.readers.open_log(out) as src:
        t0 = src.start_ns
    assert any(g.start_ns - t0 <= 30.2 * NS and g.end_ns - t0 >= 49.8 * NS for g in gaps), gaps
    # The mission profile: each is a hardware fault of its unit over its window, new.
    found = _new_faults(MISSION, recording, out)
    gps = {f for f in found if f[0] == "gps1_silent"}
    assert gps, found
    assert all(u == "gnss.gps1" and src == "hardware" and 30 <= s <= 31 for _, u, src, s, _ in gps)
    drive = {f for f in found if f[0] in ("right_departs", "right_weak")}
    assert drive, found
    assert all(
        u == "drives.right" and src == "hardware" and 50 <= s <= 52 and e <= 92
        for _, u, src, s, e in drive
    )
    assert {f[1] for f in found} == {"gnss.gps1", "drives.right"}, found


@pytest.mark.parametrize("recording", [ROS2, ROS1], ids=["ros2", "ros1"])
def test_bags_keep_every_other_message_and_decode(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / ("x" + recording.suffix)
    faults = ["--fault", "gps1:dropout@30+20", "--fault", "thrust_fb.right:scale@50+20:0.45"]
    assert main(["inject", str(recording), "-o", str(out), *faults]) == 0
    before, after = _bag_messages(recording), _bag_messages(out)
    assert [m for m in before if m[0] not in (GPS1, FB)] == [
        m for m in after if m[0] not in (GPS1, FB)
    ]
    t0 = min(m[1] for m in before)
    assert [m for m in after if m[0] == GPS1] == [
        m for m in before if m[0] == GPS1 and not _in(m[1], 30, 50, t0)
    ]
    old = dict(_decoded(recording, FB))
    new = dict(_decoded(out, FB))
    assert sorted(old) == sorted(new)
    for t, msg in new.items():
        factor = 0.45 if _in(t, 50, 70, t0) else 1.0
        assert msg.data[1] == pytest.approx(factor * old[t].data[1])  # type: ignore[attr-defined]
    assert truth_path(out).is_file()


# --- every kind ----------------------------------------------------------------------------------

PROFILE = load_profile()


def _inject_one(tmp_path: Path, spec: str, seed: int = 0, name: str = "k.mcap") -> Path:
    out = tmp_path / name
    inject(NOMINAL, out, [parse_fault(spec)], PROFILE, seed=seed)
    return out


def _fields(path: Path, topic: str, get: str) -> dict[int, float]:
    out = {}
    for t, msg in _decoded(path, topic):
        value: object = msg
        for part in get.split("."):
            value = value[int(part)] if part.isdigit() else getattr(value, part)  # type: ignore[index]
        out[t] = float(value)  # type: ignore[arg-type]
    return out


COMPASS = "/zarco/compass/heading"
KIND_CASES = {
    "stuck": ("compass.heading_deg:stuck@20+10:123.5", lambda o, n, t: n == 123.5),
    "bias": ("compass.heading_deg:bias@20+10:5", lambda o, n, t: n == pytest.approx(o + 5)),
    "scale": ("compass.heading_deg:scale@20+10:0.5", lambda o, n, t: n == pytest.approx(o / 2)),
    "jump": ("compass.heading_deg:jump@20+10:-30", lambda o, n, t: n == pytest.approx(o - 30)),
    "invalid": ("compass.heading_deg:invalid@20+10", lambda o, n, t: math.isnan(n)),
    "noise": ("compass.heading_deg:noise@20+10:2", lambda o, n, t: abs(n - o) < 20),
}


@pytest.mark.parametrize("kind", sorted(KIND_CASES))
def test_each_value_kind_changes_the_field_in_the_window_only(kind: str, tmp_path: Path) -> None:
    spec, holds = KIND_CASES[kind]
    out = _inject_one(tmp_path, spec)
    old, new = _fields(NOMINAL, COMPASS, "data"), _fields(out, COMPASS, "data")
    assert sorted(old) == sorted(new)
    inside = [t for t in old if _in(t, 20, 30)]
    assert len(inside) > 150
    for t in old:
        if _in(t, 20, 30):
            assert holds(old[t], new[t], t), (t, old[t], new[t])
        else:
            assert new[t] == old[t]
    if kind == "noise":
        assert np.std([new[t] - old[t] for t in inside]) == pytest.approx(2, rel=0.2)


def test_bias_ramp_rises_over_the_window(tmp_path: Path) -> None:
    out = _inject_one(tmp_path, "compass.heading_deg:bias@20+10:10:ramp")
    old, new = _fields(NOMINAL, COMPASS, "data"), _fields(out, COMPASS, "data")
    for t in old:
        if _in(t, 20, 30):
            assert new[t] - old[t] == pytest.approx(10 * ((t - T0) / NS - 20) / 10, abs=1e-6)


def test_stuck_default_and_stale_hold_the_value_before_start(tmp_path: Path) -> None:
    old = _fields(NOMINAL, COMPASS, "data")
    before = max(t for t in old if (t - T0) < 20 * NS)
    for spec in ("compass:stale@20+10", "compass.heading_deg:stale@20+10"):
        new = _fields(_inject_one(tmp_path, spec), COMPASS, "data")
        assert {new[t] for t in new if _in(t, 20, 30)} == {old[before]}, spec
    stuck = _fields(_inject_one(tmp_path, "compass.heading_deg:stuck@20+10"), COMPASS, "data")
    assert {stuck[t] for t in stuck if _in(t, 20, 30)} == {old[before]}


def test_whole_message_stale_repeats_the_payload_with_log_times_kept(tmp_path: Path) -> None:
    out = _inject_one(tmp_path, "gps1:stale@20+10")
    before = [m for m in _mcap_messages(NOMINAL) if m[0] == GPS1]
    after = [m for m in _mcap_messages(out) if m[0] == GPS1]
    assert [m[1] for m in before] == [m[1] for m in after]
    last = max((m for m in before if (m[1] - T0) < 20 * NS), key=lambda m: m[1])
    assert {m[2] for m in after if _in(m[1], 20, 30)} == {last[2]}


def test_invalid_status_is_no_fix_and_coordinates_nan(tmp_path: Path) -> None:
    out = _inject_one(tmp_path, "gps1.status:invalid@20+10")
    status = _fields(out, GPS1, "status.status")
    assert {status[t] for t in status if _in(t, 20, 30)} == {-1}
    assert {status[t] for t in status if not _in(t, 20, 30)} == {0}
    zero = _fields(_inject_one(tmp_path, "compass:invalid@20+10:0", name="z.mcap"), COMPASS, "data")
    assert {zero[t] for t in zero if _in(t, 20, 30)} == {0.0}
    whole = _inject_one(tmp_path, "gps1:invalid@20+10", name="w.mcap")
    lat = _fields(whole, GPS1, "latitude")
    assert all(math.isnan(lat[t]) for t in lat if _in(t, 20, 30))


@pytest.mark.parametrize(("kind", "shift"), [("delay", -0.5), ("clock_jump", 3.0)])
def test_header_kinds_shift_the_stamps_in_the_window(
    kind: str, shift: float, tmp_path: Path
) -> None:
    out = _inject_one(tmp_path, f"gps1:{kind}@20+10:{abs(shift) if kind == 'delay' else shift}")

    def stamps(path: Path) -> dict[int, int]:
        return {
            t: m.header.stamp.sec * NS + m.header.stamp.nanosec  # type: ignore[attr-defined]
            for t, m in _decoded(path, GPS1)
        }

    old, new = stamps(NOMINAL), stamps(out)
    for t in old:
        expected = round(shift * NS) if _in(t, 20, 30) else 0
        assert new[t] - old[t] == expected


def test_reorder_permutes_log_times_within_the_bound(tmp_path: Path) -> None:
    out = _inject_one(tmp_path, "gps1:reorder@20+10:0.5", seed=4)
    before = [m for m in _mcap_messages(NOMINAL) if m[0] == GPS1]
    after = [m for m in _mcap_messages(out) if m[0] == GPS1]
    assert [m[2] for m in before] == [m[2] for m in after]  # file order and payloads kept
    assert sorted(m[1] for m in before) == sorted(m[1] for m in after)
    moved = [(a[1], b[1]) for a, b in zip(before, after, strict=True) if a[1] != b[1]]
    assert moved
    assert all(_in(a, 20, 30) and abs(a - b) < 0.5 * NS for a, b in moved)


def test_every_kind_is_tested() -> None:
    tested = set(KIND_CASES) | {"dropout", "stale", "delay", "clock_jump", "reorder"}
    assert tested == set(KINDS)


def test_same_inputs_and_seed_give_the_same_bytes(tmp_path: Path) -> None:
    specs = ["compass.heading_deg:noise@20+10:2", "gps1:reorder@40+10:0.3", *REPRO[1::2]]
    faults = [parse_fault(s) for s in specs]
    paths = [tmp_path / f"{n}.mcap" for n in ("a", "b", "c")]
    for path, seed in zip(paths, (7, 7, 8), strict=True):
        inject(NOMINAL, path, faults, PROFILE, seed=seed)
    a, b, c = (p.read_bytes() for p in paths)
    assert a == b
    assert a != c


# --- the truth -----------------------------------------------------------------------------------


def test_truth_loads_as_tune_reads_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.mcap"
    assert main(["inject", str(NOMINAL), "-o", str(out), *REPRO]) == 0
    # The paper's profile reads neither signal with a primitive: labelled, no fault expected.
    truths = load_truths([truth_path(out)], PROFILE)
    found = truths.find(out)
    assert found is not None
    assert found.labels == ()
    assert "no primitive of profile zarco reads gps1" in truth_path(out).read_text()
    note = capsys.readouterr().err
    assert "no primitive of profile zarco reads gps1, thrust_fb" in note
    # The mission profile's primitives read both: one label each, over the window.
    mission = tmp_path / "m.mcap"
    assert main(["inject", str(NOMINAL), "-o", str(mission), "--profile", MISSION, *REPRO]) == 0
    assert "note" not in capsys.readouterr().err
    profile = load_profile(MISSION)
    assert fault_targets(profile, "thrust_fb") == ("energy.drives",)
    labels = load_truths([truth_path(mission)], profile).by_name["m.mcap"].labels
    assert {(lb.skill, lb.primitive, lb.start_s, lb.end_s, lb.source) for lb in labels} == {
        ("localization", "gnss", 30.0, 50.0, "hardware"),
        ("energy", "drives", 50.0, 90.0, "hardware"),
    }
    faults = [parse_fault(s) for s in REPRO[1::2]]
    assert truth_csv("m.mcap", faults, profile) == truth_path(mission).read_text()


# --- bad input -----------------------------------------------------------------------------------

BAD_SPECS = [
    "gps9:dropout@30+20",  # a signal the profile does not map
    "gps1.speed:bias@30+20:1",  # a field the signal does not map
    "gps1:dropout@99+20",  # outside the recording
    "gps1:dropout@120+1",
    "gps1:melt@30+20",  # an unknown kind
    "gps1.lat_deg:bias@30+20",  # PARAM missing
    "gps1.lat_deg:bias@30+20:x",  # a bad PARAM
    "gps1.lat_deg:bias@30+20:nan",
    "gps1.lat_deg:bias@30+20:inf",
    "gps1.lat_deg:scale@30+20:1:2",
    "gps1:noise@30+20:-1",
    "gps1:reorder@30+20:0",
    "gps1:dropout@30+20:1",
    "gps1:dropout@30+0",
    "gps1:dropout@-5+10",
    "gps1.status:dropout@30+20",  # a whole-signal kind on a field
    "compass:delay@30+20:1",  # no header
    "events.text:bias@30+20:1",  # not a number
    "gps1:dropout",  # malformed
    "gps1:dropout@30",
    "gps1@30+20",
    ":dropout@30+20",
    "gps1:dropout@30+20x",
    "gps1:dropout@thirty+20",
    "",
    "gps1:dropout@30+20\n; rm -rf /",
    "g" * 300 + ":dropout@1+1",
    "gps1:dropout@\u0663\u0660+20",  # digits, but not ASCII ones
]


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("spec", BAD_SPECS)
def test_a_bad_fault_is_one_line_exit_2_and_nothing_written(
    spec: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out.mcap"
    args = ["inject", str(NOMINAL), "-o", str(out), "--fault", "gps2:dropout@1+2"]
    assert main([*args, "--fault", spec]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert "fault " in err
    assert spec.strip()[:20].replace("\n", "\\n") in err or not spec.strip()
    assert _listing(tmp_path) == []


BAD_PLANS = [
    "faults: [gps1:melt@30+20]",
    "faults: []",
    "faults: gps1:dropout@30+20",
    "seed: 3",
    "faults: [gps1:dropout@30+20]\nseed: -1",
    "faults: [gps1:dropout@30+20]\nseed: 1.5",
    "faults: [gps1:dropout@30+20]\nspeed: 3",
    "faults: [{signal: gps1}]",
    "- gps1:dropout@30+20",
    "faults: [gps1:dropout@30+20",
    "",
]


@pytest.mark.parametrize("plan", BAD_PLANS)
def test_a_bad_plan_is_one_line_exit_2_and_nothing_written(
    plan: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "w"
    folder.mkdir()
    plan_path = tmp_path / "plan.yaml"
    plan_path.write_text(plan, encoding="utf-8")
    out = folder / "out.mcap"
    assert main(["inject", str(NOMINAL), "-o", str(out), "--plan", str(plan_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert _listing(folder) == []


def test_a_plan_injects_with_its_seed(tmp_path: Path) -> None:
    plan = tmp_path / "plan.yaml"
    plan.write_text("seed: 5\nfaults:\n  - compass.heading_deg:noise@20+10:1\n", "utf-8")
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    assert main(["inject", str(NOMINAL), "-o", str(a), "--plan", str(plan)]) == 0
    fault = "compass.heading_deg:noise@20+10:1"
    args = ["inject", str(NOMINAL), "-o", str(b), "--fault", fault, "--seed", "5"]
    assert main(args) == 0
    assert a.read_bytes() == b.read_bytes()


def test_no_fault_and_the_input_as_output_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["inject", str(NOMINAL), "-o", str(tmp_path / "x.mcap")]) == 2
    assert main(["inject", str(NOMINAL), "-o", str(NOMINAL), *REPRO]) == 2
    assert main(["inject", str(ROS2), "-o", str(ROS2 / "x"), *REPRO]) == 2
    assert "overwrite the input" in capsys.readouterr().err
    assert _listing(tmp_path) == []


# --- the page ------------------------------------------------------------------------------------

PAGE = (ROOT / "docs" / "inject.md").read_text(encoding="utf-8")


def test_the_page_documents_every_kind() -> None:
    table = re.findall(r"^\| `(\w+)` \|", PAGE, flags=re.MULTILINE)
    assert table == list(KINDS)


def _page_examples() -> list[str]:
    line = next(ln for ln in PAGE.splitlines() if ln.startswith("Examples:"))
    index = PAGE.index(line)
    paragraph = PAGE[index : PAGE.index("\n\n", index)]
    return re.findall(r"`([^`]+@[^`]+)`", paragraph)


@pytest.mark.parametrize("spec", _page_examples())
def test_the_page_examples_inject(spec: str, tmp_path: Path) -> None:
    result = inject(NOMINAL, tmp_path / "e.mcap", [parse_fault(spec)], PROFILE)
    assert result.changed[0] > 0


def test_the_page_plan_injects(tmp_path: Path) -> None:
    plan = PAGE.split("```yaml\n", 1)[1].split("```", 1)[0]
    (tmp_path / "plan.yaml").write_text(plan, encoding="utf-8")
    args = ["inject", str(NOMINAL), "-o", str(tmp_path / "p.mcap")]
    assert main([*args, "--plan", str(tmp_path / "plan.yaml"), "--profile", MISSION]) == 0
    assert len(truth_path(tmp_path / "p.mcap").read_text().splitlines()) == 4


@pytest.mark.parametrize(
    ("recording", "name"),
    [(NOMINAL, "x.bag"), (ROS1, "x.mcap"), (ROS2, "x.mcap"), (ROS2, "x.bag"), (NOMINAL, "d")],
)
def test_an_output_named_as_another_format_or_an_existing_folder_is_refused(
    recording: Path, name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "d").mkdir()
    out = tmp_path / name
    faults = ["--fault", "gps1:dropout@30+20"]
    assert main(["inject", str(recording), "-o", str(out), *faults]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert _listing(tmp_path) == ["d"]
    assert _listing(tmp_path / "d") == []


# --- every signal, field and kind: a result or one named error, never a traceback ----------------


def _outcome(text: str) -> str:
    """``ok`` or the error's line."""
    try:
        parse_fault(text)
    except ConfigError as err:
        return str(err)
    return "ok"


@given(st.text(max_size=60))
@settings(max_examples=300, deadline=None)
def test_any_text_parses_or_is_one_named_error(text: str) -> None:
    outcome = _outcome(text)
    assert outcome == "ok" or (outcome.startswith("fault ") and "\n" not in outcome)


def _specs(profile_name: str) -> list[str]:
    profile = load_profile(profile_name)
    params = {"bias": ":1", "scale": ":0.5", "noise": ":1", "jump": ":2", "delay": ":0.5"}
    params |= {"clock_jump": ":3", "reorder": ":0.5"}
    specs = []
    for signal, spec in sorted(profile.signals.items()):
        for kind in KINDS:
            specs.append(f"{signal}:{kind}@40+2{params.get(kind, '')}")
            specs += [f"{signal}.{f}:{kind}@40+2{params.get(kind, '')}" for f in spec.fields]
    return specs


def test_every_signal_field_and_kind_applies_or_is_one_named_error() -> None:
    rec = read_recording(NOMINAL, "mcap")
    by_topic: dict[str, list[Entry]] = {}
    for m in rec.messages:
        by_topic.setdefault(rec.topics[m.key], []).append(m)
    profile = load_profile(MISSION)
    applied, bad = 0, []
    for text in _specs(MISSION):
        fault = parse_fault(text)
        signal = profile.signals[fault.signal]
        entries = by_topic.get(signal.topic, [])
        codec = rec.codecs.get(entries[0].key) if entries else None
        try:
            check_fault(fault, profile, 99.1)
            out = apply_fault(fault, signal, entries, codec, T0, np.random.default_rng(0))
        except ConfigError as err:
            if "\n" in str(err) or text not in str(err):
                bad.append(str(err))
            continue
        applied += 1
        assert [e.position for e in out] == sorted(e.position for e in out)
        if codec is not None:
            changed = [e for e, o in zip(out, entries, strict=False) if e.data != o.data]
            for e in changed[:3]:
                codec.decode(e.data)
    assert bad == []
    assert applied > 200, applied


def test_a_field_fault_targets_the_primitives_that_read_that_field() -> None:
    husky = load_profile("husky")
    assert fault_targets(husky, "odom", "vx_mps") == ("drive.speed",)
    assert fault_targets(husky, "odom", "wz_radps") == ("localization.heading_rate",)
    assert fault_targets(husky, "odom") == ("drive.speed", "localization.heading_rate")
    # east_m and north_m are derived from the fix's latitude and longitude.
    assert fault_targets(husky, "gps", "lat_deg") == ("localization.gnss",)
    mission = load_profile(MISSION)
    assert fault_targets(mission, "thrust_fb", "right") == ("energy.drives",)
    assert fault_targets(PROFILE, "gps1") == ()


HUSKY_BAG = ROOT.parent / "shared" / "realdata" / "ros1" / "robot_localization" / "test1.bag"


@pytest.mark.skipif(not HUSKY_BAG.is_file(), reason="needs ../shared/realdata")
def test_a_real_husky_bag_takes_a_gnss_dropout_the_profile_finds(tmp_path: Path) -> None:
    out = tmp_path / "h.bag"
    assert main(["inject", str(HUSKY_BAG), "-o", str(out), "--profile", "husky",
                 "--fault", "gps:dropout@30+10"]) == 0  # fmt: skip
    before, after = _bag_messages(HUSKY_BAG), _bag_messages(out)
    assert [m for m in before if m[0] != "/fix"] == [m for m in after if m[0] != "/fix"]
    found = _new_faults("husky", HUSKY_BAG, out)
    assert any(f[0] == "fix_silent" and f[2] == "hardware" and 30 <= f[3] <= 32 for f in found)
    labels = load_truths([truth_path(out)], load_profile("husky")).by_name["h.bag"].labels
    assert [(lb.skill, lb.primitive, lb.start_s, lb.end_s) for lb in labels] == [
        ("localization", "gnss", 30.0, 40.0)
    ]


REALDATA = ROOT.parent / "shared" / "realdata"
REAL_COPIES = [
    "mcap/solvcon/vehicle_lz4.mcap",
    "mcap/solvcon/vehicle_unchunked.mcap",
    "mcap/evo/nav2_turtlebot.mcap",
    "mcap/lichtblick/example-2.mcap",
    "ros2/geocam_rosbags_rs/test_bag_mcap/test_bag_mcap.mcap",
    "ros2/plotjuggler/rosbag2_test",
    "ros2/bagel/mcap_file_zstd",
    "ros2/bagel/db3_file_zstd",
    "ros2/rosbag2/talker_sqlite3",
    "ros1/imu_tools/sparkfun_razor.bag",
    "ros1/rviz_satellite/sample.bag",
]


def _every_message(path: Path) -> list[tuple[str, int, bytes]]:
    if path.suffix == ".mcap":
        return [m[:3] for m in _mcap_messages(path)]
    if path.suffix == ".bag":
        return _bag_messages(path)
    with Ros2Reader(path) as reader:
        return [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]


@pytest.mark.parametrize("name", REAL_COPIES)
def test_real_recordings_copy_byte_for_byte(name: str, tmp_path: Path) -> None:
    path = REALDATA / name
    if not path.exists():
        pytest.skip("needs ../shared/realdata")
    with safety_audit.readers.open_log(path) as src:
        fmt = src.format
    rec = read_recording(path, fmt)
    out = tmp_path / ("copy" + (path.suffix if path.is_file() else ""))
    rec.write(out, rec.messages)
    assert _every_message(out) == _every_message(path)


def test_a_bag_without_the_definition_of_its_type_is_refused_by_name(tmp_path: Path) -> None:
    path = REALDATA / "ros2" / "rosbag2" / "cdr_test_sqlite3"
    if not path.exists():
        pytest.skip("needs ../shared/realdata")
    rec = read_recording(path, "ros2")
    with pytest.raises(LogReadError, match="no definition of test_msgs/msg/Arrays"):
        rec.write(tmp_path / "copy", rec.messages)
    assert _listing(tmp_path) == []


def test_a_damaged_recording_is_refused_not_copied_whole(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    truncated = SAMPLES / "zarco_thruster_fault_truncated.mcap"
    out = tmp_path / "t.mcap"
    assert main(["inject", str(truncated), "-o", str(out), "--fault", "gps1:dropout@3+2"]) == 3
    err = capsys.readouterr().err
    assert "damaged (truncated" in err
    assert len(err.strip().splitlines()) == 1
    assert _listing(tmp_path) == []


@pytest.mark.parametrize("fmt", ["ros2", "ros1"])
def test_bags_take_the_header_and_reorder_kinds(
    fmt: str, tmp_path: Path, nominal_bags: dict[str, Path]
) -> None:
    recording = nominal_bags[fmt]
    out = tmp_path / ("x.bag" if fmt == "ros1" else "x")
    faults = ["--fault", "gps2:clock_jump@10+5:-2", "--fault", "gps1:reorder@20+10:0.5"]
    assert main(["inject", str(recording), "-o", str(out), *faults]) == 0

    def stamps(path: Path) -> dict[int, int]:
        return {
            t: m.header.stamp.sec * NS + m.header.stamp.nanosec  # type: ignore[attr-defined]
            for t, m in _decoded(path, "/zarco/gps2/fix")
        }

    old, new = stamps(recording), stamps(out)
    assert sorted(old) == sorted(new)
    assert all(new[t] - old[t] == (-2 * NS if _in(t, 10, 15) else 0) for t in old)
    before = [m for m in _bag_messages(recording) if m[0] == GPS1]
    after = [m for m in _bag_messages(out) if m[0] == GPS1]
    assert sorted(m[1] for m in before) == sorted(m[1] for m in after)
    assert {m[2] for m in before} == {m[2] for m in after}
    moved = {m[2]: m[1] for m in after}
    shifted = [m for m in before if moved[m[2]] != m[1]]
    assert shifted
    assert all(_in(m[1], 20, 30) and abs(moved[m[2]] - m[1]) < 0.5 * NS for m in shifted)


def test_two_faults_on_one_signal_compose(tmp_path: Path) -> None:
    faults = [parse_fault(s) for s in ("compass.heading_deg:bias@20+10:5", "compass:dropout@25+2")]
    out = tmp_path / "c.mcap"
    inject(NOMINAL, out, faults, PROFILE)
    old, new = _fields(NOMINAL, COMPASS, "data"), _fields(out, COMPASS, "data")
    assert set(new) == {t for t in old if not _in(t, 25, 27)}
    assert all(new[t] == pytest.approx(old[t] + (5 if _in(t, 20, 30) else 0)) for t in new)


def test_tune_takes_an_injected_recording_and_its_truth(tmp_path: Path) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    out = corpus / "x.mcap"
    assert main(["inject", str(NOMINAL), "-o", str(out), "--profile", MISSION, *REPRO]) == 0
    args = ["tune", str(corpus), "--truth", str(truth_path(out)), "--profile", MISSION]
    assert main([*args, "--sweep", "supervisor.xcrit=20", "-o", str(tmp_path / "t")]) == 0
    doc = json.loads((tmp_path / "t" / "tuning.json").read_text(encoding="utf-8"))
    assert doc["corpus"]["labelled"] == 1
    (mission,) = doc["missions"]
    assert (mission["labels"], mission["found"], mission["false_alarms"]) == (2, 2, 0)


# --- a bag that carries no definitions: --types --------------------------------------------------

VAL_MSG = "float64 x\nint32 n\n"


@pytest.fixture(scope="module")
def bare_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A ROS 2 bag of a custom type whose definition it does not record, its .msg, a profile."""
    folder = tmp_path_factory.mktemp("bare")
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(VAL_MSG, "my_pkg/msg/Val"))
    val = store.types["my_pkg/msg/Val"]
    bag = folder / "bare"
    with Ros2Writer(bag, version=8) as writer:
        conn = writer.add_connection("/val", "my_pkg/msg/Val", typestore=store)
        for i in range(100):
            data = store.serialize_cdr(val(x=float(i), n=i), "my_pkg/msg/Val")
            writer.write(conn, NS + i * NS // 10, data)
    with sqlite3.connect(bag / "bare.db3") as db:  # as rosbag2 before Iron: no definitions
        db.execute("DELETE FROM message_definitions")
        db.execute("UPDATE topics SET type_description_hash = ''")
    meta = (bag / "metadata.yaml").read_text(encoding="utf-8")
    meta = re.sub(r"type_description_hash:\s*\n?\s*RIHS01_\w+", "type_description_hash: ''", meta)
    (bag / "metadata.yaml").write_text(meta, encoding="utf-8")
    (folder / "types" / "my_pkg" / "msg").mkdir(parents=True)
    (folder / "types" / "my_pkg" / "msg" / "Val.msg").write_text(VAL_MSG, encoding="utf-8")
    text = (
        default_profile_path()
        .read_text(encoding="utf-8")
        .replace(
            "\nsignals:\n",
            "\nsignals:\n  val:\n    topic: /val\n    type: my_pkg/msg/Val\n    required: false\n"
            "    fields: {x: x, n: n}\n",
            1,
        )
    )
    profile = folder / "val.yaml"
    profile.write_text(text, encoding="utf-8")
    return bag, folder / "types", profile


def test_a_bag_without_definitions_takes_them_from_types(
    bare_bag: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag, types, profile = bare_bag
    with Ros2Reader(bag) as reader:
        assert reader.connections[0].msgdef.data == ""  # the bag really carries none
    out = tmp_path / "o"
    args = ["inject", str(bag), "-o", str(out), "--profile", str(profile)]
    # Without the definition: the value cannot be changed, nor the topic written.
    assert main([*args, "--fault", "val.x:scale@2+3:10"]) == 2
    assert "cannot be decoded" in capsys.readouterr().err
    assert main([*args, "--fault", "val:dropout@2+3"]) == 3
    assert "no definition of my_pkg/msg/Val" in capsys.readouterr().err
    assert _listing(tmp_path) == []
    assert main([*args, "--fault", "val.x:scale@2+3:10", "--types", str(types)]) == 0
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(VAL_MSG, "my_pkg/msg/Val"))
    with Ros2Reader(out) as reader:
        got = {
            t: store.deserialize_cdr(d, "my_pkg/msg/Val").x  # type: ignore[attr-defined]
            for _, t, d in reader.messages()
        }
    assert len(got) == 100
    assert all(
        x == (10 if 3 * NS <= t < 6 * NS else 1) * (t - NS) / (NS / 10) for t, x in got.items()
    )


@pytest.mark.parametrize("recording", [ROS2, ROS1], ids=["ros2", "ros1"])
def test_bags_are_deterministic_too(recording: Path, tmp_path: Path) -> None:
    """The same name in two folders: the same bytes in every file (a bag names itself)."""
    spec = ["--fault", "compass.heading_deg:noise@10+5:1", "--seed", "3"]
    outs = [tmp_path / d / ("x" + recording.suffix) for d in ("a", "b")]
    for out in outs:
        out.parent.mkdir()
        assert main(["inject", str(recording), "-o", str(out), *spec]) == 0

    def files(out: Path) -> dict[str, bytes]:
        if out.is_file():
            return {out.name: out.read_bytes()}
        return {p.name: p.read_bytes() for p in sorted(out.iterdir())}

    assert files(outs[0]) == files(outs[1])
