"""The fast path of extract_signals against the library path: the same frames, bit for bit.

``extract_signals(..., fast=False)`` reads everything through rosbags and the MCAP readers;
the default reads what it can through the fast path. Every comparison here checks that both
give the same frames (index, columns, dtypes, float bits, strings), the same integrity findings,
topics and time span. The fast path must also actually be taken where it should be, or these
comparisons would prove nothing: ``fast_topics`` asks it directly.
"""

from __future__ import annotations

import io
import math
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from safety_audit.errors import LogReadError
from safety_audit.profile import Profile, load_profile, parse_profile
from safety_audit.readers import Signals, extract_signals, open_log
from safety_audit.readers._fast import Request, read_fast
from safety_audit.readers._fastcdr import MessageLayout
from safety_audit.readers._fields import compile_path, leaf
from safety_audit.readers._progress import Progress

from .conftest import HUMBLE, NOETIC, NS, REALDATA, T0_NS, Rec, build, write_mcap, zarco_recs

ZARCO = load_profile()
SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"

_TAIL = {
    "tasks": [{"name": "t", "skills": ["s"]}],
    "skills": {"s": {"primitives": {"p": {"severity": 2, "extent": 2, "occurrence": 1}}}},
}


def make_profile(signals: dict[str, dict[str, object]]) -> Profile:
    return parse_profile(yaml.safe_dump({"name": "adhoc", "signals": signals, **_TAIL}))


# --- comparing the two paths --------------------------------------------------------------------


def _bits(column: pd.Series) -> np.ndarray:
    return column.to_numpy(dtype=np.float64).view(np.int64)


def assert_same(fast: Signals, slow: Signals) -> None:
    assert (fast.path, fast.format) == (slow.path, slow.format)
    assert (fast.start_ns, fast.end_ns) == (slow.start_ns, slow.end_ns)
    assert dict(fast.topics) == dict(slow.topics)
    assert fast.integrity == slow.integrity
    assert list(fast.frames) == list(slow.frames)
    for name, table in slow.frames.items():
        assert fast.frames[name].t_ns.dtype == np.int64
        got, expected = fast.frames[name].to_pandas(), table.to_pandas()
        pd.testing.assert_frame_equal(got, expected, check_exact=True)
        assert got.index.dtype == np.int64
        for column in expected.columns:
            if expected[column].dtype == np.float64:
                assert np.array_equal(_bits(got[column]), _bits(expected[column])), (name, column)
            else:
                assert [type(v) for v in got[column]] == [type(v) for v in expected[column]]


def compare(path: Path, profile: Profile) -> Signals:
    """Both paths on one recording; returns the fast result."""
    fast = extract_signals(path, profile)
    slow = extract_signals(path, profile, fast=False)
    assert_same(fast, slow)
    return fast


def _requests(profile: Profile, present: set[str]) -> dict[str, Request]:
    grouped: dict[str, list[object]] = {}
    for spec in profile.signals.values():
        if spec.topic in present:
            grouped.setdefault(spec.topic, []).append(spec)
    out = {}
    for topic, specs in grouped.items():
        paths: dict[str, None] = {}
        for spec in specs:
            paths.update(dict.fromkeys(spec.fields.values()))  # type: ignore[attr-defined]
        out[topic] = Request(
            frozenset(spec.msgtype for spec in specs),  # type: ignore[attr-defined]
            tuple(paths),
            any(spec.stamp == "header" for spec in specs),  # type: ignore[attr-defined]
        )
    return out


def fast_topics(path: Path, profile: Profile) -> set[str]:
    """The topics the fast path reads itself (the rest is left to the library)."""
    with open_log(path) as source:
        present = {t for t, (_, n) in source.topics.items() if n}
        done = read_fast(source, _requests(profile, present), Progress(0, "", False))
    return set(done)


ZARCO_TOPICS = {spec.topic for spec in ZARCO.signals.values()}


# --- the sample recordings ------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(p.name for p in SAMPLES.glob("*.mcap")))
def test_sample_logs(name: str) -> None:
    path = SAMPLES / name
    compare(path, ZARCO)
    taken = fast_topics(path, ZARCO)
    if "truncated" in name:
        assert taken == set()  # damaged: the library reads and reports it
    else:
        with open_log(path) as source:
            present = set(source.topics)
        assert taken == ZARCO_TOPICS & present


