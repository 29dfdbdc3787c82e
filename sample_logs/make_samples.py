"""Regenerate the sample recordings and their ground truth.

Run from anywhere with the package installed::

    python sample_logs/make_samples.py

Writes ``zarco_nominal.mcap`` and ``zarco_thruster_fault.mcap`` beside this script, each with a
``.truth.json`` giving the injected faults (seconds since the recording's first message), the
primitives they are meant to trip and the verdict the audit is expected to reach. The same
seeds always give the same files (with the same library versions).

Two damaged copies show what the audit does with missing data:

- ``zarco_nominal_no_imu.mcap``: the nominal mission with the IMU topic left out, as when a
  recorder was started without it. AccelerationControl cannot be assessed, so GoTo is UNKNOWN,
  never High.
- ``zarco_thruster_fault_truncated.mcap``: the first half of the thruster-fault file's bytes, as
  when the recorder dies mid-mission. The audit reads what is there and says the file is cut.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from safety_audit.sim import SimResult, simulate

HERE = Path(__file__).resolve().parent
NS = 1_000_000_000

SAMPLES = (
    ("zarco_nominal", "nominal", 0),
    ("zarco_thruster_fault", "thruster_intermittent", 0),
)

PARAMS = {
    "tolerance_m": 1.0,
    "tolerance_deg": 5.0,
    "vn_mps": 1.0,
    "timeout_s": 120.0,
    "p1_s": 5.0,
    "p2_s": 2.0,
    "a_max_mps2": 0.5,
}

EXPECTED = {
    "nominal": {
        "faults": [],
        "aborted": False,
        "final_mode": "NORMAL",
        "worst_level_at_most": "MEDIUM",
        "exit_code": 0,
        "summary": "Clean GoTo: no Line, Rotation or AccelerationControl fault, skill_end "
        "success well inside timeout_s; the supervisor stays in Normal Mode.",
    },
    "thruster_intermittent": {
        "faults_on": ["rotation", "line", "acceleration_control"],
        "source": "hardware",
        "persistence_before_timeout": "intermittent",
        "aborted": True,
        "final_mode": "ABORT",
        "abort_guard": "ABORT_SINGLE",
        "abort_at_s": None,  # filled in: skill start + timeout_s
        "goto_risk_at_abort": 96,
        "worst_level": "FATAL",
        "exit_code": 0,
        "summary": "The supervisor enters Fault Mode on the intermittent hardware faults, "
        "reconfigures (the paper's software reconfiguration halves vn), and aborts once the "
        "GoTo's /timeout makes its primitives permanent and GoTo reaches 96 (Fatal): "
        "single-skill Fatal guard.",
    },
}


def _s(result: SimResult, t_ns: int) -> float:
    return round((t_ns - result.start_ns) / NS, 3)


def truth(name: str, result: SimResult) -> dict[str, Any]:
    skill_start_s = _s(result, result.skill_start_ns)
    expected = dict(EXPECTED[result.scenario])
    if "abort_at_s" in expected:
        expected["abort_at_s"] = round(skill_start_s + PARAMS["timeout_s"], 3)
    return {
        "recording": f"{name}.mcap",
        "scenario": result.scenario,
        "seed": result.seed,
        "generator": "safety_audit.sim via sample_logs/make_samples.py",
        "times": "seconds since the recording's first message",
        "start_log_time_ns": result.start_ns,
        "duration_s": _s(result, result.end_ns),
        "origin_lat_lon_deg": list(result.origin_lat_lon_deg),
        "goal": {
            "x_m": result.goal_xy_m[0],
            "y_m": result.goal_xy_m[1],
            "theta_deg": round(result.goal_theta_deg, 6),
        },
        "skill": {
            "task": "inspection",
            "skill": "goto",
            "params": PARAMS,
            "start_s": skill_start_s,
            "end_s": _s(result, result.skill_end_ns),
            "timeout_at_s": round(skill_start_s + PARAMS["timeout_s"], 3),
            "result": result.skill_result,
            "phases": [
                {"phase": p.phase, "start_s": _s(result, p.start_ns), "end_s": _s(result, p.end_ns)}
                for p in result.phases
            ],
        },
        "injected_faults": [
            {
                "kind": f.kind,
                "thruster": f.thruster,
                "start_s": _s(result, f.start_ns),
                "end_s": _s(result, f.end_ns),
                "phase": f.phase,
                "affects": list(f.affects),
            }
            for f in result.faults
        ],
        "expected": expected,
        "message_counts": dict(result.message_counts),
    }


def without_topic(source: Path, target: Path, topic: str) -> None:
    """Copy an MCAP file, leaving out every message of one topic."""
    with source.open("rb") as fin, target.open("wb") as fout:
        reader = make_reader(fin)
        header = reader.get_header()
        writer = Writer(fout, compression=CompressionType.ZSTD)
        writer.start(profile=header.profile, library=header.library)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.topic == topic:
                continue
            if schema is not None and schema.id not in schema_ids:
                schema_ids[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channel_ids:
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schema_ids.get(channel.schema_id, 0),
                    dict(channel.metadata),
                )
            writer.add_message(
                channel_ids[channel.id],
                message.log_time,
                message.data,
                message.publish_time,
                message.sequence,
            )
        writer.finish()


def truncated(source: Path, target: Path) -> None:
    """Copy the first half of a file's bytes, as a recorder that died mid-mission leaves it."""
    data = source.read_bytes()
    target.write_bytes(data[: len(data) // 2])


DAMAGED = {
    "zarco_nominal_no_imu": {
        "from": "zarco_nominal.mcap",
        "damage": "every /zarco/imu/data message left out",
        "expected": {
            "aborted": False,
            "final_mode": "NORMAL",
            "worst_level": "UNKNOWN",
            "assessable": False,
            "unknown": ["goto.acceleration_control over the whole GoTo"],
            "exit_code": 0,
            "exit_code_fail_on_medium": 1,
            "summary": "AccelerationControl has no input, so GoTo is UNKNOWN (never High); the "
            "report leads with the missing topic.",
        },
    },
    "zarco_thruster_fault_truncated": {
        "from": "zarco_thruster_fault.mcap",
        "damage": "the file cut after half of its bytes",
        "expected": {
            "aborted": False,
            "assessable": False,
            "integrity": ["truncated"],
            "exit_code": 0,
            "summary": "The faults before the cut are found and scored (Fault Mode, a "
            "reconfiguration); the /timeout lies beyond the cut, so no abort can be seen; the "
            "report leads with the truncation.",
        },
    },
}


def main() -> int:
    for name, scenario, seed in SAMPLES:
        path = HERE / f"{name}.mcap"
        result = simulate(scenario, path, seed=seed)
        text = json.dumps(truth(name, result), indent=2) + "\n"
        (HERE / f"{name}.truth.json").write_text(text, encoding="utf-8")
        size_kib = path.stat().st_size / 1024
        sys.stdout.write(f"wrote {path.name} ({size_kib:.0f} KiB) and {name}.truth.json\n")
    without_topic(
        HERE / "zarco_nominal.mcap", HERE / "zarco_nominal_no_imu.mcap", "/zarco/imu/data"
    )
    truncated(HERE / "zarco_thruster_fault.mcap", HERE / "zarco_thruster_fault_truncated.mcap")
    for name, info in DAMAGED.items():
        (HERE / f"{name}.truth.json").write_text(
            json.dumps({"recording": f"{name}.mcap", **info}, indent=2) + "\n", encoding="utf-8"
        )
        size_kib = (HERE / f"{name}.mcap").stat().st_size / 1024
        sys.stdout.write(f"wrote {name}.mcap ({size_kib:.0f} KiB) and {name}.truth.json\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
