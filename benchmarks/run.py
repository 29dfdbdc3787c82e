"""Benchmark signal extraction on hours-long Zarco missions: ``python benchmarks/run.py``.

1. Generates (once; cached in ``benchmarks/.data/``) a 1-hour and a 4-hour mission in the
   three recording formats: MCAP with zstd chunks, a rosbag2 sqlite3 bag and a ROS 1 bag.
2. Times each task in its own subprocess, several runs interleaved, and takes medians. A task's
   time is the operation only (after its imports); its peak RSS is the whole child process's
   (interpreter and imports included), from ``os.wait4``.
3. Prints the table of medians, ratios to the anchors and peak RSS, checks the targets, and
   writes it all to ``benchmarks/results.md``.

Floors (what the performance targets are multiples of): the physical work of each format and
nothing else: the MCAP file read and every chunk decompressed, every message blob of the rosbag2
sqlite3 storage read, the ROS 1 bag read and every chunk decompressed; each taken as its fastest
run, ours as their medians. Anchors (what users would
otherwise run): the ``mcap`` library's bare iteration over every message, ``mcap-ros2-support``'s
decoding of every message, and rosbags' ``AnyReader`` with every message deserialised (ROS 2
sqlite3 and ROS 1). Ours: ``extract_signals`` with the shipped Zarco profile on each format, the
audit to JSON (and HTML) in-process, and the whole ``safety-audit audit --json`` process.
4. Unless ``--no-fleet``, the fleet batches of ``fleet.py``: 100 one-hour missions with 1 and 2
   local workers and on a Dask cluster started as separate processes.
"""

from __future__ import annotations

import argparse
import compileall
import hashlib
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from multiprocessing import Process
from pathlib import Path

HERE = Path(__file__).resolve().parent
DATA = HERE / ".data"
RESULTS = HERE / "results.md"

FORMATS = ("mcap", "ros2", "ros1")


def _stamp() -> str:
    """Identity of the generator: a cached mission is regenerated when its code changes."""
    return hashlib.sha256((HERE / "zarco_mission.py").read_bytes()).hexdigest()[:16]


def mission_paths(hours: int, root: Path = DATA) -> dict[str, Path]:
    """Where the mission of ``hours`` hours is cached, per format."""
    return {
        "mcap": root / f"zarco_{hours}h.mcap",
        "ros2": root / f"zarco_{hours}h_ros2",
        "ros1": root / f"zarco_{hours}h.bag",
    }


def _write_cdr(hours: int, tmp: Path) -> None:
    from zarco_mission import plan_mission, write_cdr_formats

    paths = mission_paths(hours, tmp)
    write_cdr_formats(plan_mission(hours * 3600.0), paths["mcap"], paths["ros2"])


def _write_ros1(hours: int, tmp: Path) -> None:
    from zarco_mission import plan_mission, write_ros1

    write_ros1(plan_mission(hours * 3600.0), mission_paths(hours, tmp)["ros1"])


def message_count(path: Path) -> int:
    """The messages of an MCAP file, from its summary's statistics (0 when it has none)."""
    from mcap.reader import make_reader

    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    stats = summary.statistics if summary is not None else None
    return stats.message_count if stats is not None else 0


def ensure_mission(hours: int) -> dict[str, Path]:
    """Generate the mission unless it is cached with the current generator."""
    paths = mission_paths(hours)
    stamp = DATA / f"zarco_{hours}h.stamp"
    if (
        stamp.is_file()
        and stamp.read_text() == _stamp()
        and all(p.exists() for p in paths.values())
    ):
        return paths
    DATA.mkdir(parents=True, exist_ok=True)
    print(f"generating the {hours}-hour mission in {DATA} (cached for later runs)...", flush=True)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=DATA) as tmp_name:
        tmp = Path(tmp_name)
        workers = [
            Process(target=_write_cdr, args=(hours, tmp)),
            Process(target=_write_ros1, args=(hours, tmp)),
        ]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
        if any(worker.exitcode != 0 for worker in workers):
            raise SystemExit("mission generation failed")
        for fmt, path in paths.items():
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
            os.replace(mission_paths(hours, tmp)[fmt], path)
    stamp.write_text(_stamp())
    print(f"  done in {time.perf_counter() - started:.0f} s", flush=True)
    return paths


