"""Reading the signals and detecting on them load no pandas (issue 17: pandas costs 0.3 s).

The signals are `Table` objects of numpy columns; only `AuditResult.frames()` builds DataFrames.
Each sample recording (every format) is read and detected on in a fresh interpreter, which must
end without ``pandas`` among its modules.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = [
    ROOT / "sample_logs" / "zarco_thruster_fault.mcap",
    ROOT / "sample_logs" / "zarco_gps_jumps_ros1.bag",
    ROOT / "sample_logs" / "zarco_gps_jumps_ros2",
    ROOT / "sample_logs" / "zarco_thruster_fault_truncated.mcap",
]

_CODE = """
import json, sys
from safety_audit.detectors import detect
from safety_audit.profile import load_profile
from safety_audit.readers import extract_signals
from safety_audit.reports._trajectory import trajectory
from safety_audit.tables import Table

profile = load_profile()
signals = extract_signals(sys.argv[1], profile, progress=False)
detection = detect(signals, profile)
topics = {name: spec.topic for name, spec in profile.signals.items()}
trajectory(dict(signals.frames), topics, signals.start_ns, [], [])
print(json.dumps({
    "tables": all(type(t) is Table for t in signals.frames.values()),
    "signals": len(signals.frames),
    "faults": len(detection.faults),
    "pandas": sorted(m for m in sys.modules if m == "pandas" or m.startswith("pandas.")),
}))
"""


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda p: p.name)
def test_reading_and_detecting_load_no_pandas(sample: Path) -> None:
    run = subprocess.run(
        [sys.executable, "-c", _CODE, str(sample)], capture_output=True, text=True, check=False
    )
    assert run.returncode == 0, run.stderr
    got = json.loads(run.stdout.strip().splitlines()[-1])
    assert got["tables"]
    assert got["signals"] > 0
    assert got["pandas"] == []
