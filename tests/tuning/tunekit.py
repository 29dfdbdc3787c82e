"""What the tuning tests share: the corpus, the mis-tuned start, the grid (see conftest)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safety_audit.sim import SimResult

SEEDS_PER_SCENARIO = 2

MISTUNED = {
    "goto.p1_s": "8",
    "goto.p2_s": "4",
    "supervisor.zmin": "30",
    "supervisor.w": "0",
    "supervisor.abort_on_exhausted": "true",
    # Bounds that spread this corpus's rates over the four levels (with the default 0.5, 2 and
    # 10 per hour, a corpus of minutes of faulty missions is all Relatively high).
    "model.occurrence_rates_per_h": "[5, 20, 60]",
}
"""Where the tuning starts: ``--set`` values."""

GRID = (
    "goto.p1_s=3,5,8",
    "goto.p2_s=1.5,2,4",
    "goto.a_max_mps2=0.5,0.6",
    "detectors.goto.heal_s=0,1",
    "supervisor.xcrit=20,30",
    "supervisor.ycrit=8,11",
    "supervisor.zmin=30,42,60",
    "supervisor.w=0,1",
)
"""The sweep: ``--sweep`` values."""


@dataclass(frozen=True)
class SimCorpus:
    """The corpus on disk, with what the simulator returned for each mission."""

    folder: Path
    sims: tuple[SimResult, ...]


@dataclass(frozen=True)
class Tuned:
    """The tuning run's outputs."""

    out: Path
    document: dict[str, Any]  # the JSON document
    overlay_text: str