# --- the tasks, each run in a child process ---------------------------------------------


def _task_floor_mcap(path: Path) -> int:
    """The physical floor of an MCAP file: read it and decompress every chunk, nothing else."""
    import struct

    import lz4.frame
    import zstandard

    data = path.read_bytes()
    zstd = zstandard.ZstdDecompressor()
    total, pos = 0, 8  # after the magic
    while pos + 9 <= len(data):
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = pos + 9
        pos = body + length
        if opcode == 0x0F:  # DataEnd: the summary after it is not data
            break
        if opcode != 0x06:
            continue
        (size,) = struct.unpack_from("<Q", data, body + 16)
        (name_len,) = struct.unpack_from("<I", data, body + 28)
        at = body + 32
        compression = data[at : at + name_len].decode()
        at += name_len
        (records_len,) = struct.unpack_from("<Q", data, at)
        records = data[at + 8 : at + 8 + records_len]
        if compression == "zstd":
            total += len(zstd.decompress(records, max_output_size=size))
        elif compression == "lz4":
            total += len(lz4.frame.decompress(records))
        else:
            total += len(records)
    return total


def _task_floor_ros2(path: Path) -> int:
    """The floor of a rosbag2 bag: every storage file read (decompressed when compressed)."""
    import sqlite3

    import yaml
    import zstandard

    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    mode = meta.get("compression_mode", "") or ""
    total = 0
    with tempfile.TemporaryDirectory() as tmp:
        for name in meta["relative_file_paths"]:
            file = path / name
            if mode.upper() == "FILE" and name.endswith(".zstd"):
                plain = Path(tmp) / file.stem
                with file.open("rb") as src, plain.open("wb") as dst:
                    zstandard.ZstdDecompressor().copy_stream(src, dst)
                file = plain
            if file.suffix == ".mcap":
                total += _task_floor_mcap(file)
                continue
            db = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
            try:
                for (blob,) in db.execute("SELECT data FROM messages"):
                    total += len(blob)
            finally:
                db.close()
    return total


def _task_floor_ros1(path: Path) -> int:
    """The floor of a ROS 1 bag: read it and decompress every chunk (bz2, lz4), nothing else."""
    import bz2
    import struct

    import lz4.frame

    data = path.read_bytes()
    total, pos = 0, data.index(b"\n") + 1  # after "#ROSBAG V2.0"
    while pos + 4 <= len(data):
        (header_len,) = struct.unpack_from("<I", data, pos)
        header = data[pos + 4 : pos + 4 + header_len]
        pos += 4 + header_len
        (data_len,) = struct.unpack_from("<I", data, pos)
        body = data[pos + 4 : pos + 4 + data_len]
        pos += 4 + data_len
        fields: dict[bytes, bytes] = {}
        at = 0
        while at + 4 <= len(header):
            (field_len,) = struct.unpack_from("<I", header, at)
            key, _, value = header[at + 4 : at + 4 + field_len].partition(b"=")
            fields[key] = value
            at += 4 + field_len
        if fields.get(b"op") != b"\x05":
            continue
        compression = fields.get(b"compression", b"none")
        if compression == b"bz2":
            total += len(bz2.decompress(body))
        elif compression == b"lz4":
            total += len(lz4.frame.decompress(body))
        else:
            total += len(body)
    return total


def _task_noop(path: Path) -> int:
    """The interpreter with the audit's imports, for the baseline of peak RSS."""
    import safety_audit.pipeline
    from safety_audit.reports import build_report, write_json  # the package imports them lazily

    del safety_audit, build_report, write_json

    return 0


def _task_mcap_bare(path: Path) -> int:
    from mcap.reader import make_reader

    count = 0
    with path.open("rb") as stream:
        for _, _, message in make_reader(stream).iter_messages():
            count += len(message.data) >= 0
    return count


def _task_mcap_ros2(path: Path) -> int:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    count = 0
    with path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _ in reader.iter_decoded_messages():
            count += 1
    return count


def _task_rosbags(path: Path) -> int:
    from rosbags.highlevel import AnyReader

    count = 0
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
    return count


