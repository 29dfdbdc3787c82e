"""Every third-party recording in ../shared/realdata (the conformance suite aside), one test each.

Each one either yields its messages, as many per topic as ../shared/realdata/SOURCES.md reports
(its "Topics (type, messages)" line, parsed here; for the rosbag2 ``talker`` bags that is the
20 messages of the storage files, which rosbags' own reader silently drops), or is refused with
our ``LogReadError`` in one line naming the file. No other exception, and no silent empty result
for a recording that has messages. A bag directory without metadata.yaml is read from its
storage files with a ``SafetyAuditWarning``, as many messages per topic as the metadata.yaml
``ros2 bag reindex`` is expected to write (stored beside it) counts.

A few recordings also go through the command line in subprocesses: exit 3 with one error line
on stderr, or exit 0; never a traceback. None of them has Zarco topics, so the audit has nothing
to assess (exit 3); the shipped sample is the exit-0 case. An unreadable recording gets exactly
one stderr line, and so does a readable one with nothing to assess: its "not assessed" reasons
are part of the summary, on stdout.
"""

from __future__ import annotations

import contextlib
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
import yaml

from safety_audit.errors import LogReadError, SafetyAuditWarning
from safety_audit.readers import MessageDecodeError, open_log

REPO = Path(__file__).resolve().parents[2]
REALDATA = REPO.parent / "shared" / "realdata"

# Recordings refused on purpose, with words the one-line error must hold.
REFUSED = {
    "ros1/rosbag.js/empty-file.bag": "empty file",
    "ros2/rosbag2/wrong_rmw_test_mcap": "wrong_format",
    "ros2/rosbag2/wrong_rmw_test_sqlite3": "wrong_format",
    "ros2/rosbag2/reindex_file_compression_NO_METADATA.expected-metadata.yaml": "not a recording",
    "ros2/rosbag2/reindex_message_compression_NO_METADATA.expected-metadata.yaml": (
        "not a recording"
    ),
    "ros2/rosbag2/reindex_test_NO_METADATA.expected-metadata.yaml": "not a recording",
}

_SECTION = re.compile(r"^### `([^`]+)`\s*$", re.MULTILINE)
_TOPICS = re.compile(r"^- Topics \(type, messages\): (.*)$", re.MULTILINE)
_ENTRY = re.compile(r"^`([^`]+)` .* (\d+)$")
_TOTALS = re.compile(r"\((\d+) topics in total, (\d+) messages\)")


def _reported() -> dict[str, dict[str, int] | tuple[int, int]]:
    """SOURCES.md's message counts per recording: per topic, or (topics, messages) in total."""
    text = (REALDATA / "SOURCES.md").read_text()
    parts = _SECTION.split(text)
    out: dict[str, dict[str, int] | tuple[int, int]] = {}
    for name, body in zip(parts[1::2], parts[2::2], strict=True):
        line = _TOPICS.search(body)
        if line is None:
            out[name] = {}
            continue
        totals = _TOTALS.search(line.group(1))
        if totals:
            out[name] = (int(totals.group(1)), int(totals.group(2)))
            continue
        counts: dict[str, int] = {}
        for entry in re.split(r"; (?=`)", line.group(1)):
            match = _ENTRY.match(entry)
            assert match, f"SOURCES.md: cannot parse {entry!r} under {name}"
            if int(match.group(2)):
                counts[match.group(1)] = int(match.group(2))
        out[name] = counts
    return out


def _reindexed(path: Path) -> dict[str, int] | None:
    """Per-topic counts of the metadata.yaml reindex should write for a bag without one."""
    target = path.with_name(f"{path.name}.expected-metadata.yaml")
    if not path.is_dir() or (path / "metadata.yaml").exists() or not target.is_file():
        return None
    info = yaml.safe_load(target.read_text())["rosbag2_bagfile_information"]
    return {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in info["topics_with_message_count"]
        if t["message_count"]
    }


def _recordings() -> list[Path]:
    """Every recording of the tree: ROS 1 bags, rosbag2 directories and files, MCAP files."""
    found = sorted(REALDATA.glob("ros1/*/*.bag")) + sorted(REALDATA.glob("mcap/*/*.mcap"))
    for entry in sorted(REALDATA.glob("ros2/*/*")):
        if entry.name == "standalone_storage":
            found.extend(sorted(entry.glob("*.db3")))  # lone storage files, not a bag
        else:
            found.append(entry)  # bag directories, and the reindex targets beside them
    return found


