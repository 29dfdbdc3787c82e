"""Message definitions from the user: ``--types``, a profile's ``types:``.

A ROS 2 sqlite3 bag as Humble writes it (metadata version 5, no ``message_definitions``) is
made from a shipped sample, its thruster topics turned into a custom ``zarco_msgs`` type: with
the definitions it audits as the original does, without them it is refused with one line that
names the type. The definitions are given as a folder of ``.msg`` files, a workspace's
``share/`` tree, an ``install/`` prefix, ``.idl`` files, the profile's ``types:``; malformed
ones and walks past the bounds are one-line usage errors, and a given definition that differs
from the one a recording carries is a ``type_conflict`` record (the recording's is used).
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from mcap.writer import Writer as McapWriter
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

import safety_audit.readers._usertypes as usertypes
from safety_audit.cli import main
from safety_audit.counterfactual import Recording, reading_key
from safety_audit.errors import ConfigError, LogReadError
from safety_audit.pipeline import audit
from safety_audit.profile import Profile, load_profile, parse_profile
from safety_audit.readers import (
    IntegrityKind,
    Signals,
    extract_signals,
    load_types,
    open_log,
    resolve_types,
)

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "sample_logs" / "zarco_thruster_fault.mcap"
CUSTOM = "zarco_msgs/msg/ThrusterState"
THRUSTER_TOPICS = ("/zarco/thrusters/cmd", "/zarco/thrusters/feedback")

THRUSTER_MSG = "# one thruster\nfloat64 effort  # [-1, 1]\nfloat64 rpm\n"
STATE_MSG = (
    "std_msgs/Header header\nuint8 MODE_IDLE=0\nuint8 MODE_RUN=1\n"
    "Thruster left\nThruster right\nuint8 mode\n"
)
THRUSTER_IDL = """\
module zarco_msgs {
  module msg {
    struct Thruster {
      double effort;
      double rpm;
    };
  };
};
"""
STATE_IDL = """\
#include "std_msgs/msg/Header.idl"
#include "zarco_msgs/msg/Thruster.idl"
module zarco_msgs {
  module msg {
    module ThrusterState_Constants {
      const uint8 MODE_IDLE = 0;
      const uint8 MODE_RUN = 1;
    };
    struct ThrusterState {
      std_msgs::msg::Header header;
      zarco_msgs::msg::Thruster left;
      zarco_msgs::msg::Thruster right;
      uint8 mode;
    };
  };
};
"""


def custom_store() -> Typestore:
    """The Humble store with the custom types registered (what wrote the bag)."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {
        **get_types_from_msg(THRUSTER_MSG, "zarco_msgs/msg/Thruster"),
        **get_types_from_msg(STATE_MSG, CUSTOM),
    }
    store.register(types)
    return store


def write_msgs(folder: Path, files: dict[str, str] | None = None) -> Path:
    """``.msg`` files in ``folder`` under their package layout (``PKG/msg/Name.msg``)."""
    files = files or {"Thruster": THRUSTER_MSG, "ThrusterState": STATE_MSG}
    for stem, text in files.items():
        path = folder / "zarco_msgs" / "msg" / f"{stem}.msg"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return folder


def _custom_payload(store: Typestore, log_ns: int, left: float, right: float) -> bytes:
    t = store.types
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=log_ns // 10**9, nanosec=log_ns % 10**9),
        frame_id="base_link",
    )
    thruster = t["zarco_msgs/msg/Thruster"]
    msg = t[CUSTOM](
        header=header,
        left=thruster(effort=left, rpm=100.0 * left),
        right=thruster(effort=right, rpm=100.0 * right),
        mode=1,
    )
    return bytes(store.serialize_cdr(msg, CUSTOM))


