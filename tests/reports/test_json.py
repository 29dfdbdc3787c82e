"""The versioned JSON result and its shipped schema."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from safety_audit.pipeline import AuditResult
from safety_audit.reports import result_to_dict, schema_path, write_json


@pytest.mark.parametrize("case", ["abort_result", "unknown_result", "ok_result", "hostile_result"])
def test_written_json_validates(
    case: str,
    request: pytest.FixtureRequest,
    tmp_path: Path,
    validate: Callable[[object], list[str]],
) -> None:
    result: AuditResult = request.getfixturevalue(case)
    write_json(result, tmp_path / "result.json")
    doc = json.loads((tmp_path / "result.json").read_text(encoding="utf-8"))
    assert validate(doc) == []
    assert doc["schema"] == "safety-audit/result"
    assert doc["schema_version"] == 1


def test_the_checker_is_not_vacuous(
    abort_result: AuditResult, validate: Callable[[object], list[str]]
) -> None:
    good = result_to_dict(abort_result)
    broken: list[dict[str, Any]] = [copy.deepcopy(good) for _ in range(5)]
    del broken[0]["verdict"]["aborted"]
    broken[1]["verdict"]["worst_level"] = "SEVERE"
    broken[2]["faults"][0]["raised_t_s"] = "10"
    broken[3]["transitions"][0]["unexpected"] = 1
    broken[4]["recording"]["format"] = "bag"
    for doc in broken:
        assert validate(doc) != []


def test_contract_fields(abort_result: AuditResult) -> None:
    doc: dict[str, Any] = result_to_dict(abort_result)
    assert set(doc["recording"]) >= {"path", "sha256", "format", "start_ns", "end_ns"}
    assert doc["recording"]["start_ns"] == abort_result.recording.start_ns
    assert set(doc["profile"]) >= {"name", "sha256"}
    assert doc["profile"]["sha256"] == abort_result.profile.sha256
    assert doc["verdict"] == doc["verdict"] | {
        "final_mode": "ABORT",
        "aborted": True,
        "abort_t_s": 40.0,
        "worst_level": "FATAL",
        "assessable": True,
    }
    assert doc["verdict"]["abort_reason"].startswith("ABORT_SINGLE")
    assert doc["policy"]["reconfig"] == "score_drop"
    assert doc["policy"]["unknown"] == "hold"
    (goto,) = doc["skills"]
    assert (goto["name"], goto["max_score"], goto["worst_level"]) == ("goto", 96.0, "FATAL")
    assert [(p["t_s"], p["score"], p["level"]) for p in goto["timeline"]] == [
        (0.0, 0.0, "HIGH"),
        (10.0, 60.0, "SERIOUS"),
        (40.0, 96.0, "FATAL"),
    ]
    fault = doc["faults"][0]
    assert fault == fault | {
        "id": "F001",
        "persistence": "INTERMITTENT",
        "source": "hardware",
        "raised_t_s": 10.0,
        "cleared_t_s": 40.0,
    }
    assert doc["faults"][3]["cleared_t_s"] is None
    assert doc["transitions"][-1] == {
        "task": "inspection",
        "t_s": 40.0,
        "from": "FAULT",
        "to": "ABORT",
        "guard": "ABORT_SINGLE",
        "S": 96.0,
        "max_R": 96.0,
        "skill": "goto",
        "fails": 1,
    }
    assert doc["requests"][0]["outcome"] == "failure"
    assert doc["integrity"][0] == {
        "kind": "gap",
        "topic": "/zarco/gps2/fix",
        "start_t_s": 20.0,
        "end_t_s": 21.5,
        "detail": "1.5 s gap",
    }


def test_every_time_is_relative_to_the_recording_start(abort_result: AuditResult) -> None:
    duration = (abort_result.recording.end_ns - abort_result.recording.start_ns) / 1e9
    seen: list[float] = []

    def walk(node: object) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if key in {"params", "evidence", "supervisor"}:
                    continue  # free-form values whose names may end in t_s (timeout_s)
                if key.endswith("t_s") and value is not None:
                    assert isinstance(value, float)
                    seen.append(value)
                walk(value)
        elif isinstance(node, list):
            for item in node:
                walk(item)

    walk(result_to_dict(abort_result))
    assert len(seen) > 20
    assert all(0.0 <= t <= duration for t in seen)


def test_unknown_scores_are_null(unknown_result: AuditResult) -> None:
    doc: dict[str, Any] = result_to_dict(unknown_result)
    timeline = doc["skills"][0]["timeline"]
    gap = [p for p in timeline if p["level"] == "UNKNOWN"]
    assert gap == [
        {"t_s": 5.0, "score": None, "level": "UNKNOWN", "partial_unknown": True, "primitive": ""}
    ]
    assert doc["verdict"]["worst_level"] == "UNKNOWN"
    assert doc["verdict"]["assessable"] is False
    assert doc["unknown"][0]["reason"] == "imu stale"


def test_json_is_strict_and_stable(tmp_path: Path, abort_result: AuditResult) -> None:
    write_json(abort_result, tmp_path / "a.json")
    write_json(abort_result, tmp_path / "b.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    text = (tmp_path / "a.json").read_text(encoding="utf-8")
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard constant {c}"))
    assert list(json.loads(text))[:2] == ["schema", "schema_version"]


def test_schema_is_shipped_and_is_draft_2020_12() -> None:
    schema = json.loads(Path(schema_path()).read_text(encoding="utf-8"))
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert {"schema", "recording", "verdict", "skills", "faults", "transitions"} <= set(
        schema["required"]
    )