# --- synthetic recordings in every format ---------------------------------------------------------

_FRAMES = ["", "a", "ab", "abc", "base_link", "gps1_link", "é", "ünïcødé", "x" * 13, "odom"]


def _odd(recs: list[Rec]) -> list[Rec]:
    """The recordings' header frame ids (and child frame ids) of varying, odd lengths."""
    out = []
    for i, r in enumerate(recs):
        values = dict(r.values)
        fields = dict(HUMBLE.fielddefs[r.msgtype][1])
        if "header" in fields:
            values["header.frame_id"] = _FRAMES[i % len(_FRAMES)]
        if r.msgtype == "std_msgs/msg/Header":
            values["frame_id"] = _FRAMES[(i * 3) % len(_FRAMES)]
        if "child_frame_id" in fields:
            values["child_frame_id"] = _FRAMES[(i * 7) % len(_FRAMES)]
        out.append(Rec(r.topic, r.msgtype, r.log_ns, values))
    return out


def _cdr(r: Rec, *, little: bool) -> bytes:
    message = build(HUMBLE, r.msgtype, r.values)
    return bytes(HUMBLE.serialize_cdr(message, r.msgtype, little_endian=little))


def _headered(profile: Profile) -> Profile:
    """The profile with a header-stamped twin of every signal whose type has a header."""
    signals: dict[str, dict[str, object]] = {}
    for name, spec in profile.signals.items():
        base = {"topic": spec.topic, "type": spec.msgtype, "fields": dict(spec.fields)}
        if spec.period_s is not None:
            base["period_s"] = spec.period_s
        signals[name] = base
        fields = dict(HUMBLE.fielddefs[spec.msgtype][1])
        if "header" in fields or spec.msgtype == "std_msgs/msg/Header":
            signals[f"{name}_h"] = {**base, "stamp": "header"}
    return make_profile(signals)


ZARCO_H = _headered(ZARCO)


@pytest.mark.parametrize("endian", ["little", "big", "mixed"])
def test_mcap_big_endian_and_odd_frame_ids(rec, endian: str) -> None:
    recs = _odd(rec.zarco(3.0))
    index = {id(r): i for i, r in enumerate(recs)}

    def payload(r: Rec) -> bytes:
        little = endian == "little" or (endian == "mixed" and index[id(r)] % 3 != 0)
        return _cdr(r, little=little)

    path = rec.mcap(recs, payload=payload, chunk_size=4096)
    signals = compare(path, ZARCO_H)
    assert signals.integrity == ()
    assert fast_topics(path, ZARCO_H) == ZARCO_TOPICS
    frames = signals.frames["heartbeat"]["frame_id"].tolist()
    assert frames == [r.values["frame_id"] for r in recs if r.topic == "/zarco/gcs/heartbeat"]


def _write_ros2(path: Path, recs: list[Rec], *, little: bool) -> Path:
    with Ros2Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {}
        for r in recs:
            if r.topic not in conns:
                conns[r.topic] = writer.add_connection(r.topic, r.msgtype, typestore=HUMBLE)
            writer.write(conns[r.topic], r.log_ns, _cdr(r, little=little))
    return path


@pytest.mark.parametrize("little", [True, False], ids=["little", "big"])
def test_ros2_sqlite_big_endian_and_odd_frame_ids(rec, little: bool) -> None:
    path = _write_ros2(rec.root / "bag", _odd(rec.zarco(3.0)), little=little)
    assert compare(path, ZARCO_H).integrity == ()
    assert fast_topics(path, ZARCO_H) == ZARCO_TOPICS


def test_ros1_odd_frame_ids(rec) -> None:
    path = rec.ros1(_odd(rec.zarco(3.0)))
    assert compare(path, ZARCO_H).integrity == ()
    assert fast_topics(path, ZARCO_H) == ZARCO_TOPICS


def test_every_format_of_one_recording(rec) -> None:
    recs = rec.zarco(2.0)
    for path in (
        rec.mcap(recs, compression=CompressionType.LZ4, name="lz4.mcap"),
        rec.mcap(recs, compression=CompressionType.NONE, name="none.mcap"),
        rec.ros2(recs, name="sqlite"),
        rec.ros2(recs, name="mcapbag", storage=StoragePlugin.MCAP),
        rec.ros1(recs),
    ):
        compare(path, ZARCO_H)