def humble_bag(src: Path, out: Path, custom: tuple[str, ...] = THRUSTER_TOPICS) -> Path:
    """``src`` as a Humble sqlite3 bag: no stored definitions, ``custom`` topics retyped.

    The tables are the ones rosbag2 writes before Iron (``topics`` and ``messages``, no
    ``schema`` nor ``message_definitions``), ``metadata.yaml`` is version 5.
    """
    store = custom_store()
    out.mkdir(parents=True)
    db = sqlite3.connect(out / "bag_0.db3")
    db.executescript(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
        "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);"
        "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
        "timestamp INTEGER NOT NULL, data BLOB NOT NULL);"
        "CREATE INDEX timestamp_idx ON messages (timestamp ASC);"
    )
    ids: dict[str, int] = {}
    types: dict[str, str] = {}
    counts: dict[str, int] = {}
    rows: list[tuple[int, int, bytes]] = []
    with open_log(src) as log:
        for topic, (msgtype, _) in log.topics.items():
            ids[topic] = len(ids) + 1
            types[topic] = CUSTOM if topic in custom else msgtype
            db.execute(
                "INSERT INTO topics VALUES (?, ?, ?, 'cdr', '')", (ids[topic], topic, types[topic])
            )
        for raw in log.iter_messages():
            data = raw.data
            if raw.topic in custom:
                values: Any = log.deserialize(raw)
                data = _custom_payload(
                    store, raw.log_time_ns, float(values.data[0]), float(values.data[1])
                )
            rows.append((ids[raw.topic], raw.log_time_ns, data))
            counts[raw.topic] = counts.get(raw.topic, 0) + 1
    db.executemany("INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)", rows)
    db.commit()
    db.close()
    first, last = min(r[1] for r in rows), max(r[1] for r in rows)
    lines = [
        "rosbag2_bagfile_information:",
        "  version: 5",
        "  storage_identifier: sqlite3",
        f"  duration: {{nanoseconds: {last - first}}}",
        f"  starting_time: {{nanoseconds_since_epoch: {first}}}",
        f"  message_count: {len(rows)}",
        "  topics_with_message_count:",
    ]
    for topic in ids:
        lines += [
            "    - topic_metadata:",
            f"        name: {topic}",
            f"        type: {types[topic]}",
            "        serialization_format: cdr",
            "        offered_qos_profiles: ''",
            f"      message_count: {counts.get(topic, 0)}",
        ]
    lines += [
        "  compression_format: ''",
        "  compression_mode: ''",
        "  relative_file_paths: [bag_0.db3]",
        "  files:",
        "    - path: bag_0.db3",
        f"      starting_time: {{nanoseconds_since_epoch: {first}}}",
        f"      duration: {{nanoseconds: {last - first}}}",
        f"      message_count: {len(rows)}",
    ]
    (out / "metadata.yaml").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out


def custom_profile_text(*, required: bool = True, types: list[str] | None = None) -> str:
    """The shipped Zarco profile, its thruster signals read from the custom type's fields."""
    text = (ROOT / "safety_audit" / "profiles" / "zarco.yaml").read_text(encoding="utf-8")
    text = text.replace("type: std_msgs/msg/Float64MultiArray", f"type: {CUSTOM}")
    text = text.replace(
        'fields: {left: "data[0]", right: "data[1]"}',
        "fields: {left: left.effort, right: right.effort}"
        + ("" if required else "\n    required: false"),
    )
    assert text.count(CUSTOM) == 2
    if types is not None:
        text += "\ntypes:\n" + "".join(f"  - {t}\n" for t in types)
    return text


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return humble_bag(SAMPLE, tmp_path_factory.mktemp("humble") / "thrusters")


@pytest.fixture(scope="module")
def msgs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_msgs(tmp_path_factory.mktemp("msgs"))


