"""A simulated corpus, written once per test session, and one tuning run over it.

Every shipped scenario twice, each with its own seed: 42 missions of 74 to 152 s. Simulating
and writing one takes about 0.8 s and reading it back 0.3 s on the project's 2-core machine,
so the corpus costs about 45 s and is shared by every test here (session scope). The tuning
run starts from a deliberately mis-tuned profile (P1 and P2 too long, a supervisor that aborts
as soon as it would have to reconfigure) over a modest grid of 2-3 values per parameter.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

# The shared helpers live beside this file; pytest runs in importlib mode, so put them on the
# path.
sys.path.insert(0, str(Path(__file__).resolve().parent))

from tunekit import GRID, MISTUNED, SEEDS_PER_SCENARIO, SimCorpus, Tuned

from safety_audit.cli import main
from safety_audit.sim import (
    run_scenario,
    scenario_names,
    truth_path,
    write_recording,
    write_truth,
)


@pytest.fixture(scope="session")
def sim_corpus(tmp_path_factory: pytest.TempPathFactory) -> SimCorpus:
    folder = tmp_path_factory.mktemp("tuning_corpus")
    sims = []
    for i, name in enumerate(scenario_names()):
        for k in range(SEEDS_PER_SCENARIO):
            seed = 1 + i + 100 * k
            sim = write_recording(run_scenario(name, seed=seed), folder / f"{name}_s{seed}.mcap")
            write_truth(sim, truth_path(sim.path))
            sims.append(sim)
    return SimCorpus(folder, tuple(sims))


@pytest.fixture(scope="session")
def tuned(sim_corpus: SimCorpus, tmp_path_factory: pytest.TempPathFactory) -> Tuned:
    out = tmp_path_factory.mktemp("tuning_out")
    args = ["tune", str(sim_corpus.folder), "--truth", str(sim_corpus.folder), "-o", str(out)]
    for key, value in MISTUNED.items():
        args += ["--set", f"{key}={value}"]
    for spec in GRID:
        args += ["--sweep", spec]
    assert main(args) == 0
    return Tuned(
        out=out,
        document=json.loads((out / "tuning.json").read_text(encoding="utf-8")),
        overlay_text=(out / "recommended.yaml").read_text(encoding="utf-8"),
    )
