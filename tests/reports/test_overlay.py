"""The MCAP overlay: JSON channels in the recording's log time, beside the recording."""

from __future__ import annotations

import itertools
import json
import re
import shutil
from collections import defaultdict
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from mcap.reader import make_reader

from safety_audit.cli import EXIT_FINDING, EXIT_OK, EXIT_USAGE, main
from safety_audit.detectors._records import Unknown
from safety_audit.pipeline import AuditResult, audit
from safety_audit.reports import result_to_dict, write_overlay
from safety_audit.reports._overlay import SCHEMAS

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
THRUSTER = SAMPLES / "zarco_thruster_fault.mcap"
NO_IMU = SAMPLES / "zarco_nominal_no_imu.mcap"


@pytest.fixture(scope="module")
def thruster() -> AuditResult:
    return audit(THRUSTER, progress=False)


@pytest.fixture(scope="module")
def no_imu() -> AuditResult:
    return audit(NO_IMU, progress=False)


class Overlay:
    """An overlay file read back: header, channels, metadata and decoded messages."""

    def __init__(self, path: Path) -> None:
        with path.open("rb") as fh:
            reader = make_reader(fh)
            self.header = reader.get_header()
            summary = reader.get_summary()
            assert summary is not None
            self.summary = summary
            self.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            self.by_topic: dict[str, list[tuple[int, dict[str, Any]]]] = defaultdict(list)
            self.schemas: dict[str, tuple[str, str, dict[str, Any]]] = {}
            self.log_times: list[int] = []
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                assert schema is not None
                self.schemas[channel.topic] = (
                    channel.message_encoding,
                    schema.encoding,
                    json.loads(schema.data),
                )
                doc = json.loads(message.data)
                self.by_topic[channel.topic].append((message.log_time, doc))
                self.log_times.append(message.log_time)
        self.topics = {c.topic for c in self.summary.channels.values()}

    def docs(self, topic: str) -> list[dict[str, Any]]:
        return [doc for _, doc in self.by_topic[topic]]


def overlay_of(result: AuditResult, path: Path) -> Overlay:
    write_overlay(result, path)
    return Overlay(path)


def test_every_message_is_json_valid_against_its_channel_schema(
    thruster: AuditResult, tmp_path: Path
) -> None:
    ov = overlay_of(thruster, tmp_path / "o.mcap")
    assert sum(len(v) for v in ov.by_topic.values()) > 0
    for topic, messages in ov.by_topic.items():
        encoding, schema_encoding, schema = ov.schemas[topic]
        assert encoding == "json"
        assert schema_encoding == "jsonschema"
        cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
        cls.check_schema(schema)
        validator = cls(schema)
        for _, doc in messages:
            errors = [e.message for e in validator.iter_errors(doc)]
            assert errors == [], (topic, doc)


