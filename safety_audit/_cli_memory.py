"""The ``--max-memory SIZE`` option of the commands that read recordings."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import click

__all__ = ["max_memory_option"]

_F = TypeVar("_F", bound=Callable[..., object])

HELP = (
    "Memory budget for reading recordings: bytes, or a number with K, M, G or T (512M, 2G); "
    "1G by default, sized for a 4-hour mission. One decompressed chunk or message may take "
    "an eighth of it; a larger one is skipped as damage and reported."
)


def _enter_budget(ctx: click.Context, _param: click.Parameter, value: str | None) -> None:
    """Put the budget in force for the rest of the command (until its context closes)."""
    from safety_audit.errors import ConfigError  # noqa: PLC0415 - keeps --help light
    from safety_audit.readers._decode import memory_budget, parse_size  # noqa: PLC0415

    if value is None:
        return
    try:
        size = parse_size(value)
    except ConfigError as err:
        raise click.BadParameter(str(err).removeprefix("--max-memory: ")) from None
    ctx.with_resource(memory_budget(size))


def max_memory_option() -> Callable[[_F], _F]:
    """The ``--max-memory SIZE`` option; its budget is in force while the command runs."""
    return click.option(
        "--max-memory",
        metavar="SIZE",
        callback=_enter_budget,
        expose_value=False,
        help=HELP,
    )
