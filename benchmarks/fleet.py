"""Benchmark a fleet batch: 100 one-hour missions with 1 and 2 local workers, and on Dask.

``python benchmarks/fleet.py`` (``benchmarks/run.py`` runs it too, unless ``--no-fleet``):

1. Copies the cached 1-hour MCAP mission of ``run.py`` into ``benchmarks/.data/fleet/`` as
   ``--missions`` files (100 by default, 5.8 GB; real copies, because a batch audits a file once
   however many names it has, hard links included).
2. Times ``safety-audit batch FLEET -o OUT`` as a user runs it, a whole process each, every
   batch after reading the whole fleet once (so each starts with its files in memory): with
   ``--jobs 1``, with ``--jobs 2``, and on a Dask cluster started as docs/batch.md tells users
   to start one: ``dask scheduler`` and ``dask worker --nworkers 2 --nthreads 1`` as separate
   processes, the workers with Dask's statistical profiler off
   (``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False``), the batch given ``--scheduler``;
   and once more on a cluster with all of Dask's defaults, to show what the profiler costs.
   Each cluster's start-up is not timed; the batch's own is.
3. Checks that the four batches wrote the same bytes, and prints the speed-ups (targets: 2
   workers at least 1.9x faster than 1; Dask within 10 % of the local pool of 2) and the
   CPU-seconds each batch spent per mission: every process of the batch (the batch itself, the
   fork server and the pool's workers) or of the Dask cluster (scheduler, nannies, workers),
   sampled from ``/proc`` every 50 ms (Linux only; the machine's load does not count).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
DATA = HERE / ".data" / "fleet"
MISSIONS = 100
SPEEDUP = 1.9
"""2 local workers at least this many times faster than 1."""
DASK_SLACK = 0.10
"""Dask with 2 worker processes within this fraction of the local pool of 2."""
ENV = dict(os.environ, SOURCE_DATE_EPOCH="1780000000")
"""The audits' time of writing pinned, so that the batches can be compared byte for byte."""
WORKER_ENV = {"DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}
"""What docs/batch.md gives the Dask workers of an audit: no statistical profiler, which samples
every task's stack a hundred times a second (about 8 % of a busy worker's CPU here)."""


def ensure_fleet(source: Path, missions: int) -> Path:
    """A folder of ``missions`` copies of ``source`` (kept for later runs)."""
    DATA.mkdir(parents=True, exist_ok=True)
    size = source.stat().st_size
    wanted = {f"mission_{i:03d}.mcap" for i in range(missions)}
    for stale in DATA.glob("*.mcap"):
        if stale.name not in wanted:
            stale.unlink()
    made = 0
    for name in sorted(wanted):
        target = DATA / name
        if target.is_file() and target.stat().st_size == size:
            continue
        shutil.copyfile(source, target)
        made += 1
    if made:
        print(f"copied {made} mission(s) into {DATA}", flush=True)
    return DATA


def warm(fleet: Path) -> int:
    """Read every mission of ``fleet`` once, so that each batch starts with it in memory.

    This machine's kernel reclaims cached file pages (minutes after a run, some missions were
    only 72 % resident): without this, the first batch of a run read more of the fleet from
    disk than the next, and one worker looked slower than it is. Returns the bytes read.
    """
    total = 0
    for path in sorted(fleet.glob("*.mcap")):
        with path.open("rb") as fh:
            while block := fh.read(16 << 20):
                total += len(block)
    return total


def _command() -> list[str]:
    script = Path(sys.executable).with_name("safety-audit")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "safety_audit"]


def _digest(folder: Path) -> str:
    """The batch's outputs, the fleet page's time of writing aside."""
    digest = hashlib.sha256()
    for file in sorted(folder.iterdir()):
        if file.suffix == ".json" and file.name != "fleet.json":
            digest.update(file.name.encode())
            digest.update(file.read_bytes())
    return digest.hexdigest()


