"""``safety-audit simulate``: a Zarco mission from a scenario, written as a recording."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from safety_audit.cli._common import (
    EXIT_UNASSESSABLE,
    EXIT_USAGE,
    check_outputs,
    error_exit,
    fail,
    name,
    printable,
    say,
    warnings_to_stderr,
)
from safety_audit.errors import SafetyAuditError, one_line

if TYPE_CHECKING:
    from safety_audit.readers import Progress

__all__ = ["simulate"]


class _Bars:
    """One progress bar per stage of a simulation, on stderr when it is a terminal."""

    def __init__(self, label: str) -> None:
        from safety_audit.readers import Progress  # noqa: PLC0415

        self._progress = Progress
        self._label = printable(one_line(label, 60))
        self._stage: str | None = None
        self._bar: Progress | None = None
        self._done = 0

    def update(self, stage: str, done: int, total: int) -> None:
        if stage != self._stage:
            self.close()
            self._stage, self._done = stage, 0
            self._bar = self._progress(total, f"{stage} {self._label}")
        assert self._bar is not None
        self._bar.advance(done - self._done)
        self._done = done

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> _Bars:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@click.command()
@click.argument("scenario", required=False)
@click.option(
    "-o", "--output", "out", type=click.Path(path_type=Path), help="Output path (unless --list)."
)
@click.option("--seed", type=click.IntRange(min=0), help="Random seed [default: the scenario's].")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["mcap", "ros2", "ros1"]),
    default="mcap",
    show_default=True,
    help="An MCAP file, a ROS 2 bag directory (sqlite3) or a ROS 1 bag.",
)
@click.option(
    "--compress",
    is_flag=True,
    help="Compress a bag as the ROS tools do: zstd per file (ROS 2), LZ4 chunks (ROS 1).",
)
@click.option(
    "--truth/--no-truth",
    default=True,
    show_default=True,
    help="Also write the ground truth beside the recording, as <name>.truth.json.",
)
@click.option("--list", "list_", is_flag=True, help="List the shipped scenarios and exit.")
def simulate(
    scenario: str | None,
    out: Path | None,
    seed: int | None,
    fmt: str,
    compress: bool,
    truth: bool,
    list_: bool,
) -> None:
    """Simulate a Zarco mission in SCENARIO (a shipped name or a YAML file) as a recording."""
    from safety_audit import sim  # noqa: PLC0415

    try:
        if list_:
            entries = sim.list_scenarios()
            width = max(len(entry) for entry, _ in entries)
            for entry, description in entries:
                say(f"{entry.ljust(width)}  {description}")
            return
        if scenario is None or out is None:
            missing = "a SCENARIO" if scenario is None else "-o/--output"
            raise fail(f"simulate needs {missing} (or --list to see the scenarios)", EXIT_USAGE)
        scenario_file = Path(scenario)
        inputs = [scenario_file] if scenario_file.is_file() else []
        check_outputs(
            [("-o/--output", out), ("--truth", sim.truth_path(out) if truth else None)], inputs
        )
        chosen = next(f for f in sim.FORMATS if f == fmt)
        with warnings_to_stderr(), _Bars(Path(scenario).name) as bars:
            result = sim.simulate(
                scenario, out, seed=seed, fmt=chosen, compress=compress, progress=bars.update
            )
        if truth:
            sim.write_truth(result, sim.truth_path(out))
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:  # the scenario file is read first; the writes raise OutputError
        raise fail(f"{err.filename or out}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    title = result.scenario.name
    say(f"wrote {name(out)} ({title}, seed {result.seed}, {fmt})")
    if truth:
        say(f"  truth: {name(sim.truth_path(out))}")