def _shuffled(recs: list[Rec]) -> list[Rec]:
    """Repeated log times and steps back on the IMU and odometry topics."""
    out = []
    for i, r in enumerate(recs):
        t = r.log_ns
        if r.topic == "/zarco/imu/data" and i % 5 == 0:
            t = recs[i - 1].log_ns if i else t  # repeat the previous message's time
        if r.topic == "/zarco/odom" and i % 7 == 0:
            t -= 35_000_000  # a step back
        out.append(Rec(r.topic, r.msgtype, t, r.values))
    return out


def test_repeated_and_backward_log_times(rec) -> None:
    recs = _shuffled(rec.zarco(3.0))
    mcap = rec.mcap(recs, chunk_size=2048)
    signals = compare(mcap, ZARCO_H)
    kinds = {(i.kind.value, i.topic) for i in signals.integrity}
    assert ("duplicate", "/zarco/imu/data") in kinds
    assert fast_topics(mcap, ZARCO_H) == ZARCO_TOPICS  # MCAP ties: file order, reproduced
    compare(rec.ros2(recs), ZARCO_H)  # sqlite ties: left to the library
    compare(rec.ros1(recs), ZARCO_H)


def test_one_topic_on_two_channels(rec) -> None:
    recs = rec.zarco(2.0)
    moved = [
        Rec("/zarco/imu/data", r.msgtype, r.log_ns, r.values) if r.topic == "/zarco/imu/data" else r
        for r in recs
    ]
    path = rec.root / "two.mcap"
    with path.open("wb") as stream:
        writer = McapWriter(stream, chunk_size=3000)
        writer.start(profile="ros2", library="tests")
        schemas: dict[str, int] = {}
        channels: dict[tuple[str, int], int] = {}
        for i, r in enumerate(moved):
            if r.msgtype not in schemas:
                text, _ = HUMBLE.generate_msgdef(r.msgtype, ros_version=2)
                schemas[r.msgtype] = writer.register_schema(r.msgtype, "ros2msg", text.encode())
            key = (r.topic, i % 2 if r.topic == "/zarco/imu/data" else 0)
            if key not in channels:
                channels[key] = writer.register_channel(r.topic, "cdr", schemas[r.msgtype])
            writer.add_message(channels[key], r.log_ns, _cdr(r, little=True), r.log_ns)
        writer.finish()
    compare(path, ZARCO_H)
    assert "/zarco/imu/data" in fast_topics(path, ZARCO_H)


# --- what the fast path leaves to the library -----------------------------------------------------


def test_a_bad_payload_leaves_its_topic_to_the_library(rec) -> None:
    recs = rec.zarco(2.0)
    bad = {i for i, r in enumerate(recs) if r.topic == "/zarco/odom"}
    victim = sorted(bad)[10]
    index = {id(r): i for i, r in enumerate(recs)}

    def payload(r: Rec) -> bytes:
        data = _cdr(r, little=True)
        return data[:-40] if index[id(r)] == victim else data

    path = rec.mcap(recs, payload=payload)
    signals = compare(path, ZARCO)
    assert [i.kind.value for i in signals.integrity] == ["decode_error"]
    assert fast_topics(path, ZARCO) == ZARCO_TOPICS - {"/zarco/odom"}


def _signal(topic: str, msgtype: str, **fields: str) -> dict[str, object]:
    return {"topic": topic, "type": msgtype, "fields": fields}


def test_unsupported_paths_and_wrong_types_fall_back_per_topic(rec) -> None:
    path = rec.mcap(rec.zarco(1.0))
    profile = make_profile(
        {
            "odom": _signal("/zarco/odom", "nav_msgs/msg/Odometry", x="pose.pose"),
            "imu": _signal("/zarco/imu/data", "sensor_msgs/msg/Imu", k="nope"),
            "cmd": _signal(
                "/zarco/thrusters/cmd", "std_msgs/msg/Float64MultiArray", l="data[7]", r="data[-1]"
            ),
            "gps": _signal("/zarco/gps1/fix", "sensor_msgs/msg/Imu", x="latitude"),
            "fix": _signal(
                "/zarco/gps2/fix",
                "sensor_msgs/msg/NavSatFix",
                c="position_covariance[8]",
                s="status.service",
                f="header.frame_id",
            ),
        }
    )
    compare(path, profile)
    assert fast_topics(path, profile) == {"/zarco/gps2/fix"}