_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _cpu_of(pid: int) -> tuple[int, float] | None:
    """(parent pid, CPU seconds of every thread so far) of a live process, from /proc."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2 :].split()
    return int(fields[1]), (int(fields[11]) + int(fields[12])) / _TICK


@dataclass
class CpuMeter:
    """CPU seconds of some processes and all their descendants, sampled every 50 ms.

    A process's CPU counts from the first sample that sees it (or from ``start`` for the roots
    already running) to the last sample before it ends: a worker's last 50 ms are missed.
    """

    roots: list[int]
    seen: dict[int, float] = field(default_factory=dict)
    base: dict[int, float] = field(default_factory=dict)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def _sample(self) -> None:
        parents: dict[int, tuple[int, float]] = {}
        for entry in os.listdir("/proc"):
            if entry.isdigit() and (got := _cpu_of(int(entry))) is not None:
                parents[int(entry)] = got
        wanted = {pid for pid in self.roots if pid in parents}
        grew = True
        while grew:
            more = {pid for pid, (ppid, _) in parents.items() if ppid in wanted} - wanted
            wanted |= more
            grew = bool(more)
        for pid in wanted:
            self.seen[pid] = parents[pid][1]

    def start(self) -> None:
        self._sample()
        self.base = dict(self.seen)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            self._sample()

    def add_root(self, pid: int) -> None:
        self.roots.append(pid)

    def stop(self) -> float:
        """CPU seconds spent since `start`."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        return sum(cpu - self.base.get(pid, 0.0) for pid, cpu in self.seen.items())


def run_batch(fleet: Path, extra: list[str], roots: list[int]) -> tuple[float, float, str]:
    """(wall seconds, CPU seconds, digest of the outputs) of one ``safety-audit batch``.

    The CPU is the batch process's and its descendants', and that of ``roots`` (a Dask
    cluster's processes) and theirs, over the batch.
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        command = [*_command(), "batch", str(fleet), "-o", str(out), *extra]
        meter = CpuMeter(list(roots))
        meter.start()
        started = time.perf_counter()
        proc = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV
        )
        meter.add_root(proc.pid)
        _, stderr = proc.communicate()
        seconds = time.perf_counter() - started
        cpu = meter.stop()
        if proc.returncode not in (0, 1):
            raise SystemExit(f"{' '.join(command)} failed ({proc.returncode}):\n{stderr}")
        return seconds, cpu, _digest(out)


@dataclass
class Cluster:
    """A Dask scheduler and a worker process started as a user starts them."""

    scheduler: subprocess.Popen[bytes]
    worker: subprocess.Popen[bytes]
    address: str

    def stop(self) -> None:
        for proc in (self.worker, self.scheduler):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in (self.worker, self.scheduler):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()


_WARM = """
import importlib
from safety_audit.batch import _PRELOAD
for module in _PRELOAD:
    importlib.import_module(module)
