"""The audit as an MCAP overlay, to open beside the recording in Foxglove or PlotJuggler.

Every message is stamped in the recording's own log time, so the overlay and the recording line
up on one timeline. Channels carry JSON messages (``json`` message encoding) described by JSON
Schemas (``jsonschema`` schema encoding), so the viewers decode them without a plugin:

- ``/safety_audit/skills/<skill>/score``: one message per step of the skill's R (where R, its
  level or the primitive giving it changes). R is absent where the skill is UNKNOWN, and
  ``unknown`` is true there; ``level_code`` is 0-4 (HIGH-FATAL), -1 for UNKNOWN. A skill that
  never ran has one message with no R, level ``NOT_RUN`` (code -2) and ``ran`` false: never 0
  or HIGH.
- ``/safety_audit/tasks/<task>/S``: the task's cumulative score S where it changes; no message
  for a task none of whose skills was assessed.

Both score channels are written as steps, because a plot (Foxglove's Plot panel, PlotJuggler)
joins consecutive points with a straight line: 1 ns before each change the previous value is
repeated, and the last value is repeated at the recording's end. Those repeated points carry
``"hold": true``; a consumer that wants the changes only skips them. Between any two
consecutive points of a score channel the value is constant, or they are 1 ns apart.
- ``/safety_audit/supervisor/<task>/mode``: one message per transition of the replay.
- ``/safety_audit/faults``: one message when each fault is raised and one when it clears.
- ``/safety_audit/unknown``: one message where each UNKNOWN interval starts and one where it
  ends.
- ``/safety_audit/log``: the same events as one line of text each, in Foxglove's well-known
  ``foxglove.Log`` schema, for the Log panel.

Optional values (an UNKNOWN R, an active fault's clearing time) are left out of a message rather
than written as null, so every field has one JSON type. Text from the recording (evidence,
reasons) is carried as JSON string data, never interpreted. The output is deterministic: no
wall-clock time, fixed header and metadata, messages in (log time, channel, sequence) order.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.model.score import Level
from safety_audit.reports._data import NOT_RUN, UNKNOWN, ReportData, build_report
from safety_audit.reports._format import display
from safety_audit.reports._json import fault_to_dict
from safety_audit.supervisor.machine import Guard, Mode

if TYPE_CHECKING:
    from safety_audit.pipeline import AuditResult

__all__ = [
    "LOG_TOPIC",
    "OVERLAY_SCHEMA",
    "OVERLAY_VERSION",
    "SCHEMAS",
    "mode_topic",
    "skill_topic",
    "task_topic",
    "write_overlay",
]

OVERLAY_SCHEMA = "safety-audit/overlay"
"""The value of the ``schema`` key of the overlay's ``safety_audit`` metadata record."""

OVERLAY_VERSION = 1
"""Bumped whenever a channel or a field is removed or changes meaning."""

PREFIX = "/safety_audit"
"""Every overlay topic starts with this."""

LOG_TOPIC = f"{PREFIX}/log"
"""The overlay's ``foxglove.Log`` channel."""


def skill_topic(skill: str) -> str:
    """The channel of a skill's R (``safety_audit.SkillScore``)."""
    return f"{PREFIX}/skills/{skill}/score"


def task_topic(task: str) -> str:
    """The channel of a task's S (``safety_audit.TaskScore``)."""
    return f"{PREFIX}/tasks/{task}/S"


def mode_topic(task: str) -> str:
    """The channel of a task's supervisor transitions (``safety_audit.SupervisorTransition``)."""
    return f"{PREFIX}/supervisor/{task}/mode"


_DRAFT = "https://json-schema.org/draft/2020-12/schema"
_LEVELS = [level.name for level in Level] + [UNKNOWN, NOT_RUN]
_T_S = {
    "type": "number",
    "description": "Seconds since the recording's first message (log time).",
}

_HOLD = {
    "const": True,
    "description": "Present on a repeated point only: the previous value 1 ns before a change, "
    "or the last value at the recording's end, so that plots draw steps, not ramps.",
}


def _schema(title: str, description: str, props: dict[str, object], optional: set[str]) -> bytes:
    doc = {
        "$schema": _DRAFT,
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": [name for name in props if name not in optional],
        "additionalProperties": False,
    }
    return json.dumps(doc, indent=2, ensure_ascii=False).encode("utf-8")


