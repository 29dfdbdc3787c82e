"""A recording's message definitions are bounded before rosbags parses them or generates code.

rosbags parses about 5 s a MiB of definition text and takes a minute to generate the code of
sixty thousand fields, so a recording could carry a definition that stalls the audit for as long
as it likes. A definition over `MAX_DEFINITION_CHARS` characters, with a type of more than
`MAX_FIELDS` fields, or with more than `MAX_DEFINITION_FIELDS` fields in all, leaves its topic
undecodable: an integrity record says why, and the signal is missing (its primitives UNKNOWN),
in every format that carries definitions: MCAP, ROS 1 and ROS 2 (sqlite3).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.writer import Writer
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import Writer as Ros2Writer

from safety_audit.profile import load_profile
from safety_audit.readers import (
    MAX_DEFINITION_CHARS,
    MAX_DEFINITION_FIELDS,
    MAX_FIELDS,
    extract_signals,
)

TOPIC = "/zarco/compass/heading"
MSGTYPE = "std_msgs/msg/Float64"
T0 = 1_700_000_000_000_000_000
SEPARATOR = "=" * 80


def _wide(fields: int) -> str:
    """Float64 with ``fields`` fields in all (``data`` first)."""
    return "float64 data\n" + "".join(f"float64 f{i}\n" for i in range(fields - 1))


def _many(types: int, fields: int) -> str:
    """Float64 whose ``data`` is followed by ``types`` nested types of ``fields`` fields each."""
    main = "float64 data\n" + "".join(f"pkg/T{i} t{i}\n" for i in range(types))
    parts = [main]
    for i in range(types):
        body = "".join(f"float64 f{j}\n" for j in range(fields))
        parts.append(f"{SEPARATOR}\nMSG: pkg/T{i}\n{body}")
    return "\n".join(parts)


def _long(chars: int) -> str:
    """Float64 behind a comment of ``chars`` characters."""
    return "# " + "x" * chars + "\nfloat64 data\n"


DEFINITIONS: dict[str, tuple[str, str]] = {
    "one type too wide": (_wide(MAX_FIELDS + 1), f"over the {MAX_FIELDS}"),
    "too many fields in all": (
        _many(MAX_DEFINITION_FIELDS // MAX_FIELDS + 1, MAX_FIELDS),
        f"over the {MAX_DEFINITION_FIELDS}",
    ),
    "too long a text": (_long(MAX_DEFINITION_CHARS), f"over the {MAX_DEFINITION_CHARS}"),
}


def _payload(value: float, *, ros1: bool) -> bytes:
    data = struct.pack("<d", value)
    return data if ros1 else b"\x00\x01\x00\x00" + data


def _mcap(path: Path, text: str) -> Path:
    path = path.with_suffix(".mcap")
    with path.open("wb") as fh:
        writer = Writer(fh)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema(name=MSGTYPE, encoding="ros2msg", data=text.encode())
        channel = writer.register_channel(topic=TOPIC, message_encoding="cdr", schema_id=schema)
        for i in range(40):
            t = T0 + i * 50_000_000
            writer.add_message(channel, log_time=t, data=_payload(i, ros1=False), publish_time=t)
        writer.finish()  # type: ignore[no-untyped-call]
    return path


def _ros1(path: Path, text: str) -> Path:
    path = path.with_suffix(".bag")
    with Ros1Writer(path) as writer:
        conn = writer.add_connection(
            TOPIC, "std_msgs/msg/Float64", msgdef=text, md5sum="fd7ef5b5a8d2a0e6e5d5b2e0d6b4a0f1"
        )
        for i in range(40):
            writer.write(conn, T0 + i * 50_000_000, _payload(i, ros1=True))
    return path


def _ros2(path: Path, text: str) -> Path:
    folder = path.with_suffix("")
    with Ros2Writer(folder, version=9) as writer:
        conn = writer.add_connection(TOPIC, MSGTYPE, msgdef=text, rihs01="RIHS01_" + "0" * 64)
        for i in range(40):
            writer.write(conn, T0 + i * 50_000_000, _payload(i, ros1=False))
    return folder


WRITERS: dict[str, Callable[[Path, str], Path]] = {"mcap": _mcap, "ros1": _ros1, "ros2": _ros2}


@pytest.mark.parametrize("fmt", sorted(WRITERS))
def test_a_sound_definition_is_read(tmp_path: Path, fmt: str) -> None:
    """The control: the same recording with a plain definition gives the compass."""
    recording = WRITERS[fmt](tmp_path / "sound", _wide(1))
    signals = extract_signals(recording, load_profile("zarco"))
    assert len(signals.frames["compass"]) == 40


@pytest.mark.parametrize("fmt", sorted(WRITERS))
@pytest.mark.parametrize("kind", sorted(DEFINITIONS))
def test_a_definition_too_large_leaves_its_topic_undecoded(
    tmp_path: Path, fmt: str, kind: str
) -> None:
    text, why = DEFINITIONS[kind]
    recording = WRITERS[fmt](tmp_path / "big", text)
    signals = extract_signals(recording, load_profile("zarco"))
    assert "compass" not in signals.frames
    found = [i for i in signals.integrity if i.topic == TOPIC and why in i.detail]
    assert found, [(i.kind, i.topic, i.detail[:120]) for i in signals.integrity]
    assert len(found[0].detail) < 600  # one line, not the definition
