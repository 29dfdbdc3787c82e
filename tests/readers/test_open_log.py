"""open_log: format detection, topics and span, message iteration, damage, and clean errors."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import pytest
from mcap.writer import CompressionType
from rosbags.rosbag2 import StoragePlugin

from safety_audit.errors import LogReadError, SafetyAuditWarning
from safety_audit.readers import IntegrityKind, LogSource, MessageDecodeError, open_log

NS = 1_000_000_000


def _expected_topics(recs) -> dict[str, tuple[str, int]]:
    counts = Counter(r.topic for r in recs)
    types = {r.topic: r.msgtype for r in recs}
    return {topic: (types[topic], n) for topic, n in counts.items()}


def test_format_comes_from_content_not_name(rec) -> None:
    recs = rec.zarco(1.0)
    cases = [
        (rec.mcap(recs, name="actually_mcap.bag"), "mcap"),
        (rec.ros1(recs, name="actually_ros1.bag"), "ros1"),
        (rec.ros2(recs, name="sqlite_bag"), "ros2"),
        (rec.ros2(recs, name="mcap_bag", storage=StoragePlugin.MCAP), "ros2"),
    ]
    # A ROS 1 bag under an .mcap name is still a ROS 1 bag.
    renamed = cases[1][0].rename(cases[1][0].with_name("looks_like.mcap"))
    cases[1] = (renamed, "ros1")
    for path, fmt in cases:
        with open_log(path) as src:
            assert isinstance(src, LogSource)
            assert src.format == fmt
            assert src.path == path
            assert dict(src.topics) == _expected_topics(recs)
            assert src.start_ns == recs[0].log_ns
            assert src.end_ns == recs[-1].log_ns
            assert src.integrity == ()


def test_lone_db3_storage_file_is_a_ros2_recording(rec) -> None:
    recs = rec.zarco(0.5)
    bag = rec.ros2(recs)
    (db3,) = bag.glob("*.db3")
    with open_log(db3) as src:
        assert src.format == "ros2"
        assert sum(1 for _ in src.iter_messages()) == len(recs)


@pytest.mark.parametrize("fmt", ["mcap", "ros2", "ros1"])
def test_iteration_is_in_log_time_order_and_filters(rec, fmt: str) -> None:
    recs = rec.zarco(1.0)
    path = {"mcap": rec.mcap, "ros2": rec.ros2, "ros1": rec.ros1}[fmt](recs)
    with open_log(path) as src:
        times = [m.log_time_ns for m in src.iter_messages()]
        assert times == sorted(r.log_ns for r in recs)
        odom = list(src.iter_messages(topics=["/zarco/odom", "/not/there"]))
        assert {m.topic for m in odom} == {"/zarco/odom"}
        assert all(m.msgtype == "nav_msgs/msg/Odometry" for m in odom)
        start, stop = rec.t0_ns + NS // 2, rec.t0_ns + NS
        window = [m.log_time_ns for m in src.iter_messages(start_ns=start, stop_ns=stop)]
        assert window == sorted(r.log_ns for r in recs if start <= r.log_ns < stop)
        msg = src.deserialize(odom[3])
        assert msg.pose.pose.position.x == pytest.approx(0.3)  # type: ignore[attr-defined]


@pytest.mark.parametrize("indexed", [True, False])
def test_mcap_written_out_of_order_is_yielded_in_log_time_order(rec, indexed: bool) -> None:
    recs = rec.zarco(1.0)
    shuffled = recs[len(recs) // 2 :] + recs[: len(recs) // 2]
    path = rec.mcap(shuffled, chunk_size=2048, use_statistics=indexed)
    with open_log(path) as src:
        assert src.indexed is indexed  # type: ignore[attr-defined]
        assert [m.log_time_ns for m in src.iter_messages()] == [r.log_ns for r in recs]
        assert src.start_ns == recs[0].log_ns
        assert src.end_ns == recs[-1].log_ns


def test_truncated_mcap_keeps_what_precedes_the_cut(rec) -> None:
    recs = rec.zarco(2.0)
    path = rec.mcap(recs, chunk_size=4096)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with open_log(path) as src:
        got = list(src.iter_messages())
        assert 0 < len(got) < len(recs)
        assert [m.log_time_ns for m in got] == [r.log_ns for r in recs[: len(got)]]
        assert sum(n for _, n in src.topics.values()) == len(got)
        (issue,) = src.integrity
        assert issue.kind is IntegrityKind.TRUNCATED
        assert issue.topic == ""
        assert issue.start_ns == got[-1].log_time_ns
        assert "ends early" in issue.detail


@pytest.mark.parametrize("indexed", [True, False])
def test_damaged_mcap_chunk_is_skipped_and_recorded(rec, indexed: bool) -> None:
    recs = rec.zarco(2.0)
    path = rec.mcap(recs, chunk_size=4096, compression=CompressionType.NONE, use_statistics=indexed)
    data = bytearray(path.read_bytes())
    at = data.index(b'"k": 2}')  # an events message, stored uncompressed inside a chunk
    data[at : at + 7] = b'"k": 9}'
    path.write_bytes(bytes(data))
    with open_log(path) as src:
        got = list(src.iter_messages())
        issues = [i for i in src.integrity if i.kind is IntegrityKind.UNREADABLE]
    assert 0 < len(got) < len(recs)
    assert len(issues) == 1
    assert "chunk" in issues[0].detail
    assert issues[0].start_ns <= issues[0].end_ns


def test_truncated_ros1_bag_keeps_what_precedes_the_cut(rec) -> None:
    """The index is at the end of a ROS 1 bag: a cut bag is read record by record."""
    recs = rec.zarco(2.0)
    path = rec.ros1(recs, chunk_bytes=4096)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with open_log(path) as src:
        got = list(src.iter_messages())
        assert 0 < len(got) < len(recs)
        assert [m.log_time_ns for m in got] == [r.log_ns for r in recs[: len(got)]]
        assert sum(n for _, n in src.topics.values()) == len(got)
        assert src.deserialize(got[0]) is not None
        (issue,) = src.integrity
    assert issue.kind is IntegrityKind.TRUNCATED
    assert issue.topic == ""
    assert issue.start_ns == got[-1].log_time_ns
    assert "ends early" in issue.detail
    assert "rosbag reindex" in issue.detail


def test_ros1_bag_cut_inside_its_header_is_a_clean_error(rec) -> None:
    path = rec.ros1(rec.zarco(0.5))
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(LogReadError) as err:
        open_log(path)
    _assert_one_line(err, path, "ROS 1 bag header is unreadable", "rosbag reindex")


def test_undecodable_payload_raises_message_decode_error(rec) -> None:
    recs = rec.zarco(0.2)
    path = rec.mcap(recs, payload=lambda r: b"\x00\x01" if r.topic.endswith("odom") else rec.cdr(r))
    with open_log(path) as src:
        odom = next(src.iter_messages(topics=["/zarco/odom"]))
        with pytest.raises(MessageDecodeError):
            src.deserialize(odom)
        other = next(src.iter_messages(topics=["/zarco/compass/heading"]))
        assert src.deserialize(other).data == 0.0  # type: ignore[attr-defined]


def test_closed_source_refuses_to_iterate(rec) -> None:
    path = rec.mcap(rec.zarco(0.2))
    src = open_log(path)
    src.close()
    src.close()
    with pytest.raises(LogReadError, match="closed"):
        src.iter_messages()


def _assert_one_line(err: pytest.ExceptionInfo[LogReadError], path: Path, *words: str) -> None:
    text = str(err.value)
    assert "\n" not in text
    assert str(path) in text
    for word in words:
        assert word in text


def test_nonexistent_path(tmp_path: Path) -> None:
    path = tmp_path / "nope.mcap"
    with pytest.raises(LogReadError) as err:
        open_log(path)
    _assert_one_line(err, path, "no such file")


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    path.write_bytes(b"")
    with pytest.raises(LogReadError) as err:
        open_log(path)
    _assert_one_line(err, path, "empty file")


def test_text_file_renamed_mcap(tmp_path: Path) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("these are my notes\nnot a recording\n")
    with pytest.raises(LogReadError) as err:
        open_log(path)
    _assert_one_line(err, path, "not a recording: no MCAP or ROS bag signature")


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"\x89MCAP0\r\n" + b"\xff" * 40, ("MCAP header is unreadable",)),
        (b"#ROSBAG V2.0\n" + b"garbage" * 20, ("ROS 1 bag",)),
        (b"#ROSBAG V1.2\n" + b"garbage", ("version 1.2",)),
        (b"\x28\xb5\x2f\xfd" + bytes(20), ("zstd",)),
    ],
)
def test_damaged_or_foreign_signature(tmp_path: Path, content: bytes, words: tuple[str]) -> None:
    path = tmp_path / "x.bag"
    path.write_bytes(content)
    with pytest.raises(LogReadError) as err:
        open_log(path)
    _assert_one_line(err, path, *words)


def test_directory_without_a_bag(tmp_path: Path) -> None:
    (tmp_path / "readme.txt").write_text("hello")
    with pytest.raises(LogReadError) as err:
        open_log(tmp_path)
    _assert_one_line(err, tmp_path, "no metadata.yaml")


def test_directory_with_storage_but_no_metadata_is_read_with_a_warning(rec) -> None:
    recs = rec.zarco(0.2)
    bag = rec.ros2(recs)
    (bag / "metadata.yaml").unlink()
    with pytest.warns(SafetyAuditWarning, match="metadata.yaml is missing") as record:
        src = open_log(bag)
    with src:
        assert dict(src.topics) == _expected_topics(recs)
        assert sum(1 for _ in src.iter_messages()) == len(recs)
    (warning,) = record
    assert "\n" not in str(warning.message)
    assert "(bag.db3)" in str(warning.message)
    assert "ros2 bag reindex" in str(warning.message)


def test_bag_directory_with_broken_metadata(rec) -> None:
    bag = rec.ros2(rec.zarco(0.2))
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    with pytest.raises(LogReadError) as err:
        open_log(bag)
    _assert_one_line(err, bag, "ROS 2 bag")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads any file")
def test_permission_denied(rec) -> None:
    path = rec.mcap(rec.zarco(0.2))
    path.chmod(0)
    try:
        with pytest.raises(LogReadError) as err:
            open_log(path)
        _assert_one_line(err, path, "permission denied")
    finally:
        path.chmod(0o600)


def test_permission_denied_as_reported_by_the_os(rec, monkeypatch: pytest.MonkeyPatch) -> None:
    path = rec.mcap(rec.zarco(0.2))

    def refuse(self: Path, *args: object, **kwargs: object) -> object:
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "open", refuse)
    with pytest.raises(LogReadError) as err:
        open_log(path)
    monkeypatch.undo()
    _assert_one_line(err, path, "permission denied")


@pytest.mark.parametrize("command", ["audit", "info"])
def test_a_fifo_is_refused_at_once_not_waited_on(tmp_path: Path, command: str) -> None:
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415

    fifo = tmp_path / "recording.mcap"
    os.mkfifo(fifo)  # nobody writes: opening it for reading would block for ever
    with pytest.raises(LogReadError, match="not a regular file"):
        open_log(fifo)
    done = subprocess.run(
        [sys.executable, "-m", "safety_audit", command, str(fifo)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 3
    assert done.stderr.count("\n") == 1
    assert "not a regular file" in done.stderr