SCHEMAS: dict[str, bytes] = {
    "safety_audit.SkillScore": _schema(
        "safety_audit.SkillScore",
        "A skill's safety state R from this time until the next message.",
        {
            "t_s": _T_S,
            "skill": {"type": "string"},
            "R": {
                "type": "number",
                "minimum": 0,
                "description": "R = max over the skill's primitives; absent where UNKNOWN.",
            },
            "level": {"type": "string", "enum": _LEVELS},
            "level_code": {
                "type": "integer",
                "minimum": -2,
                "maximum": 4,
                "description": "0 HIGH ... 4 FATAL; -1 UNKNOWN; -2 NOT_RUN (the skill never ran).",
            },
            "primitive": {
                "type": "string",
                "description": "The primitive giving R ('' when R is 0 or UNKNOWN).",
            },
            "unknown": {
                "type": "boolean",
                "description": "R is UNKNOWN: some primitive UNKNOWN and no known fault.",
            },
            "partial_unknown": {
                "type": "boolean",
                "description": "Some primitive is UNKNOWN, so R may be a lower bound.",
            },
            "ran": {
                "type": "boolean",
                "description": "False for a skill that never ran: no R, level NOT_RUN.",
            },
            "hold": _HOLD,
        },
        {"R", "hold"},
    ),
    "safety_audit.TaskScore": _schema(
        "safety_audit.TaskScore",
        "A task's cumulative score S (sum of its essential skills' R, UNKNOWN counted as 0).",
        {
            "t_s": _T_S,
            "task": {"type": "string"},
            "S": {"type": "number", "minimum": 0},
            "hold": _HOLD,
        },
        {"hold"},
    ),
    "safety_audit.SupervisorTransition": _schema(
        "safety_audit.SupervisorTransition",
        "One mode change of the replayed fault supervisor; the mode holds until the next.",
        {
            "t_s": _T_S,
            "task": {"type": "string"},
            "mode": {"type": "string", "enum": [m.value for m in Mode]},
            "from": {"type": "string", "enum": [m.value for m in Mode]},
            "guard": {"type": "string", "enum": [g.value for g in Guard]},
            "S": {"type": "number"},
            "max_R": {"type": "number"},
            "skill": {"type": "string", "description": "The worst skill ('' when every R is 0)."},
            "fails": {"type": "integer", "minimum": 0},
        },
        set(),
    ),
    "safety_audit.FaultEvent": _schema(
        "safety_audit.FaultEvent",
        "A fault raised or cleared. Score and level are the fault's at its worst moment.",
        {
            "t_s": _T_S,
            "event": {"type": "string", "enum": ["raised", "cleared"]},
            "id": {"type": "string"},
            "skill": {"type": "string"},
            "primitive": {"type": "string"},
            "rule": {"type": "string"},
            "persistence": {"type": "string", "enum": ["INTERMITTENT", "PERMANENT"]},
            "source": {"type": "string", "enum": ["hardware", "software", "unknown"]},
            "score": {
                "type": "number",
                "description": "Absent when the profile does not know the primitive.",
            },
            "level": {"type": "string", "enum": _LEVELS},
            "chi": {"type": "integer"},
            "raised_t_s": _T_S,
            "cleared_t_s": {
                "type": "number",
                "description": "Absent while the fault is active at the end of the recording.",
            },
            "permanent_t_s": {
                "type": "number",
                "description": "When an intermittent fault became permanent, if it did.",
            },
            "unit": {"type": "string", "description": "The resource unit it took out, if any."},
        },
        {"score", "chi", "cleared_t_s", "permanent_t_s", "unit"},
    ),
    "safety_audit.UnknownEvent": _schema(
        "safety_audit.UnknownEvent",
        "Start or end of an interval over which a primitive could not be assessed.",
        {
            "t_s": _T_S,
            "event": {"type": "string", "enum": ["start", "end"]},
            "skill": {"type": "string"},
            "primitive": {"type": "string"},
            "reason": {"type": "string"},
            "start_t_s": _T_S,
            "end_t_s": _T_S,
        },
        set(),
    ),
    # Foxglove's well-known schema, by the name and shape Foxglove recognises.
    "foxglove.Log": json.dumps(
        {
            "title": "foxglove.Log",
            "description": "A log message",
            "type": "object",
            "properties": {
                "timestamp": {
                    "type": "object",
                    "title": "time",
                    "properties": {
                        "sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
                    },
                },
                "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5]},
                "message": {"type": "string"},
                "name": {"type": "string"},
                "file": {"type": "string"},
                "line": {"type": "integer", "minimum": 0},
            },
            "required": ["timestamp", "level", "message", "name", "file", "line"],
        },
        indent=2,
    ).encode("utf-8"),
}
"""The overlay's JSON Schemas by schema name, as written into the file."""

_INFO, _WARNING, _ERROR, _FATAL = 2, 3, 4, 5
"""foxglove.LogLevel values."""


