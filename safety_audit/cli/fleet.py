"""``safety-audit fleet``: the fleet database's history (``report``) and occurrence levels.

Also what ``audit --db`` and ``batch --db`` (the options are ``_common.db_options``) call to
record each audit in the database: `check_db_option` before any audit, `record_doc` (or a
batch's `recorder`) after each; those commands import this module only when ``--db`` is given.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from safety_audit.cli._common import (
    EXIT_USAGE,
    EXIT_WRITE,
    check_outputs,
    error_exit,
    fail,
    name,
    printable,
    profile_option,
    say,
    warnings_to_stderr,
)
from safety_audit.errors import SafetyAuditError

if TYPE_CHECKING:
    from safety_audit.fleet import FleetOccurrence

__all__ = ["check_db_option", "fleet", "record_doc", "recorder"]

ROBOT_CHARS = 200
"""Most characters of ``--robot``."""


def check_db_option(db_path: Path | None, robot: str | None) -> None:
    """Before any audit: refuse a database that cannot take the records (one line, exit 2/3).

    Raises:
        click.exceptions.Exit: It cannot, or ``--robot`` is given without ``--db`` or is empty.
    """
    if robot is not None and db_path is None:
        raise fail("--robot names the robot in the fleet database: give --db too", EXIT_USAGE)
    if robot is not None and (not robot.strip() or len(robot) > ROBOT_CHARS):
        raise fail(f"--robot must be 1 to {ROBOT_CHARS} characters", EXIT_USAGE)
    if db_path is None:
        return
    from safety_audit.fleet import check_db  # noqa: PLC0415 - keeps --help light

    try:
        check_db(db_path)
    except SafetyAuditError as err:
        raise error_exit(err) from None


def record_doc(
    db_path: Path,
    docs: list[Mapping[str, Any]],
    robot: str | None,
    overrides: Mapping[str, object],
) -> None:
    """Record audits' JSON results in the database (the driver's one writer).

    Raises:
        click.exceptions.Exit: The database refused, stayed locked or could not be written.
    """
    from safety_audit.fleet import record_audits, record_of  # noqa: PLC0415

    try:
        records = [record_of(d, robot=robot, overrides=overrides) for d in docs]
        record_audits(db_path, records)
    except SafetyAuditError as err:
        raise error_exit(err) from None


def recorder(
    db_path: Path | None, robot: str | None, overrides: Mapping[str, object]
) -> Callable[[Mapping[str, Any]], None] | None:
    """What ``batch --db`` calls with each mission's result, in the driver (None: no --db)."""
    if db_path is None:
        return None

    def record(doc: Mapping[str, Any]) -> None:
        record_doc(db_path, [doc], robot, overrides)

    return record


@click.group()
def fleet() -> None:
    """Read the fleet database that audit --db and batch --db write: trends and occurrence."""


@fleet.command()
@click.argument("database", type=click.Path(path_type=Path, dir_okay=False))
@click.option(
    "-o",
    "--output",
    "out_path",
    type=click.Path(path_type=Path, dir_okay=False, allow_dash=True),
    help="Write the report here (HTML, or JSON with --format json; - or none prints JSON).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["html", "json"]),
    default="html",
    show_default=True,
    help="The report's format.",
)
@click.option(
    "--by",
    type=click.Choice(["week", "mission"]),
    default="week",
    show_default=True,
    help="Group each rate series by the ISO week of the recording's start, or per mission.",
)
@click.option(
    "--recent",
    type=click.IntRange(min=1),
    help="Missions in each history's recent window, tested against the missions before it "
    "[default: a quarter of them, at least one].",
)
@click.option(
    "--alpha",
    type=click.FloatRange(min=0.0, max=1.0, min_open=True, max_open=True),
    default=0.01,
    show_default=True,
    help="Significance level of a change flag (the Poisson rate test's p-value below it).",
)
def report(
    database: Path,
    out_path: Path | None,
    fmt: str,
    by: str,
    recent: int | None,
    alpha: float,
) -> None:
    """Report the fleet DATABASE's history: rates per robot and primitive, and change flags.

    Episodes per hour of assessed skill time, per robot, primitive and configuration (tool
    version and profile), over time; abort and Fault Mode rates; the worst missions; and the
    rates that depart from their own history (a recent window against the missions before it,
    and each configuration against the one before it), with the counts behind each flag.
    """
    if fmt == "html" and (out_path is None or str(out_path) == "-"):
        raise fail("--format html needs -o FILE (JSON can go to stdout)", EXIT_USAGE)
    to_stdout = out_path is None or str(out_path) == "-"
    try:
        if not to_stdout:
            check_outputs([("-o/--output", out_path)], [database])
        from safety_audit.fleet import fleet_history  # noqa: PLC0415

        history = fleet_history(database, by=by, recent=recent, alpha=alpha)
        if fmt == "json":
            from safety_audit.reports import dumps, fleet_history_to_dict  # noqa: PLC0415

            text = dumps(fleet_history_to_dict(history))
            if to_stdout:
                click.echo(text, nl=False)
            else:
                from safety_audit.outputs import write_text  # noqa: PLC0415

                assert out_path is not None
                write_text(out_path, text)
        else:
            from safety_audit.reports import render_fleet_history_html  # noqa: PLC0415

            assert out_path is not None
            render_fleet_history_html(history, out_path)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        raise fail(f"{err.filename or out_path}: {err.strerror or err}", EXIT_WRITE) from None
    flags = history.flags
    on_err = to_stdout
    say(
        f"{history.audits} audit(s), {len(history.configs)} configuration(s), "
        f"{len(flags)} change flag(s)"
        + (
            "" if history.tests_made else " (no change test could be made: the history cannot tell)"
        ),
        err=on_err,
    )
    for robot_name, primitive, test in flags[:10]:
        say(
            f"  changed: {printable(robot_name)} {printable(primitive)}: "
            f"{printable(test.baseline)} -> {printable(test.recent)}: "
            f"{test.baseline_episodes} in {test.baseline_h:.3f} h -> {test.recent_episodes} in "
            f"{test.recent_h:.3f} h (p = {test.p_value:.2g})",
            err=on_err,
        )
    if len(flags) > 10:
        say(f"  ... and {len(flags) - 10} more (see the report)", err=on_err)
    if not to_stdout:
        assert out_path is not None
        say(f"  report: {name(out_path)}", err=on_err)


