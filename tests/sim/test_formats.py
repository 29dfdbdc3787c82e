"""Every scenario in all three formats: identical content, identical audits.

Each scenario runs as a short mission (``simkit.short``: one GoTo with all its faults squeezed
in) so that the whole set stays fast; the content that matters for the formats (topics, NaN
fixes, silent sensors, the mode topic) is all there.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag2 import Reader as Ros2Reader
from simkit import short

from safety_audit.pipeline import audit
from safety_audit.profile import load_profile
from safety_audit.reports import result_to_dict
from safety_audit.sim import (
    FORMATS,
    MODE_TOPIC,
    load_scenario,
    run_scenario,
    scenario_names,
    write_recording,
)
from safety_audit.sim._recording import STORES, build_messages
from safety_audit.sim._scenarios import _KIND_OF_TARGET as MODES_KIND
from safety_audit.sim._scenarios import _MODES, TARGETS

NAMES = scenario_names()
PROFILE = load_profile()
OUT = {"mcap": "rec.mcap", "ros2": "rec_ros2", "ros1": "rec.bag"}


@pytest.mark.parametrize("name", NAMES)
def test_three_formats_audit_to_the_same_result(name: str, tmp_path: Path) -> None:
    sim = run_scenario(short(load_scenario(name)))
    compress = NAMES.index(name) % 2 == 1  # both bag flavours, over the set
    results = {}
    counts = {}
    for fmt in FORMATS:
        written = write_recording(sim, tmp_path / OUT[fmt], fmt, compress=compress)
        counts[fmt] = dict(written.message_counts)
        result = result_to_dict(audit(written.path, PROFILE))
        assert result.pop("recording")["format"] == fmt  # type: ignore[index]
        results[fmt] = json.loads(json.dumps(result))
    assert counts["ros2"] == counts["mcap"] == counts["ros1"]
    assert results["ros2"] == results["mcap"]
    assert results["ros1"] == results["mcap"]


def test_every_target_and_mode_is_exercised_by_some_scenario() -> None:
    used = {(f.target, f.mode) for name in NAMES for f in load_scenario(name).faults}
    assert {target for target, _ in used} == set(TARGETS)
    kinds = {(MODES_KIND.get(target, target), mode) for target, mode in used}
    expected = {(kind, mode) for kind, modes in _MODES.items() for mode in modes}
    assert kinds == expected


@pytest.mark.parametrize("name", ["sensors_degraded", "onboard_misconfigured", "battery_sag"])
def test_packed_messages_are_the_typestores(name: str) -> None:
    sim = run_scenario(short(load_scenario(name)))
    for ros_version in (2, 1):
        packed = build_messages(sim.trajectory, sim.measurements, sim.onboard_modes, ros_version)
        reference = build_messages(
            sim.trajectory, sim.measurements, sim.onboard_modes, ros_version, fast=False
        )
        assert packed == reference, ros_version


def test_bags_carry_the_ros_type_names_and_definitions(tmp_path: Path) -> None:
    sim = run_scenario(short(load_scenario("onboard_misconfigured")))
    ros1 = write_recording(sim, tmp_path / "r.bag", "ros1")
    ros2 = write_recording(sim, tmp_path / "r2", "ros2", compress=True)
    noetic = STORES[1]
    with Ros1Reader(ros1.path) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == set(ros1.message_counts)
        for topic, conn in conns.items():
            msgdef, md5 = noetic.generate_msgdef(conn.msgtype, ros_version=1)
            assert conn.digest == md5, topic
            assert conn.msgdef.data == msgdef, topic
        # The bag stores the ROS 1 spelling; rosbags hands it back in ROS 2 spelling.
        assert conns[MODE_TOPIC].msgtype == "std_msgs/msg/String"
        assert reader.message_count == sum(ros1.message_counts.values())
    with (tmp_path / "r.bag").open("rb") as raw:
        head = raw.read(1 << 16)
    assert b"type=sensor_msgs/Imu" in head
    assert b"sensor_msgs/msg/Imu" not in head
    with Ros2Reader(ros2.path) as reader:
        assert reader.compression_mode == "file"
        assert {c.topic: c.msgcount for c in reader.connections} == dict(ros2.message_counts)


def test_ros1_headers_count_per_topic(tmp_path: Path) -> None:
    sim = run_scenario(short(load_scenario("nominal")))
    written = write_recording(sim, tmp_path / "r.bag", "ros1")
    noetic = STORES[1]
    with Ros1Reader(written.path) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/zarco/imu/data"]
        messages: list[Any] = [
            noetic.deserialize_ros1(raw, conn.msgtype) for _, _, raw in reader.messages([conn])
        ]
    seqs = [m.header.seq for m in messages]
    assert seqs == list(range(len(seqs)))


def test_mcap_and_ros2_hold_the_same_cdr(tmp_path: Path) -> None:
    sim = run_scenario(short(load_scenario("sensors_degraded")))
    mcap = write_recording(sim, tmp_path / "r.mcap", "mcap")
    ros2 = write_recording(sim, tmp_path / "r2", "ros2")
    with mcap.path.open("rb") as stream:
        from_mcap = [
            (c.topic, m.log_time, m.data) for _, c, m in make_reader(stream).iter_messages()
        ]
    with Ros2Reader(ros2.path) as reader:
        from_bag = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert sorted(from_bag) == sorted(from_mcap)


def test_the_bag_writers_are_deterministic(tmp_path: Path) -> None:
    # The samples test covers the same seed giving the same simulation and compressed bags.
    sim = run_scenario(short(load_scenario("link_loss")))
    for i in (0, 1):
        write_recording(sim, tmp_path / str(i) / "r2", "ros2")
        write_recording(sim, tmp_path / str(i) / "r.bag", "ros1")
    for rel in ("r2/metadata.yaml", "r2/r2.db3", "r.bag"):
        assert (tmp_path / "0" / rel).read_bytes() == (tmp_path / "1" / rel).read_bytes(), rel
