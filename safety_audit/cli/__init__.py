"""The ``safety-audit`` command: a thin shell over the library, with named exit codes.

One module per command (``audit``, ``info``, ``simulate``, ``profile``, ``replay``, ``batch``,
``tune``), what they share in ``_common``, and the generated reference (``docs/cli.md``) in
``reference``. The group below names each command's module in `COMMANDS` and imports it only
when that command runs or shows its help, so that ``safety-audit --help`` and a command's
start do not pay for the others. A new command: a module here, and one line in `COMMANDS`
with its one-line help (``tests/test_cli_lazy.py`` checks that line against the command).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from gettext import gettext
from typing import Any

import click

from safety_audit.cli._common import (
    EXIT_FINDING,
    EXIT_OK,
    EXIT_UNASSESSABLE,
    EXIT_USAGE,
    EXIT_WRITE,
    printable,
)

__all__ = [
    "COMMANDS",
    "EXIT_FINDING",
    "EXIT_OK",
    "EXIT_UNASSESSABLE",
    "EXIT_USAGE",
    "EXIT_WRITE",
    "LazyCommand",
    "LazyGroup",
    "cli",
    "main",
]


@dataclass(frozen=True, slots=True)
class LazyCommand:
    """A command known by where it lives, and its one-line help for the group's listing.

    Attributes:
        target: ``module:attribute`` of the `click.Command`.
        summary: The first paragraph of its help (what ``safety-audit --help`` shortens).
    """

    target: str
    summary: str

    def load(self) -> click.Command:
        """Import the command's module and return the command."""
        module_name, _, attribute = self.target.partition(":")
        command = getattr(importlib.import_module(module_name), attribute)
        if not isinstance(command, click.Command):
            msg = f"{self.target} is not a click command"
            raise TypeError(msg)
        return command

    def stand_in(self, name: str) -> click.Command:
        """A command with only the help, for the listing (never run)."""
        return click.Command(name, help=self.summary)


