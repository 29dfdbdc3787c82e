"""extract_signals on synthetic Zarco recordings: frames, and every kind of integrity finding."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.writer import Writer as McapWriter
from rosbags.rosbag2 import CompressionMode, StoragePlugin
from rosbags.typesys import Stores, get_typestore

from safety_audit.errors import ConfigError
from safety_audit.profile import Profile, load_profile, parse_profile
from safety_audit.readers import IntegrityKind, Signals, extract_signals, open_log

NS = 1_000_000_000
ZARCO = load_profile()
XSS = "</script><img src=x onerror=alert(1)>"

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
    """A minimal profile around the given ``signals:`` block."""
    return parse_profile(f"name: adhoc\nsignals:\n{signals_yaml}{_TAIL}")


def kinds(signals: Signals) -> list[tuple[IntegrityKind, str]]:
    return [(i.kind, i.topic) for i in signals.integrity]


def test_all_formats_give_identical_frames(rec) -> None:
    recs = rec.zarco(2.0)
    paths = [
        rec.mcap(recs),
        rec.ros2(recs, name="sqlite"),
        rec.ros2(recs, name="mcapbag", storage=StoragePlugin.MCAP),
        rec.ros1(recs),
    ]
    results = [extract_signals(p, ZARCO) for p in paths]
    reference = results[0]
    assert set(reference.frames) == set(ZARCO.signals)
    assert reference.integrity == ()
    for other in results[1:]:
        assert list(other.frames) == list(reference.frames)
        for name, frame in reference.frames.items():
            pd.testing.assert_frame_equal(other.frames[name].to_pandas(), frame.to_pandas())
        assert other.integrity == ()
        assert other.topics == reference.topics
        assert (other.start_ns, other.end_ns) == (reference.start_ns, reference.end_ns)
    assert [r.format for r in results] == ["mcap", "ros2", "ros2", "ros1"]


@pytest.mark.parametrize(
    "mode", [CompressionMode.FILE, CompressionMode.MESSAGE], ids=lambda m: m.name.lower()
)
@pytest.mark.parametrize(
    "storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP], ids=lambda s: s.name.lower()
)
def test_compressed_ros2_bags_read_like_plain_ones(
    rec, mode: CompressionMode, storage: StoragePlugin
) -> None:
    recs = rec.zarco(0.5)
    plain = extract_signals(rec.mcap(recs), ZARCO)
    packed = extract_signals(rec.ros2(recs, storage=storage, compression=mode), ZARCO)
    assert packed.integrity == ()
    assert list(packed.frames) == list(plain.frames)
    for name, frame in plain.frames.items():
        pd.testing.assert_frame_equal(packed.frames[name].to_pandas(), frame.to_pandas())


def test_frame_layout_and_values(rec) -> None:
    recs = rec.zarco(2.0)
    signals = extract_signals(rec.mcap(recs), ZARCO)
    for name, frame in signals.frames.items():
        assert frame.t_ns.dtype == np.int64
        assert bool(np.all(np.diff(frame.t_ns) >= 0))
        assert list(frame.columns) == list(ZARCO.signals[name].fields)
    odom = signals.frames["odom"]
    assert len(odom) == 101  # 2 s at 0.02 s, both ends included
    assert odom.t_ns[0] == rec.t0_ns
    assert all(values.dtype == np.float64 for _, values in odom.items())
    np.testing.assert_allclose(odom["x_m"], 0.1 * np.arange(101))
    thrust = signals.frames["thrust_cmd"]
    np.testing.assert_allclose(thrust["right"], 0.4)
    assert signals.frames["gps1"]["status"].dtype == np.float64
    events = signals.frames["events"]["text"]
    assert events.dtype == object
    assert json.loads(events[2]) == {"event": "note", "k": 2}
    assert signals.frames["heartbeat"]["frame_id"].tolist() == ["gcs-0", "gcs-1", "gcs-2"]
    assert signals.start_ns == recs[0].log_ns
    assert signals.end_ns == recs[-1].log_ns
    assert signals.topics["/zarco/imu/data"] == ("sensor_msgs/msg/Imu", 201)


def test_missing_required_topic_is_an_issue_not_an_exception(rec) -> None:
    recs = rec.zarco(1.0, skip=["imu", "supervisor_mode", "heartbeat"])
    signals = extract_signals(rec.mcap(recs), ZARCO)
    assert "imu" not in signals.frames
    assert "supervisor_mode" not in signals.frames  # optional: silently absent
    (issue,) = signals.integrity
    assert issue.kind is IntegrityKind.MISSING_TOPIC
    assert issue.topic == "/zarco/imu/data"
    assert (issue.start_ns, issue.end_ns) == (signals.start_ns, signals.end_ns)
    assert "'imu'" in issue.detail


def test_gaps_inside_and_at_both_edges(rec) -> None:
    recs = rec.zarco(3.0, silent={"imu": (1.0, 1.5), "compass": (0.0, 0.5), "gps2": (2.0, 9.0)})
    signals = extract_signals(rec.ros2(recs), ZARCO)
    gaps = {i.topic: i for i in signals.integrity if i.kind is IntegrityKind.GAP}
    assert set(gaps) == {"/zarco/imu/data", "/zarco/compass/heading", "/zarco/gps2/fix"}
    imu = gaps["/zarco/imu/data"]
    assert (imu.start_ns, imu.end_ns) == (rec.t0_ns + 990_000_000, rec.t0_ns + 1_500_000_000)
    compass = gaps["/zarco/compass/heading"]
    assert (compass.start_ns, compass.end_ns) == (rec.t0_ns, rec.t0_ns + NS // 2)
    assert "before its first message" in compass.detail
    gps2 = gaps["/zarco/gps2/fix"]
    assert (gps2.start_ns, gps2.end_ns) == (rec.t0_ns + 1_900_000_000, signals.end_ns)
    assert "after its last message" in gps2.detail
    assert [i.kind for i in signals.integrity] == [IntegrityKind.GAP] * 3
    assert [i.start_ns for i in signals.integrity] == sorted(i.start_ns for i in gaps.values())
    relaxed = extract_signals(rec.ros2(recs, name="again"), ZARCO, gap_factor=100.0)
    assert relaxed.integrity == ()  # 100 periods of 0.1 s: a 1.1 s silence is no gap


def test_gap_factor_must_be_positive(rec) -> None:
    with pytest.raises(ValueError, match="gap_factor"):
        extract_signals(rec.mcap(rec.zarco(0.2)), ZARCO, gap_factor=0.0)


def test_truncated_mcap_gives_frames_and_a_truncated_issue(rec) -> None:
    recs = rec.zarco(4.0)
    path = rec.mcap(recs, chunk_size=8192)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    signals = extract_signals(path, ZARCO)
    truncated = [i for i in signals.integrity if i.kind is IntegrityKind.TRUNCATED]
    assert len(truncated) == 1
    assert truncated[0].topic == ""
    odom = signals.frames["odom"]
    assert 0 < len(odom) < 201
    np.testing.assert_allclose(odom["x_m"], 0.1 * np.arange(len(odom)))
    assert signals.end_ns < recs[-1].log_ns
    # The last message read bounds the recording: no spurious trailing gaps are reported.
    assert all(i.kind is not IntegrityKind.UNREADABLE for i in signals.integrity)


def test_type_mismatch_is_a_decode_error_and_drops_the_frame(rec) -> None:
    prof = profile(
        "  heading:\n    topic: /zarco/compass/heading\n    type: std_msgs/msg/Float32\n"
        "    period_s: 0.05\n    fields: {deg: data}\n"
    )
    signals = extract_signals(rec.mcap(rec.zarco(1.0)), prof)
    assert signals.frames == {}
    (issue,) = signals.integrity
    assert issue.kind is IntegrityKind.DECODE_ERROR
    assert issue.topic == "/zarco/compass/heading"
    assert "21 of 21" in issue.detail
    assert "std_msgs/msg/Float64" in issue.detail
    assert (issue.start_ns, issue.end_ns) == (rec.t0_ns, rec.t0_ns + NS)


def test_ros1_spelling_in_the_profile_is_normalised(rec) -> None:
    prof = profile(
        "  heading:\n    topic: /zarco/compass/heading\n    type: std_msgs/Float64\n"
        "    fields: {deg: data}\n"
    )
    signals = extract_signals(rec.ros1(rec.zarco(1.0)), prof)
    assert len(signals.frames["heading"]) == 21
    assert signals.integrity == ()


def test_missing_field_and_bad_index_are_decode_errors(rec) -> None:
    prof = profile(
        "  thrust:\n    topic: /zarco/thrusters/cmd\n    type: std_msgs/msg/Float64MultiArray\n"
        "    fields: {third: 'data[2]'}\n"
        "  gps:\n    topic: /zarco/gps1/fix\n    type: sensor_msgs/msg/NavSatFix\n"
        "    fields: {lat: latitude, speed: velocity.x}\n"
        "  nested:\n    topic: /zarco/odom\n    type: nav_msgs/msg/Odometry\n"
        "    fields: {pose: pose.pose}\n"
    )
    signals = extract_signals(rec.mcap(rec.zarco(0.5)), prof)
    assert signals.frames == {}
    details = {i.topic: i.detail for i in signals.integrity}
    assert all(i.kind is IntegrityKind.DECODE_ERROR for i in signals.integrity)
    assert "'data[2]': index out of range" in details["/zarco/thrusters/cmd"]
    assert "no field 'velocity.x'" in details["/zarco/gps1/fix"]
    assert "not a number or text" in details["/zarco/odom"]


def test_corrupt_payloads_are_counted_and_the_rest_kept(rec) -> None:
    recs = rec.zarco(1.0)
    bad = {r.log_ns for r in recs if r.topic == "/zarco/odom"}
    bad = set(sorted(bad)[10:15])

    def payload(r) -> bytes:
        return (
            b"\x00\x01\x00\x00\xff" if r.log_ns in bad and r.topic == "/zarco/odom" else rec.cdr(r)
        )

    signals = extract_signals(rec.mcap(recs, payload=payload), ZARCO)
    assert len(signals.frames["odom"]) == 51 - 5
    (issue,) = [i for i in signals.integrity if i.kind is IntegrityKind.DECODE_ERROR]
    assert issue.topic == "/zarco/odom"
    assert issue.detail.startswith("5 of 51 messages")
    assert (issue.start_ns, issue.end_ns) == (min(bad), max(bad))
    assert "\n" not in issue.detail


def test_header_stamps_index_the_frame_and_reveal_disorder(rec) -> None:
    prof = profile(
        "  odom:\n    topic: /zarco/odom\n    type: nav_msgs/msg/Odometry\n"
        "    period_s: 0.1\n    stamp: header\n    fields: {x_m: pose.pose.position.x}\n"
    )
    stamps_s = [0.0, 0.1, 0.2, 0.15, 0.3, 0.3, 0.3, 0.4]
    recs = [
        rec.message(
            "/zarco/odom",
            "nav_msgs/msg/Odometry",
            rec.t0_ns + k * NS // 10,
            {
                "header.stamp.sec": 5,
                "header.stamp.nanosec": round(s * NS),
                "pose.pose.position.x": float(k),
            },
        )
        for k, s in enumerate(stamps_s)
    ]
    signals = extract_signals(rec.mcap(recs), prof)
    frame = signals.frames["odom"]
    assert bool(np.all(np.diff(frame.t_ns) >= 0))
    assert frame.t_ns[0] == 5 * NS
    assert frame["x_m"].tolist() == [0.0, 1.0, 3.0, 2.0, 4.0, 5.0, 6.0, 7.0]
    by_kind = {i.kind: i for i in signals.integrity}
    # The stamps are in 1970 while log time is not: an unset clock, in order or not.
    assert set(by_kind) == {
        IntegrityKind.OUT_OF_ORDER,
        IntegrityKind.DUPLICATE,
        IntegrityKind.ZERO_STAMP,
    }
    ooo = by_kind[IntegrityKind.OUT_OF_ORDER]
    assert ooo.detail.startswith("header stamps step back once in file order (of 8 messages)")
    assert ooo.size == pytest.approx(0.05)
    assert ooo.start_ns == ooo.end_ns == rec.t0_ns + 3 * NS // 10
    dup = by_kind[IntegrityKind.DUPLICATE]
    assert dup.detail.startswith("2 of 8 header stamps repeat")
    assert (dup.start_ns, dup.end_ns) == (rec.t0_ns + 5 * NS // 10, rec.t0_ns + 6 * NS // 10)


def test_repeated_log_times_are_duplicates(rec) -> None:
    recs = rec.zarco(0.5, skip=[n for n in ZARCO.signals if n != "compass"])
    recs = sorted([*recs, recs[3], recs[3]], key=lambda r: r.log_ns)
    prof = profile(
        "  compass:\n    topic: /zarco/compass/heading\n    type: std_msgs/msg/Float64\n"
        "    fields: {deg: data}\n"
    )
    signals = extract_signals(rec.ros2(recs), prof)
    (issue,) = signals.integrity
    assert issue.kind is IntegrityKind.DUPLICATE
    assert issue.detail.startswith("2 of 13 log-time stamps repeat")
    assert len(signals.frames["compass"]) == 13


def test_hostile_topic_name_and_text_survive_verbatim(rec) -> None:
    recs = [
        rec.message(XSS, "std_msgs/msg/String", rec.t0_ns + k, {"data": f"<b>{k}</b>&amp;"})
        for k in range(3)
    ]
    prof = profile(
        f"  evil:\n    topic: {json.dumps(XSS)}\n    type: std_msgs/msg/String\n"
        "    fields: {text: data}\n"
        f"  gone:\n    topic: {json.dumps(XSS + '/gone')}\n    type: std_msgs/msg/String\n"
        "    fields: {text: data}\n"
    )
    signals = extract_signals(rec.mcap(recs), prof)
    assert signals.topics == {XSS: ("std_msgs/msg/String", 3)}
    assert signals.frames["evil"]["text"].tolist() == [
        "<b>0</b>&amp;",
        "<b>1</b>&amp;",
        "<b>2</b>&amp;",
    ]
    (issue,) = signals.integrity
    assert issue.topic == XSS + "/gone"
    assert XSS in issue.detail


def test_two_signals_on_one_topic_decode_it_once(rec) -> None:
    prof = profile(
        "  pos:\n    topic: /zarco/odom\n    type: nav_msgs/msg/Odometry\n"
        "    period_s: 0.02\n    fields: {x: pose.pose.position.x}\n"
        "  vel:\n    topic: /zarco/odom\n    type: nav_msgs/msg/Odometry\n"
        "    period_s: 0.02\n    fields: {vx: twist.twist.linear.x}\n"
    )
    path = rec.mcap(rec.zarco(1.0))
    with open_log(path) as src:
        calls = []
        original = src.deserialize

        def counting(raw):  # type: ignore[no-untyped-def]
            calls.append(raw.log_time_ns)
            return original(raw)

        src.deserialize = counting  # type: ignore[method-assign]
        # The library path; the fast path decodes only its cross-check samples this way.
        signals = extract_signals(src, prof, fast=False)
        assert len(calls) == 51
        assert sum(1 for _ in src.iter_messages()) > 0  # the caller's source stays open
    assert len(signals.frames["pos"]) == len(signals.frames["vel"]) == 51
    assert signals.integrity == ()


def test_malformed_field_path_is_a_config_error(rec) -> None:
    prof = profile(
        "  odom:\n    topic: /zarco/odom\n    type: nav_msgs/msg/Odometry\n"
        "    fields: {x: 'pose..x'}\n"
    )
    with pytest.raises(ConfigError, match=r"signals\.odom\.fields\.x"):
        extract_signals(rec.mcap(rec.zarco(0.1)), prof)


def test_json_encoded_mcap_through_attribute_access(tmp_path: Path) -> None:
    path = tmp_path / "json.mcap"
    with path.open("wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="", library="tests")
        schema = writer.register_schema("geometry_msgs/msg/PoseStamped", "jsonschema", b"{}")
        channel = writer.register_channel("/goal", "json", schema)
        for k in range(3):
            doc = {
                "header": {"stamp": {"sec": 7, "nsec": k}, "frame_id": "map"},
                "pose": {"position": {"x": k, "y": None}, "orientation": {"w": True}},
                "tags": ["a", {"name": "b"}],
            }
            writer.add_message(channel, 100 + k, json.dumps(doc).encode(), 100 + k)
        writer.finish()
    prof = profile(
        "  goal:\n    topic: /goal\n    type: geometry_msgs/msg/PoseStamped\n    stamp: header\n"
        "    fields: {x_m: pose.position.x, y_m: pose.position.y, w: pose.orientation.w,"
        " frame: header.frame_id, tag: 'tags[1].name'}\n"
    )
    signals = extract_signals(path, prof)
    frame = signals.frames["goal"]
    assert frame.t_ns.tolist() == [7 * NS, 7 * NS + 1, 7 * NS + 2]
    assert frame["x_m"].tolist() == [0.0, 1.0, 2.0]
    assert frame.to_pandas()["y_m"].isna().all()
    assert frame["w"].tolist() == [1.0, 1.0, 1.0]
    assert frame["frame"].tolist() == ["map"] * 3
    assert frame["tag"].tolist() == ["b"] * 3
    # Stamped at 7 s, logged at 100 ns: the header leads log time by 7 s.
    assert [(i.kind, i.size) for i in signals.integrity] == [
        (IntegrityKind.CLOCK_OFFSET, pytest.approx(7.0))
    ]


def test_ros1_encoded_mcap(tmp_path: Path) -> None:
    noetic = get_typestore(Stores.ROS1_NOETIC)
    msgtype = "sensor_msgs/msg/NavSatFix"
    text, _ = noetic.generate_msgdef(msgtype, ros_version=1)
    path = tmp_path / "ros1.mcap"
    fix = noetic.types[msgtype]
    header = noetic.types["std_msgs/msg/Header"]
    time = noetic.types["builtin_interfaces/msg/Time"]
    status = noetic.types["sensor_msgs/msg/NavSatStatus"]
    with path.open("wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="ros1", library="tests")
        schema = writer.register_schema("sensor_msgs/NavSatFix", "ros1msg", text.encode())
        channel = writer.register_channel("/fix", "ros1", schema)
        for k in range(4):
            msg = fix(
                header=header(seq=k, stamp=time(sec=1, nanosec=k), frame_id="gps"),
                status=status(status=0, service=1),
                latitude=41.0 + k,
                longitude=-8.0,
                altitude=3.0,
                position_covariance=np.zeros(9),
                position_covariance_type=0,
            )
            data = bytes(noetic.serialize_ros1(msg, msgtype))
            writer.add_message(channel, 10 * k, data, 10 * k)
        writer.finish()
    prof = profile(
        "  gps:\n    topic: /fix\n    type: sensor_msgs/msg/NavSatFix\n"
        "    fields: {lat_deg: latitude, seq: header.seq}\n"
    )
    signals = extract_signals(path, prof)
    assert signals.topics == {"/fix": ("sensor_msgs/msg/NavSatFix", 4)}
    assert signals.frames["gps"]["lat_deg"].tolist() == [41.0, 42.0, 43.0, 44.0]
    assert signals.frames["gps"]["seq"].tolist() == [0.0, 1.0, 2.0, 3.0]


def test_integrity_is_sorted_by_start_kind_topic(rec) -> None:
    recs = rec.zarco(
        2.0, skip=["goal"], silent={"imu": (0.5, 1.0), "odom": (0.5, 1.0), "gps1": (0.0, 1.0)}
    )
    signals = extract_signals(rec.mcap(recs), ZARCO)
    keys = [(i.start_ns, list(IntegrityKind).index(i.kind), i.topic) for i in signals.integrity]
    assert keys == sorted(keys)
    assert kinds(signals)[0] == (IntegrityKind.MISSING_TOPIC, "/zarco/mission/goal")
    assert kinds(signals)[1] == (IntegrityKind.GAP, "/zarco/gps1/fix")
