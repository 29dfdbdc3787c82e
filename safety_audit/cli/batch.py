"""``safety-audit batch``: audit many recordings in parallel and write a fleet summary."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from safety_audit.cli._common import (
    EXIT_FINDING,
    EXIT_OK,
    EXIT_UNASSESSABLE,
    EXIT_USAGE,
    EXIT_WRITE,
    check_outputs,
    db_options,
    error_exit,
    fail,
    fail_on_option,
    fail_on_text,
    load_overridden_profile,
    load_types_option,
    max_memory_option,
    name,
    one_line,
    overrides_options,
    printable,
    profile_option,
    reached_by,
    read_overrides,
    say,
    types_option,
)
from safety_audit.errors import SafetyAuditError

if TYPE_CHECKING:
    from safety_audit.batch import Mission, MissionRow
    from safety_audit.reports import CiSuite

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
@overrides_options()
@click.option(
    "--junit",
    "junit_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write JUnit XML here for a CI system: a test suite per mission (a case per skill, per "
    "task's supervisor gate and for the recording); a mission that could not be read or "
    "assessed is an error, never a pass.",
)
@click.option(
    "--summary-md",
    "summary_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write a Markdown summary here for a CI job page ($GITHUB_STEP_SUMMARY): the verdict, "
    "the missions, their skills and tasks, links to their HTML reports.",
)
@fail_on_option("any mission (one that could not be read reaches unknown)")
@max_memory_option()
@types_option()
@db_options()
@click.option("-q", "--quiet", is_flag=True, help="No progress lines on stderr.")
def batch(
    paths: tuple[Path, ...],
    out_dir: Path,
    jobs: int | None,
    profile_path: Path | None,
    assignments: tuple[str, ...],
    overrides_path: Path | None,
    junit_path: Path | None,
    summary_path: Path | None,
    fail_on: frozenset[str] | None,
    resume: bool,
    scheduler: str | None,
    types_paths: tuple[Path, ...],
    db_path: Path | None,
    robot: str | None,
    quiet: bool,
) -> None:
    """Audit every recording in PATHS (files, bag directories, or folders to search).

    Writes <mission>.json and <mission>.html per mission into the output folder, with
    fleet.csv, fleet_primitives.csv, fleet_occurrence.csv (and Parquet copies with pyarrow) and
    index.html. A recording that cannot be read is listed with its error. The exit code is 1
    when any mission reaches --fail-on, else 3 when any mission could not be assessed, else 0.
    """
    from safety_audit.batch import find_missions, run_batch  # noqa: PLC0415 - keeps --help light
    from safety_audit.readers import max_memory  # noqa: PLC0415

    if scheduler is not None and jobs is not None:
        raise fail("--jobs sets local processes; with --scheduler the cluster decides", EXIT_USAGE)
    missions = find_missions(paths)
    if not missions:
        shown = ", ".join(str(p) for p in paths[:3]) + (" ..." if len(paths) > 3 else "")
        raise fail(f"no recording (*.mcap, *.bag, bag directory) found in {shown}", EXIT_USAGE)

    def progress(line: str) -> None:
        if not quiet:
            click.echo(f"safety-audit: {printable(one_line(line))}", err=True)

    try:
        profile_file = profile_path if profile_path is not None and profile_path.is_file() else None
        inputs = (*(Path(m.path) for m in missions), profile_file, overrides_path)
        ci_files = [("--junit", junit_path), ("--summary-md", summary_path), ("--db", db_path)]
        check_outputs([*_batch_outputs(out_dir, missions), *ci_files], inputs)
        overrides = read_overrides(assignments, overrides_path)
        record: Callable[[Mapping[str, Any]], None] | None = None
        if db_path is not None or robot is not None:  # before any audit: a refused database
            from safety_audit.cli.fleet import check_db_option, recorder  # noqa: PLC0415

            check_db_option(db_path, robot)  # fails at once
            record = recorder(db_path, robot, overrides)
        profile = load_overridden_profile(profile_path, overrides)
        from safety_audit.reports import run_time  # noqa: PLC0415 - keeps --help light

        run_time()  # a malformed SOURCE_DATE_EPOCH fails once here, not in every mission
        user_types = load_types_option(types_paths, profile)  # read once, sent to the workers
        result = run_batch(
            paths,
            out_dir,
            profile,
            jobs=jobs,
            resume=resume,
            scheduler=scheduler,
            progress=progress,
            max_memory_bytes=max_memory(),  # --max-memory: workers are other processes
            types=user_types,
            on_result=record,
        )
        _write_ci(result.suites, junit_path, summary_path, fail_on or frozenset())
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:  # the output folder could not be made or written
        where = err.filename or out_dir
        raise fail(f"{where}: could not write: {err.strerror or err}", EXIT_WRITE) from None
    rows = result.rows
    aborted = sum(1 for r in rows if r.aborted)
    say(
        f"{len(rows)} mission(s): {aborted} would have aborted, {len(result.failed)} not "
        f"assessed, {len(result.resumed)} up to date"
    )
    for row in result.failed:
        say(f"  {row.status}: {one_line(row.error or '')}")
    say(f"  summary: {name(out_dir / 'index.html')}")
    for label, path in (("junit", junit_path), ("summary-md", summary_path)):
        if path is not None:
            say(f"  {label}: {name(path)}")
    if not result.parquet:
        from safety_audit.reports import PARQUET_HINT  # noqa: PLC0415

        click.echo(f"safety-audit: {PARQUET_HINT} (the CSV files are written)", err=True)
    reaching = [r for r in rows if _row_reached(r, fail_on or ())]
    if reaching:
        shown = ", ".join(printable(r.mission) for r in reaching[:5])
        more = f" and {len(reaching) - 5} more" if len(reaching) > 5 else ""
        click.echo(
            f"safety-audit: --fail-on {fail_on_text(fail_on or ())}: reached by "
            f"{len(reaching)} mission(s): {shown}{more}",
            err=True,
        )
        raise click.exceptions.Exit(EXIT_FINDING)
    if result.failed:
        raise click.exceptions.Exit(EXIT_UNASSESSABLE)
    raise click.exceptions.Exit(EXIT_OK)


_FLEET_TABLES = ("fleet", "fleet_primitives", "fleet_occurrence")
_FLEET_FILES = ("index.html", *(f"{t}.{e}" for t in _FLEET_TABLES for e in ("csv", "parquet")))
"""The summary files a batch writes into its folder."""


def _batch_outputs(out_dir: Path, missions: Sequence[Mission]) -> list[tuple[str, Path | None]]:
    """The output folder and every file a batch writes there, for `check_outputs`."""
    pairs: list[tuple[str, Path | None]] = [("-o/--output", out_dir)]
    pairs += [("-o/--output", out_dir / f) for f in _FLEET_FILES]
    for mission in missions:
        pairs += [("-o/--output", out_dir / f"{mission.name}.{ext}") for ext in ("json", "html")]
    return pairs


def _write_ci(
    suites: Sequence[CiSuite],
    junit_path: Path | None,
    summary_path: Path | None,
    fail_on: frozenset[str],
) -> None:
    """The CI files asked for: a suite per mission in JUnit XML, the Markdown summary."""
    if junit_path is not None:
        from safety_audit.reports import write_junit  # noqa: PLC0415

        write_junit(suites, junit_path, fail_on)
    if summary_path is not None:
        from safety_audit.reports import write_summary_md  # noqa: PLC0415

        write_summary_md(suites, summary_path, fail_on, title="safety-audit batch")


def _row_reached(row: MissionRow, tokens: frozenset[str] | tuple[()]) -> frozenset[str]:
    """The --fail-on tokens one mission reaches; one that was not read reaches unknown."""
    if not tokens:
        return frozenset()
    return reached_by(
        tokens,
        aborted=row.aborted is True,
        worst=row.worst_level,
        complete=row.status == "ok" and row.assessable is True,
    )