def _task_extract(path: Path, *, fast: bool = True) -> int:
    from safety_audit.profile import load_profile
    from safety_audit.readers import extract_signals

    signals = extract_signals(path, load_profile(), progress=False, fast=fast)
    return sum(len(frame) for frame in signals.frames.values())


def _task_library(path: Path) -> int:
    return _task_extract(path, fast=False)


def _task_audit(path: Path) -> int:
    from safety_audit.pipeline import audit
    from safety_audit.reports import write_json

    result = audit(path)
    with tempfile.TemporaryDirectory() as tmp:
        write_json(result, Path(tmp) / "result.json")
    return sum(len(frame) for frame in result.signals.frames.values())


def _task_audit_html(path: Path) -> int:
    from safety_audit.pipeline import audit
    from safety_audit.reports import build_report, render_html, write_json

    result = audit(path)
    with tempfile.TemporaryDirectory() as tmp:
        write_json(result, Path(tmp) / "result.json")
        render_html(build_report(result), Path(tmp) / "report.html")
    return sum(len(frame) for frame in result.signals.frames.values())


def _task_audit_pdf(path: Path) -> int:
    from safety_audit.pipeline import audit
    from safety_audit.reports import build_report, render_pdf, write_json

    result = audit(path)
    with tempfile.TemporaryDirectory() as tmp:
        write_json(result, Path(tmp) / "result.json")
        render_pdf(build_report(result), Path(tmp) / "report.pdf")
    return sum(len(frame) for frame in result.signals.frames.values())


ODOM_KEYS = (
    "pose.pose.position.x",
    "pose.pose.position.y",
    "pose.pose.orientation.z",
    "pose.pose.orientation.w",
    "twist.twist.linear.x",
    "twist.twist.angular.z",
)
"""The odometry columns the Zarco profile maps, for the one-topic rosbags-dataframe anchor."""


def _task_rosbags_df(path: Path) -> int:
    from rosbags.dataframe import get_dataframe
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        return len(get_dataframe(reader, "/zarco/odom", list(ODOM_KEYS)))


TASKS = {
    "floor_mcap": _task_floor_mcap,
    "floor_ros2": _task_floor_ros2,
    "floor_ros1": _task_floor_ros1,
    "noop": _task_noop,
    "mcap_bare": _task_mcap_bare,
    "mcap_ros2": _task_mcap_ros2,
    "rosbags": _task_rosbags,
    "extract": _task_extract,
    "library": _task_library,
    "audit": _task_audit,
    "audit_html": _task_audit_html,
    "audit_pdf": _task_audit_pdf,
    "rosbags_df": _task_rosbags_df,
}


_OURS_IMPORTS = (
    "safety_audit.pipeline",
    "safety_audit.profile",
    "safety_audit.readers._extract",
    "safety_audit.reports._json",
)
PRELOAD = {
    "mcap_bare": ("mcap.reader",),
    "mcap_ros2": ("mcap.reader", "mcap_ros2.decoder"),
    "rosbags": ("rosbags.highlevel",),
    "rosbags_df": ("rosbags.highlevel", "rosbags.dataframe"),
    "floor_mcap": ("lz4.frame", "zstandard"),
    "floor_ros1": ("lz4.frame",),
    "floor_ros2": ("sqlite3", "yaml", "zstandard"),
    "extract": _OURS_IMPORTS,
    "library": _OURS_IMPORTS,
    "audit": _OURS_IMPORTS,
    "audit_html": (*_OURS_IMPORTS, "safety_audit.reports._html", "safety_audit.reports._figures"),
    "audit_pdf": (*_OURS_IMPORTS, "safety_audit.reports._pdf", "safety_audit.reports._figures"),
}
"""What each task imports, done before its clock starts: a row times the operation, not the
imports (the whole-process row and the ``noop`` task show those)."""


def child(task: str, path: str) -> None:
    """Run one task on one file; print its time and result as one JSON line."""
    import importlib

    function = TASKS[task]
    for module in PRELOAD.get(task, ()):
        importlib.import_module(module)
    started = time.perf_counter()
    count = function(Path(path))
    seconds = time.perf_counter() - started
    print(json.dumps({"seconds": seconds, "count": count}))


# --- running and reporting --------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One row of the table: a task on one format of one mission."""

    label: str
    task: str
    fmt: str
    hours: int


