"""The JSON result of the hand-made abort case, pinned as a gold file (see golden/README.md)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from safety_audit.pipeline import AuditResult
from safety_audit.reports import result_to_dict
from safety_audit.reports._json import dumps

GOLDEN = Path(__file__).resolve().parent / "golden" / "abort_result.json"


def scrub(doc: dict[str, Any]) -> dict[str, Any]:
    """Blank what changes without any change of meaning: versions and the profile's identity."""
    doc["tool_version"] = "<version>"
    doc["profile"]["sha256"] = "<sha256>"
    doc["profile"]["source"] = "<profile>"
    return doc


def test_abort_result_matches_gold(abort_result: AuditResult, tmp_path: Path) -> None:
    actual = dumps(scrub(result_to_dict(abort_result)))
    if os.environ.get("SAFETY_AUDIT_UPDATE_GOLDEN") == "1":
        GOLDEN.write_text(actual, encoding="utf-8")
    expected = GOLDEN.read_text(encoding="utf-8")
    if actual != expected:
        (tmp_path / GOLDEN.name).write_text(actual, encoding="utf-8")
    assert json.loads(actual) == json.loads(expected), f"see {tmp_path / GOLDEN.name}"