def test_truncated_and_damaged_mcap_files_are_left_to_the_library(rec) -> None:
    path = rec.mcap(rec.zarco(4.0), chunk_size=8192)
    data = path.read_bytes()
    cut = rec.root / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    compare(cut, ZARCO)
    assert fast_topics(cut, ZARCO) == set()
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    bad = rec.root / "flipped.mcap"
    bad.write_bytes(bytes(flipped))
    compare(bad, ZARCO)


def test_unindexed_mcap_is_left_to_the_library(rec) -> None:
    path = rec.mcap(rec.zarco(1.0), index_types=IndexType.NONE)
    compare(path, ZARCO)


def test_truncated_ros1_bag_is_left_to_the_library(rec) -> None:
    path = rec.ros1(rec.zarco(3.0))
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * 0.6)])
    compare(path, ZARCO)
    assert fast_topics(path, ZARCO) == set()


# --- random recordings -------------------------------------------------------------------------


@settings(max_examples=20, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    st.lists(st.integers(0, 12), min_size=1, max_size=40),
    st.sampled_from(["little", "big", "mixed"]),
    st.integers(256, 20_000),
    st.booleans(),
)
def test_random_small_mcap_recordings(
    tmp_path_factory: pytest.TempPathFactory,
    lengths: list[int],
    endian: str,
    chunk: int,
    ties: bool,
) -> None:
    root = tmp_path_factory.mktemp("random")
    recs = []
    for i, r in enumerate(zarco_recs(0.4)):
        values = dict(r.values)
        if "header.stamp.sec" in values:
            values["header.frame_id"] = "f" * lengths[i % len(lengths)]
        t = r.log_ns - (5_000_000 if ties and i % 4 == 0 else 0)
        recs.append(Rec(r.topic, r.msgtype, t, values))
    order = {id(r): i for i, r in enumerate(recs)}

    def payload(r: Rec) -> bytes:
        little = endian == "little" or (endian == "mixed" and order[id(r)] % 2 == 0)
        return _cdr(r, little=little)

    path = write_mcap(root / "r.mcap", recs, payload=payload, chunk_size=chunk)
    compare(path, ZARCO_H)


# --- the layout against rosbags on random message definitions ---------------------------------

_BASES = [
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "float32", "float64", "string",
]  # fmt: skip
_NUMPY = {
    "bool": np.bool_, "byte": np.int8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64,
}  # fmt: skip


@st.composite
def _definition(draw: st.DrawFn) -> str:
    subs = [f"Sub{i}" for i in range(draw(st.integers(0, 2)))]

    def fields(available: list[str]) -> str:
        lines = []
        for i in range(draw(st.integers(1, 5))):
            base = draw(st.sampled_from(_BASES + [f"test_pkg/{n}" for n in available]))
            shape = draw(st.sampled_from(["", "", "[]", "[2]", "[1]"]))
            lines.append(f"{base}{shape} f{i}")
        return "\n".join(lines)

    texts = {}
    for i in reversed(range(len(subs))):
        texts[subs[i]] = fields(subs[i + 1 :])
    main = fields(subs)
    sep = "\n" + "=" * 80 + "\n"
    return main + "".join(f"{sep}MSG: test_pkg/{n}\n{texts[n]}" for n in subs)


def _value(store, desc, draw):  # type: ignore[no-untyped-def]
    node, detail = desc
    if node == 1:
        return _base(detail[0], draw)
    if node == 2:
        return _message(store, detail, draw)
    sub, length = detail
    n = length if node == 3 else draw(st.integers(0, 3))
    if sub[0] == 1 and sub[1][0] != "string":
        items = [_base(sub[1][0], draw) for _ in range(n)]
        with np.errstate(all="ignore"):
            return np.array(items, dtype=_NUMPY[sub[1][0]])
    return [_value(store, sub, draw) for _ in range(n)]


