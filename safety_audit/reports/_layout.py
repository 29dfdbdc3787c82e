"""A Foxglove layout beside the MCAP overlay: open the recording and the overlay, load it, done.

The layout is the JSON document Foxglove imports (*Layouts > Import from file*) and exports: the
panels' configurations by id (``configById``), and the arrangement (``layout``, a tree of
splits whose leaves are panel ids). It holds:

- a Plot panel of each skill's R (``/safety_audit/skills/<skill>/score.R``) and one of each
  task's S (``/safety_audit/tasks/<task>/S.S``), the overlay's step channels;
- a State Transitions panel of each task's supervisor mode
  (``/safety_audit/supervisor/<task>/mode.mode``) and each skill's level (``...score.level``);
- a Log panel on the overlay's ``foxglove.Log`` channel;
- a Plot panel per raw signal a fault came from (the inputs of each primitive that raised a
  fault, by the profile's topic and field paths, ``/zarco/imu/data.linear_acceleration.x``),
  in the order the faults were raised, at most `MAX_RAW_PANELS`.

Every series is on the message's log time (``timestampMethod: receiveTime``), the time the
overlay is stamped in, so the overlay and the recording share one time axis. The channel names
come from :mod:`safety_audit.reports._overlay`; nothing is scored here.

The panel configuration follows what Foxglove documents for its Plot and State Transitions
panels (docs.foxglove.dev/docs/visualization/panels/plot and .../state-transitions: series of
message paths, a timestamp x-axis, synced zoom) and the configuration the app itself saves
(``paths: [{value, enabled, timestampMethod, label}]``, ``xAxisVal: "timestamp"``,
``isSynced``). A topic name outside ``[A-Za-z0-9_/]`` is quoted in the message path, as
Foxglove's message path syntax allows.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.reports._data import ReportData, build_report
from safety_audit.reports._junit import bounded
from safety_audit.reports._overlay import LOG_TOPIC, mode_topic, skill_topic, task_topic

if TYPE_CHECKING:
    from safety_audit.pipeline import AuditResult

__all__ = ["MAX_RAW_PANELS", "foxglove_layout", "message_path", "write_foxglove_layout"]

MAX_RAW_PANELS = 6
"""Raw signals the layout plots (the first faults' inputs); the rest are listed in the report."""

MAX_SERIES = 12
"""Series per raw-signal panel."""

_PLAIN_TOPIC = re.compile(r"/?[A-Za-z0-9_]+(?:/[A-Za-z0-9_]+)*")
_NAME = r"[A-Za-z_][A-Za-z0-9_]*(?:\[[0-9]+\])*"
_FIELD_PATH = re.compile(rf"{_NAME}(?:\.{_NAME})*")
"""A field path Foxglove reads as the profile means it (``pose.position.x``, ``data[0]``)."""

JsonValue = dict[str, object]


def message_path(topic: str, field: str) -> str:
    r"""A Foxglove message path: ``topic.field``, the topic quoted when it has other characters.

    Args:
        topic: The topic's name.
        field: The field path inside the message (``pose.position.x``, ``data[0]``).

    Returns:
        ``/topic.field``, or ``"/odd topic".field`` with ``"`` and ``\`` escaped.
    """
    if _PLAIN_TOPIC.fullmatch(topic):
        return f"{topic}.{field}"
    quoted = topic.replace("\\", "\\\\").replace('"', '\\"')
    return f'"{quoted}".{field}'


def _series(value: str, label: str) -> JsonValue:
    return {
        "value": value,
        "enabled": True,
        "timestampMethod": "receiveTime",
        "label": bounded(label, 80),
    }


def _plot(title: str, series: list[JsonValue]) -> JsonValue:
    return {
        "title": bounded(title, 80),
        "paths": series,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }


def _states(series: list[JsonValue]) -> JsonValue:
    return {"paths": series, "isSynced": True, "showPoints": True}


def _tree(leaves: Sequence[object], direction: str) -> object:
    """A balanced split of ``leaves`` (panel ids or subtrees), in order, sized by count."""
    if len(leaves) == 1:
        return leaves[0]
    half = len(leaves) // 2
    return {
        "direction": direction,
        "first": _tree(leaves[:half], direction),
        "second": _tree(leaves[half:], direction),
        "splitPercentage": round(100.0 * half / len(leaves), 3),
    }


def _raw_signals(
    data: ReportData, result: AuditResult
) -> list[tuple[str, str, list[tuple[str, str]]]]:
    """(signal, topic, (column, field path)s) of each signal a fault came from, by first fault."""
    inputs = {(f.skill, f.primitive): f.inputs for f in data.factors}
    signals = result.profile.signals
    chosen: list[tuple[str, str, list[tuple[str, str]]]] = []
    seen: set[str] = set()
    for fault in data.faults:  # sorted by raise time
        for name in inputs.get((fault.skill, fault.primitive), ()):
            spec = signals.get(name)
            if name in seen or spec is None:
                continue
            seen.add(name)
            fields = [
                (col, path) for col, path in spec.fields.items() if _FIELD_PATH.fullmatch(path)
            ]
            if fields and len(spec.topic) <= 1000:
                chosen.append((name, spec.topic, fields[:MAX_SERIES]))
    return chosen[:MAX_RAW_PANELS]


def foxglove_layout(result: AuditResult, data: ReportData | None = None) -> JsonValue:
    """The Foxglove layout of an audit: R, S, modes, the log and the faults' raw signals.

    Args:
        result: The audit result (the profile's topics and fields of the raw signals).
        data: Its report data, when already built.

    Returns:
        The layout document as plain JSON values.
    """
    data = build_report(result) if data is None else data
    configs: dict[str, JsonValue] = {}
    ran = [s for s in data.skills if s.ran]
    configs["Plot!safety_audit_R"] = _plot(
        "Skills: R (safety state; higher is worse)",
        [_series(f"{skill_topic(s.name)}.R", f"{s.name} R") for s in ran],
    )
    configs["Plot!safety_audit_S"] = _plot(
        "Tasks: S (cumulative score)",
        [_series(f"{task_topic(t.name)}.S", f"{t.name} S") for t in data.tasks if t.assessed],
    )
    configs["StateTransitions!safety_audit_modes"] = _states(
        [_series(f"{mode_topic(t.name)}.mode", f"{t.name} mode") for t in data.tasks]
        + [_series(f"{skill_topic(s.name)}.level", f"{s.name} level") for s in data.skills]
    )
    configs["RosOut!safety_audit_log"] = {
        "searchTerms": [],
        "minLogLevel": 1,
        "topicToRender": LOG_TOPIC,
    }
    raw_ids: list[str] = []
    for i, (name, topic, fields) in enumerate(_raw_signals(data, result)):
        panel = f"Plot!safety_audit_raw_{i}"
        raw_ids.append(panel)
        configs[panel] = _plot(
            f"Raw: {name} ({topic})",
            [_series(message_path(topic, path), f"{name}.{col}") for col, path in fields],
        )
    rows: list[object] = [
        _tree(["Plot!safety_audit_R", "Plot!safety_audit_S"], "row"),
        _tree(["StateTransitions!safety_audit_modes", "RosOut!safety_audit_log"], "row"),
    ]
    if raw_ids:
        rows.append(_tree(raw_ids, "row"))
    return {
        "configById": configs,
        "globalVariables": {},
        "userNodes": {},
        "linkedGlobalVariables": [],
        "playbackConfig": {"speed": 1},
        "layout": _tree(rows, "column"),
    }


def write_foxglove_layout(
    result: AuditResult, path: Path | str, data: ReportData | None = None
) -> None:
    """Write the Foxglove layout of an audit atomically (`safety_audit.outputs`).

    Raises:
        OutputError: The file could not be written.
    """
    from safety_audit.outputs import write_text  # noqa: PLC0415 - atomic, never truncated

    doc = foxglove_layout(result, data)
    write_text(path, json.dumps(doc, indent=2, ensure_ascii=True) + "\n")
