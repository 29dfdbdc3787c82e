"""What every ``safety-audit`` command shares: the exit codes, the one-line error, the gate.

Also the one way a command shows the library's warnings (`warnings_to_stderr`), and the
options several commands take (``--profile``, ``--set``/``--overrides``, ``--fail-on``,
``--max-memory``, ``--types``).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import click

from safety_audit.errors import ConfigError, OutputError, SafetyAuditError, one_line

if TYPE_CHECKING:
    from safety_audit.pipeline import Verdict
    from safety_audit.profile import Profile
    from safety_audit.readers import UserTypes

_F = TypeVar("_F", bound=Callable[..., object])

__all__ = [
    "DOCS",
    "EXIT_FINDING",
    "EXIT_OK",
    "EXIT_UNASSESSABLE",
    "EXIT_USAGE",
    "EXIT_WRITE",
    "FAIL_ON_TOKENS",
    "LEVELS",
    "check_outputs",
    "echo_warnings",
    "error_exit",
    "exit_code",
    "fail",
    "fail_on_option",
    "fail_on_text",
    "gate_reached",
    "load_overridden_profile",
    "load_types_option",
    "max_memory_option",
    "name",
    "one_line",
    "overrides_options",
    "parse_fail_on",
    "printable",
    "profile_option",
    "reached_by",
    "read_overrides",
    "say",
    "shipped_profile_names",
    "types_option",
    "warnings_to_stderr",
]

EXIT_OK = 0
"""The audit ran and nothing reached ``--fail-on``."""
EXIT_FINDING = 1
"""A finding reached ``--fail-on`` (for example: the supervisor would have aborted)."""
EXIT_USAGE = 2
"""Usage or profile error (click's own convention), or an output that would overwrite an input."""
EXIT_UNASSESSABLE = 3
"""The recording could not be assessed: unreadable, or nothing in it could be scored."""
EXIT_WRITE = 4
"""An output could not be written (a full disk, a read-only folder); the line names it."""

LEVELS = ("HIGH", "MEDIUM", "WEAK", "SERIOUS", "FATAL")
FAIL_ON_TOKENS = ("abort", *(level.lower() for level in LEVELS), "unknown")
"""What ``--fail-on`` takes, comma-separated."""
DOCS = "docs/errors.md#"

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def printable(text: str) -> str:
    r"""Text safe for a terminal: every control or invisible formatting character escaped.

    C0 and C1 controls, ESC, DEL, bidirectional overrides and isolates (U+202E, U+2066, ...),
    line separators and undecodable bytes of a file name (surrogates) become Python-style
    escapes (``\x1b``, ``\n``, ``\u202e``), so that a file, topic or log string cannot move
    the cursor, recolour the terminal or reorder what it shows.
    """
    if text.isprintable():
        return text
    out: list[str] = []
    for ch in text:
        if ch.isprintable():
            out.append(ch)
        elif ch in _NAMED:
            out.append(_NAMED[ch])
        else:
            code = ord(ch)
            out.append(
                f"\\x{code:02x}"
                if code < 0x100
                else f"\\u{code:04x}"
                if code < 0x10000
                else f"\\U{code:08x}"
            )
    return "".join(out)


def name(path: Path | str) -> str:
    """A file name as a terminal line shows it (``click.format_filename``, then escaped)."""
    return printable(click.format_filename(path))


def say(message: str, *, err: bool = False) -> None:
    """Echo one line of the summary (stdout, or stderr with ``err``), control characters escaped.

    The message is one line already (a file name in it has its newlines escaped by `name`);
    any other control character is escaped here.
    """
    click.echo(printable(message), err=err)


def fail(message: str, code: int) -> click.exceptions.Exit:
    """Print one line to stderr and return the exit to raise (control characters escaped)."""
    click.echo(f"safety-audit: {printable(one_line(message))}", err=True)
    return click.exceptions.Exit(code)


def error_exit(err: SafetyAuditError) -> click.exceptions.Exit:
    """The one line and exit code of a library error.

    2 for a profile or usage error (and an output that would overwrite an input), 4 for an
    output that could not be written, else 3.
    """
    if isinstance(err, OutputError):
        code = EXIT_USAGE if err.usage else EXIT_WRITE
    elif isinstance(err, ConfigError):
        code = EXIT_USAGE
    else:
        code = EXIT_UNASSESSABLE
    return fail(f"{err} (see {DOCS}{err.slug})", code)


def echo_warnings(
    caught: Iterable[warnings.WarningMessage], *, seen: set[str] | None = None
) -> None:
    """Print each caught warning as one escaped line on stderr (each text once with ``seen``)."""
    for warning in caught:
        text = one_line(str(warning.message))
        if seen is not None:
            if text in seen:
                continue
            seen.add(text)
        click.echo(f"safety-audit: warning: {printable(text)}", err=True)


@contextmanager
def warnings_to_stderr(*, once: bool = False) -> Iterator[None]:
    """Record every warning raised inside, then print each as one escaped line on stderr.

    The one place a command shows the library's warnings (`echo_warnings`). When the block
    raises, nothing is printed: the error line is what the user needs. With ``once``, a text
    warned several times (a baseline and a variant loading the same profile) is printed once.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    echo_warnings(caught, seen=set() if once else None)


def shipped_profile_names() -> tuple[str, ...]:
    """The shipped profiles' names, as `safety_audit.profile.shipped_profiles` lists them.

    Listed here from the package's ``profiles`` folder, so that a command's ``--help`` does not
    import the profile package (its YAML reader and validators: most of the help's start-up).
    """
    folder = Path(__file__).resolve().parents[1] / "profiles"
    return tuple(sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml")))


def profile_option(what: str) -> Callable[[_F], _F]:
    """The ``--profile`` option every command takes, into ``profile_path``: ``what`` it is for."""
    shipped = ", ".join(shipped_profile_names())
    return click.option(
        "--profile",
        "profile_path",
        type=click.Path(path_type=Path),
        help=f"{what}: a YAML file, or a shipped profile's name ({shipped}); zarco by default.",
    )


# --- --fail-on -----------------------------------------------------------------------------------


def parse_fail_on(value: str) -> frozenset[str]:
    """The tokens of a ``--fail-on`` value: ``abort``, a level, ``unknown``, comma-separated.

    Raises:
        ConfigError: A token is none of these (the message names it), or none is given.
    """
    tokens = [t.strip().lower() for t in value.split(",")]
    for token in tokens:
        if token not in FAIL_ON_TOKENS:
            shown = printable(repr(token)) if token else "an empty item"
            msg = f"--fail-on: {shown} is not one of {', '.join(FAIL_ON_TOKENS)}"
            raise ConfigError(msg)
    return frozenset(tokens)


def _fail_on_callback(
    _ctx: click.Context, _param: click.Parameter, value: str | None
) -> frozenset[str] | None:
    if value is None:
        return None
    try:
        return parse_fail_on(value)
    except ConfigError as err:
        raise click.BadParameter(str(err).removeprefix("--fail-on: ")) from None


def fail_on_option(subject: str) -> Callable[[_F], _F]:
    """The ``--fail-on`` option, into ``fail_on`` (a frozenset of tokens, or None)."""
    return click.option(
        "--fail-on",
        "fail_on",
        callback=_fail_on_callback,
        metavar="LEVEL|abort|unknown,...",
        help=f"Exit 1 when {subject} reaches any of these: abort (the supervisor would have "
        "aborted), a level high|medium|weak|serious|fatal (the worst level is that or worse; "
        "UNKNOWN reaches every level), unknown (not fully assessable: an UNKNOWN interval, data "
        "lost from the file, or nothing assessed). The CI gate: abort,unknown.",
    )


def gate_reached(verdict: Verdict, tokens: Iterable[str]) -> frozenset[str]:
    """The ``--fail-on`` tokens a verdict reaches (empty: the gate passes).

    ``abort``: the supervisor would have aborted. A level: the worst level is that level or
    worse, or is UNKNOWN (missing data is not safety). ``unknown``: the recording was not fully
    assessable (an UNKNOWN interval, a lossy file or missing topic, no skill run found, nothing
    assessed) or its worst level is UNKNOWN.
    """
    worst = verdict.worst_level
    return reached_by(
        tokens,
        aborted=verdict.aborted,
        worst=None if worst is None else worst.name,
        complete=verdict.assessable and not verdict.nothing_assessed,
    )


def reached_by(
    tokens: Iterable[str], *, aborted: bool, worst: str | None, complete: bool
) -> frozenset[str]:
    """The ``--fail-on`` tokens reached by an outcome (see `gate_reached`).

    Args:
        tokens: ``abort``, level names (any case) and ``unknown``.
        aborted: The supervisor would have aborted.
        worst: The worst level's name; None (or ``UNKNOWN``) when it is not known.
        complete: Everything was assessed (False for a mission that could not be read).
    """
    known = worst if worst in LEVELS else None
    reached: set[str] = set()
    for token in tokens:
        if token == "abort":
            hit = aborted
        elif token == "unknown":
            hit = known is None or not complete
        else:
            hit = known is None or LEVELS.index(known) >= LEVELS.index(token.upper())
        if hit:
            reached.add(token)
    return frozenset(reached)


def exit_code(verdict: Verdict, tokens: Iterable[str]) -> int:
    """The exit code of an audit's verdict under ``--fail-on``.

    1 when a token is reached (even when nothing was assessed: the gate was asked about
    exactly that), else 3 when nothing could be assessed, else 0.
    """
    if gate_reached(verdict, tokens):
        return EXIT_FINDING
    return EXIT_UNASSESSABLE if verdict.nothing_assessed else EXIT_OK


def fail_on_text(tokens: Iterable[str]) -> str:
    """A token set as the user typed it, in the documented order."""
    chosen = set(tokens)
    return ",".join(t for t in FAIL_ON_TOKENS if t in chosen)


# --- --set and --overrides ----------------------------------------------------------------------


def overrides_options(*, with_set: bool = True) -> Callable[[_F], _F]:
    """``--set PATH=VALUE`` (into ``assignments``) and ``--overrides FILE`` (``overrides_path``)."""

    def decorate(func: _F) -> _F:
        func = click.option(
            "--overrides",
            "overrides_path",
            type=click.Path(path_type=Path, dir_okay=False),
            help="A YAML mapping of profile key paths to values to set (the recommended.yaml "
            "that tune writes); --set values win over it.",
        )(func)
        if with_set:
            func = click.option(
                "--set",
                "assignments",
                multiple=True,
                metavar="PATH=VALUE",
                help="A profile value to set, by key path (supervisor.xcrit=30, goto.p1_s=8, "
                "goto.line.occurrence=3); repeat for several. VALUE is YAML.",
            )(func)
        return func

    return decorate


def read_overrides(assignments: Sequence[str], overrides_path: Path | None) -> dict[str, object]:
    """The overrides ``--overrides FILE`` and ``--set`` give, ``--set`` last (it wins).

    The file is read by :func:`safety_audit.profile.read_overrides`, bounded and hardened as a
    profile is.

    Raises:
        ConfigError: The file cannot be read, is not YAML or not a mapping of key paths, or a
            ``--set`` is not ``PATH=VALUE``.
    """
    from safety_audit.profile import parse_override  # noqa: PLC0415
    from safety_audit.profile import read_overrides as read_file  # noqa: PLC0415

    out: dict[str, object] = {}
    if overrides_path is not None:
        out.update(read_file(overrides_path))
    for assignment in assignments:
        key, value = parse_override(assignment)
        out[key] = value
    return out


def load_overridden_profile(profile_path: Path | None, overrides: Mapping[str, object]) -> Profile:
    """Load and validate the profile with the overrides set; its warnings go to stderr.

    Raises:
        ConfigError: The profile, or the profile with an override, is invalid.
    """
    from safety_audit.profile import load_profile  # noqa: PLC0415

    with warnings_to_stderr():
        return load_profile(profile_path, overrides=dict(overrides) or None)


# --- outputs -------------------------------------------------------------------------------------


def check_outputs(
    outputs: Iterable[tuple[str, Path | None]], inputs: Iterable[Path | None]
) -> None:
    """Refuse an output that names an input (`safety_audit.outputs.check_not_input`).

    Raises:
        OutputError: ``usage`` set: an output would overwrite an input.
    """
    from safety_audit.outputs import check_not_input  # noqa: PLC0415

    pairs = list(outputs)
    check_not_input(pairs, [p for p in inputs if p is not None])
    seen: dict[Path, str] = {}
    for option, path in pairs:
        if path is None:
            continue
        key = Path(os.path.abspath(path))
        if key in seen and seen[key] != option:
            msg = f"{seen[key]} and {option} name the same file {path}"
            raise OutputError(msg, usage=True)
        seen.setdefault(key, option)


# --- --max-memory --------------------------------------------------------------------------------

MAX_MEMORY_HELP = (
    "Memory budget for reading recordings: bytes, or a number with K, M, G or T (512M, 2G); "
    "1G by default, sized for a 4-hour mission. One decompressed chunk or message may take "
    "an eighth of it; a larger one is skipped as damage and reported."
)


def _enter_budget(ctx: click.Context, _param: click.Parameter, value: str | None) -> None:
    """Put the budget in force for the rest of the command (until its context closes)."""
    from safety_audit.readers import memory_budget, parse_size  # noqa: PLC0415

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
        help=MAX_MEMORY_HELP,
    )


# --- --types -------------------------------------------------------------------------------------

TYPES_HELP = (
    "Message definitions for the types a recording carries none of (a ROS 2 sqlite3 bag from "
    "Humble or earlier): a folder of .msg/.idl files, a ROS workspace's share/ tree or install/ "
    "prefix, or one file; repeat for several (a later one wins for a type both define). Adds to "
    "the profile's types:. A definition the recording carries wins; one that differs from it is "
    "a type_conflict integrity record."
)


def types_option() -> Callable[[_F], _F]:
    """The ``--types PATH`` option (repeatable), into ``types_paths``."""
    return click.option(
        "--types",
        "types_paths",
        multiple=True,
        metavar="PATH",
        type=click.Path(path_type=Path),
        help=TYPES_HELP,
    )


def load_types_option(
    types_paths: Sequence[Path], profile: Profile | None = None
) -> UserTypes | None:
    """The definitions ``--types`` and the profile's ``types:`` give (``--types`` wins).

    Read once here, so that a command's workers get them parsed.

    Raises:
        ConfigError: A path that does not exist or holds no definition, a bound exceeded, or a
            file that cannot be read or parsed (one line naming the file and the cause).
    """
    from safety_audit.readers import resolve_types  # noqa: PLC0415

    own = profile.types if profile is not None else ()
    return resolve_types(own, list(types_paths) or None)


# --- --db, --robot -------------------------------------------------------------------------------


def db_options() -> Callable[[_F], _F]:
    """``--db FILE`` and ``--robot NAME``, for ``audit`` and ``batch``."""

    def decorate(func: _F) -> _F:
        func = click.option(
            "--robot",
            metavar="NAME",
            help="The robot or vehicle the recordings are of, in the fleet database "
            "[default: the profile's name].",
        )(func)
        return click.option(
            "--db",
            "db_path",
            type=click.Path(path_type=Path, dir_okay=False),
            help="Record each audit in this fleet database (SQLite, created if missing; "
            "see 'safety-audit fleet').",
        )(func)

    return decorate