def _base(name: str, draw):  # type: ignore[no-untyped-def]
    if name == "string":
        alphabet = st.characters(codec="utf-8", exclude_characters="\x00")
        return draw(st.text(alphabet=alphabet, max_size=6))
    if name == "bool":
        return draw(st.booleans())
    if name == "float32":
        raw = struct.pack("<I", draw(st.integers(0, 2**32 - 1)))
        return float(np.frombuffer(raw, "<f4")[0])
    if name == "float64":
        return struct.unpack("<d", struct.pack("<Q", draw(st.integers(0, 2**64 - 1))))[0]
    info = np.iinfo(_NUMPY[name])
    return draw(st.integers(int(info.min), int(info.max)))


def _message(store, typename, draw):  # type: ignore[no-untyped-def]
    fields = store.fielddefs[typename][1]
    return store.types[typename](**{name: _value(store, desc, draw) for name, desc in fields})


def _leaf_paths(store, typename: str, prefix: str = ""):  # type: ignore[no-untyped-def]
    for name, (node, detail) in store.fielddefs[typename][1]:
        path = prefix + name
        if node == 1:
            yield path
        elif node == 2:
            yield from _leaf_paths(store, detail, path + ".")
        elif detail[0][0] == 1 and detail[0][1][0] != "string":
            yield from (f"{path}[{i}]" for i in (0, 1, -1))


def _key(value: object) -> tuple[str, object]:
    if isinstance(value, float | np.floating):
        return ("f", struct.pack("<d", float(value)))
    return ("s", value)


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.data(), _definition(), st.sampled_from(["le", "be", "ros1"]))
def test_layout_matches_rosbags_on_random_types(data: st.DataObject, text: str, enc: str) -> None:
    """Values equal rosbags' bit for bit; a batch rosbags rejects in part is refused."""
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, "test_pkg/msg/Main"))
    msgtype = "test_pkg/msg/Main"
    draw = data.draw
    messages = [_message(store, msgtype, draw) for _ in range(draw(st.integers(1, 6)))]
    if enc == "ros1":
        raws = [bytes(store.serialize_ros1(m, msgtype)) for m in messages]
    else:
        raws = [bytes(store.serialize_cdr(m, msgtype, little_endian=enc == "le")) for m in messages]
    if draw(st.booleans()):  # damage one message
        i = draw(st.integers(0, len(raws) - 1))
        damaged = bytearray(raws[i])
        how = draw(st.sampled_from(["cut", "flip", "grow"]))
        if how == "cut" and damaged:
            damaged = damaged[: draw(st.integers(0, len(damaged) - 1))]
        elif how == "flip" and damaged:
            damaged[draw(st.integers(0, len(damaged) - 1))] = draw(st.integers(0, 255))
        else:
            damaged += bytes(draw(st.integers(1, 6)))
        raws[i] = bytes(damaged)
    paths = list(_leaf_paths(store, msgtype))
    chosen = draw(st.lists(st.sampled_from(paths), max_size=4, unique=True)) if paths else []
    encoding = "ros1" if enc == "ros1" else "cdr"
    layout = MessageLayout.compile(store, msgtype, chosen, stamp=False, encoding=encoding)
    getters = [compile_path(p) for p in chosen]
    if layout is None:  # refused only where the library cannot read a path either
        failures = 0
        for get in getters:
            try:
                leaf(get(messages[0]))
            except Exception:
                failures += 1
        assert failures
        return
    pad = bytes(draw(st.integers(0, 3)))
    buf = np.frombuffer(pad + b"".join(raws) + bytes(3), dtype=np.uint8)
    sizes = np.array([len(r) for r in raws], dtype=np.int64)
    starts = (len(pad) + np.concatenate([[0], np.cumsum(sizes)[:-1]])).astype(np.int64)
    decoded = layout.decode(buf, starts, sizes)
    expected = []
    for raw in raws:
        try:
            if enc == "ros1":
                message = store.deserialize_ros1(raw, msgtype)
            else:
                message = store.deserialize_cdr(raw, msgtype)
            expected.append([leaf(get(message)) for get in getters])
        except Exception:
            expected.append(None)
    if decoded is None:
        assert None in expected  # refused: some message does not deserialise
        return
    assert None not in expected  # accepted: every message deserialises
    for i, row in enumerate(expected):
        assert row is not None
        for j, value in enumerate(row):
            assert _key(value) == _key(decoded.columns[j][i]), (text, chosen[j])


