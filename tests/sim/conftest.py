"""Session fixtures: the samples regenerated once, every fault scenario simulated and audited once.

Simulating and auditing is the slow part of these tests, so each recording is made once per
session and shared: ``samples`` runs ``sample_logs/make_samples.py`` into a temporary directory
(the byte-for-byte test compares it with the shipped files, the other tests read it), and
``full_run`` simulates a shipped scenario that is not a sample, writes it as MCAP and audits it.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import pytest

# The oracle and the helpers live beside this file; pytest runs in importlib mode, so put them
# on the path.
sys.path.insert(0, str(Path(__file__).resolve().parent))

from simkit import Full, Samples, load_make_samples
from zarco_checker import Run, read_messages
from zarco_checker import audit as oracle

from safety_audit.pipeline import audit
from safety_audit.sim import SimResult, run_scenario, write_recording


@pytest.fixture(scope="session")
def samples(tmp_path_factory: pytest.TempPathFactory) -> Samples:
    make_samples = load_make_samples()
    out = tmp_path_factory.mktemp("samples")
    results: dict[str, SimResult] = make_samples.generate(out)
    return Samples(out, results)


@pytest.fixture(scope="session")
def full_run(samples: Samples, tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Full]:
    """Return the (cached) full run of a shipped scenario; samples are reused, not re-simulated."""
    cache: dict[str, Full] = {}
    base = tmp_path_factory.mktemp("full")

    def get(name: str) -> Full:
        if name not in cache:
            sample = next(
                (
                    r
                    for r in samples.results.values()
                    if r.scenario.name == name and r.format == "mcap"
                ),
                None,
            )
            result = sample or write_recording(run_scenario(name), base / f"{name}.mcap")
            cache[name] = Full(result, audit(result.path))
        return cache[name]

    return get


def _run(samples: Samples, recording: str) -> Run:
    result = samples.results[recording]
    messages = read_messages(result.path)
    return Run(result.path, result, oracle(messages), messages)


@pytest.fixture(scope="session")
def nominal(samples: Samples) -> Run:
    return _run(samples, "zarco_nominal.mcap")


@pytest.fixture(scope="session")
def thruster(samples: Samples) -> Run:
    return _run(samples, "zarco_thruster_fault.mcap")
