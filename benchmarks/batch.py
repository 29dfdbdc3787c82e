"""Benchmark the batch audit with 1 and 2 worker processes: ``python benchmarks/batch.py``.

1. Generates (once; cached in ``benchmarks/.data/batch/``) a corpus of 20 simulated Zarco
   missions: the first 20 shipped scenarios in name order, each at its own seed, as MCAP files
   (``safety_audit.sim``, the same generator as ``safety-audit simulate``).
2. Times ``safety_audit.batch.run_batch`` over the whole corpus with ``jobs=1`` and ``jobs=2``,
   each run in a fresh interpreter (the pool's start-up and the workers' imports included, as a
   user pays them), several runs interleaved, and takes medians.
3. Prints the times and the speed-up of 2 workers over 1 (target: at least 1.8x), and checks
   that both runs wrote the same bytes.

The machine is shared with other work: the load average is printed with the figures, and the
ratio is only meaningful within one run of this script.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DATA = HERE / ".data" / "batch"
MISSIONS = 20
TARGET = 1.8


def _stamp() -> str:
    """Identity of the corpus: regenerated when the simulator or its scenarios change."""
    from safety_audit import sim

    root = Path(sim.__file__).resolve().parent
    digest = hashlib.sha256()
    for file in sorted([*root.glob("*.py"), *root.glob("scenarios/*.yaml")]):
        digest.update(file.name.encode())
        digest.update(file.read_bytes())
    return digest.hexdigest()[:16]


def ensure_corpus() -> list[Path]:
    """Simulate the corpus unless it is cached with the current simulator."""
    from safety_audit import sim

    names = [name for name, _ in sim.list_scenarios()][:MISSIONS]
    paths = [DATA / f"{name}.mcap" for name in names]
    stamp = DATA / "corpus.stamp"
    if stamp.is_file() and stamp.read_text() == _stamp() and all(p.is_file() for p in paths):
        return paths
    DATA.mkdir(parents=True, exist_ok=True)
    print(f"simulating {len(names)} missions into {DATA} (cached for later runs)...", flush=True)
    started = time.perf_counter()
    for name, path in zip(names, paths, strict=True):
        sim.simulate(name, path)
    stamp.write_text(_stamp())
    print(f"  done in {time.perf_counter() - started:.0f} s", flush=True)
    return paths


def child(jobs: int, out: str, paths: list[str]) -> None:
    """Run one batch; print its wall time and a digest of what it wrote as one JSON line."""
    from safety_audit.batch import run_batch
    from safety_audit.profile import load_profile

    profile = load_profile()
    started = time.perf_counter()
    result = run_batch(paths, out, profile, jobs=jobs)
    seconds = time.perf_counter() - started
    digest = hashlib.sha256()
    for file in sorted(Path(out).iterdir()):
        digest.update(file.name.encode())
        digest.update(file.read_bytes())
    failed = len(result.failed)
    print(json.dumps({"seconds": seconds, "digest": digest.hexdigest(), "failed": failed}))


def run_child(jobs: int, paths: list[Path]) -> tuple[float, str]:
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, str(Path(__file__).resolve()), "--child", str(jobs), tmp]
        proc = subprocess.run(
            [*command, *map(str, paths)],
            capture_output=True,
            text=True,
            check=False,
            cwd=HERE.parent,
        )
    if proc.returncode != 0:
        raise SystemExit(f"batch with {jobs} job(s) failed:\n{proc.stderr}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    if result["failed"]:
        raise SystemExit(f"batch with {jobs} job(s): {result['failed']} mission(s) failed")
    return float(result["seconds"]), str(result["digest"])


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", type=int, default=1, help="runs per worker count (default 1)")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(int(args.child[0]), args.child[1], args.child[2:])
        return
    paths = ensure_corpus()
    size_mb = sum(p.stat().st_size for p in paths) / 2**20
    load_start = " ".join(f"{x:.2f}" for x in os.getloadavg())
    times: dict[int, list[float]] = {1: [], 2: []}
    digests: set[str] = set()
    for _ in range(args.runs):
        for jobs in (1, 2):
            seconds, digest = run_child(jobs, paths)
            times[jobs].append(seconds)
            digests.add(digest)
            print(f"  jobs={jobs}: {seconds:.2f} s (outputs {digest[:12]})", flush=True)
    load_end = " ".join(f"{x:.2f}" for x in os.getloadavg())
    one, two = statistics.median(times[1]), statistics.median(times[2])
    ratio = one / two
    print()
    print(f"batch of {len(paths)} missions ({size_mb:.1f} MiB of MCAP), {os.cpu_count()} cores")
    print(f"load average {load_start} at the start, {load_end} at the end (shared machine)")
    print("| workers | median (s) | runs (s) |")
    print("|---:|---:|---|")
    for jobs in (1, 2):
        runs = ", ".join(f"{s:.2f}" for s in times[jobs])
        print(f"| {jobs} | {statistics.median(times[jobs]):.2f} | {runs} |")
    verdict = "holds" if ratio >= TARGET else "does NOT hold"
    print(f"speed-up with 2 workers: {ratio:.2f}x (target >= {TARGET}x: {verdict})")
    print(f"outputs identical across worker counts: {'yes' if len(digests) == 1 else 'NO'}")


if __name__ == "__main__":
    main()