# --- real recordings ---------------------------------------------------------------------------

_FIELDS: dict[str, dict[str, str]] = {
    "sensor_msgs/msg/NavSatFix": {
        "lat": "latitude", "lon": "longitude", "alt": "altitude", "status": "status.status",
        "cov": "position_covariance[0]", "frame": "header.frame_id",
    },
    "sensor_msgs/msg/Imu": {
        "ax": "linear_acceleration.x", "az": "linear_acceleration.z", "wz": "angular_velocity.z",
        "qw": "orientation.w", "cov": "orientation_covariance[8]", "frame": "header.frame_id",
    },
    "nav_msgs/msg/Odometry": {
        "x": "pose.pose.position.x", "qz": "pose.pose.orientation.z",
        "vx": "twist.twist.linear.x", "child": "child_frame_id", "cov": "pose.covariance[35]",
    },
    "sensor_msgs/msg/BatteryState": {"v": "voltage", "p": "percentage", "present": "present"},
    "geometry_msgs/msg/PoseStamped": {"x": "pose.position.x", "qw": "pose.orientation.w"},
    "geometry_msgs/msg/PoseWithCovarianceStamped": {
        "x": "pose.pose.position.x", "cov": "pose.covariance[0]",
    },
    "geometry_msgs/msg/Twist": {"vx": "linear.x", "wz": "angular.z"},
    "geometry_msgs/msg/TwistStamped": {"vx": "twist.linear.x"},
    "std_msgs/msg/String": {"text": "data"},
    "std_msgs/msg/Float64": {"v": "data"},
    "std_msgs/msg/Float32": {"v": "data"},
    "std_msgs/msg/Int32": {"v": "data"},
    "std_msgs/msg/Header": {"frame": "frame_id", "sec": "stamp.sec"},
    "turtlesim/msg/Pose": {"x": "x", "theta": "theta"},
    "turtlesim/msg/Color": {"r": "r"},
    "sensor_msgs/msg/LaserScan": {"amin": "angle_min", "r0": "ranges[0]"},
    "sensor_msgs/msg/JointState": {"p0": "position[0]", "name": "name[0]"},
    "tf2_msgs/msg/TFMessage": {"x": "transforms[0].transform.translation.x"},
    "rosgraph_msgs/msg/Log": {"msg": "msg", "level": "level"},
}  # fmt: skip
_HEADERED = {
    "sensor_msgs/msg/NavSatFix", "sensor_msgs/msg/Imu", "nav_msgs/msg/Odometry",
    "sensor_msgs/msg/BatteryState", "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped", "geometry_msgs/msg/TwistStamped",
    "std_msgs/msg/Header", "sensor_msgs/msg/LaserScan", "sensor_msgs/msg/JointState",
}  # fmt: skip


def _profile_for(topics: dict[str, tuple[str, int]]) -> Profile | None:
    signals: dict[str, dict[str, object]] = {}
    for i, (topic, (msgtype, count)) in enumerate(sorted(topics.items())):
        fields = _FIELDS.get(msgtype)
        if not count:
            continue
        if fields is None:  # an unknown type: a field it lacks, on both paths alike
            fields = {"missing": "no_such_field"}
        signal = {"topic": topic, "type": msgtype or "unknown/msg/Type", "fields": fields}
        signals[f"s{i}"] = {**signal, "period_s": 0.1, "required": False}
        if msgtype in _HEADERED:
            signals[f"h{i}"] = {**signal, "stamp": "header", "required": False}
    return make_profile(signals) if signals else None


def _recordings() -> list[Path]:
    if not (REALDATA / "SOURCES.md").is_file():
        return []
    found = sorted(REALDATA.glob("ros1/**/*.bag")) + sorted(REALDATA.glob("mcap/**/*.mcap"))
    found += sorted(p.parent for p in REALDATA.glob("ros2/**/metadata.yaml"))
    found += sorted(
        p for p in REALDATA.glob("ros2/**/*.db3") if not (p.parent / "metadata.yaml").exists()
    )
    found += sorted(p for p in REALDATA.glob("ros2/**/*NO_METADATA") if p.is_dir())
    return found


