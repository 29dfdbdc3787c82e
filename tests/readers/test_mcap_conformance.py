"""The MCAP conformance suite: every file of ../shared/realdata/mcap-conformance, one test each.

Each ``<Base>-<features>.mcap`` has a ``.json`` beside it listing every record a streamed reader
must produce, in file order, with numbers as strings. The Message records of that list, resolved
through its Channel and Schema records, are what ``open_log(...).iter_messages()`` must yield:
topic, schema name, log time and payload, in log-time order (file order breaking ties, which is
the order of ``sequence``). ``RawMessage`` does not carry ``publish_time`` or ``sequence``, so
those are compared only through that order.

The suite has no invalid-file cases: upstream's test case type holds only ``records`` and
``meta.variant.features``, and every one of the 416 files is a valid MCAP that must be read in
full, with no integrity finding.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest

from safety_audit.readers import open_log

CONFORMANCE = (
    Path(__file__).resolve().parents[2].parent / "shared" / "realdata" / "mcap-conformance"
)
FILES = sorted(CONFORMANCE.glob("*/*.mcap"))
EXPECTED_FILES = 416


def _params() -> list[object]:
    if not FILES:
        reason = f"MCAP conformance files not available at {CONFORMANCE}"
        return [pytest.param(None, marks=pytest.mark.skip(reason=reason), id="absent")]
    return [pytest.param(path, id=path.stem) for path in FILES]


def _fields(record: dict[str, object]) -> dict[str, object]:
    pairs = record["fields"]
    assert isinstance(pairs, list)
    return dict(pairs)


def _expected(path: Path) -> tuple[list[tuple[str, str, int, bytes]], dict[str, object]]:
    """Messages the JSON lists as (topic, schema name, log time, payload), and its ``meta``."""
    spec = json.loads(path.with_suffix(".json").read_text())
    schemas: dict[str, dict[str, object]] = {}
    channels: dict[str, dict[str, object]] = {}
    messages: list[tuple[str, str, int, bytes]] = []
    for record in spec["records"]:
        fields = _fields(record)
        kind = record["type"]
        if kind == "Schema":
            schemas[str(fields["id"])] = fields
        elif kind == "Channel":
            channels[str(fields["id"])] = fields
        elif kind == "Message":
            channel = channels[str(fields["channel_id"])]
            schema = schemas.get(str(channel["schema_id"]))
            data = fields["data"]
            assert isinstance(data, list)
            messages.append(
                (
                    str(channel["topic"]),
                    "" if schema is None else str(schema["name"]),
                    int(str(fields["log_time"])),
                    bytes(int(b) for b in data),
                )
            )
    return messages, spec.get("meta", {})


def _indexable(features: set[str], messages: int, schemaless: bool) -> bool:
    """Whether the summary alone serves every message: statistics, chunk indexes, and the
    channels and schemas repeated in the summary."""
    if "st" not in features:
        return False
    if messages == 0:
        return True
    return {"chx", "rch"} <= features and ("rsh" in features or schemaless)


def test_the_whole_suite_is_here() -> None:
    if not FILES:
        pytest.skip(f"MCAP conformance files not available at {CONFORMANCE}")
    assert len(FILES) == EXPECTED_FILES
    assert all(path.with_suffix(".json").is_file() for path in FILES)


@pytest.mark.parametrize("path", _params())
def test_conformance_file(path: Path) -> None:
    expected, meta = _expected(path)
    want = sorted(expected, key=lambda m: m[2])  # stable: file order breaks ties
    with open_log(path) as src:
        got = [(m.topic, m.msgtype, m.log_time_ns, m.data) for m in src.iter_messages()]
        assert got == want
        assert src.integrity == ()
        counts = Counter(m[0] for m in expected)
        assert {t: n for t, (_, n) in src.topics.items() if n} == dict(counts)
        if expected:
            assert (src.start_ns, src.end_ns) == (want[0][2], want[-1][2])
        else:
            assert (src.start_ns, src.end_ns) == (0, 0)
        features = set(meta["variant"]["features"]) if isinstance(meta, dict) else set()
        schemaless = path.parent.name == "OneSchemalessMessage"
        assert src.indexed is _indexable(features, len(expected), schemaless)  # type: ignore[attr-defined]
        if expected:
            # Filters agree with the full read, through the index or the sequential path.
            first = want[0]
            only = [m for m in want if m[0] == first[0]]
            assert [
                (m.topic, m.msgtype, m.log_time_ns, m.data)
                for m in src.iter_messages(topics=[first[0]])
            ] == only
            later = [m for m in want if m[2] >= want[-1][2]]
            assert [
                (m.topic, m.msgtype, m.log_time_ns, m.data)
                for m in src.iter_messages(start_ns=want[-1][2])
            ] == later
            assert list(src.iter_messages(stop_ns=want[0][2])) == []