@dataclass
class Timing:
    """The runs of one job."""

    seconds: list[float]
    rss_mb: list[float]
    count: int

    @property
    def median(self) -> float:
        return statistics.median(self.seconds)

    @property
    def fastest(self) -> float:
        """The fastest run: what a floor is taken as (noise only ever adds to it)."""
        return min(self.seconds)

    @property
    def peak_mb(self) -> float:
        return max(self.rss_mb)


def run_child(task: str, path: Path) -> tuple[float, float, int]:
    """(seconds, peak RSS in MB, count) of one task in a fresh interpreter."""
    command = [sys.executable, str(Path(__file__).resolve()), "--task", task, str(path)]
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])
    )
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, env=env, cwd=HERE.parent)
    assert proc.stdout is not None
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"task {task} on {path} failed with exit code {proc.returncode}")
    result = json.loads(out.decode().strip().splitlines()[-1])
    return float(result["seconds"]), usage.ru_maxrss / 1024.0, int(result["count"])


def run_cli(path: Path) -> tuple[float, float, int]:
    """(wall seconds, peak RSS in MB, 0) of the whole ``safety-audit audit PATH --json OUT``."""
    script = Path(sys.executable).with_name("safety-audit")
    head = [str(script)] if script.is_file() else [sys.executable, "-m", "safety_audit"]
    with tempfile.TemporaryDirectory() as tmp:
        command = [*head, "audit", str(path), "--json", str(Path(tmp) / "r.json")]
        started = time.perf_counter()
        proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - started
    code = os.waitstatus_to_exitcode(status)
    if code not in (0, 1):
        raise SystemExit(f"safety-audit audit {path} failed with exit code {code}")
    return seconds, usage.ru_maxrss / 1024.0, 0


