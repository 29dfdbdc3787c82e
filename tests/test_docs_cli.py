"""docs/cli.md is the help the commands print, and lists every command there is."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from safety_audit.cli import cli
from safety_audit.cli.reference import render

PAGE = Path(__file__).resolve().parents[1] / "docs" / "cli.md"
REGENERATE = "python -m safety_audit.cli.reference > docs/cli.md"


def _sections(text: str) -> dict[str, str]:
    """Heading (a command path) -> the text block under it."""
    found = re.findall(
        r"^## ([^\n]+)\n\n```text\n(.*?)\n```$", text, flags=re.MULTILINE | re.DOTALL
    )
    return dict(found)


def _command_paths(group: click.Group, prefix: str) -> set[str]:
    """Every visible command path under ``group``, read from click's own registry."""
    paths = {prefix}
    ctx = click.Context(group, info_name=prefix)
    for name in group.list_commands(ctx):  # a lazy group lists what it has not loaded yet
        command = group.get_command(ctx, name)
        if command is None or command.hidden:
            continue
        if isinstance(command, click.Group):
            paths |= _command_paths(command, f"{prefix} {name}")
        else:
            paths.add(f"{prefix} {name}")
    return paths


def test_page_is_up_to_date() -> None:
    assert PAGE.read_text(encoding="utf-8") == render(cli, "safety-audit"), (
        f"docs/cli.md is out of date with the commands: run `{REGENERATE}`"
    )


def test_page_lists_every_registered_command() -> None:
    headings = set(_sections(PAGE.read_text(encoding="utf-8")))
    missing = _command_paths(cli, "safety-audit") - headings
    assert not missing, f"commands missing from docs/cli.md: {sorted(missing)}; run `{REGENERATE}`"
    assert {"safety-audit", "safety-audit audit", "safety-audit info"} <= headings


def test_each_block_is_what_the_command_prints_in_an_80_column_terminal() -> None:
    # An 80-column terminal leaves click 78 columns; CliRunner would force 80 otherwise.
    runner = CliRunner()
    for path, block in _sections(PAGE.read_text(encoding="utf-8")).items():
        args = path.split()[1:]
        run = runner.invoke(cli, [*args, "--help"], prog_name="safety-audit", terminal_width=78)
        assert run.exit_code == 0, run.output
        assert run.output.rstrip() == block, f"`{path} --help` differs from docs/cli.md"


def test_the_installed_program_prints_the_same() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "safety_audit", "audit", "--help"],
        capture_output=True,
        text=True,
        env={**os.environ, "COLUMNS": "80"},
        check=True,
    )
    # The program names itself after how it was started; the page says safety-audit.
    printed = run.stdout.replace("python -m safety_audit", "safety-audit").rstrip()
    assert printed == _sections(PAGE.read_text(encoding="utf-8"))["safety-audit audit"]


def test_audit_section_documents_the_ci_options() -> None:
    audit = _sections(PAGE.read_text(encoding="utf-8"))["safety-audit audit"]
    for option in ("--profile PATH", "--json FILE", "--fail-on LEVEL|abort", "-o, --output FILE"):
        assert option in audit


def test_render_walks_nested_groups_in_name_order() -> None:
    @click.group(context_settings={"help_option_names": ["-h", "--help"]})
    def tool() -> None:
        """A tool."""

    @tool.group()
    def things() -> None:
        """Work on things."""

    @things.command()
    @click.argument("path")
    def check(path: str) -> None:
        """Check PATH."""

    @tool.command()
    @click.option("--loud", is_flag=True, help="Say it loudly.")
    def alpha(loud: bool) -> None:
        """First, by name."""

    @tool.command(hidden=True)
    def secret() -> None:
        """Not shown."""

    text = render(tool, "tool")
    headings = re.findall(r"^## (.+)$", text, flags=re.MULTILINE)
    assert headings == ["tool", "tool alpha", "tool things", "tool things check"]
    assert "- [`tool things check`](#tool-things-check): Check PATH." in text
    sections = _sections(text)
    assert sections["tool things check"].startswith("Usage: tool things check [OPTIONS] PATH")
    # The group's -h reaches its subcommands, as it does on the command line.
    assert "-h, --help" in sections["tool alpha"]
    assert "--loud" in sections["tool alpha"]
    assert "secret" not in text


@pytest.mark.parametrize("width", [40, 200])
def test_render_ignores_the_terminal_width(width: int, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", str(width))
    assert render(cli, "safety-audit") == PAGE.read_text(encoding="utf-8")