def test_schemas_reject_what_they_should(thruster: AuditResult) -> None:
    """The validation above is not vacuous: a wrong type or an unknown key fails."""
    schema = json.loads(SCHEMAS["safety_audit.SkillScore"])
    good = {
        "t_s": 1.0,
        "skill": "goto",
        "R": 16.0,
        "level": "MEDIUM",
        "level_code": 1,
        "primitive": "rotation",
        "unknown": False,
        "partial_unknown": False,
        "ran": True,
    }
    jsonschema.validate(good, schema)
    for broken in ({**good, "R": "16"}, {**good, "level": "SEVERE"}, {**good, "extra": 1}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(broken, schema)
    unknown = {k: v for k, v in good.items() if k != "R"} | {"level": "UNKNOWN", "unknown": True}
    jsonschema.validate(unknown, schema)
    not_run = unknown | {"level": "NOT_RUN", "level_code": -2, "ran": False}
    jsonschema.validate(not_run, schema)
    with pytest.raises(jsonschema.ValidationError):  # a not-run skill has no R, not an R of 0
        jsonschema.validate({**not_run, "level": "NOT RUN"}, schema)


def test_header_channels_chunks_and_metadata(thruster: AuditResult, tmp_path: Path) -> None:
    ov = overlay_of(thruster, tmp_path / "o.mcap")
    assert ov.header.library == f"safety-audit/{thruster.tool_version}"
    assert ov.header.profile == ""
    assert ov.topics == {
        "/safety_audit/skills/goto/score",
        "/safety_audit/tasks/inspection/S",
        "/safety_audit/supervisor/inspection/mode",
        "/safety_audit/faults",
        "/safety_audit/unknown",
        "/safety_audit/log",
    }
    assert ov.summary.chunk_indexes, "chunked, with a chunk index"
    assert {c.compression for c in ov.summary.chunk_indexes} == {"zstd"}
    assert all(c.message_index_offsets for c in ov.summary.chunk_indexes)
    meta = ov.metadata["safety_audit"]
    assert meta["schema"] == "safety-audit/overlay"
    assert meta["recording_sha256"] == thruster.recording.sha256
    assert meta["final_mode"] == "ABORT"
    assert meta["aborted"] == "true"


def test_log_times_lie_within_the_recording(thruster: AuditResult, tmp_path: Path) -> None:
    ov = overlay_of(thruster, tmp_path / "o.mcap")
    start, end = thruster.recording.start_ns, thruster.recording.end_ns
    assert ov.log_times
    assert all(start <= t <= end for t in ov.log_times)
    assert ov.summary.statistics is not None
    assert ov.summary.statistics.message_start_time >= start
    assert ov.summary.statistics.message_end_time <= end
    for messages in ov.by_topic.values():
        for t_ns, doc in messages:
            if "t_s" in doc:  # the recording's own log time, and the JSON's seconds
                assert t_ns == start + round(doc["t_s"] * 1e9)


def test_supervisor_ends_in_abort_at_122_s(thruster: AuditResult, tmp_path: Path) -> None:
    ov = overlay_of(thruster, tmp_path / "o.mcap")
    transitions = ov.by_topic["/safety_audit/supervisor/inspection/mode"]
    doc: dict[str, Any] = result_to_dict(thruster)
    assert len(transitions) == len(doc["transitions"])
    t_ns, last = transitions[-1]
    assert last["mode"] == "ABORT"
    assert last["guard"] == "ABORT_SINGLE"
    assert last["t_s"] == 122.0
    assert t_ns == thruster.recording.start_ns + 122_000_000_000
    assert t_ns == thruster.verdict.abort_t_ns
    assert [(m["from"], m["mode"]) for _, m in transitions] == [
        (t["from"], t["to"]) for t in doc["transitions"]
    ]


def test_a_raise_message_per_fault_and_a_clear_per_cleared_one(
    thruster: AuditResult, tmp_path: Path
) -> None:
    ov = overlay_of(thruster, tmp_path / "o.mcap")
    faults: list[dict[str, Any]] = result_to_dict(thruster)["faults"]
    assert faults
    events = ov.docs("/safety_audit/faults")
    raised = {m["id"]: m for m in events if m["event"] == "raised"}
    cleared = {m["id"]: m for m in events if m["event"] == "cleared"}
    assert len(raised) == len([m for m in events if m["event"] == "raised"])
    assert set(raised) == {f["id"] for f in faults}
    assert set(cleared) == {f["id"] for f in faults if f["cleared_t_s"] is not None}
    for f in faults:
        m = raised[f["id"]]
        assert m["t_s"] == f["raised_t_s"]
        for key in ("skill", "primitive", "rule", "persistence", "source", "score", "level"):
            assert m[key] == f[key], key
        if f["cleared_t_s"] is not None:
            assert cleared[f["id"]]["t_s"] == f["cleared_t_s"]
        else:
            assert "cleared_t_s" not in m
    log = [m["message"] for m in ov.docs("/safety_audit/log")]
    assert sum(" raised on " in line for line in log) == len(faults)


def test_skill_and_task_channels_follow_the_json_timeline(
    thruster: AuditResult, no_imu: AuditResult, tmp_path: Path
) -> None:
    for n, result in enumerate((thruster, no_imu)):
        ov = overlay_of(result, tmp_path / f"{n}.mcap")
        doc: dict[str, Any] = result_to_dict(result)
        for skill in doc["skills"]:
            changes = ov.docs(f"/safety_audit/skills/{skill['name']}/score")
            messages = [m for m in changes if not m.get("hold")]
            assert len(messages) == len(skill["timeline"])
            for m, step in zip(messages, skill["timeline"], strict=True):
                assert m["t_s"] == step["t_s"]
                assert m.get("R") == step["score"]
                assert m["level"] == step["level"]
                assert m["unknown"] is (step["score"] is None)
                assert m["primitive"] == step["primitive"]
                assert m["partial_unknown"] == step["partial_unknown"]
        s_values = [
            m["S"] for m in ov.docs("/safety_audit/tasks/inspection/S") if not m.get("hold")
        ]
        assert s_values[0] == 0.0
        assert max(s_values) == max(
            (p["score"] or 0.0) for s in doc["skills"] for p in s["timeline"]
        )


SCORE_TOPIC = re.compile(r"^/safety_audit/(?:skills/[^/]+/score|tasks/[^/]+/S)$")


def _value(doc: dict[str, Any]) -> tuple[object, ...]:
    """What a plot of a score channel draws from one message (everything but time and hold)."""
    return tuple(sorted((k, v) for k, v in doc.items() if k not in {"t_s", "hold"}))


def _step_cases(cases: Any) -> dict[str, AuditResult]:
    """Audits whose score channels step in different ways: faults, UNKNOWN, several skills."""
    at = cases.at
    multi = cases.multi_skill_profile()
    return {
        "faults": cases.make_result(faults=cases.thruster_faults()),
        "unknown": cases.make_result(
            faults=cases.thruster_faults(),
            unknown=[Unknown("goto", "acceleration_control", at(5.0), at(9.0), "imu stale")],
        ),
        "unknown-to-end": cases.make_result(
            unknown=[Unknown("goto", "acceleration_control", at(30.0), at(60.0), "imu stale")],
        ),
        "quiet": cases.make_result(),
        "multi": cases.make_result(faults=cases.thruster_faults(), profile=multi),
    }


def test_score_channels_are_steps(
    thruster: AuditResult, no_imu: AuditResult, cases: Any, tmp_path: Path
) -> None:
    results = {"thruster": thruster, "no_imu": no_imu} | _step_cases(cases)
    for name, result in results.items():
        ov = overlay_of(result, tmp_path / f"{name}.mcap")
        end = result.recording.end_ns
        topics = sorted(t for t in ov.by_topic if SCORE_TOPIC.match(t))
        assert any("/skills/" in t for t in topics), name
        assert any("/tasks/" in t for t in topics), name
        changed = 0
        for topic in topics:
            points = ov.by_topic[topic]
            assert [t for t, _ in points] == sorted(t for t, _ in points), (name, topic)
            for (t0, a), (t1, b) in itertools.pairwise(points):
                # A line between two points is flat, or vertical (1 ns wide): a step, no ramp.
                assert _value(a) == _value(b) or t1 - t0 <= 1, (name, topic, t0, t1)
                if _value(a) != _value(b):
                    changed += 1
                    assert b.get("hold") is None, (name, topic, t1)  # a change is never a hold
                    assert a.get("hold") is True or t1 - t0 == 0, (name, topic, t0)
            last_t, last = points[-1]
            assert last_t == end, (name, topic)  # the last value reaches the recording's end
            assert last.get("hold") is True or len(points) == 1 or last_t == points[-2][0] + 1
        assert changed > 0 or name == "quiet", name


def test_a_hold_repeats_the_value_before_it(thruster: AuditResult, tmp_path: Path) -> None:
    ov = overlay_of(thruster, tmp_path / "o.mcap")
    start = thruster.recording.start_ns
    r = ov.by_topic["/safety_audit/skills/goto/score"]
    held = [(i, t, doc) for i, (t, doc) in enumerate(r) if doc.get("hold")]
    changes = [doc for _, doc in r if not doc.get("hold")]
    assert len(changes) >= 10  # R steps many times in the thruster sample
    assert len(held) == len(changes)  # one before every change but the first, one at the end
    for i, t_ns, doc in held:
        assert doc["t_s"] == (t_ns - start) / 1e9
        assert _value(doc) == _value(r[i - 1][1])
        if i + 1 < len(r):
            assert r[i + 1][0] == t_ns + 1


def test_unknown_intervals_start_and_end(no_imu: AuditResult, tmp_path: Path) -> None:
    ov = overlay_of(no_imu, tmp_path / "o.mcap")
    doc: dict[str, Any] = result_to_dict(no_imu)
    unknown: list[dict[str, Any]] = doc["unknown"]
    assert unknown
    events = ov.docs("/safety_audit/unknown")
    assert [(m["event"], m["t_s"]) for m in events] == [
        pair for u in unknown for pair in (("start", u["start_t_s"]), ("end", u["end_t_s"]))
    ]
    assert {m["reason"] for m in events} == {u["reason"] for u in unknown}
    steps = ov.docs("/safety_audit/skills/goto/score")
    assert any(m["unknown"] and "R" not in m and m["level_code"] == -1 for m in steps)


def test_recorded_text_is_carried_as_data(cases: Any, tmp_path: Path) -> None:
    hostile = cases.hostile + "\n\u0000${jndi:x} {0} %s"
    result = cases.make_result(
        faults=cases.thruster_faults(evidence_text=hostile),
        unknown=[Unknown("goto", "acceleration_control", cases.at(5.0), cases.at(9.0), hostile)],
    )
    ov = overlay_of(result, tmp_path / "o.mcap")
    assert {m["reason"] for m in ov.docs("/safety_audit/unknown")} == {hostile}
    log = [m["message"] for m in ov.docs("/safety_audit/log")]
    assert any(hostile in line for line in log)  # verbatim: JSON string data, not markup


def test_same_inputs_give_the_same_bytes(thruster: AuditResult, tmp_path: Path) -> None:
    write_overlay(thruster, tmp_path / "a.mcap")
    write_overlay(audit(THRUSTER, progress=False), tmp_path / "b.mcap")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_cli_mcap_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "overlay.mcap"
    assert main(["audit", str(THRUSTER), "-q", "--mcap-out", str(out)]) == EXIT_OK
    assert f"  mcap: {out}" in capsys.readouterr().out.splitlines()
    again = tmp_path / "again.mcap"
    code = main(["audit", str(THRUSTER), "-q", "--mcap-out", str(again), "--fail-on", "abort"])
    assert code == EXIT_FINDING
    assert again.read_bytes() == out.read_bytes()


def test_cli_mcap_out_refuses_to_overwrite_the_recording(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "mission.mcap"
    shutil.copyfile(THRUSTER, copy)
    before = copy.read_bytes()
    assert main(["audit", str(copy), "--mcap-out", str(copy)]) == EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "would overwrite the input" in err[0]
    assert copy.read_bytes() == before


def test_help_lists_the_new_outputs(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["audit", "--help"]) == EXIT_OK
    text = capsys.readouterr().out
    assert "--mcap-out" in text
    assert "--export" in text
