"""``safety-audit replay``: a recording under changed profile values, against the baseline."""

from __future__ import annotations

import warnings
from pathlib import Path

import click

from safety_audit._cli_common import EXIT_UNASSESSABLE, error_exit, fail, one_line, profile_option
from safety_audit._cli_memory import max_memory_option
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
@click.option(
    "--json",
    "json_path",
    type=click.Path(path_type=Path, dir_okay=False),
    help="Write the comparison as JSON here.",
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
@click.option("-q", "--quiet", is_flag=True, help="No progress bar while reading.")
def replay(
    recording: Path,
    profile_path: Path | None,
    assignments: tuple[str, ...],
    json_path: Path | None,
    html_path: Path | None,
    no_cache: bool,
    quiet: bool,
) -> None:
    """Replay RECORDING with changed profile values and show where the supervisor's modes differ.

    The detectors rerun only when a changed value reaches them; a change of supervisor values
    reuses the baseline's detection, from the on-disk cache on later runs.
    """
    from safety_audit.counterfactual import (  # noqa: PLC0415 - keeps --help light
        counterfactual,
        render_replay_html,
        replay_text,
        replay_to_dict,
    )
    from safety_audit.profile import parse_override  # noqa: PLC0415
    from safety_audit.reports._json import dumps  # noqa: PLC0415

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            overrides = dict(parse_override(a) for a in assignments)
            result = counterfactual(
                recording,
                overrides,
                profile_path,
                use_disk_cache=not no_cache,
                progress=False if quiet else None,
            )
        seen: set[str] = set()
        for warning in caught:
            text = one_line(str(warning.message))
            if text not in seen:  # the baseline and the variant load the same profile
                seen.add(text)
                click.echo(f"safety-audit: warning: {text}", err=True)
        if json_path is not None:
            json_path.write_text(dumps(replay_to_dict(result)), encoding="utf-8")
        if html_path is not None:
            render_replay_html(result, html_path)
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        where = err.filename or recording
        raise fail(f"{where}: {err.strerror or err}", EXIT_UNASSESSABLE) from None
    for line in replay_text(result):
        click.echo(line)
    for label, path in (("json", json_path), ("page", html_path)):
        if path is not None:
            click.echo(f"  {label}: {click.format_filename(path)}")
    if result.baseline.verdict.nothing_assessed:
        reasons = result.baseline.verdict.not_assessed
        reason = reasons[0] if reasons else "no data"
        raise fail(f"{recording}: could not be assessed: {reason}", EXIT_UNASSESSABLE)
