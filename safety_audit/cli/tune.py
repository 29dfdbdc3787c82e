"""``safety-audit tune``: thresholds and occurrence levels from a labelled corpus."""

from __future__ import annotations

from pathlib import Path

import click

from safety_audit.cli._common import (
    EXIT_UNASSESSABLE,
    EXIT_WRITE,
    check_outputs,
    error_exit,
    fail,
    name,
    one_line,
    profile_option,
    say,
    types_option,
    warnings_to_stderr,
)
from safety_audit.errors import SafetyAuditError

__all__ = ["tune"]

_TUNE_FILES = ("tune.html", "tuning.json", "recommended.yaml")
"""What tune writes into its folder."""


@click.command()
@click.argument("corpus", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--truth",
    "truths",
    multiple=True,
    required=True,
    type=click.Path(path_type=Path),
    help="Labels: a simulator truth (<recording>.truth.json), a label CSV (recording, target, "
    "start_s, end_s[, persistence, source, note]) or a folder of truth files. Repeatable.",
)
@profile_option("The profile to tune")
@click.option(
    "--set",
    "assignments",
    multiple=True,
    metavar="PATH=VALUE",
    help="Start from this profile value (supervisor.xcrit=30, goto.p1_s=6). Repeatable.",
)
@click.option(
    "--sweep",
    "sweeps",
    multiple=True,
    metavar="PATH=V1,V2,...",
    help="Sweep this profile value over these values (supervisor.xcrit=16,20,24). Repeatable; "
    "given, only these are swept, instead of the default grid of P1, P2, a_max, heal_s, "
    "Xcrit, Ycrit, Zmin and W.",
)
@click.option(
    "--objective",
    default=None,
    metavar="METRIC,...",
    help="Metrics to minimise, in order [default: wrong_aborts,missed_aborts,missed_faults,"
    "false_alarms_per_h,delay_s].",
)
@click.option(
    "-o",
    "--output",
    "out_dir",
    required=True,
    type=click.Path(path_type=Path, file_okay=False),
    help="Write tune.html, tuning.json and recommended.yaml into this directory.",
)
@types_option()
def tune(
    corpus: tuple[Path, ...],
    truths: tuple[Path, ...],
    profile_path: Path | None,
    assignments: tuple[str, ...],
    sweeps: tuple[str, ...],
    objective: str | None,
    out_dir: Path,
    types_paths: tuple[Path, ...],
) -> None:
    """Tune detector windows and supervisor thresholds on a CORPUS of labelled recordings."""
    from safety_audit.profile import parse_override  # noqa: PLC0415 - keeps --help light
    from safety_audit.reports import write_tuning_outputs  # noqa: PLC0415
    from safety_audit.tuning import (  # noqa: PLC0415
        DEFAULT_OBJECTIVE,
        parse_objective,
    )
    from safety_audit.tuning import tune as run_tune  # noqa: PLC0415

    try:
        profile_file = profile_path if profile_path is not None and profile_path.is_file() else None
        check_outputs(
            [("-o/--output", out_dir)] + [("-o/--output", out_dir / f) for f in _TUNE_FILES],
            # A folder that is searched is no input of its own: the tuning may go inside it.
            [p for p in (*corpus, *truths) if p.is_file() or (p / "metadata.yaml").is_file()]
            + ([profile_file] if profile_file is not None else []),
        )
        overrides = dict(parse_override(a) for a in assignments)
        goal = parse_objective(objective) if objective is not None else DEFAULT_OBJECTIVE
        with warnings_to_stderr():
            result = run_tune(
                list(corpus),
                list(truths),
                profile_path,
                overrides=overrides,
                sweeps=sweeps,
                objective=goal,
                types=list(types_paths) or None,
            )
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        raise fail(f"{err.filename or out_dir}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    try:
        paths = write_tuning_outputs(result, out_dir)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:  # the folder could not be made
        where = err.filename or out_dir
        raise fail(f"{where}: could not write: {err.strerror or err}", EXIT_WRITE) from None
    for skipped in result.corpus.skipped:
        say(f"safety-audit: skipped {name(skipped.path)}: {one_line(skipped.reason)}", err=True)
    m = result.recommended_point.metrics
    labelled = len(result.corpus.labelled)
    say(
        f"tuned {result.profile.name} on {labelled} labelled recording(s) of "
        f"{len(result.corpus.missions)} read; {result.variants} variant(s), "
        f"{result.detection_runs} detector run(s)"
    )
    changed = result.changed
    if changed:
        for p in changed:
            say(f"  {p.key}: {p.base:g} -> {result.recommended[p.key]:g}")
    else:
        click.echo("  no swept value changes: the profile's values are best on this corpus")
    if m is not None:
        click.echo(
            f"  with it: {m.wrong_aborts} wrong abort(s), {m.missed_aborts} missed abort(s), "
            f"{m.missed_faults} of {m.labels} fault(s) missed, "
            f"{m.false_alarms_per_h:.2f} false alarm(s)/h"
        )
    for label, path in (("report", "report"), ("json", "json"), ("overlay", "overlay")):
        say(f"  {label}: {name(paths[path])}")
