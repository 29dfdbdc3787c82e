"""Helpers shared by the simulator's tests: where the samples live, and short test missions."""

from __future__ import annotations

import dataclasses
import importlib.util
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from safety_audit.pipeline import AuditResult
from safety_audit.sim import Scenario, SimResult
from safety_audit.sim._goto import Goal
from safety_audit.sim._scenarios import Waypoint

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "sample_logs"


def load_make_samples() -> ModuleType:
    """Import sample_logs/make_samples.py, which is a script, not a package module."""
    spec = importlib.util.spec_from_file_location("make_samples", SHIPPED / "make_samples.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@dataclass(frozen=True)
class Samples:
    """The samples as make_samples.py writes them today."""

    out: Path
    results: dict[str, SimResult]


@dataclass(frozen=True)
class Full:
    """A shipped scenario, simulated with its own seed, written as MCAP and audited."""

    result: SimResult
    audit: AuditResult


def short(scenario: Scenario) -> Scenario:
    """The scenario as one GoTo of 5 m with every fault squeezed into it (about 15 s long).

    Each fault starts within the GoTo, once or twice, for at most 3 s, so that every kind of
    content the scenario writes (its topics, NaN fixes, gaps, the mode topic...) is there.
    """
    first = scenario.mission.waypoints[0]
    waypoint = Waypoint(first.name, Goal(x_m=5.0, y_m=0.5, theta_rad=0.3), first.params)
    mission = dataclasses.replace(
        scenario.mission, waypoints=(waypoint,), laps=1, start_yaw_rad=0.0
    )
    faults = []
    for i, fault in enumerate(scenario.faults):
        duration = min(fault.duration_s or 3.0, 3.0)
        count = min(fault.count, 2)
        faults.append(
            dataclasses.replace(
                fault,
                goto=1,
                phase=None,
                start_s=0.5 + 0.5 * i,
                duration_s=duration,
                count=count,
                every_s=duration + 1.0 if count > 1 else 0.0,
                jitter_s=0.0,
            )
        )
    return dataclasses.replace(scenario, mission=mission, faults=tuple(faults))