def _has(module: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def jobs_for(hours: list[int], baseline: bool) -> list[Job]:
    jobs: list[Job] = []
    for h in hours:
        jobs += [Job(FLOOR_LABEL[fmt], f"floor_{fmt}", fmt, h) for fmt in FORMATS]
        jobs += [Job(NOOP_LABEL, "noop", "mcap", h)]
        jobs += [
            Job("mcap bare iteration", "mcap_bare", "mcap", h),
            Job("mcap-ros2 decode all", "mcap_ros2", "mcap", h),
            Job("rosbags AnyReader + deserialise (ROS 2 sqlite3)", "rosbags", "ros2", h),
            Job("rosbags AnyReader + deserialise (ROS 1)", "rosbags", "ros1", h),
        ]
        if _has("rosbags.dataframe"):
            jobs += [
                Job("rosbags-dataframe, /zarco/odom only (ROS 2 sqlite3)", "rosbags_df", "ros2", h),
                Job("rosbags-dataframe, /zarco/odom only (ROS 1)", "rosbags_df", "ros1", h),
            ]
        jobs += [Job(f"extract_signals ({fmt})", "extract", fmt, h) for fmt in FORMATS]
        jobs += [Job(f"audit to JSON ({fmt})", "audit", fmt, h) for fmt in FORMATS]
        jobs += [Job(f"audit to JSON and HTML ({fmt})", "audit_html", fmt, h) for fmt in FORMATS]
        # The report is the same whatever the format: the PDF is timed on the MCAP file only.
        jobs += [Job("audit to JSON and PDF (mcap)", "audit_pdf", "mcap", h)]
        jobs += [Job(f"{CLI_LABEL} ({fmt})", "cli_audit", fmt, h) for fmt in FORMATS]
        if baseline and h == min(hours):
            jobs += [
                Job(f"extract_signals, library path ({fmt})", "library", fmt, h) for fmt in FORMATS
            ]
    return jobs


FLOOR_LABEL = {
    "mcap": "floor: read + decompress every chunk (mcap)",
    "ros2": "floor: read every storage file's messages (ros2)",
    "ros1": "floor: read + decompress every chunk (ros1)",
}
NOOP_LABEL = "interpreter + the audit's imports, no work"
CLI_LABEL = "whole `safety-audit audit --json` process"
ANCHOR_TASKS = ("mcap_bare", "mcap_ros2", "rosbags", "rosbags_df")
"""The other libraries' rows (``--no-anchors``, ``--anchor-hours``)."""
OURS = ("extract", "audit", "audit_html", "audit_pdf", "library", "cli_audit")
FLOOR_LIMIT = 3.0
"""In-process audit to JSON: at most this many times its format's floor."""
CLI_FLOOR_LIMIT = 5.0
"""The whole audit process on the 1-hour MCAP: at most this many times the MCAP floor."""
AUDIT_SCALE_LIMIT = 4.2
"""The 4-hour audit at most this many times the 1-hour one."""
RSS_ABOVE_INTERPRETER_MB_PER_H = 100.0
"""Peak RSS of the audit above the interpreter's own (with the imports), per mission hour."""
ANCHOR = {"mcap": ("mcap_bare", "mcap"), "ros2": ("rosbags", "ros2"), "ros1": ("rosbags", "ros1")}
LIMIT = {"mcap": 0.25, "ros2": 0.5, "ros1": 0.5}
SCALE_LIMIT = 4.4
RSS_PER_HOUR_MB = 250.0
DECODE_SPEEDUP = 16.0
HTML_LIMIT_S = 3.0
PDF_LIMIT_S = 6.0


def _git_head() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            cwd=HERE,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.stdout.strip()


def _versions() -> str:
    from importlib.metadata import version

    names = ("mcap", "mcap-ros2-support", "rosbags", "numpy", "pandas", "zstandard", "apsw")
    parts = []
    for name in names:
        try:
            parts.append(f"{name} {version(name)}")
        except Exception:
            continue
    return ", ".join(parts)


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def report(
    timings: dict[Job, Timing],
    hours: list[int],
    runs: int,
    loads: tuple[str, str],
    counts: dict[int, int],
    fleet: dict[str, list[float]] | None = None,
    fleet_missions: int = 0,
) -> str:
    lines: list[str] = []
    out = lines.append
    out("# Benchmark: reading, auditing and reporting hours-long missions")
    out("")
    out(
        f"`python benchmarks/run.py` on {datetime.now(UTC):%Y-%m-%d %H:%M} UTC, commit "
        f"{_git_head()}; {os.cpu_count()} cores ({_cpu()}), Python {platform.python_version()}; "
        f"{_versions()}."
    )
    out("")
    out(
        f"Medians of {runs} runs, each task in its own subprocess, runs interleaved. Time is the "
        "operation only (imports excluded); peak RSS is the whole child process's (interpreter and "
        "imports, about 80 MB for ours, included). The package is byte-compiled first, as Python "
        "caches it on a user's first run. The machine is shared with other work "
        f"(load average {loads[0]} at the start, {loads[1]} at the end), so single runs vary; "
        "ratios are taken within this run."
    )
    out("")
    for h in hours:
        out(f"Mission of {h} h: {counts.get(h, 0):,} messages in each format.".replace(",", " "))
    out("")
    out("| mission | task | median (s) | min-max (s) | x floor | x anchor | peak RSS (MB) |")
    out("|---|---|---:|---:|---:|---:|---:|")
    for job, timing in timings.items():
        ratio = floor_ratio = ""
        if job.task in OURS:
            anchor = timings.get(Job(*_anchor_job(job)))
            if anchor is not None:
                ratio = f"{timing.median / anchor.median:.3f}"
        if job.task in OURS or job.task in ("mcap_bare", "mcap_ros2", "rosbags", "rosbags_df"):
            floor = timings.get(_floor_job(job.fmt, job.hours))
            if floor is not None:
                floor_ratio = f"{timing.median / floor.fastest:.1f}"
        low, high = min(timing.seconds), max(timing.seconds)
        out(
            f"| {job.hours} h | {job.label} | {timing.median:.2f} | {low:.2f}-{high:.2f} | "
            f"{floor_ratio} | {ratio} | {timing.peak_mb:.0f} |"
        )
    out("")
    out(
        "Floors: the physical work of each format and nothing else, in the same run: the MCAP "
        "file read and every zstd chunk decompressed; every message blob of the rosbag2 bag's "
        "sqlite3 storage read; the ROS 1 bag read and every chunk decompressed (these are "
        "uncompressed). `x floor` is a row's median over its format's floor, taken as the floor's "
        "fastest run (noise only ever adds time, and a floor's runs can differ by half; the "
        "median would flatter every ratio). Anchors: MCAP rows "
        "are compared with the mcap bare iteration of the same file, ROS 2 and ROS 1 rows with "
        "rosbags AnyReader + deserialise of the same bag. The whole process row is the wall "
        "time of `safety-audit audit FILE --json OUT` from start to exit, imports included."
    )
    out("")
    rows = floor_targets(timings, hours) + targets(timings, hours)
    if fleet:
        out(
            f"Fleet: `safety-audit batch` over {fleet_missions} copies of the 1-hour MCAP mission, "
            "each batch a whole process as a user runs it (pool start-up included); Dask: "
            "`dask scheduler` and `dask worker --nworkers 2 --nthreads 1` started as separate "
            "processes beforehand (their start-up not timed), the workers as docs/batch.md starts "
            "them, with Dask's statistical profiler off, and once more with it on (Dask's "
            "default). All four wrote the same results."
        )
        out("")
        out("| batch | median (s) | runs (s) |")
        out("|---|---:|---|")
        for label, seconds in fleet.items():
            runs_s = ", ".join(f"{x:.1f}" for x in seconds)
            out(f"| {label} | {statistics.median(seconds):.1f} | {runs_s} |")
        out("")
        import fleet as fleet_bench  # benchmarks/fleet.py, beside this script

        rows += fleet_bench.fleet_targets(fleet, fleet_missions)
    out("## Targets")
    out("")
    out("| target | measured | holds |")
    out("|---|---|---|")
    for target, measured, holds in rows:
        out(f"| {target} | {measured} | {'yes' if holds else '**no**'} |")
    out("")
    return "\n".join(lines)


def _floor_job(fmt: str, hours: int) -> Job:
    return Job(FLOOR_LABEL[fmt], f"floor_{fmt}", fmt, hours)


def floor_targets(timings: dict[Job, Timing], hours: list[int]) -> list[tuple[str, str, bool]]:
    """The targets of the performance floor: multiples of each format's own floor."""
    rows: list[tuple[str, str, bool]] = []
    for fmt in FORMATS:
        for h in hours:
            floor = timings.get(_floor_job(fmt, h))
            ours = timings.get(Job(f"audit to JSON ({fmt})", "audit", fmt, h))
            if floor and ours and h == 1:
                ratio = ours.median / floor.fastest
                rows.append(
                    (
                        f"{fmt} {h} h: audit to JSON in-process <= {FLOOR_LIMIT:g} x floor",
                        f"{ratio:.1f} x ({ours.median:.2f} s / {floor.fastest:.2f} s)",
                        ratio <= FLOOR_LIMIT,
                    )
                )
            cli = timings.get(Job(f"{CLI_LABEL} ({fmt})", "cli_audit", fmt, h))
            if floor and cli and fmt == "mcap" and h == 1:
                ratio = cli.median / floor.fastest
                rows.append(
                    (
                        f"mcap 1 h: {CLI_LABEL} <= {CLI_FLOOR_LIMIT:g} x floor",
                        f"{ratio:.1f} x ({cli.median:.2f} s / {floor.fastest:.2f} s)",
                        ratio <= CLI_FLOOR_LIMIT,
                    )
                )
            noop = timings.get(Job(NOOP_LABEL, "noop", "mcap", h))
            if ours and noop:
                above = (ours.peak_mb - noop.peak_mb) / h
                rows.append(
                    (
                        f"{fmt} {h} h: audit peak RSS <= {RSS_ABOVE_INTERPRETER_MB_PER_H:.0f} MB "
                        "per hour above the interpreter",
                        f"{above:.0f} MB/h ({ours.peak_mb:.0f} MB - {noop.peak_mb:.0f} MB)",
                        above <= RSS_ABOVE_INTERPRETER_MB_PER_H,
                    )
                )
        if 1 in hours and 4 in hours:
            one = timings.get(Job(f"audit to JSON ({fmt})", "audit", fmt, 1))
            four = timings.get(Job(f"audit to JSON ({fmt})", "audit", fmt, 4))
            if one and four:
                scale = four.median / one.median
                rows.append(
                    (
                        f"{fmt}: 4 h audit <= {AUDIT_SCALE_LIMIT} x 1 h audit",
                        f"{scale:.2f} x ({four.median:.2f} s / {one.median:.2f} s)",
                        scale <= AUDIT_SCALE_LIMIT,
                    )
                )
    return rows


def _anchor_job(job: Job) -> tuple[str, str, str, int]:
    task, fmt = ANCHOR[job.fmt]
    labels = {
        ("mcap_bare", "mcap"): "mcap bare iteration",
        ("rosbags", "ros2"): "rosbags AnyReader + deserialise (ROS 2 sqlite3)",
        ("rosbags", "ros1"): "rosbags AnyReader + deserialise (ROS 1)",
    }
    return labels[(task, fmt)], task, fmt, job.hours


def targets(timings: dict[Job, Timing], hours: list[int]) -> list[tuple[str, str, bool]]:
    rows: list[tuple[str, str, bool]] = []
    for fmt in FORMATS:
        for h in hours:
            ours = timings.get(Job(f"extract_signals ({fmt})", "extract", fmt, h))
            anchor = timings.get(Job(*_anchor_job(Job("", "extract", fmt, h))))
            if ours and anchor:
                ratio = ours.median / anchor.median
                rows.append(
                    (
                        f"{fmt} {h} h: extract_signals <= {LIMIT[fmt]} x anchor",
                        f"{ratio:.3f} x ({ours.median:.2f} s / {anchor.median:.2f} s)",
                        ratio <= LIMIT[fmt],
                    )
                )
        for h in hours:
            ours = timings.get(Job(f"audit to JSON ({fmt})", "audit", fmt, h))
            anchor = timings.get(Job(*_anchor_job(Job("", "extract", fmt, h))))
            if ours and anchor:
                ratio = ours.median / anchor.median
                rows.append(
                    (
                        f"{fmt} {h} h: whole audit to JSON <= {LIMIT[fmt]} x anchor",
                        f"{ratio:.3f} x ({ours.median:.2f} s / {anchor.median:.2f} s)",
                        ratio <= LIMIT[fmt],
                    )
                )
            decode = timings.get(Job("mcap-ros2 decode all", "mcap_ros2", "mcap", h))
            if fmt == "mcap" and ours and decode:
                speedup = decode.median / ours.median
                rows.append(
                    (
                        f"mcap {h} h: whole audit >= {DECODE_SPEEDUP:.0f} x faster than "
                        "mcap-ros2 decoding",
                        f"{speedup:.1f} x ({decode.median:.2f} s / {ours.median:.2f} s)",
                        speedup >= DECODE_SPEEDUP,
                    )
                )
            html = timings.get(Job(f"audit to JSON and HTML ({fmt})", "audit_html", fmt, h))
            if h == 1 and ours and html:
                extra = html.median - ours.median
                rows.append(
                    (
                        f"{fmt} 1 h: the HTML report adds <= {HTML_LIMIT_S:.0f} s",
                        f"{extra:.2f} s ({html.median:.2f} s - {ours.median:.2f} s)",
                        extra <= HTML_LIMIT_S,
                    )
                )
            pdf = timings.get(Job(f"audit to JSON and PDF ({fmt})", "audit_pdf", fmt, h))
            if h == 1 and ours and pdf:
                extra = pdf.median - ours.median
                rows.append(
                    (
                        f"{fmt} 1 h: the PDF report adds <= {PDF_LIMIT_S:.0f} s",
                        f"{extra:.2f} s ({pdf.median:.2f} s - {ours.median:.2f} s)",
                        extra <= PDF_LIMIT_S,
                    )
                )
        if 1 in hours and 4 in hours:
            one = timings.get(Job(f"extract_signals ({fmt})", "extract", fmt, 1))
            four = timings.get(Job(f"extract_signals ({fmt})", "extract", fmt, 4))
            if one and four:
                scale = four.median / one.median
                rows.append(
                    (
                        f"{fmt}: 4 h time <= {SCALE_LIMIT} x 1 h time",
                        f"{scale:.2f} x ({four.median:.2f} s / {one.median:.2f} s)",
                        scale <= SCALE_LIMIT,
                    )
                )
        for h in hours:
            ours = timings.get(Job(f"extract_signals ({fmt})", "extract", fmt, h))
            if ours:
                per_hour = ours.peak_mb / h
                rows.append(
                    (
                        f"{fmt} {h} h: peak RSS <= {RSS_PER_HOUR_MB:.0f} MB per hour",
                        f"{ours.peak_mb:.0f} MB ({per_hour:.0f} MB/h)",
                        per_hour <= RSS_PER_HOUR_MB,
                    )
                )
    return rows


def compile_package() -> None:
    """Byte-compile the package, as Python caches it on a user's first run.

    Where ``PYTHONDONTWRITEBYTECODE`` is set (this machine sets it), an editable install is
    otherwise compiled anew by every process, which adds its compile time (about 0.2 s) to
    every row that starts an interpreter; a user's second run never pays it.
    """
    package = HERE.parent / "safety_audit"
    if not compileall.compile_dir(package, quiet=1):
        raise SystemExit(f"could not byte-compile {package}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--runs", type=int, default=3, help="runs per task (default 3)")
    parser.add_argument(
        "--hours", type=int, nargs="+", default=[1, 4], help="missions (default 1 4)"
    )
    parser.add_argument(
        "--no-baseline", action="store_true", help="skip the library-path extraction (slow)"
    )
    parser.add_argument(
        "--no-anchors",
        action="store_true",
        help="skip the other libraries' rows (minutes each): floors and ours only",
    )
    parser.add_argument(
        "--anchor-hours",
        type=int,
        nargs="+",
        help="the missions the other libraries' rows run on (default: every mission; they take "
        "minutes per hour of mission, and their ratios do not change with its length)",
    )
    parser.add_argument("--no-write", action="store_true", help="do not write results.md")
    parser.add_argument(
        "--no-fleet", action="store_true", help="skip the fleet batches (fleet.py; many minutes)"
    )
    parser.add_argument(
        "--fleet-missions", type=int, default=100, help="missions of the fleet (default 100)"
    )
    parser.add_argument("--fleet-runs", type=int, default=1, help="runs of each fleet batch")
    parser.add_argument("--task", nargs=2, metavar=("TASK", "PATH"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.task:
        child(*args.task)
        return
    compile_package()
    hours = sorted(set(args.hours))
    missions = {h: ensure_mission(h) for h in hours}
    loads = (" ".join(f"{x:.2f}" for x in os.getloadavg()), "")
    jobs = jobs_for(hours, baseline=not args.no_baseline)
    anchor_hours = set() if args.no_anchors else set(args.anchor_hours or hours)
    jobs = [j for j in jobs if j.task not in ANCHOR_TASKS or j.hours in anchor_hours]
    timings: dict[Job, Timing] = {}
    counts: dict[int, int] = {}
    for run in range(args.runs):
        for job in jobs:
            if job.task == "library" and run > 0:
                continue  # the old path, once: it is there for scale, not for a target
            path = missions[job.hours][job.fmt]
            if job.task == "cli_audit":
                seconds, rss, count = run_cli(path)
            else:
                seconds, rss, count = run_child(job.task, path)
            timing = timings.setdefault(job, Timing([], [], count))
            timing.seconds.append(seconds)
            timing.rss_mb.append(rss)
            if job.task in ("mcap_bare", "rosbags"):
                counts[job.hours] = count
            print(
                f"run {run + 1}/{args.runs}  {job.hours} h  {job.label:52s} "
                f"{seconds:7.2f} s  {rss:6.0f} MB",
                flush=True,
            )
    fleet: dict[str, list[float]] = {}
    if not args.no_fleet and 1 in missions:
        import fleet as fleet_bench  # benchmarks/fleet.py, beside this script

        fleet = fleet_bench.run_fleet(missions[1]["mcap"], args.fleet_missions, args.fleet_runs)
    loads = (loads[0], " ".join(f"{x:.2f}" for x in os.getloadavg()))
    for h in hours:  # no anchor ran on this mission (--anchor-hours): count from the file
        counts.setdefault(h, message_count(missions[h]["mcap"]))
    text = report(timings, hours, args.runs, loads, counts, fleet, args.fleet_missions)
    print()
    print(text)
    if not args.no_write:
        RESULTS.write_text(text, encoding="utf-8")
        print(f"written to {RESULTS}")


if __name__ == "__main__":
    main()