def _conformance() -> list[Path]:
    return sorted((REALDATA / "mcap-conformance").glob("*/*.mcap"))


def _params(paths: list[Path]) -> list[object]:
    if not paths:
        reason = f"real recordings not available at {REALDATA}"
        return [pytest.param(None, marks=pytest.mark.skip(reason=reason), id="absent")]
    return [pytest.param(p, id=str(p.relative_to(REALDATA))) for p in paths]


def _compare_real(path: Path) -> set[str]:
    try:
        with open_log(path) as source:
            topics = dict(source.topics)
    except LogReadError:
        with pytest.raises(LogReadError):
            extract_signals(
                path, make_profile({"x": {"topic": "/x", "type": "a/msg/B", "fields": {"v": "v"}}})
            )
        return set()  # fmt: skip
    profile = _profile_for(topics)
    if profile is None:
        return set()
    compare(path, profile)
    return fast_topics(path, profile)


@pytest.mark.filterwarnings("ignore::safety_audit.errors.SafetyAuditWarning")  # no metadata.yaml
@pytest.mark.parametrize("path", _params(_recordings()))
def test_real_recordings(path: Path) -> None:
    _compare_real(path)


@pytest.mark.parametrize("path", _params(_conformance()))
def test_mcap_conformance_files(path: Path) -> None:
    _compare_real(path)


def test_fast_path_is_taken_on_real_recordings(realdata: Path) -> None:
    """The fast path reads these topics itself (their values are compared in the tests above)."""
    expected = {
        "ros1/robot_localization/test1.bag": {
            "/fix",
            "/imu/data",
            "/husky_velocity_controller/odom",
        },
        "mcap/evo/nav2_turtlebot.mcap": {"/odom", "/amcl_pose"},
        "ros2/geocam_rosbags_rs/test_bag_sqlite3": {
            "/test/sensor_msgs/nav_sat_fix",
            "/test/sensor_msgs/imu",
        },
        "ros2/plotjuggler/rosbag2_test": {"/imu", "/pose"},
    }
    for relative, topics in expected.items():
        path = realdata / relative
        with open_log(path) as source:
            profile = _profile_for(dict(source.topics))
        assert profile is not None, relative
        assert topics <= fast_topics(path, profile), relative


# --- the progress bar ----------------------------------------------------------------------------


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_progress_bar_draws_late_and_erases(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = _Clock()
    monkeypatch.setattr("safety_audit.readers._progress.time.monotonic", clock)
    out = io.StringIO()
    with Progress(200, "reading x", enabled=True, stream=out) as bar:
        bar.advance(50)
        assert out.getvalue() == ""  # nothing in the first half second
        clock.now += 1.0
        bar.advance(50)
        assert "reading x [" in out.getvalue()
        assert "50%" in out.getvalue()
    assert out.getvalue().endswith("\r")


def test_progress_bar_off_when_not_a_terminal() -> None:
    out = io.StringIO()
    bar = Progress(10, "x", enabled=None, stream=out)
    assert not bar.enabled
    bar.advance(10)
    bar.close()
    assert out.getvalue() == ""


def test_extract_signals_progress_parameter(rec, capsys: pytest.CaptureFixture[str]) -> None:
    path = rec.mcap(rec.zarco(0.5))
    for progress in (None, False, True):
        extract_signals(path, ZARCO, progress=progress)
    assert "\n" not in capsys.readouterr().err  # at most an erased bar on one line


def test_stamps_of_noetic_headers(rec) -> None:
    """ROS 1 headers carry seq before the stamp: the layout finds the stamp after it."""
    recs = rec.zarco(1.0)
    path = rec.ros1(recs)
    signals = compare(path, ZARCO_H)
    odom = signals.frames["odom_h"]
    sent = [
        int(r.values["header.stamp.sec"]) * NS + int(r.values["header.stamp.nanosec"])  # type: ignore[call-overload]
        for r in recs
        if r.topic == "/zarco/odom"
    ]
    assert odom.t_ns.tolist() == sent
    assert math.isclose(odom.t_ns[0], T0_NS)
    assert NOETIC.fielddefs["std_msgs/msg/Header"][1][0][0] == "seq"