"""
"""What the local pool's fork server imports before it forks a worker, run in a Dask worker
(as source: a function of this module would not unpickle where it is not importable)."""


def start_cluster(workers: int, folder: Path, *, profiler: bool = False) -> Cluster:
    """``dask scheduler`` and ``dask worker --nworkers WORKERS --nthreads 1``, ready.

    The workers as docs/batch.md starts them (`WORKER_ENV`), or with Dask's own ``profiler``.
    """
    dask = Path(sys.executable).with_name("dask")
    head = [str(dask)] if dask.is_file() else [sys.executable, "-m", "distributed.cli.dask_spec"]
    file = folder / "scheduler.json"
    scheduler = subprocess.Popen(
        [*head, "scheduler", "--port", "0", "--dashboard-address", ":0",
         "--scheduler-file", str(file)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while not file.is_file() or not file.read_text().strip():
        if time.monotonic() > deadline or scheduler.poll() is not None:
            scheduler.kill()
            raise SystemExit("the Dask scheduler did not start")
        time.sleep(0.2)
    address = json.loads(file.read_text())["address"]
    worker = subprocess.Popen(
        [*head, "worker", address, "--nworkers", str(workers), "--nthreads", "1",
         "--dashboard-address", ":0", "--local-directory", str(folder)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        env=ENV if profiler else {**ENV, **WORKER_ENV},
    )  # fmt: skip
    cluster = Cluster(scheduler, worker, address)
    from distributed import Client

    with Client(address, timeout="30s") as client:
        client.wait_for_workers(workers, timeout=120)
        # Each worker process imports the audit and the report's renderers once, as the local
        # pool's fork server does before it forks a worker; a user's long-lived cluster has.
        client.run(exec, _WARM)
    return cluster


LABELS = ("1 local worker", "2 local workers", "Dask, 2", "Dask, 2, its profiler on")


def run_fleet(
    source: Path,
    missions: int = MISSIONS,
    runs: int = 1,
    cpus: dict[str, list[float]] | None = None,
) -> dict[str, list[float]]:
    """Time the four batches ``runs`` times each, interleaved; check they agree.

    Each Dask batch gets a cluster of its own, started before it and stopped after it.

    Returns the wall seconds of each batch by label, one per run; ``cpus``, when given, gets
    their CPU seconds the same way.
    """
    fleet = ensure_fleet(source, missions)
    times: dict[str, list[float]] = {label: [] for label in LABELS}
    cpus = {} if cpus is None else cpus
    cpus.update({label: [] for label in LABELS})
    digests: set[str] = set()
    for run in range(runs):
        for label in LABELS:
            with tempfile.TemporaryDirectory() as tmp:
                cluster = None
                if label.startswith("Dask"):
                    cluster = start_cluster(2, Path(tmp), profiler="profiler on" in label)
                try:
                    warm(fleet)
                    if cluster is None:
                        extra = ["--jobs", label.split()[0]]
                        roots = []
                    else:
                        extra = ["--scheduler", cluster.address]
                        roots = [cluster.scheduler.pid, cluster.worker.pid]
                    seconds, cpu, digest = run_batch(fleet, extra, roots)
                finally:
                    if cluster is not None:
                        cluster.stop()
            times[label].append(seconds)
            cpus[label].append(cpu)
            digests.add(digest)
            print(f"run {run + 1}/{runs}  fleet of {missions}, {label:25s} "
                  f"{seconds:8.1f} s  {cpu / missions:5.2f} CPU s/mission",
                  flush=True)  # fmt: skip
    if len(digests) != 1:
        raise SystemExit("the batches wrote different results")
    return times


def fleet_targets(times: dict[str, list[float]], missions: int) -> list[tuple[str, str, bool]]:
    one = statistics.median(times["1 local worker"])
    two = statistics.median(times["2 local workers"])
    dask = statistics.median(times["Dask, 2"])
    default = statistics.median(times["Dask, 2, its profiler on"])
    return [
        (
            f"batch of {missions} one-hour missions: 2 workers >= {SPEEDUP} x faster than 1",
            f"{one / two:.2f} x ({one:.1f} s / {two:.1f} s)",
            one / two >= SPEEDUP,
        ),
        (
            f"the same batch on Dask (2 worker processes) within {DASK_SLACK:.0%} of the "
            "local pool of 2",
            f"{dask / two:.3f} x ({dask:.1f} s / {two:.1f} s)",
            dask / two <= 1 + DASK_SLACK,
        ),
        (
            "(not a target) the same with Dask's statistical profiler on, its default",
            f"{default / two:.3f} x ({default:.1f} s / {two:.1f} s)",
            default / two <= 1 + DASK_SLACK,
        ),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--missions", type=int, default=MISSIONS, help="default 100")
    parser.add_argument("--runs", type=int, default=1, help="runs per batch (default 1)")
    args = parser.parse_args()
    sys.path.insert(0, str(HERE))
    import run as bench  # benchmarks/run.py, beside this script

    source = bench.ensure_mission(1)["mcap"]
    cpus: dict[str, list[float]] = {}
    times = run_fleet(source, args.missions, args.runs, cpus)
    print(f"\n{os.cpu_count()} cores; load average {os.getloadavg()}")
    for label, seconds in times.items():
        per = statistics.median(cpus[label]) / args.missions
        print(f"| {label} | {statistics.median(seconds):.1f} s | {per:.2f} CPU s/mission |")
    for target, measured, holds in fleet_targets(times, args.missions):
        print(f"{target}: {measured}: {'holds' if holds else 'does NOT hold'}")


if __name__ == "__main__":
    main()
