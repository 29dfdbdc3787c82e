"""Session fixtures: short simulated missions, each simulated and audited once.

A fleet is built from these audits' JSON results: each mission of a simulated fleet is one of
them, given its own recording identity (SHA-256, path) and start time, so a fleet of any size,
with or without a rate step, costs five simulations.
"""

from __future__ import annotations

import copy
import hashlib
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sim"))

from simkit import short

from safety_audit.pipeline import audit
from safety_audit.reports import result_to_dict
from safety_audit.sim import SimResult, load_scenario, run_scenario, write_recording

SCENARIOS = ("nominal", "thruster_intermittent", "imu_spikes", "software_line", "gps_jumps")
"""Short missions: nominal, and faults on Line (three kinds) and AccelerationControl."""

WEEK_NS = 7 * 86_400 * 1_000_000_000


@dataclass(frozen=True)
class SimAudit:
    """A simulated mission and its audit's JSON result."""

    sim: SimResult
    doc: Mapping[str, Any]


@pytest.fixture(scope="session")
def sim_audits(tmp_path_factory: pytest.TempPathFactory) -> dict[str, SimAudit]:
    out = tmp_path_factory.mktemp("fleet_sim")
    audits = {}
    for name in SCENARIOS:
        sim = write_recording(run_scenario(short(load_scenario(name))), out / f"{name}.mcap")
        audits[name] = SimAudit(sim, result_to_dict(audit(sim.path)))
    return audits


def mission(doc: Mapping[str, Any], index: int, start_ns: int) -> dict[str, Any]:
    """A copy of an audit's result as another mission: its own SHA-256, path and start time."""
    out = copy.deepcopy(dict(doc))
    rec = out["recording"]
    duration_ns = rec["end_ns"] - rec["start_ns"]
    rec["sha256"] = hashlib.sha256(f"mission {index}".encode()).hexdigest()
    rec["path"] = f"/fleet/mission_{index:03d}.mcap"
    rec["start_ns"], rec["end_ns"] = start_ns, start_ns + duration_ns
    return out


@pytest.fixture(scope="session")
def make_fleet(
    sim_audits: dict[str, SimAudit],
) -> Callable[[Sequence[str]], list[dict[str, Any]]]:
    """A fleet: one mission per scenario name given, a week apart, in that order."""

    def build(names: Sequence[str]) -> list[dict[str, Any]]:
        start = sim_audits["nominal"].doc["recording"]["start_ns"]
        return [mission(sim_audits[n].doc, i, start + i * WEEK_NS) for i, n in enumerate(names)]

    return build