class LazyGroup(click.Group):
    """A click group whose commands are imported on first use (click's "lazy loading").

    A command is imported when it is resolved (run, or its own help shown); the group's help
    lists every command from its `LazyCommand.summary` without importing any.
    """

    def __init__(
        self, *args: Any, lazy_commands: Mapping[str, LazyCommand] | None = None, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        self.lazy_commands: dict[str, LazyCommand] = dict(lazy_commands or {})

    def list_commands(self, ctx: click.Context) -> list[str]:
        """Every command name, the loaded and the not yet loaded, by name."""
        return sorted({*super().list_commands(ctx), *self.lazy_commands})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        """The command ``cmd_name``, imported (and registered) on first use."""
        if cmd_name not in self.commands and cmd_name in self.lazy_commands:
            self.add_command(self.lazy_commands[cmd_name].load(), cmd_name)
        return super().get_command(ctx, cmd_name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The "Commands" section as click writes it, from the summaries of unloaded commands."""
        listed: list[tuple[str, click.Command]] = []
        for cmd_name in self.list_commands(ctx):
            command = self.commands.get(cmd_name)
            if command is None:
                lazy = self.lazy_commands.get(cmd_name)
                if lazy is None:
                    continue
                command = lazy.stand_in(cmd_name)
            if not command.hidden:
                listed.append((cmd_name, command))
        if not listed:
            return
        # As click.Group.format_commands: three times the default spacing.
        limit = formatter.width - 6 - max(len(cmd_name) for cmd_name, _ in listed)
        rows = [(cmd_name, command.get_short_help_str(limit)) for cmd_name, command in listed]
        with formatter.section(gettext("Commands")):
            formatter.write_dl(rows)


COMMANDS: dict[str, LazyCommand] = {
    "audit": LazyCommand(
        "safety_audit.cli.audit:audit",
        "Audit RECORDING (an MCAP file, a ROS 2 bag directory or a ROS 1 bag).",
    ),
    "batch": LazyCommand(
        "safety_audit.cli.batch:batch",
        "Audit every recording in PATHS (files, bag directories, or folders to search).",
    ),
    "fleet": LazyCommand(
        "safety_audit.cli.fleet:fleet",
        "Read the fleet database that audit --db and batch --db write: trends and occurrence.",
    ),
    "info": LazyCommand(
        "safety_audit.cli.info:info",
        "Show what RECORDING holds: format, duration, topics, rates, gaps and integrity.",
    ),
    "inject": LazyCommand(
        "safety_audit.cli.inject:inject",
        "Inject known faults into RECORDING and write it as a new recording, with its truth.",
    ),
    "profile": LazyCommand(
        "safety_audit.cli.profile:profile",
        "Check a robot profile, explain what its thresholds can do, and what it catches.",
    ),
    "replay": LazyCommand(
        "safety_audit.cli.replay:replay",
        "Replay RECORDING with changed profile values and show where the supervisor's modes "
        "differ.",
    ),
    "simulate": LazyCommand(
        "safety_audit.cli.simulate:simulate",
        "Simulate a Zarco mission in SCENARIO (a shipped name or a YAML file) as a recording.",
    ),
    "tune": LazyCommand(
        "safety_audit.cli.tune:tune",
        "Tune detector windows and supervisor thresholds on a CORPUS of labelled recordings.",
    ),
}
"""Every command: its name, where it lives and its one-line help."""


def _show_version(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    """``--version``, as click's ``version_option`` shows it, without importlib.metadata."""
    if not value or ctx.resilient_parsing:
        return
    from safety_audit import __version__  # noqa: PLC0415

    click.echo(f"{ctx.find_root().info_name}, version {__version__}", color=ctx.color)
    ctx.exit()


@click.group(
    cls=LazyGroup,
    lazy_commands=COMMANDS,
    context_settings={"help_option_names": ["-h", "--help"]},
)
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_show_version,
    help="Show the version and exit.",
)
def cli() -> None:
    """Audit mobile-robot recordings with the Leite-Pinto-Matos (2018) safety model."""


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code instead of exiting when ``argv`` is given.

    Without ``argv`` (the ``safety-audit`` program, ``python -m safety_audit``) the process
    ends here once the command is done (see `_exit_now`).
    """
    code = _run(argv)
    if argv is None:
        _exit_now(code)
    return code


def _run(argv: Sequence[str] | None) -> int:
    """Run the command line and return its exit code."""
    try:
        # Without standalone mode click returns an Exit's code instead of raising it.
        code = cli.main(args=list(argv) if argv is not None else None, standalone_mode=False)
    except click.exceptions.Exit as exit_:
        return int(exit_.exit_code)
    except click.ClickException as err:
        vars(err)["message"] = printable(err.message)  # an option or value may hold controls
        err.show()
        return err.exit_code
    except click.exceptions.Abort:
        click.echo("Aborted!", err=True)
        return 1
    return code if isinstance(code, int) else EXIT_OK


def _exit_now(code: int) -> None:
    """End the process with ``code`` at once, without the interpreter's teardown.

    After an audit the interpreter would spend longer freeing the recording's arrays and
    unloading pandas and numpy one object at a time than some commands take to run (0.3 s of
    ``audit --json`` on a 1-hour mission). Every output is written, renamed into place and
    closed by then; the standard streams are flushed and the exit handlers run (temporary
    folders, multiprocessing's helpers) before the process ends. Returns, for the normal exit,
    when a stream cannot be flushed (a closed pipe: the interpreter reports it as it always
    does) or a thread that is not a daemon still runs.
    """
    import atexit  # noqa: PLC0415 - only on the way out
    import os  # noqa: PLC0415
    import sys  # noqa: PLC0415
    import threading  # noqa: PLC0415

    main_thread = threading.main_thread()
    if any(t is not main_thread and not t.daemon for t in threading.enumerate()):
        return
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):
        return
    atexit._run_exitfuncs()  # what the interpreter's own exit runs first
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):
        return
    os._exit(code if 0 <= code <= 255 else 1)
