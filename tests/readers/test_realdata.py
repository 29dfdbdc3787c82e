"""Real third-party recordings, read in place from ../shared/realdata (skipped when absent).

Expected counts are the ones ../shared/realdata/SOURCES.md reports for each file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from safety_audit.errors import LogReadError
from safety_audit.profile import Profile, parse_profile
from safety_audit.readers import IntegrityKind, extract_signals, open_log

_TAIL = """
tasks:
  - name: t
    skills: [s]
skills:
  s:
    primitives:
      p: {severity: 2, extent: 2, occurrence: 1}
"""


def profile(signals_yaml: str) -> Profile:
    return parse_profile(f"name: realdata\nsignals:\n{signals_yaml}{_TAIL}", source="<test>")


def counts(path: Path) -> dict[str, int]:
    with open_log(path) as src:
        return {topic: n for topic, (_, n) in src.topics.items()}


def test_ros1_husky_drive(realdata: Path) -> None:
    prof = profile("""
  gps:
    topic: /fix
    type: sensor_msgs/msg/NavSatFix
    period_s: 0.4
    fields: {lat_deg: latitude, lon_deg: longitude, alt_m: altitude, status: status.status}
  imu:
    topic: /imu/data
    type: sensor_msgs/msg/Imu
    period_s: 0.0333
    stamp: header
    fields: {az_mps2: linear_acceleration.z, wz_radps: angular_velocity.z}
  odom:
    topic: /husky_velocity_controller/odom
    type: nav_msgs/msg/Odometry
    period_s: 0.1
    fields: {x_m: pose.pose.position.x, vx_mps: twist.twist.linear.x, frame: header.frame_id}
""")
    signals = extract_signals(realdata / "ros1/robot_localization/test1.bag", prof)
    assert signals.format == "ros1"
    assert {name: len(f) for name, f in signals.frames.items()} == {
        "gps": 989,
        "imu": 11865,
        "odom": 3952,
    }
    gps = signals.frames["gps"].to_pandas()
    assert gps["lat_deg"].between(42.375799, 42.377113).all()
    assert gps["alt_m"].min() == pytest.approx(-28.0)
    assert gps["alt_m"].max() == pytest.approx(13.8)
    assert (gps["status"] == 1.0).all()
    assert signals.frames["imu"].to_pandas()["az_mps2"].between(-7.53, 7.41).all()
    assert signals.frames["odom"]["frame"][0] == "odom"
    assert (signals.end_ns - signals.start_ns) / 1e9 == pytest.approx(395.3, abs=0.1)
    lossy = {IntegrityKind.DECODE_ERROR, IntegrityKind.UNREADABLE, IntegrityKind.MISSING_TOPIC}
    assert not [i for i in signals.integrity if i.kind in lossy]


def test_ros1_bag_merged_from_several_runs(realdata: Path) -> None:
    """Chunks overlap in time here; every pose still comes out, in log-time order."""
    path = realdata / "ros1/evo/ROS_example.bag"
    assert counts(path) == {"ORB-SLAM": 8362, "S-PTAM": 5439, "groundtruth": 12765}
    with open_log(path) as src:
        times = np.fromiter((m.log_time_ns for m in src.iter_messages()), dtype=np.int64)
    assert len(times) == 26566
    assert bool(np.all(np.diff(times) >= 0))


def test_ros1_gps_with_two_connections_on_one_topic(realdata: Path) -> None:
    assert counts(realdata / "ros1/rviz_satellite/sample.bag") == {"/gps/fix": 151}
    assert counts(realdata / "ros1/rosbag2_bag_v2/test_bag_multiple_connections.bag") == {
        "/int_test_topic": 2,
        "/rosout": 2,
        "/test_topic": 2,
    }


def test_mcap_nav2_turtlebot(realdata: Path) -> None:
    path = realdata / "mcap/evo/nav2_turtlebot.mcap"
    assert counts(path) == {"/amcl_pose": 135, "/odom": 2639, "/tf": 5422, "/tf_static": 1}
    prof = profile("""
  odom:
    topic: /odom
    type: nav_msgs/msg/Odometry
    period_s: 0.037
    fields: {x_m: pose.pose.position.x, qz: pose.pose.orientation.z, child: child_frame_id}
  amcl:
    topic: /amcl_pose
    type: geometry_msgs/msg/PoseWithCovarianceStamped
    fields: {x_m: pose.pose.position.x, cov_xx: "pose.covariance[0]"}
""")
    signals = extract_signals(path, prof)
    assert signals.format == "mcap"
    assert len(signals.frames["odom"]) == 2639
    assert len(signals.frames["amcl"]) == 135
    assert set(signals.frames["odom"]["child"]) == {"base_link"}
    assert (signals.end_ns - signals.start_ns) / 1e9 == pytest.approx(97.36, abs=0.1)


@pytest.mark.parametrize("bag", ["test_bag_sqlite3", "test_bag_mcap"])
def test_ros2_bags_with_every_standard_type(realdata: Path, bag: str) -> None:
    path = realdata / "ros2/geocam_rosbags_rs" / bag
    topics = counts(path)
    assert len(topics) == 94
    assert sum(topics.values()) == 188
    prof = profile("""
  fix:
    topic: /test/sensor_msgs/nav_sat_fix
    type: sensor_msgs/msg/NavSatFix
    fields: {lat_deg: latitude, lon_deg: longitude, alt_m: altitude}
  imu:
    topic: /test/sensor_msgs/imu
    type: sensor_msgs/msg/Imu
    fields: {az_mps2: linear_acceleration.z}
  battery:
    topic: /test/sensor_msgs/battery_state
    type: sensor_msgs/msg/BatteryState
    fields: {voltage_v: voltage}
  odom:
    topic: /test/nav_msgs/odometry
    type: nav_msgs/msg/Odometry
    fields: {x_m: pose.pose.position.x}
