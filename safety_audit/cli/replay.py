"""``safety-audit replay``: a recording under changed profile values, against the baseline."""

from __future__ import annotations

from pathlib import Path

import click

from safety_audit.cli._common import (
    EXIT_UNASSESSABLE,
    EXIT_WRITE,
    check_outputs,
    error_exit,
    fail,
    max_memory_option,
    name,
    overrides_options,
    profile_option,
    read_overrides,
    say,
    types_option,
    warnings_to_stderr,
)
from safety_audit.errors import SafetyAuditError

__all__ = ["replay"]


@click.command()
@click.argument("recording", type=click.Path(path_type=Path))
@profile_option("The baseline robot profile")
@click.option(
    "--set",
    "assignments",
    multiple=True,
    metavar="PATH=VALUE",
    help="A profile value to change, by key path (supervisor.xcrit=30, goto.p1_s=8, "
    "goto.line.occurrence=3); repeat for several. VALUE is YAML.",
)
@overrides_options(with_set=False)
@click.option(
    "--json",
    "json_path",
    type=click.Path(path_type=Path, dir_okay=False, allow_dash=True),
    help="Write the comparison as JSON here; - prints it on stdout (and the summary on stderr).",
)
@click.option(
    "-o",
    "--output",
    "html_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write the comparison as an HTML page here.",
)
@click.option(
    "--no-cache",
    is_flag=True,
    help="Neither read nor write the on-disk detection cache ($XDG_CACHE_HOME/safety-audit).",
)
@max_memory_option()
@types_option()
@click.option("-q", "--quiet", is_flag=True, help="No progress bar while reading.")
def replay(
    recording: Path,
    profile_path: Path | None,
    assignments: tuple[str, ...],
    overrides_path: Path | None,
    json_path: Path | None,
    html_path: Path | None,
    no_cache: bool,
    types_paths: tuple[Path, ...],
    quiet: bool,
) -> None:
    """Replay RECORDING with changed profile values and show where the supervisor's modes differ.

    The detectors rerun only when a changed value reaches them; a change of supervisor values
    reuses the baseline's detection, from the on-disk cache on later runs. --overrides FILE
    (the recommended.yaml that tune writes) changes its values too; --set wins over it.
    """
    from safety_audit.counterfactual import counterfactual  # noqa: PLC0415 - keeps --help light
    from safety_audit.outputs import write_text  # noqa: PLC0415
    from safety_audit.reports import (  # noqa: PLC0415
        dumps,
        render_replay_html,
        replay_text,
        replay_to_dict,
    )

    to_stdout = json_path is not None and str(json_path) == "-"
    try:
        profile_file = profile_path if profile_path is not None and profile_path.is_file() else None
        check_outputs(
            [("--json", None if to_stdout else json_path), ("-o/--output", html_path)],
            (recording, profile_file, overrides_path),
        )
        overrides = read_overrides(assignments, overrides_path)
        # The baseline and the variant load the same profile: each warning once.
        with warnings_to_stderr(once=True):
            result = counterfactual(
                recording,
                overrides,
                profile_path,
                use_disk_cache=not no_cache,
                progress=False if quiet else None,
                types=list(types_paths) or None,
            )
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        where = err.filename or recording
        raise fail(f"{where}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    try:
        if to_stdout:
            click.echo(dumps(replay_to_dict(result)), nl=False)
        elif json_path is not None:
            write_text(json_path, dumps(replay_to_dict(result)))
        if html_path is not None:
            render_replay_html(result, html_path)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        where = err.filename or html_path
        raise fail(f"{where}: could not write: {err.strerror or err}", EXIT_WRITE) from None
    for line in replay_text(result):
        say(line, err=to_stdout)
    for label, path in (("json", None if to_stdout else json_path), ("page", html_path)):
        if path is not None:
            say(f"  {label}: {name(path)}", err=to_stdout)
    if result.baseline.verdict.nothing_assessed:
        reasons = result.baseline.verdict.not_assessed
        reason = reasons[0] if reasons else "no data"
        raise fail(f"{recording}: could not be assessed: {reason}", EXIT_UNASSESSABLE)
