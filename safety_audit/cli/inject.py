"""``safety-audit inject``: known faults written into a copy of a real recording."""

from __future__ import annotations

from pathlib import Path

import click

from safety_audit.cli._common import (
    EXIT_UNASSESSABLE,
    error_exit,
    fail,
    name,
    profile_option,
    say,
    types_option,
    warnings_to_stderr,
)
from safety_audit.errors import SafetyAuditError

__all__ = ["inject"]

_SPEC_HELP = (
    "A fault, SIGNAL[.FIELD]:KIND@START+DURATION[:PARAM...], times in seconds from the "
    "recording's first message: gps1:dropout@30+20, thrust_fb.right:scale@50+40:0.45. "
    "KIND: dropout, stale, stuck[:V], bias:B[:ramp], scale:G, noise:SIGMA, jump:STEP, "
    "invalid[:V], delay:S, clock_jump:S, reorder:S. SIGNAL and FIELD are the profile's. "
    "Repeatable; see docs/inject.md."
)


@click.command()
@click.argument("recording", type=click.Path(path_type=Path))
@click.option(
    "-o",
    "--output",
    "output",
    required=True,
    type=click.Path(path_type=Path),
    help="The new recording, in RECORDING's format (a ROS 2 bag: a directory that must not "
    "exist); its truth goes beside it (x.truth.csv for x.mcap), the label CSV tune --truth "
    "reads.",
)
@click.option("--fault", "faults", multiple=True, metavar="SPEC", help=_SPEC_HELP)
@click.option(
    "--plan",
    "plan_path",
    type=click.Path(path_type=Path),
    help="A YAML file of faults (faults: [SPEC, ...], optional seed: N), added after --fault.",
)
@profile_option("The profile whose signals the faults name")
@click.option(
    "--seed",
    type=click.IntRange(min=0),
    default=None,
    help="Seed of noise and reorder draws [default: the plan's seed, else 0].",
)
@types_option()
def inject(
    recording: Path,
    output: Path,
    faults: tuple[str, ...],
    plan_path: Path | None,
    profile_path: Path | None,
    seed: int | None,
    types_paths: tuple[Path, ...],
) -> None:
    """Inject known faults into RECORDING and write it as a new recording, with its truth."""
    from safety_audit.cli._common import (  # noqa: PLC0415 - keeps --help light
        check_outputs,
        load_types_option,
    )
    from safety_audit.inject import inject as run_inject  # noqa: PLC0415
    from safety_audit.inject import parse_faults, read_plan, truth_path  # noqa: PLC0415
    from safety_audit.profile import load_profile  # noqa: PLC0415

    try:
        specs = list(parse_faults(faults))
        plan_seed = None
        if plan_path is not None:
            plan = read_plan(plan_path)
            specs.extend(plan.faults)
            plan_seed = plan.seed
        profile_file = profile_path if profile_path is not None and profile_path.is_file() else None
        inputs = [recording, *(p for p in (plan_path, profile_file) if p is not None)]
        check_outputs([("-o/--output", output), ("truth", truth_path(output))], inputs)
        with warnings_to_stderr():
            profile = load_profile(profile_path)
            types = load_types_option(types_paths, profile)
            result = run_inject(
                recording,
                output,
                specs,
                profile,
                seed=seed if seed is not None else (plan_seed or 0),
                types=types,
            )
    except SafetyAuditError as err:
        raise error_exit(err) from None
    except OSError as err:
        raise fail(
            f"{err.filename or recording}: {err.strerror or err}", EXIT_UNASSESSABLE
        ) from None
    changed = sum(result.changed)
    say(
        f"injected {len(result.faults)} fault(s) into {name(recording)} ({result.format}, "
        f"{changed} message(s) changed or removed): {name(result.output)}, "
        f"truth {name(result.truth)}"
    )
    if result.unseen:
        say(
            f"safety-audit: note: no primitive of profile {profile.name} reads "
            f"{', '.join(result.unseen)}: the truth labels those faults none (not expected to "
            "be raised)",
            err=True,
        )
