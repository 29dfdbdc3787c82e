"""Session fixtures: each scenario simulated once (seed 0) and read back by the oracle."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# The oracle lives beside this file; pytest runs in importlib mode, so put it on the path.
sys.path.insert(0, str(Path(__file__).resolve().parent))

from zarco_checker import Run, simulate_and_audit


@pytest.fixture(scope="session")
def nominal(tmp_path_factory: pytest.TempPathFactory) -> Run:
    return simulate_and_audit(tmp_path_factory.mktemp("nominal") / "n.mcap", "nominal")


@pytest.fixture(scope="session")
def thruster(tmp_path_factory: pytest.TempPathFactory) -> Run:
    out = tmp_path_factory.mktemp("thruster") / "t.mcap"
    return simulate_and_audit(out, "thruster_intermittent")
