"""The recording itself: topics, rates, stamps, content, formats and determinism."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from zarco_checker import Run

from safety_audit.errors import ConfigError
from safety_audit.sim import LOG_START_NS, TOPICS, simulate

RATES_HZ = {
    "/zarco/gps1/fix": 10.0,
    "/zarco/gps2/fix": 10.0,
    "/zarco/imu/data": 100.0,
    "/zarco/compass/heading": 20.0,
    "/zarco/odom": 50.0,
    "/zarco/thrusters/cmd": 20.0,
    "/zarco/thrusters/feedback": 20.0,
    "/zarco/battery": 1.0,
    "/zarco/gcs/heartbeat": 1.0,
}
LATENCY_MAX_NS = 100_000_000


def test_unknown_scenario_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="kraken"):
        simulate("kraken", tmp_path / "x.mcap")
    assert not (tmp_path / "x.mcap").exists()


def test_existing_bag_directory_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="exists"):
        simulate("nominal", tmp_path, fmt="ros2")


def test_every_topic_at_its_rate(nominal: Run, thruster: Run) -> None:
    for run in (nominal, thruster):
        msgs = run.messages
        assert set(msgs) == set(TOPICS)
        assert {t: len(v) for t, v in msgs.items()} == dict(run.result.message_counts)
        span_s = (run.result.end_ns - run.result.start_ns) / 1e9
        for topic, rate_hz in RATES_HZ.items():
            t_ns = np.array([t for t, _ in msgs[topic]])
            assert np.all(np.diff(t_ns) == round(1e9 / rate_hz)), topic
            assert len(t_ns) == math.floor(span_s * rate_hz + 1e-9) + 1, topic
        assert len(msgs["/zarco/mission/goal"]) == 1
        assert len(msgs["/zarco/mission/events"]) == 4
        assert run.result.start_ns == LOG_START_NS


def test_header_stamps_trail_log_time_by_a_small_latency(nominal: Run) -> None:
    for topic, entries in nominal.messages.items():
        if not hasattr(entries[0][1], "header") and topic != "/zarco/gcs/heartbeat":
            continue
        lags = set()
        for t_ns, msg in entries:
            header = msg if topic == "/zarco/gcs/heartbeat" else msg.header
            lags.add(t_ns - (header.stamp.sec * 1_000_000_000 + header.stamp.nanosec))
        assert len(lags) == 1, topic  # one fixed latency per sensor
        assert 0 <= lags.pop() <= LATENCY_MAX_NS, topic


def test_goal_is_published_at_skill_start(nominal: Run) -> None:
    ((t_ns, goal),) = nominal.messages["/zarco/mission/goal"]
    (goto,) = nominal.result.gotos
    assert t_ns == goto.start_ns
    assert goal.header.frame_id == "map"
    assert (goal.pose.position.x, goal.pose.position.y) == goto.goal_xy_m
    theta = math.degrees(2.0 * math.atan2(goal.pose.orientation.z, goal.pose.orientation.w))
    assert theta == pytest.approx(goto.goal_theta_deg)
    distance_m = math.hypot(*goto.goal_xy_m)
    assert 60.0 <= distance_m <= 80.0


def test_sensors_agree_with_each_other(nominal: Run) -> None:
    msgs = nominal.messages
    odom = dict(msgs["/zarco/odom"])
    # GNSS around the Porto origin, within centimetres of the odometry (after its 50 ms lag).
    lat0, lon0 = nominal.result.origin_lat_lon_deg
    m_per_deg_lat = 111_034.0
    m_per_deg_lon = 111_319.0 * math.cos(math.radians(lat0))
    for topic in ("/zarco/gps1/fix", "/zarco/gps2/fix"):
        errors = []
        for t_ns, fix in msgs[topic][10:]:
            ref = odom[t_ns - 40_000_000]  # odometry describes t - 20 ms, GNSS t - 50 ms
            east = (fix.longitude - lon0) * m_per_deg_lon
            north = (fix.latitude - lat0) * m_per_deg_lat
            errors.append(
                math.hypot(east - ref.pose.pose.position.x, north - ref.pose.pose.position.y)
            )
            assert fix.status.status == 0
            assert not np.any(fix.position_covariance)
        assert np.median(errors) < 0.06, topic
    # Compass: magnetic heading, 0 north, clockwise, against the odometry's ENU yaw.
    diffs = []
    for t_ns, heading in msgs["/zarco/compass/heading"][10:]:
        if t_ns not in odom:  # both describe t - 20 ms; they coincide every 100 ms
            continue
        q = odom[t_ns].pose.pose.orientation
        yaw_deg = math.degrees(2.0 * math.atan2(q.z, q.w))
        diffs.append((heading.data - (90.0 - yaw_deg) + 180.0) % 360.0 - 180.0)
    assert abs(np.median(diffs) - 1.2) < 0.5  # Porto's declination is about 1.2 deg west
    assert np.percentile(np.abs(diffs), 99) < 4.0
    # IMU: gravity on z, yaw rate as the odometry's, zero covariances.
    imu = [m for _, m in msgs["/zarco/imu/data"]]
    assert np.mean([m.linear_acceleration.z for m in imu]) == pytest.approx(9.80665, abs=0.02)
    assert not any(np.any(m.linear_acceleration_covariance) for m in imu)
    odom_wz = np.array([m.twist.twist.angular.z for _, m in msgs["/zarco/odom"]])
    imu_wz = np.array([m.angular_velocity.z for m in imu[::2]])
    assert (
        np.abs(np.convolve(imu_wz - odom_wz[: len(imu_wz)], np.ones(50) / 50, "valid")).max() < 0.05
    )
    # Battery: a lead-acid pack near 25 V, discharging.
    for _, batt in msgs["/zarco/battery"]:
        assert 24.0 < batt.voltage < 26.0
        assert batt.current < 0.0
        assert 0.0 < batt.percentage <= 1.0
    assert all(h.frame_id == "gcs" for _, h in msgs["/zarco/gcs/heartbeat"])
    assert all(
        m.header.frame_id == "map" and m.child_frame_id == "base_link"
        for _, m in msgs["/zarco/odom"]
    )


def test_imu_is_the_body_frame_kinematic_acceleration(thruster: Run) -> None:
    # During the fast turns of the surges, a_y is the centripetal u*r of the odometry.
    msgs = thruster.messages
    odom = msgs["/zarco/odom"]
    imu = dict(msgs["/zarco/imu/data"])
    pairs = [
        (
            m.twist.twist.linear.x * m.twist.twist.angular.z,
            imu[t - 10_000_000].linear_acceleration.y,
        )
        for t, m in odom
        if t - 10_000_000 in imu
    ]
    expected, measured = np.array(pairs).T
    big = np.abs(expected) > 0.3
    assert big.sum() > 100
    assert np.median(np.abs(measured[big] - expected[big])) < 0.08


def test_schemas_are_valid_ros2msg(nominal: Run) -> None:
    factory = DecoderFactory()
    seen = set()
    with nominal.path.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        assert reader.get_header().profile == "ros2"
        for chunk in summary.chunk_indexes:
            assert chunk.compression == "zstd"
        for schema, channel, message in reader.iter_messages():
            if channel.topic in seen:
                continue
            seen.add(channel.topic)
            assert schema is not None
            assert schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            decoder = factory.decoder_for("cdr", schema)
            assert decoder is not None
            decoder(message.data)
    assert seen == set(TOPICS)


def test_recordings_stay_small(nominal: Run, thruster: Run) -> None:
    for run in (nominal, thruster):
        assert run.path.stat().st_size < 2 * 1024 * 1024


def test_messages_are_written_in_log_time_order(thruster: Run) -> None:
    with thruster.path.open("rb") as stream:
        times = [m.log_time for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert times == sorted(times)