@fleet.command()
@click.argument("database", type=click.Path(path_type=Path, dir_okay=False))
@profile_option("The profile whose primitives and model.occurrence_rates_per_h are used")
@click.option("--robot", metavar="NAME", help="Only this robot's missions [default: all].")
@click.option(
    "-o",
    "--output",
    "out_path",
    type=click.Path(path_type=Path, dir_okay=False, allow_dash=True),
    help="Write the overlay here [default: stdout].",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["yaml", "json"]),
    default="yaml",
    show_default=True,
    help="yaml: the overlay --overrides reads, the counts in comments; json: the counts.",
)
def occurrence(
    database: Path,
    profile_path: Path | None,
    robot: str | None,
    out_path: Path | None,
    fmt: str,
) -> None:
    """Give the occurrence level each primitive's fleet history supports, as an overlay.

    Each primitive's episodes pooled over the fleet's recordings (each once: its latest audit
    under this profile, else under any),
    per hour of assessed skill time (running time less UNKNOWN time), mapped onto the levels by
    the profile's model.occurrence_rates_per_h. The YAML is an overrides file: audit --overrides
    reads it.
    """
    to_stdout = out_path is None or str(out_path) == "-"
    try:
        if not to_stdout:
            check_outputs([("-o/--output", out_path)], [database, profile_path])
        from safety_audit.fleet import fleet_occurrence, overlay_yaml  # noqa: PLC0415
        from safety_audit.profile import load_profile  # noqa: PLC0415

        with warnings_to_stderr():
            profile = load_profile(profile_path)
        result = fleet_occurrence(database, profile, robot=robot)
        text = overlay_yaml(result) if fmt == "yaml" else _occurrence_json(result)
        if to_stdout:
            click.echo(text, nl=False)
        else:
            from safety_audit.outputs import write_text  # noqa: PLC0415

            assert out_path is not None
            write_text(out_path, text)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        raise fail(f"{err.filename or out_path}: {err.strerror or err}", EXIT_WRITE) from None
    if not to_stdout:
        assert out_path is not None
        levels = sum(1 for r in result.rows if r.level is not None)
        say(f"{result.recordings} recording(s): {levels} occurrence level(s) in {name(out_path)}")


def _occurrence_json(result: FleetOccurrence) -> str:
    doc = {
        "schema": "safety-audit/fleet-occurrence",
        "schema_version": 1,
        "database": result.database,
        "profile": result.profile,
        "profile_sha256": result.profile_sha256,
        "same_profile": result.same_profile,
        "occurrence_rates_per_h": list(result.bounds),
        "robot": result.robot,
        "recordings": result.recordings,
        "primitives": [
            {
                "skill": r.skill,
                "primitive": r.primitive,
                "missions": r.missions,
                "episodes": r.episodes,
                "skill_h": r.skill_h,
                "unknown_h": r.unknown_h,
                "assessed_h": r.assessed_h,
                "rate_per_h": r.rate_per_h,
                "declared": r.declared.name,
                "level": None if r.level is None else r.level.name,
            }
            for r in result.rows
        ],
        "overlay": result.overlay,
    }
    return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
