"""``safety-audit batch``: audit many recordings in parallel and write a fleet summary."""

from __future__ import annotations

import warnings
from pathlib import Path

import click

from safety_audit._cli_common import (
    EXIT_OK,
    EXIT_UNASSESSABLE,
    EXIT_USAGE,
    error_exit,
    fail,
    one_line,
    profile_option,
)
from safety_audit._cli_memory import max_memory_option
from safety_audit.errors import SafetyAuditError

__all__ = ["batch"]


@click.command()
@click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    "out_dir",
    required=True,
    type=click.Path(path_type=Path, file_okay=False),
    help="Folder for each mission's JSON and HTML and the fleet summary (created if missing).",
)
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    help="Local worker processes [default: the CPUs available].",
)
@profile_option("Robot profile for every mission")
@click.option(
    "--resume",
    is_flag=True,
    help="Skip missions whose outputs exist and match the recording's SHA-256, the profile's "
    "and the tool's version.",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    help="Run on a Dask distributed cluster (tcp://host:8786) instead of local processes; "
    "its workers need safety-audit and the recordings at the same paths.",
)
@max_memory_option()
@click.option("-q", "--quiet", is_flag=True, help="No progress lines on stderr.")
def batch(
    paths: tuple[Path, ...],
    out_dir: Path,
    jobs: int | None,
    profile_path: Path | None,
    resume: bool,
    scheduler: str | None,
    quiet: bool,
) -> None:
    """Audit every recording in PATHS (files, bag directories, or folders to search).

    Writes <mission>.json and <mission>.html per mission into the output folder, with
    fleet.csv, fleet_primitives.csv, fleet_occurrence.csv (and Parquet copies with pyarrow) and
    index.html. A recording that cannot be read is listed with its error; the exit code is 3
    when any mission could not be assessed, else 0.
    """
    from safety_audit.batch import discover, run_batch  # noqa: PLC0415 - keeps --help light
    from safety_audit.profile import load_profile  # noqa: PLC0415
    from safety_audit.readers import max_memory  # noqa: PLC0415

    if scheduler is not None and jobs is not None:
        raise fail("--jobs sets local processes; with --scheduler the cluster decides", EXIT_USAGE)
    if not discover(paths):
        shown = ", ".join(str(p) for p in paths[:3]) + (" ..." if len(paths) > 3 else "")
        raise fail(f"no recording (*.mcap, *.bag, bag directory) found in {shown}", EXIT_USAGE)

    def progress(line: str) -> None:
        if not quiet:
            click.echo(f"safety-audit: {one_line(line)}", err=True)

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            profile = load_profile(profile_path)
        for warning in caught:
            click.echo(f"safety-audit: warning: {one_line(str(warning.message))}", err=True)
        result = run_batch(
            paths,
            out_dir,
            profile,
            jobs=jobs,
            resume=resume,
            scheduler=scheduler,
            progress=progress,
            max_memory_bytes=max_memory(),  # --max-memory: workers are other processes
        )
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        raise fail(f"{err.filename or out_dir}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    rows = result.rows
    aborted = sum(1 for r in rows if r.aborted)
    click.echo(
        f"{len(rows)} mission(s): {aborted} would have aborted, {len(result.failed)} not "
        f"assessed, {len(result.resumed)} up to date"
    )
    for row in result.failed:
        click.echo(f"  {row.status}: {row.error}")
    click.echo(f"  summary: {click.format_filename(out_dir / 'index.html')}")
    if not result.parquet:
        from safety_audit.reports import PARQUET_HINT  # noqa: PLC0415

        click.echo(f"safety-audit: {PARQUET_HINT} (the CSV files are written)", err=True)
    if result.failed:
        raise click.exceptions.Exit(EXIT_UNASSESSABLE)
    raise click.exceptions.Exit(EXIT_OK)