@pytest.fixture(scope="module")
def custom_profile(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("profile") / "custom.yaml"
    path.write_text(custom_profile_text(), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def reference(bag: Path, msgs: Path, custom_profile: Path) -> Signals:
    """The custom bag read with the definitions from a plain folder of .msg files."""
    return extract_signals(bag, load_profile(custom_profile), progress=False, types=[msgs])


class Ran:
    """What one command line gave: its exit code and its two streams."""

    def __init__(self, capsys: pytest.CaptureFixture[str], *args: str) -> None:
        self.exit_code = main(list(args))
        captured = capsys.readouterr()
        self.stdout, self.stderr = captured.out, captured.err
        self.output = self.stdout + self.stderr


def same_frames(a: Signals, b: Signals) -> None:
    assert list(a.frames) == list(b.frames)
    for name, frame in a.frames.items():
        assert frame.to_pandas().equals(b.frames[name].to_pandas()), name


# --- the Humble bag -------------------------------------------------------------------------


def test_the_bag_is_humble_and_carries_no_definitions(bag: Path) -> None:
    tables = {
        row[0]
        for row in sqlite3.connect(bag / "bag_0.db3").execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'"
        )
    }
    assert tables == {"topics", "messages"}
    assert "version: 5" in (bag / "metadata.yaml").read_text()
    with open_log(bag) as log:
        assert log.topics["/zarco/thrusters/cmd"][0] == CUSTOM


def test_with_types_the_humble_bag_audits_as_the_original(
    bag: Path, msgs: Path, custom_profile: Path
) -> None:
    original = audit(SAMPLE, load_profile(), progress=False)
    custom = audit(bag, load_profile(custom_profile), progress=False, types=[msgs])
    assert original.verdict.aborted  # a verdict worth comparing: the thruster fault aborts
    assert custom.verdict == original.verdict
    assert custom.detection.faults == original.detection.faults
    assert {i.kind for i in custom.signals.integrity} == {
        i.kind for i in original.signals.integrity
    }
    for name in ("thrust_cmd", "thrust_fb"):
        ours, theirs = custom.signals.frames[name], original.signals.frames[name]
        ours_lr = ours.to_pandas()[["left", "right"]]
        assert ours_lr.equals(theirs.to_pandas()[["left", "right"]])


def test_the_fast_path_reads_the_custom_type(
    bag: Path, msgs: Path, custom_profile: Path, reference: Signals
) -> None:
    """The fast path takes the custom topics, and agrees with the library path."""
    from safety_audit.readers._fast import Request, read_fast  # noqa: PLC0415
    from safety_audit.readers._progress import Progress  # noqa: PLC0415

    slow = extract_signals(
        bag, load_profile(custom_profile), progress=False, fast=False, types=[msgs]
    )
    same_frames(reference, slow)
    request = Request(frozenset({CUSTOM}), ("left.effort", "right.effort"), stamp=True)
    with open_log(bag, types=[msgs]) as source, Progress(1, "", False) as bar:
        done = read_fast(source, dict.fromkeys(THRUSTER_TOPICS, request), bar)
    assert set(done) == set(THRUSTER_TOPICS)


def test_without_types_the_cli_refuses_with_one_line_naming_the_type(
    bag: Path, custom_profile: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    result = Ran(capsys, *["audit", str(bag), "--profile", str(custom_profile), "-q"])
    assert result.exit_code == 3, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    line = lines[0]
    assert CUSTOM in line
    assert "/zarco/thrusters/cmd" in line
    assert "--types" in line
    assert "Traceback" not in result.output


def test_without_types_the_library_refuses_before_reading(bag: Path, custom_profile: Path) -> None:
    with pytest.raises(LogReadError, match="zarco_msgs/msg/ThrusterState") as caught:
        extract_signals(bag, load_profile(custom_profile), progress=False)
    assert "\n" not in str(caught.value)


def test_an_optional_signal_of_an_undefined_type_is_a_decode_error_with_the_hint(
    bag: Path, tmp_path: Path
) -> None:
    profile = parse_profile(custom_profile_text(required=False), source="optional.yaml")
    signals = extract_signals(bag, profile, progress=False)
    errors = [i for i in signals.integrity if i.kind is IntegrityKind.DECODE_ERROR]
    assert {i.topic for i in errors} == set(THRUSTER_TOPICS)
    assert all(CUSTOM in i.detail and "--types" in i.detail for i in errors)
    assert "thrust_cmd" not in signals.frames


def test_the_cli_audits_with_types(
    bag: Path, msgs: Path, custom_profile: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["audit", str(bag), "--profile", str(custom_profile), "--types", str(msgs), "-q"]
    result = Ran(capsys, *args)
    assert result.exit_code == 0, result.output
    assert "ABORT at 122.0 s" in result.stdout
    assert "assessable" in result.stdout


def test_info_names_the_undefined_type_and_is_clean_with_types(
    bag: Path, msgs: Path, custom_profile: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["info", str(bag), "--profile", str(custom_profile)]
    without = Ran(capsys, *base)
    assert without.exit_code == 0, without.output
    assert without.stdout.count(f"no definition of '{CUSTOM}'") == 2
    with_types = Ran(capsys, *[*base, "--types", str(msgs)])
    assert with_types.exit_code == 0, with_types.output
    assert "no definition" not in with_types.stdout


# --- where the definitions come from --------------------------------------------------------


def test_a_share_tree_and_an_install_prefix_give_the_same_reading(
    bag: Path, custom_profile: Path, reference: Signals, tmp_path: Path
) -> None:
    """install/PKG/share/PKG/msg holds each type as .msg and as the .idl generated from it."""
    share = tmp_path / "install" / "zarco_msgs" / "share"
    write_msgs(share)
    (share / "zarco_msgs" / "msg" / "Thruster.idl").write_text("not idl at all {", "utf-8")
    (share / "zarco_msgs" / "package.xml").write_text("<package/>", "utf-8")
    (share / "zarco_msgs" / "srv").mkdir()
    (share / "zarco_msgs" / "srv" / "Reset.srv").write_text("---\nbool ok\n", "utf-8")
    other = tmp_path / "install" / "other_pkg" / "share" / "other_pkg" / "msg"
    other.mkdir(parents=True)
    (other / "Ping.msg").write_text("uint32 seq\n", "utf-8")
    profile = load_profile(custom_profile)
    for given in (share, tmp_path / "install", share / "zarco_msgs"):
        signals = extract_signals(bag, profile, progress=False, types=[given])
        same_frames(reference, signals)
    loaded = load_types([tmp_path / "install"])
    assert loaded is not None
    assert set(loaded.definitions) == {CUSTOM, "zarco_msgs/msg/Thruster", "other_pkg/msg/Ping"}


def test_idl_files_give_the_same_reading(
    bag: Path, custom_profile: Path, reference: Signals, tmp_path: Path
) -> None:
    folder = tmp_path / "idl" / "zarco_msgs" / "msg"
    folder.mkdir(parents=True)
    (folder / "Thruster.idl").write_text(THRUSTER_IDL, "utf-8")
    (folder / "ThrusterState.idl").write_text(STATE_IDL, "utf-8")
    signals = extract_signals(
        bag, load_profile(custom_profile), progress=False, types=[tmp_path / "idl"]
    )
    same_frames(reference, signals)


def test_single_files_and_packages_without_a_msg_folder(tmp_path: Path) -> None:
    flat = tmp_path / "zarco_msgs"
    flat.mkdir()
    (flat / "Thruster.msg").write_text(THRUSTER_MSG, "utf-8")
    (flat / "ThrusterState.msg").write_text(STATE_MSG, "utf-8")
    by_folder = load_types([flat])
    by_files = load_types([flat / "Thruster.msg", flat / "ThrusterState.msg"])
    assert by_folder is not None
    assert by_files is not None
    assert set(by_folder.definitions) == {CUSTOM, "zarco_msgs/msg/Thruster"}
    assert by_files.digest == by_folder.digest


def test_the_profile_types_are_relative_to_its_file_and_types_add_to_them(
    bag: Path, tmp_path: Path, reference: Signals, capsys: pytest.CaptureFixture[str]
) -> None:
    write_msgs(tmp_path / "robot" / "msgs")
    path = tmp_path / "robot" / "profile.yaml"
    path.write_text(custom_profile_text(types=["msgs"]), "utf-8")
    profile = load_profile(path)
    assert profile.types == (tmp_path / "robot" / "msgs",)
    same_frames(reference, extract_signals(bag, profile, progress=False))
    # --types wins for a type both define.
    write_msgs(tmp_path / "other", {"Thruster": "float64 effort\nfloat64 rpm\nfloat64 temp\n"})
    both = resolve_types(profile.types, [tmp_path / "other"])
    assert both is not None
    assert len(both.definitions["zarco_msgs/msg/Thruster"][1]) == 3
    assert both.file_of("zarco_msgs/msg/Thruster").startswith(str(tmp_path / "other"))
    result = Ran(capsys, *["audit", str(bag), "--profile", str(path), "-q"])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("value", ["msgs", "[1]", "['']", "[" + ", ".join(["a"] * 65) + "]"])
def test_a_profile_types_entry_must_be_a_list_of_paths(value: str) -> None:
    text = custom_profile_text() + f"\ntypes: {value}\n"
    with pytest.raises(ConfigError, match="types"):
        parse_profile(text, source="bad.yaml")


def test_the_profile_schema_knows_types() -> None:
    import json  # noqa: PLC0415

    import jsonschema  # noqa: PLC0415

    schema = json.loads((ROOT / "safety_audit" / "profile.schema.json").read_text())
    import yaml  # noqa: PLC0415

    doc = yaml.safe_load(custom_profile_text(types=["msgs", "/opt/ws/install"]))
    jsonschema.validate(doc, schema)
    doc["types"] = "msgs"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, schema)


# --- a definition the recording carries wins ------------------------------------------------


def mcap_with_schema(path: Path, thruster_def: str = THRUSTER_MSG) -> Path:
    """An MCAP whose thruster topic carries the custom type with its ros2msg schema."""
    store = custom_store()
    sep = "=" * 80 + "\n"
    schema_text = (
        f"{STATE_MSG}{sep}MSG: zarco_msgs/Thruster\n{thruster_def}{sep}MSG: std_msgs/Header\n"
        "builtin_interfaces/Time stamp\nstring frame_id\n"
        f"{sep}MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    )
    with path.open("wb") as stream:
        writer = McapWriter(stream)
        writer.start()
        sid = writer.register_schema(CUSTOM, "ros2msg", schema_text.encode())
        cid = writer.register_channel("/zarco/thrusters/cmd", "cdr", sid)
        for i in range(50):
            t = 1_780_308_000_000_000_000 + i * 50_000_000
            writer.add_message(cid, t, _custom_payload(store, t, 0.01 * i, -0.01 * i), t)
        writer.finish()
    return path


def test_a_conflicting_user_definition_is_a_type_conflict_record(tmp_path: Path) -> None:
    recording = mcap_with_schema(tmp_path / "carried.mcap")
    profile = parse_profile(custom_profile_text(), source="custom.yaml")
    same = extract_signals(recording, profile, progress=False, types=[write_msgs(tmp_path / "a")])
    assert IntegrityKind.TYPE_CONFLICT not in {i.kind for i in same.integrity}
    # The user's Thruster has float32 effort: another layout; the recording's wins.
    odd = write_msgs(tmp_path / "b", {"Thruster": "float32 effort\nfloat64 rpm\n"})
    odd_read = extract_signals(recording, profile, progress=False, types=[odd])
    conflicts = [i for i in odd_read.integrity if i.kind is IntegrityKind.TYPE_CONFLICT]
    assert len(conflicts) == 1
    (record,) = conflicts
    assert record.topic == "/zarco/thrusters/cmd"
    assert "zarco_msgs/msg/Thruster" in record.detail
    assert "float32 effort" in record.detail
    assert "float64 effort" in record.detail
    assert str(odd / "zarco_msgs" / "msg" / "Thruster.msg") in record.detail
    same_frames(same, odd_read)  # decoded with the recording's definition
    assert same.frames["thrust_cmd"]["left"][10] == pytest.approx(0.1)


def test_the_conflict_reaches_the_json_result(tmp_path: Path) -> None:
    from safety_audit.reports import result_to_dict  # noqa: PLC0415

    recording = mcap_with_schema(tmp_path / "carried.mcap")
    profile = tmp_path / "custom.yaml"
    profile.write_text(custom_profile_text(), "utf-8")
    odd = write_msgs(tmp_path / "b", {"Thruster": "float64 effort\n"})
    result = audit(recording, load_profile(profile), progress=False, types=[odd])
    doc = result_to_dict(result)
    kinds = {i["kind"] for i in doc["integrity"]}  # type: ignore[index, union-attr]
    assert "type_conflict" in kinds
    import json  # noqa: PLC0415

    import jsonschema  # noqa: PLC0415

    schema = json.loads((ROOT / "safety_audit" / "reports" / "result.schema.json").read_text())
    jsonschema.validate(doc, schema)


BASE_FIELDS = ["float64 effort", "float64 rpm", "uint8[4] flags", "string label"]


def mutations() -> Iterator[tuple[str, list[str], bool]]:
    """Every one-step change of a definition: (what, its lines, whether the fields differ)."""
    yield "comments and blank lines", [f"{f}  # note" for f in BASE_FIELDS] + ["", "# end"], False
    yield "a constant added", [*BASE_FIELDS, "uint8 MAX=3"], False
    for i, line in enumerate(BASE_FIELDS):
        kind, name = line.rsplit(" ", 1)
        yield (
            f"field {i} renamed",
            [*BASE_FIELDS[:i], f"{kind} {name}_x", *BASE_FIELDS[i + 1 :]],
            True,
        )
        other = "float32" if kind != "float32" else "float64"
        yield (
            f"field {i} retyped",
            [*BASE_FIELDS[:i], f"{other} {name}", *BASE_FIELDS[i + 1 :]],
            True,
        )
        yield f"field {i} dropped", [*BASE_FIELDS[:i], *BASE_FIELDS[i + 1 :]], True
        yield f"a field before {i}", [*BASE_FIELDS[:i], "int8 extra", *BASE_FIELDS[i:]], True
    yield "two fields swapped", [BASE_FIELDS[1], BASE_FIELDS[0], *BASE_FIELDS[2:]], True
    yield "an array resized", [*BASE_FIELDS[:2], "uint8[5] flags", BASE_FIELDS[3]], True
    yield "an array unbounded", [*BASE_FIELDS[:2], "uint8[] flags", BASE_FIELDS[3]], True


@pytest.mark.parametrize(("what", "lines", "differs"), list(mutations()), ids=str)
def test_each_change_of_the_fields_is_a_conflict_and_nothing_else_is(
    what: str, lines: list[str], differs: bool, tmp_path: Path
) -> None:
    from safety_audit.readers._decode import TypeRegistry  # noqa: PLC0415

    given = load_types([write_msgs(tmp_path, {"Thruster": "\n".join(lines) + "\n"})])
    registry = TypeRegistry(user=given)
    text = "\n".join(BASE_FIELDS) + "\n"
    registry.store_for("zarco_msgs/msg/Thruster", "msg", text)
    conflicts = registry.conflicts("zarco_msgs/msg/Thruster", "msg", text)
    assert bool(conflicts) is differs, what
    assert given is not None
    base = load_types([write_msgs(tmp_path / "base", {"Thruster": text})])
    assert base is not None
    assert (given.digest != base.digest) is differs, what


# --- bad definitions: one line, exit 2 ------------------------------------------------------

BAD_FILES: dict[str, tuple[str, bytes, str]] = {
    "idl syntax": ("zarco_msgs/msg/Broken.idl", b"module zarco_msgs { struct ", "cannot parse"),
    "misspelt type": ("zarco_msgs/msg/Bad.msg", b"floa64 effort\n", "zarco_msgs/msg/floa64"),
    "unknown package": ("zarco_msgs/msg/Bad.msg", b"nope_msgs/Thing t\n", "nope_msgs/msg/Thing"),
    "not utf-8": ("zarco_msgs/msg/Bad.msg", b"float64 \xff\xfe\n", "not UTF-8"),
    "bad name": ("zarco_msgs/msg/my-type.msg", b"float64 x\n", "not a ROS package"),
    "bad package": ("zarco msgs/msg/T.msg", b"float64 x\n", "not a ROS package"),
    "too large": ("zarco_msgs/msg/Big.msg", b"# " + b"x" * (256 << 10) + b"\n", "over 256 KiB"),
    "too many fields": (
        "zarco_msgs/msg/Wide.msg",
        b"".join(b"float64 f%d\n" % i for i in range(1001)),
        "1001 fields, over the 1000",
    ),
    "empty idl": (
        "zarco_msgs/msg/Empty.idl",
        b"module zarco_msgs { module msg { module E_Constants { const uint8 A = 1; }; }; };",
        "defines no message type",
    ),
    "blank idl": ("zarco_msgs/msg/Blank.idl", b"// nothing\n", "cannot parse"),
    "two definitions": ("zarco_msgs/Thruster.msg", b"float32 effort\n", "unlike"),
    "contains itself": ("zarco_msgs/msg/Tree.msg", b"float64 x\nTree[] children\n", "itself"),
    "contains itself through another": (
        "zarco_msgs/msg/Thruster.msg",
        b"float64 effort\nThrusterState[<=2] nested\n",
        "contains itself",
    ),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_a_bad_definition_file_is_one_line_naming_it_and_exit_2(
    case: str, bag: Path, custom_profile: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    relative, data, cause = BAD_FILES[case]
    folder = write_msgs(tmp_path / "types")
    bad = folder / relative
    bad.parent.mkdir(parents=True, exist_ok=True)
    bad.write_bytes(data)
    with pytest.raises(ConfigError) as caught:
        load_types([folder])
    message = str(caught.value)
    assert "\n" not in message
    assert cause in message
    assert str(bad) in message or str(folder / "zarco_msgs" / "msg") in message
    args = ["audit", str(bag), "--profile", str(custom_profile), "--types", str(folder), "-q"]
    result = Ran(capsys, *args)
    assert result.exit_code == 2, result.output
    assert len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    ("make", "cause"),
    [
        (lambda p: p / "absent", "no such file or folder"),
        (lambda p: (p / "empty").mkdir() or p / "empty", "no .msg or .idl file found"),
        (lambda p: (p / "x.txt").write_text("float64 a") and p / "x.txt", "not a .msg or .idl"),
    ],
)
def test_a_path_without_definitions_is_a_usage_error(
    make: Callable[[Path], Path], cause: str, tmp_path: Path
) -> None:
    with pytest.raises(ConfigError, match=cause):
        load_types([make(tmp_path)])


# --- bounds ---------------------------------------------------------------------------------


def test_too_many_files_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(usertypes, "MAX_FILES", 5)
    write_msgs(tmp_path, {f"T{i}": "float64 x\n" for i in range(6)})
    with pytest.raises(ConfigError, match=r"more than 5 \.msg/\.idl files"):
        load_types([tmp_path])


def test_too_many_bytes_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(usertypes, "MAX_TOTAL_BYTES", 100)
    write_msgs(tmp_path, {f"T{i}": "float64 x  # padding to 40 bytes.....\n" for i in range(3)})
    with pytest.raises(ConfigError, match="over 0 MiB of"):
        load_types([tmp_path])


def test_too_many_entries_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(usertypes, "MAX_ENTRIES", 20)
    for i in range(25):
        (tmp_path / f"file{i}.txt").write_text("")
    with pytest.raises(ConfigError, match="more than 20 files and folders"):
        load_types([tmp_path])


def test_folders_past_the_depth_are_not_searched(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(usertypes, "MAX_DEPTH", 3)
    write_msgs(tmp_path / "a")  # a/zarco_msgs/msg: depth 3
    deep = tmp_path / "b" / "c" / "d"
    write_msgs(deep, {"Deep": "float64 x\n"})
    loaded = load_types([tmp_path])
    assert loaded is not None
    assert "zarco_msgs/msg/Deep" not in loaded.definitions
    assert CUSTOM in loaded.definitions
    with pytest.raises(ConfigError, match="deeper than 3 levels"):
        load_types([tmp_path / "b"])


@pytest.mark.skipif(not hasattr(os, "symlink"), reason="no symbolic links")
def test_links_out_of_the_tree_are_not_followed(tmp_path: Path) -> None:
    outside = write_msgs(tmp_path / "outside")
    tree = tmp_path / "tree" / "zarco_msgs" / "msg"
    tree.mkdir(parents=True)
    # A --symlink-install workspace: its share/ files link into src/.
    for name in ("Thruster.msg", "ThrusterState.msg"):
        (tree / name).symlink_to(outside / "zarco_msgs" / "msg" / name)
    with pytest.raises(ConfigError, match=r"2 symbolic link.*not followed"):
        load_types([tmp_path / "tree"])
    # A linked folder is never followed, even inside; a linked file inside is read.
    (tmp_path / "tree" / "loop").symlink_to(tmp_path / "tree")
    inside = tmp_path / "tree" / "own" / "msg"
    inside.mkdir(parents=True)
    (inside / "Real.msg").write_text("float64 x\n")
    (inside / "Alias.msg").symlink_to(inside / "Real.msg")
    loaded = load_types([tmp_path / "tree"])
    assert loaded is not None
    assert set(loaded.definitions) == {"own/msg/Real", "own/msg/Alias"}


def test_a_rosbags_ignore_mark_skips_its_folder(tmp_path: Path) -> None:
    write_msgs(tmp_path / "keep")
    write_msgs(tmp_path / "skip", {"Broken": "floa64 x\n"})
    (tmp_path / "skip" / ".rosbags_ignore").write_text("")
    loaded = load_types([tmp_path])
    assert loaded is not None
    assert "zarco_msgs/msg/Broken" not in loaded.definitions


def test_the_walk_never_reads_a_fifo(tmp_path: Path) -> None:
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs")
    folder = write_msgs(tmp_path)
    os.mkfifo(folder / "zarco_msgs" / "msg" / "Pipe.msg")
    loaded = load_types([folder])  # not a regular file: not a definition, never opened
    assert loaded is not None
    assert "zarco_msgs/msg/Pipe" not in loaded.definitions


# --- caches and workers ---------------------------------------------------------------------


def test_cache_keys_hold_the_definitions_digest(
    bag: Path, msgs: Path, custom_profile: Path, tmp_path: Path
) -> None:
    profile = load_profile(custom_profile)
    given = load_types([msgs])
    other = load_types(
        [write_msgs(tmp_path, {"Thruster": "float64 effort\nfloat64 rpm\nint8 x\n"})]
    )
    assert given is not None
    assert other is not None
    assert reading_key(profile) != reading_key(profile, given.digest)
    assert reading_key(profile, given.digest) != reading_key(profile, other.digest)
    recording = Recording(bag, use_disk_cache=False, types=[msgs])
    result = recording.audit(profile)
    assert result.verdict.aborted
    assert recording.audit(profile).verdict == result.verdict
    assert recording.reads == 1


def test_a_batch_sends_the_definitions_to_its_workers(
    bag: Path, msgs: Path, custom_profile: Path, tmp_path: Path
) -> None:
    from safety_audit.batch import audit_mission, find_missions, run_batch  # noqa: PLC0415

    profile = load_profile(custom_profile)
    out = tmp_path / "out"
    result = run_batch([bag], out, profile, jobs=1, types=load_types([msgs]))
    assert [r.status for r in result.rows] == ["ok"], result.rows
    (mission,) = find_missions([bag])
    refused = audit_mission(mission, profile)  # what a worker does without them
    assert refused.status == "error"
    assert CUSTOM in (refused.error or "")


def test_user_types_pickle_for_dask_and_process_workers(msgs: Path) -> None:
    import pickle  # noqa: PLC0415

    given = load_types([msgs])
    assert given is not None
    again = pickle.loads(pickle.dumps(given))
    assert again.digest == given.digest
    assert dict(again.definitions) == dict(given.definitions)


def test_an_open_source_must_have_the_same_definitions(
    bag: Path, msgs: Path, custom_profile: Path
) -> None:
    profile: Profile = load_profile(custom_profile)
    with open_log(bag, types=[msgs]) as source:
        signals = extract_signals(source, profile, progress=False, types=[msgs])
        assert "thrust_cmd" in signals.frames
        with pytest.raises(ConfigError, match="open_log"):
            extract_signals(source, profile, progress=False)


def test_a_tuning_corpus_reads_with_the_definitions(
    bag: Path, msgs: Path, custom_profile: Path
) -> None:
    from safety_audit.tuning.corpus import TruthSet, read_corpus  # noqa: PLC0415

    profile = load_profile(custom_profile)
    read = read_corpus([bag], TruthSet({}, {}), profile, load_types([msgs]))
    assert len(read.missions) == 1
    assert not read.skipped
    unread = read_corpus([bag], TruthSet({}, {}), profile)
    assert not unread.missions
    assert CUSTOM in unread.skipped[0].reason


# --- a real bag without definitions -----------------------------------------------------------

REAL_2019 = ROOT.parent / "shared" / "realdata" / "ros2" / "rosbag2" / "cdr_test_2019_v1"
PRIMITIVES = (
    "bool bool_value\nbyte byte_value\nchar char_value\nfloat32 float32_value\n"
    "float64 float64_value\nint8 int8_value\nuint8 uint8_value\nint16 int16_value\n"
    "uint16 uint16_value\nint32 int32_value\nuint32 uint32_value\nint64 int64_value\n"
    "uint64 uint64_value\nstring string_value\n"
)


@pytest.mark.skipif(not REAL_2019.is_dir(), reason="needs ../shared/realdata")
def test_a_real_2019_rosbag2_bag_decodes_its_custom_type_with_types(tmp_path: Path) -> None:
    """rosbag2's own test bag of 2019 (metadata v1): test_msgs types, spelt pkg/Type, no
    definitions; with test_msgs' Primitives.msg its payloads decode whole."""
    folder = tmp_path / "test_msgs" / "msg"
    folder.mkdir(parents=True)
    (folder / "Primitives.msg").write_text(PRIMITIVES, "utf-8")
    with open_log(REAL_2019) as bare:
        assert bare.topics["/test_topic"] == ("test_msgs/msg/Primitives", 3)
        problem = bare.missing_definition("/test_topic", "test_msgs/msg/Primitives")
        assert problem is not None
        assert "--types" in problem
    with open_log(REAL_2019, types=[tmp_path]) as source:
        assert source.missing_definition("/test_topic", "test_msgs/msg/Primitives") is None
        messages = [source.deserialize(raw) for raw in source.iter_messages(["/test_topic"])]
    assert len(messages) == 3
    assert all(m.string_value == "test" for m in messages)  # type: ignore[attr-defined]