""")
    signals = extract_signals(path, prof)
    assert signals.format == "ros2"
    assert {n: len(f) for n, f in signals.frames.items()} == dict.fromkeys(
        ("fix", "imu", "battery", "odom"), 2
    )
    assert signals.frames["fix"]["lat_deg"].tolist() == pytest.approx([37.7749] * 2)
    assert signals.frames["fix"]["lon_deg"].tolist() == pytest.approx([-122.4194] * 2)
    assert signals.frames["imu"]["az_mps2"].tolist() == pytest.approx([9.8] * 2)
    assert signals.frames["battery"]["voltage_v"].tolist() == pytest.approx([12.6] * 2)
    # The fixture's NavSatFix stamps are 5.5 and 13.9 s before their log times (its other
    # signals' are within 0.1 s, or a period, of theirs): a header lag, nothing lost.
    (lag,) = signals.integrity
    assert (lag.kind, lag.topic) == (IntegrityKind.CLOCK_OFFSET, "/test/sensor_msgs/nav_sat_fix")
    assert lag.size == pytest.approx(-9.71, abs=0.01)


def test_ros2_dashing_bag_without_type_definitions(realdata: Path) -> None:
    prof = profile("""
  imu:
    topic: /imu
    type: sensor_msgs/msg/Imu
    period_s: 0.04
    fields: {az_mps2: linear_acceleration.z}
  battery:
    topic: /battery
    type: sensor_msgs/msg/BatteryState
    fields: {voltage_v: voltage}
  pose:
    topic: /pose
    type: geometry_msgs/msg/PoseStamped
    fields: {x_m: pose.position.x}
""")
    signals = extract_signals(realdata / "ros2/plotjuggler/rosbag2_test", prof)
    assert {n: len(f) for n, f in signals.frames.items()} == dict.fromkeys(
        ("imu", "battery", "pose"), 1565
    )
    assert (signals.frames["imu"]["az_mps2"] == 153.0).all()
    assert signals.frames["battery"].to_pandas()["voltage_v"].between(-1.0, 1.0).all()


def test_ros2_bag_whose_qos_strings_disagree_still_reads(realdata: Path) -> None:
    """rosbags' own reader yields 0 of these 20 messages; SOURCES.md lists 10 on /topic."""
    prof = profile("""
  chatter:
    topic: /topic
    type: std_msgs/msg/String
    fields: {text: data}
""")
    for storage in ("talker_sqlite3", "talker_mcap"):
        signals = extract_signals(realdata / "ros2/rosbag2" / storage, prof)
        assert len(signals.frames["chatter"]) == 10, storage
        assert signals.frames["chatter"]["text"][0] == "Hello, world! 0"


def test_service_event_schema_breaks_only_its_own_topic(realdata: Path) -> None:
    path = realdata / "ros2/rosbag2/bag_with_topics_and_service_events_mcap"
    prof = profile("""
  strings:
    topic: /test_topic1
    type: test_msgs/msg/Strings
    fields: {s: string_value}
  service:
    topic: /test_service1/_service_event
    type: test_msgs/srv/BasicTypes_Event
    fields: {seq: info.sequence_number}
""")
    signals = extract_signals(path, prof)
    assert list(signals.frames) == ["strings"]
    (issue,) = signals.integrity
    assert issue.kind is IntegrityKind.DECODE_ERROR
    assert issue.topic == "/test_service1/_service_event"
    assert issue.detail.startswith("4 of 4 messages")


@pytest.mark.parametrize(
    "name",
    [
        "TenMessages/TenMessages-ch-chx-mx-pad-rch-st-sum.mcap",  # indexed reader: KeyError
        "TenMessages/TenMessages-ch-chx-mx-rch-rsh-st-sum.mcap",
        "TenMessages/TenMessages-pad.mcap",
        "OneSchemalessMessage/OneSchemalessMessage-ch-chx-mx-pad-rch-st-sum.mcap",
    ],
)
def test_mcap_conformance_variants(realdata: Path, name: str) -> None:
    expected = 1 if name.startswith("One") else 10
    with open_log(realdata / "mcap-conformance" / name) as src:
        assert sum(1 for _ in src.iter_messages()) == expected
        assert sum(n for _, n in src.topics.values()) == expected
        assert src.integrity == ()


@pytest.mark.parametrize(
    ("relative", "words"),
    [
        ("ros1/rosbag.js/empty-file.bag", "empty file"),
        ("ros2/rosbag2/wrong_rmw_test_sqlite3", "wrong_format"),
    ],
)
def test_unreadable_real_recordings_fail_in_one_line(
    realdata: Path, relative: str, words: str
) -> None:
    path = realdata / relative
    with pytest.raises(LogReadError) as err:
        open_log(path)
    assert "\n" not in str(err.value)
    assert str(path) in str(err.value)
    assert words in str(err.value)


def test_empty_real_bags_open_with_no_messages(realdata: Path) -> None:
    for relative in ("ros1/rosbag.js/no-messages.bag", "ros2/rosbag2/empty_bag"):
        with open_log(realdata / relative) as src:
            assert list(src.iter_messages()) == []
            assert (src.start_ns, src.end_ns) == (0, 0)
