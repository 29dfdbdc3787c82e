"""Regenerate the sample recordings and their ground truth.

Run from anywhere with the package installed::

    python sample_logs/make_samples.py [--out DIR]

Writes each sample beside this script (or into DIR), with a ``.truth.json`` beside it: the
injected faults (seconds since the recording's first message), the primitives they impair, the
GoTos as the controller ran them, and what a perfect auditor would conclude under the shipped
profile (format: ``docs/simulator.md``). The same seeds always give the same bytes (with the
same library versions). Each sample is also what ``safety-audit simulate`` writes::

    safety-audit simulate SCENARIO -o sample_logs/NAME.mcap --seed SEED [--format F --compress]

Two damaged copies show what the audit does with missing data:

- ``zarco_nominal_no_imu.mcap``: the nominal mission with the IMU topic left out, as when a
  recorder was started without it. AccelerationControl cannot be assessed, so GoTo is UNKNOWN,
  never High.
- ``zarco_thruster_fault_truncated.mcap``: the first half of the thruster-fault file's bytes, as
  when the recorder dies mid-mission. The audit reads what is there and says the file is cut.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from safety_audit.sim import Format, SimResult, run_scenario, write_recording, write_truth

HERE = Path(__file__).resolve().parent

SAMPLES: tuple[tuple[str, int, tuple[tuple[str, Format], ...]], ...] = (
    ("nominal", 0, (("zarco_nominal.mcap", "mcap"),)),
    ("thruster_intermittent", 0, (("zarco_thruster_fault.mcap", "mcap"),)),
    ("bridge_inspection", 0, (("zarco_bridge_inspection.mcap", "mcap"),)),
    ("onboard_misconfigured", 0, (("zarco_onboard_misconfigured.mcap", "mcap"),)),
    (
        "gps_jumps",
        0,
        (
            ("zarco_gps_jumps.mcap", "mcap"),
            ("zarco_gps_jumps_ros2", "ros2"),
            ("zarco_gps_jumps_ros1.bag", "ros1"),
        ),
    ),
)
"""(scenario, seed, ((recording, format), ...)); bags are written compressed."""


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
        writer.finish()  # type: ignore[no-untyped-call]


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


def _size_kib(path: Path) -> float:
    files = [p for p in path.rglob("*") if p.is_file()] if path.is_dir() else [path]
    return sum(p.stat().st_size for p in files) / 1024


def _truth_name(recording: str) -> str:
    return recording.removesuffix(".mcap").removesuffix(".bag") + ".truth.json"


def generate(out: Path) -> dict[str, SimResult]:
    """Write every sample and its ground truth into ``out``.

    Returns:
        The simulator's result for each simulated recording, by file name.
    """
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, SimResult] = {}
    for scenario, seed, recordings in SAMPLES:
        sim = run_scenario(scenario, seed=seed)
        for recording, fmt in recordings:
            path = out / recording
            if path.is_dir():
                shutil.rmtree(path)
            result = write_recording(sim, path, fmt, compress=fmt != "mcap")
            truth = out / _truth_name(recording)
            write_truth(result, truth, recording=recording)
            results[recording] = result
            sys.stdout.write(f"wrote {recording} ({_size_kib(path):.0f} KiB) and {truth.name}\n")
    without_topic(out / "zarco_nominal.mcap", out / "zarco_nominal_no_imu.mcap", "/zarco/imu/data")
    truncated(out / "zarco_thruster_fault.mcap", out / "zarco_thruster_fault_truncated.mcap")
    for name, info in DAMAGED.items():
        truth = out / f"{name}.truth.json"
        truth.write_text(
            json.dumps({"recording": f"{name}.mcap", **info}, indent=2) + "\n", encoding="utf-8"
        )
        kib = _size_kib(out / f"{name}.mcap")
        sys.stdout.write(f"wrote {name}.mcap ({kib:.0f} KiB) and {truth.name}\n")
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="where to write (default: here)")
    args = parser.parse_args(argv)
    generate(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
