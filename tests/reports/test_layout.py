"""``--foxglove-layout``: a Foxglove layout whose every series reads a channel that exists.

The layout is checked against ``data/foxglove_layout.schema.json``, written from Foxglove's
documentation of its layouts and of the Plot and State Transitions panels (see the schema's
``$comment``); every overlay series against the overlay's own channels and JSON Schemas; every
raw series against the recording's topics and the profile's fields.
"""

from __future__ import annotations

import json
import re
from collections import Counter
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from safety_audit.cli import EXIT_FINDING, EXIT_WRITE, main
from safety_audit.pipeline import AuditResult, audit
from safety_audit.reports import foxglove_layout, write_overlay
from safety_audit.reports._layout import message_path

DATA = Path(__file__).resolve().parent / "data"
SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
THRUSTER = SAMPLES / "zarco_thruster_fault.mcap"
SCHEMA = json.loads((DATA / "foxglove_layout.schema.json").read_text(encoding="utf-8"))

_QUOTED = re.compile(r'^"((?:[^"\\]|\\.)*)"\.(.+)$')


def _split_path(value: str) -> tuple[str, str]:
    """A message path back into its topic and field path."""
    match = _QUOTED.match(value)
    if match:
        return re.sub(r"\\(.)", r"\1", match.group(1)), match.group(2)
    topic, _, field = value.partition(".")
    return topic, field


def _doc(result: AuditResult) -> dict[str, Any]:
    """The layout document, typed for the checks."""
    return foxglove_layout(result)


def _leaves(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict)
    return _leaves(node["first"]) + _leaves(node["second"])


def _channels(path: Path) -> dict[str, dict[str, Any]]:
    """Each channel of an MCAP file: its topic and its JSON Schema (if JSON)."""
    out: dict[str, dict[str, Any]] = {}
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        body: dict[str, Any] = {}
        if schema is not None and schema.encoding == "jsonschema":
            body = json.loads(schema.data)
        out[channel.topic] = body
    return out


@pytest.fixture(scope="module")
def thruster() -> AuditResult:
    return audit(THRUSTER, progress=False)


def _check_document(doc: dict[str, Any]) -> None:
    jsonschema.validate(doc, SCHEMA)
    leaves = _leaves(doc["layout"])
    assert Counter(leaves) == Counter(list(doc["configById"]))  # each panel once, none dangling


def test_layout_matches_the_documented_panel_configuration(
    thruster: AuditResult, ok_result: AuditResult, unknown_result: AuditResult
) -> None:
    for result in (thruster, ok_result, unknown_result):
        _check_document(_doc(result))


def test_every_overlay_series_reads_a_channel_and_field_of_the_overlay(
    thruster: AuditResult, tmp_path: Path
) -> None:
    overlay = tmp_path / "overlay.mcap"
    write_overlay(thruster, overlay)
    channels = _channels(overlay)
    doc = _doc(thruster)
    seen = 0
    for config in doc["configById"].values():
        for series in config.get("paths", []):
            topic, field = _split_path(series["value"])
            if not topic.startswith("/safety_audit/"):
                continue
            seen += 1
            assert topic in channels, topic
            assert field in channels[topic]["properties"], (topic, field)
            assert series["timestampMethod"] == "receiveTime"  # the overlay's log time
    assert seen >= 4  # R, S, mode, level
    log = next(c for k, c in doc["configById"].items() if k.startswith("RosOut!"))
    assert log["topicToRender"] in channels


def test_raw_series_are_the_faults_signals_in_the_recording(thruster: AuditResult) -> None:
    recording = _channels(THRUSTER)
    doc = _doc(thruster)
    raw = [c for k, c in doc["configById"].items() if k.startswith("Plot!safety_audit_raw_")]
    assert raw, "the thruster mission raised faults: their signals are plotted"
    inputs = {
        name
        for f in thruster.detection.faults
        for p in thruster.profile.skills[f.skill].primitives
        if p.name == f.primitive
        for name in p.inputs
    }
    topics = {thruster.profile.signals[name].topic: name for name in inputs}
    for config in raw:
        for series in config["paths"]:
            topic, field = _split_path(series["value"])
            assert topic in recording, topic
            assert topic in topics, topic
            assert field in thruster.profile.signals[topics[topic]].fields.values()


def test_no_fault_no_raw_panel(ok_result: AuditResult) -> None:
    doc = _doc(ok_result)
    assert not [k for k in doc["configById"] if "raw" in k]


def test_layout_is_deterministic(thruster: AuditResult) -> None:
    first = json.dumps(_doc(thruster), sort_keys=False)
    assert json.dumps(_doc(thruster), sort_keys=False) == first


@settings(max_examples=300, deadline=None)
@given(
    topic=st.text(min_size=1, max_size=80),
    field=st.from_regex(r"[a-z_]{1,8}(\.[a-z]{1,5})?", fullmatch=True),
)
def test_message_paths_quote_any_topic_and_parse_back(topic: str, field: str) -> None:
    path = message_path(topic, field)
    assert _split_path(path) == (topic, field)
    if re.fullmatch(r"/?[A-Za-z0-9_]+(/[A-Za-z0-9_]+)*", topic):
        assert path == f"{topic}.{field}"
    else:
        assert path.startswith('"')


def test_hostile_topics_are_quoted_in_the_layout(cases: Any) -> None:
    result = cases.make_result(faults=cases.thruster_faults(), topics={cases.hostile: ("x", 1)})
    profile = result.profile
    odd = '/odd "topic" with spaces\\'
    signals = {
        name: spec if name != "odom" else type(spec)(**{**_fields(spec), "topic": odd})
        for name, spec in profile.signals.items()
    }
    import dataclasses  # noqa: PLC0415

    result = dataclasses.replace(result, profile=dataclasses.replace(profile, signals=signals))
    doc = _doc(result)
    _check_document(doc)
    values = [s["value"] for c in doc["configById"].values() for s in c.get("paths", [])]
    odd_paths = [v for v in values if _split_path(v)[0] == odd]
    assert odd_paths
    assert all(v.startswith('"') for v in odd_paths)


def _fields(spec: object) -> dict[str, object]:
    import dataclasses  # noqa: PLC0415

    assert dataclasses.is_dataclass(spec)
    return {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}


def test_audit_writes_the_layout_beside_the_overlay(tmp_path: Path) -> None:
    layout = tmp_path / "layout.json"
    code = main(
        [
            "audit",
            str(THRUSTER),
            "-q",
            "--mcap-out",
            str(tmp_path / "overlay.mcap"),
            "--foxglove-layout",
            str(layout),
            "--fail-on",
            "abort",
        ]
    )
    assert code == EXIT_FINDING
    _check_document(json.loads(layout.read_text(encoding="utf-8")))


def test_an_unwritable_layout_is_exit_4(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "missing" / "layout.json"
    code = main(["audit", str(THRUSTER), "-q", "--foxglove-layout", str(target)])
    assert code == EXIT_WRITE
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