def _params() -> list[object]:
    if not (REALDATA / "SOURCES.md").is_file():
        reason = f"real recordings not available at {REALDATA}"
        return [pytest.param(None, marks=pytest.mark.skip(reason=reason), id="absent")]
    return [pytest.param(p, id=str(p.relative_to(REALDATA))) for p in _recordings()]


@pytest.fixture(scope="module")
def reported() -> dict[str, dict[str, int] | tuple[int, int]]:
    return _reported()


@pytest.mark.parametrize("path", _params())
def test_recording_reads_or_is_refused_in_one_line(
    path: Path, reported: dict[str, dict[str, int] | tuple[int, int]]
) -> None:
    name = str(path.relative_to(REALDATA))
    assert name in reported, f"{name} is not described in SOURCES.md"
    if name in REFUSED:
        with pytest.raises(LogReadError) as err:
            open_log(path).close()
        text = str(err.value)
        assert "\n" not in text
        assert str(path) in text
        assert REFUSED[name] in text
        return
    reindexed = _reindexed(path)
    if reindexed is None:
        src = open_log(path)
    else:
        with pytest.warns(SafetyAuditWarning, match="metadata.yaml is missing"):
            src = open_log(path)
    with src:
        seen: Counter[str] = Counter()
        first: dict[str, object] = {}
        previous = -1
        for message in src.iter_messages():
            seen[message.topic] += 1
            first.setdefault(message.topic, message)
            assert message.log_time_ns >= previous, "messages out of log-time order"
            previous = message.log_time_ns
        declared = {t: n for t, (_, n) in src.topics.items() if n}
        assert dict(seen) == declared
        assert src.integrity == ()
        for message in first.values():
            # Undecodable types (custom encodings, definitions missing) are allowed, not crashes.
            with contextlib.suppress(MessageDecodeError):
                src.deserialize(message)  # type: ignore[arg-type]
    expected = reported[name]
    if reindexed is not None:
        assert dict(seen) == reindexed
        expected = expected or reindexed  # SOURCES.md lists no counts for some of them
    if isinstance(expected, tuple):
        assert (len(seen), sum(seen.values())) == expected
    else:
        assert dict(seen) == expected
    if expected:
        assert seen, "a recording with messages must not read as empty"


def test_every_refused_recording_exists() -> None:
    if not (REALDATA / "SOURCES.md").is_file():
        pytest.skip(f"real recordings not available at {REALDATA}")
    assert all((REALDATA / name).exists() for name in REFUSED)


CLI_CASES = [
    "ros1/robot_localization/test1.bag",
    "ros1/rosbag.js/empty-file.bag",
    "ros2/rosbag2/talker_sqlite3",
    "ros2/rosbag2/wrong_rmw_test_mcap",
    "mcap/evo/nav2_turtlebot.mcap",
    "mcap/lichtblick/example-2.mcap",
]
UNREADABLE_CLI = {"empty-file.bag", "wrong_rmw_test_mcap"}


def test_cli_on_real_recordings_exits_cleanly() -> None:
    if not (REALDATA / "SOURCES.md").is_file():
        pytest.skip(f"real recordings not available at {REALDATA}")
    paths = [REALDATA / name for name in CLI_CASES] + [REPO / "sample_logs" / "zarco_nominal.mcap"]
    runs = [
        (
            path,
            subprocess.Popen(
                [sys.executable, "-m", "safety_audit", "audit", str(path)],
                cwd=REPO,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            ),
        )
        for path in paths
    ]
    codes = {}
    for path, run in runs:
        stdout, stderr = run.communicate(timeout=120)
        codes[path.name] = run.returncode
        assert "Traceback" not in stderr, (path, stderr)
        assert run.returncode in (0, 3), (path, run.returncode, stderr)
        if run.returncode == 3:
            (line,) = [line for line in stderr.splitlines() if line.strip()]
            assert line.startswith(f"safety-audit: {path}: "), (path, stderr)
            reasons = [line for line in stdout.splitlines() if "not assessed" in line]
            assert len(reasons) <= 6  # five, and how many more
            if path.name in UNREADABLE_CLI:
                assert not stdout, (path, stdout)
            else:
                assert reasons, (path, stdout)
    assert codes["zarco_nominal.mcap"] == 0
    assert all(code == 3 for name, code in codes.items() if name != "zarco_nominal.mcap")