@dataclass(slots=True)
class _Overlay:
    """Channels and messages collected before writing, so they can be sorted."""

    start_ns: int
    channels: list[tuple[str, str]] = field(default_factory=list)
    messages: list[tuple[int, int, int, bytes]] = field(default_factory=list)

    def channel(self, topic: str, schema: str) -> int:
        self.channels.append((topic, schema))
        return len(self.channels) - 1

    def add(self, channel: int, t_s: float, message: dict[str, object]) -> None:
        self.add_ns(channel, self.log_time(t_s), message)

    def add_ns(self, channel: int, t_ns: int, message: dict[str, object]) -> None:
        data = json.dumps(message, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
        self.messages.append((t_ns, channel, len(self.messages), data.encode()))

    def steps(self, channel: int, points: list[tuple[float, dict[str, object]]], end: int) -> None:
        """Add a step series: each (t_s, message) at its change, the previous one held 1 ns before.

        The last message is held at ``end`` (the recording's last log time [ns]) too, so that a
        line plot draws flat steps from change to change, never ramps.
        """
        previous: tuple[int, dict[str, object]] | None = None
        for t_s, point in points:
            t_ns = self.log_time(t_s)
            if previous is not None and t_ns - 1 > previous[0]:
                self._hold(channel, previous[1], t_ns - 1)
            self.add_ns(channel, t_ns, point)
            previous = (t_ns, point)
        if previous is not None and end > previous[0]:
            self._hold(channel, previous[1], end)

    def _hold(self, channel: int, point: dict[str, object], t_ns: int) -> None:
        held = point | {"t_s": (t_ns - self.start_ns) / 1e9, "hold": True}
        self.add_ns(channel, t_ns, held)

    def log_time(self, t_s: float) -> int:
        """Seconds since the start back to log time (exact to the ns for weeks of recording)."""
        return self.start_ns + round(t_s * 1e9)


def _level_code(level: str) -> int:
    if level == NOT_RUN:
        return -2
    return -1 if level == UNKNOWN else int(Level[level])


def _collect(data: ReportData) -> _Overlay:
    start = data.provenance.start_ns
    out = _Overlay(start)
    places = data.score_places
    lines: list[tuple[float, int, str]] = []

    def say(t_s: float, level: int, text: str) -> None:
        lines.append((t_s, level, text))

    end = data.provenance.end_ns
    for skill in data.skills:
        channel = out.channel(skill_topic(skill.name), "safety_audit.SkillScore")
        points: list[tuple[float, dict[str, object]]] = []
        for step in skill.steps:
            message: dict[str, object] = {"t_s": step.t_s, "skill": skill.name}
            if step.score is not None:
                message["R"] = step.score
            message |= {
                "level": step.level,
                "level_code": _level_code(step.level),
                "primitive": step.primitive,
                "unknown": step.unknown,
                "partial_unknown": step.partial_unknown,
                "ran": skill.ran,
            }
            points.append((step.t_s, message))
        out.steps(channel, points, end)
        if not skill.ran:
            say(0.0, _WARNING, f"skill {skill.name}: not run (no score, no level)")
    if data.verdict.nothing_assessed:
        say(
            0.0,
            _WARNING,
            "nothing assessed: cannot tell (worst level UNKNOWN); this audit says nothing about "
            "the mission's safety",
        )
    for task in data.tasks:
        channel = out.channel(task_topic(task.name), "safety_audit.TaskScore")
        out.steps(
            channel,
            [(t_s, {"t_s": t_s, "task": task.name, "S": v}) for t_s, v in task.s_steps],
            end,
        )
    for task in data.tasks:
        channel = out.channel(mode_topic(task.name), "safety_audit.SupervisorTransition")
        for tr in (t for t in data.transitions if t.task == task.name):
            out.add(
                channel,
                tr.t_s,
                {
                    "t_s": tr.t_s,
                    "task": tr.task,
                    "mode": tr.dst,
                    "from": tr.src,
                    "guard": tr.guard,
                    "S": tr.s,
                    "max_R": tr.max_r,
                    "skill": tr.skill,
                    "fails": tr.fails,
                },
            )
            level = {Mode.ABORT.value: _FATAL, Mode.FAULT.value: _WARNING}.get(tr.dst, _INFO)
            worst = f" ({tr.skill})" if tr.skill else ""
            say(
                tr.t_s,
                level,
                f"{tr.task}: {tr.src} -> {tr.dst} ({tr.guard}), S = "
                f"{display(tr.s, places)}, max R = {display(tr.max_r, places)}{worst}",
            )
    faults = out.channel(f"{PREFIX}/faults", "safety_audit.FaultEvent")
    for f in data.faults:
        # The result's fault, its absent values left out and its evidence in the log line.
        body: dict[str, object] = {
            k: v for k, v in fault_to_dict(f).items() if v is not None and k != "evidence"
        }
        out.add(faults, f.raised_t_s, {"t_s": f.raised_t_s, "event": "raised", **body})
        score = "UNKNOWN" if f.score is None else display(f.score, places)
        evidence = ", ".join(f"{k} = {display(v)}" for k, v in f.evidence)
        say(
            f.raised_t_s,
            _ERROR if f.level in {"SERIOUS", "FATAL"} else _WARNING,
            f"{f.id} raised on {f.skill}.{f.primitive} by {f.rule}: {f.persistence}, "
            f"{f.source}, score {score} ({f.level})" + (f"; {evidence}" if evidence else ""),
        )
        if f.cleared_t_s is not None:
            out.add(faults, f.cleared_t_s, {"t_s": f.cleared_t_s, "event": "cleared", **body})
            say(f.cleared_t_s, _INFO, f"{f.id} cleared on {f.skill}.{f.primitive}")
    unknown = out.channel(f"{PREFIX}/unknown", "safety_audit.UnknownEvent")
    for u in data.unknown:
        body = {
            "skill": u.skill,
            "primitive": u.primitive,
            "reason": u.reason,
            "start_t_s": u.start_t_s,
            "end_t_s": u.end_t_s,
        }
        out.add(unknown, u.start_t_s, {"t_s": u.start_t_s, "event": "start", **body})
        out.add(unknown, u.end_t_s, {"t_s": u.end_t_s, "event": "end", **body})
        say(u.start_t_s, _WARNING, f"{u.skill}.{u.primitive} UNKNOWN: {u.reason}")
        say(u.end_t_s, _INFO, f"{u.skill}.{u.primitive} assessable again")
    log = out.channel(LOG_TOPIC, "foxglove.Log")
    for t_s, level, text in lines:
        t_ns = out.log_time(t_s)
        stamp = {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
        message = {"timestamp": stamp, "level": level, "message": text}
        out.add(log, t_s, {**message, "name": "safety_audit", "file": "", "line": 0})
    return out


def _metadata(data: ReportData) -> dict[str, str]:
    """The ``safety_audit`` metadata record: strings only, None as '', booleans as in JSON."""
    prov, verdict = data.provenance, data.verdict
    values: dict[str, object] = {
        "schema": OVERLAY_SCHEMA,
        "schema_version": OVERLAY_VERSION,
        "tool_version": prov.tool_version,
        "recording_sha256": prov.recording_sha256,
        "recording_format": prov.recording_format,
        "recording_start_ns": prov.start_ns,
        "recording_end_ns": prov.end_ns,
        "profile_name": prov.profile_name,
        "profile_sha256": prov.profile_sha256,
        "final_mode": verdict.final_mode,
        "aborted": verdict.aborted,
        "abort_t_s": verdict.abort_t_s,
        "abort_reason": verdict.abort_reason,
        "worst_level": verdict.worst_level,
        "assessable": verdict.assessable,
        "nothing_assessed": verdict.nothing_assessed,
        "not_run": " ".join(verdict.not_run),
    }
    return {k: _text(v) for k, v in values.items()}


def _text(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def write_overlay(result: AuditResult, path: Path) -> None:
    """Write the audit as an MCAP file of JSON channels, in the recording's log time.

    The same audit always gives the same bytes (for one version of safety-audit and mcap).

    Args:
        result: The audit result.
        path: Output file; overwritten.
    """
    from mcap.writer import CompressionType, IndexType, Writer  # noqa: PLC0415

    data = build_report(result)
    overlay = _collect(data)
    from safety_audit.outputs import atomic_output  # noqa: PLC0415 - never truncated

    with atomic_output(path) as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, index_types=IndexType.ALL)
        writer.start(profile="", library=f"safety-audit/{data.provenance.tool_version}")
        writer.add_metadata("safety_audit", _metadata(data))
        schema_ids = {
            name: writer.register_schema(name=name, encoding="jsonschema", data=text)
            for name, text in SCHEMAS.items()
        }
        channel_ids = [
            writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_ids[schema]
            )
            for topic, schema in overlay.channels
        ]
        sequence = [0] * len(channel_ids)
        for log_time, channel, _order, payload in sorted(overlay.messages):
            writer.add_message(
                channel_id=channel_ids[channel],
                log_time=log_time,
                data=payload,
                publish_time=log_time,
                sequence=sequence[channel],
            )
            sequence[channel] += 1
        writer.finish()  # type: ignore[no-untyped-call]
