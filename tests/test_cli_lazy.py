"""The command group imports a command's module only when that command is used.

``safety-audit --help`` lists every command from `safety_audit.cli.COMMANDS`, without importing
them: the table must say what each command's own help says, and the listing must be the one
click writes for the loaded commands.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from safety_audit.cli import COMMANDS, LazyCommand, LazyGroup, cli

PACKAGE = Path(__file__).resolve().parents[1] / "safety_audit" / "cli"
COMMAND_MODULES = sorted(f"safety_audit.cli.{n}" for n in COMMANDS)


def _loaded_after(*args: str) -> list[str]:
    """The command modules a fresh interpreter has imported after ``safety-audit ARGS``."""
    code = (
        "import json, sys\n"
        "from safety_audit.cli import main\n"
        f"code = main({list(args)!r})\n"
        "mods = sorted(m for m in sys.modules if m.startswith('safety_audit.cli.'))\n"
        "print(json.dumps([code, mods]), file=sys.stderr)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    code_, mods = json.loads(run.stderr.strip().splitlines()[-1])
    assert code_ == 0, run.stderr
    return [m for m in mods if m != "safety_audit.cli._common"]


def test_the_table_names_every_command_module() -> None:
    modules = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__", "_common", "reference"}
    assert set(COMMANDS) == modules
    for name, lazy in COMMANDS.items():
        assert lazy.target == f"safety_audit.cli.{name}:{name}"
        assert lazy.load().name == name


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_the_table_says_what_the_command_says(name: str) -> None:
    command = COMMANDS[name].load()
    stand_in = COMMANDS[name].stand_in(name)
    assert command.short_help is None  # else the table would have to hold it instead
    assert command.help is not None
    assert COMMANDS[name].summary == " ".join(command.help.partition("\n\n")[0].split())
    for limit in (20, 45, 57, 72, 200):
        assert stand_in.get_short_help_str(limit) == command.get_short_help_str(limit)


@pytest.mark.parametrize("width", [60, 78, 120])
def test_the_listing_is_what_click_writes_for_the_loaded_commands(width: int) -> None:
    lazy = LazyGroup("safety-audit", lazy_commands=COMMANDS, help=cli.help)
    eager = click.Group("safety-audit", help=cli.help)
    for name, entry in COMMANDS.items():
        eager.add_command(entry.load(), name)
    runner = CliRunner()
    shown = runner.invoke(lazy, ["--help"], terminal_width=width)
    expected = runner.invoke(eager, ["--help"], terminal_width=width)
    assert shown.exit_code == expected.exit_code == 0
    assert shown.output == expected.output
    assert not lazy.commands  # listed without loading one


def test_help_imports_no_command_module() -> None:
    assert _loaded_after("--help") == []


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_a_command_imports_its_own_module_only(name: str) -> None:
    loaded = _loaded_after(name, "--help")
    assert loaded == [f"safety_audit.cli.{name}"]


def test_an_unknown_command_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    from safety_audit.cli import EXIT_USAGE, main  # noqa: PLC0415

    assert main(["nosuch"]) == EXIT_USAGE
    assert "No such command 'nosuch'" in capsys.readouterr().err


def test_a_target_that_is_not_a_command_is_refused() -> None:
    with pytest.raises(TypeError, match="not a click command"):
        LazyCommand("safety_audit.cli:COMMANDS", "Nothing.").load()


def test_the_program_lists_the_commands_as_the_reference_does() -> None:
    """A fresh ``--help`` (nothing loaded) prints the reference's section (everything loaded)."""
    page = (PACKAGE.parents[1] / "docs" / "cli.md").read_text(encoding="utf-8")
    section = page.split("## safety-audit\n\n```text\n", 1)[1].split("\n```", 1)[0]
    run = subprocess.run(
        [sys.executable, "-m", "safety_audit", "--help"],
        capture_output=True,
        text=True,
        env={**os.environ, "COLUMNS": "80"},
        check=True,
    )
    assert run.stdout.replace("python -m safety_audit", "safety-audit").rstrip() == section


def test_one_warnings_helper_and_no_registration_by_late_import() -> None:
    """The commands show warnings through `_common.warnings_to_stderr`, and none is imported
    mid-file to register it (the group's table registers them)."""
    texts = {p.name: p.read_text(encoding="utf-8") for p in sorted(PACKAGE.glob("*.py"))}
    recorders = [n for n, t in texts.items() for _ in range(t.count("catch_warnings(record=True)"))]
    assert recorders == ["_common.py"]
    assert [n for n, t in texts.items() if "E402" in t] == []
    for name in COMMANDS:
        assert 'warnings.simplefilter("always")' not in texts[f"{name}.py"]


HEAVY = (
    "pandas",
    "numpy",
    "matplotlib",
    "jinja2",
    "mcap",
    "rosbags",
    "safety_audit.pipeline",
    "safety_audit.profile",
    "yaml",
    "importlib.metadata",
)
"""What the group's help and version, and every command's help, never load (the profile
package and its YAML reader too: they were most of a command's ``--help``; importlib.metadata
cost ``--version`` more than the rest of it)."""

_PROBE = """
import contextlib, io, json, sys
import click
from safety_audit.cli import COMMANDS, cli, main

HEAVY = {heavy!r}
def heavy():
    return sorted(m for m in HEAVY if m in sys.modules)

def run(args):
    with contextlib.redirect_stdout(io.StringIO()) as out:
        code = main(args)
    return {{"args": args, "code": code, "heavy": heavy(), "out": out.getvalue()[:80]}}

steps = [run(["--help"]), run(["--version"])]
for name in sorted(COMMANDS):
    steps.append(run([name, "--help"]))
    command = cli.get_command(click.Context(cli), name)
    if isinstance(command, click.Group):
        for sub in sorted(command.list_commands(click.Context(command))):
            steps.append(run([name, sub, "--help"]))
print(json.dumps(steps))
"""


def test_help_and_version_load_nothing_heavy() -> None:
    """``safety-audit --help``, ``--version`` and every ``CMD --help`` (subcommands too), in
    one fresh interpreter, one after another: none loads pandas, numpy, the plotting or
    templating stacks, the recording libraries or the pipeline."""
    code = _PROBE.format(heavy=HEAVY)
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    steps = json.loads(run.stdout)
    assert len(steps) > 2 + len(COMMANDS)  # a group's subcommands were found and shown
    for step in steps:
        assert step["code"] == 0, step
        assert step["out"].strip(), step  # it printed the help (or the version)
        assert step["heavy"] == [], step


def test_the_heavy_probe_sees_a_heavy_import() -> None:
    code = _PROBE.format(heavy=HEAVY).replace(
        "steps = [", "import safety_audit.pipeline\nsteps = ["
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert all("safety_audit.pipeline" in step["heavy"] for step in json.loads(run.stdout))


def test_the_help_lists_the_shipped_profiles_as_the_profile_package_does() -> None:
    from safety_audit.cli._common import shipped_profile_names  # noqa: PLC0415
    from safety_audit.profile import shipped_profiles  # noqa: PLC0415

    assert shipped_profile_names() == shipped_profiles()
    assert "husky" in shipped_profile_names()
    help_text = CliRunner().invoke(cli, ["audit", "--help"], terminal_width=200).output
    assert f"({', '.join(shipped_profiles())})" in " ".join(help_text.split())


def test_the_version_is_the_installed_distributions() -> None:
    from importlib.metadata import version  # noqa: PLC0415

    import safety_audit  # noqa: PLC0415
    from safety_audit.pipeline import tool_version  # noqa: PLC0415

    assert safety_audit.__version__ == version("safety-audit") == tool_version()
    shown = CliRunner().invoke(cli, ["--version"], prog_name="safety-audit")
    assert shown.exit_code == 0
    assert shown.output == f"safety-audit, version {tool_version()}\n"  # as click's own says it


AUDIT_JSON_NEVER = (
    "pandas",
    "numpy.ma",
    "importlib.resources",
    "matplotlib",
    "jinja2",
    "pyarrow",
    "dask",
    "distributed",
    "safety_audit.frames",
    "safety_audit.batch",
    "safety_audit.counterfactual",
    "safety_audit.tuning",
    "safety_audit.sim",
    "safety_audit.inject",
    "safety_audit.reports._html",
    "safety_audit.reports._figures",
    "safety_audit.reports._pdf",
    "safety_audit.reports._overlay",
    "safety_audit.reports._export",
    "safety_audit.reports._fleet",
    "safety_audit.reports._tuning",
    "safety_audit.reports._replay",
    "safety_audit.reports._templates",
    "safety_audit.reports._gallery",
    "safety_audit.reports._explain",
)
"""What ``safety-audit audit X --json OUT`` never loads: the pipeline holds its signals and
scores as numpy tables (pandas), no figure is drawn and no page is rendered (matplotlib, jinja2),
no DataFrame is built for a notebook (``frames``), no table is exported (pyarrow), and no other
command's library is needed."""

_AUDIT_PROBE = """
import json, sys
from safety_audit.cli import main
code = main(sys.argv[1:])
never = {never!r}
loaded = sorted(m for m in never if m in sys.modules)
print(json.dumps([code, loaded, "safety_audit.reports._json" in sys.modules]), file=sys.stderr)
"""


@pytest.mark.parametrize("extra", [[], ["--fail-on", "abort"]])
def test_audit_json_loads_only_what_it_uses(tmp_path: Path, extra: list[str]) -> None:
    """``audit X --json OUT``, in a fresh interpreter: the JSON is written, and none of the
    renderers, plotting or templating stacks or other commands' libraries is loaded."""
    recording = PACKAGE.parents[1] / "sample_logs" / "zarco_nominal.mcap"
    out = tmp_path / "out.json"
    code = _AUDIT_PROBE.format(never=AUDIT_JSON_NEVER)
    args = ["audit", str(recording), "--json", str(out), "-q", *extra]
    run = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    )
    exit_code, loaded, json_writer = json.loads(run.stderr.strip().splitlines()[-1])
    assert exit_code == 0, run.stderr
    assert json.loads(out.read_text(encoding="utf-8"))["verdict"]
    assert json_writer  # the probe sees what was loaded
    assert loaded == []


def test_an_mcap_audit_loads_no_rosbag_reader(tmp_path: Path) -> None:
    """The rosbag readers are the ROS bags' alone: an MCAP audit should not load them."""
    recording = PACKAGE.parents[1] / "sample_logs" / "zarco_nominal.mcap"
    bags = (
        "rosbags.rosbag2",
        "rosbags.rosbag1",
        "apsw",
        "sqlite3",
        "importlib.metadata",
        "safety_audit.readers._ros1_scan",
        "safety_audit.readers._ros1_plain",
    )
    code = _AUDIT_PROBE.format(never=bags)
    args = ["audit", str(recording), "--json", str(tmp_path / "o.json"), "-q"]
    run = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    )
    assert json.loads(run.stderr.strip().splitlines()[-1])[1] == []


def test_a_ros1_audit_loads_no_ros2_reader(tmp_path: Path) -> None:
    """The ROS 2 readers (rosbag2, sqlite, the storage directory) are ROS 2 bags' alone."""
    bag = PACKAGE.parents[1] / "sample_logs" / "zarco_gps_jumps_ros1.bag"
    ros2 = (
        "rosbags.rosbag2",
        "apsw",
        "sqlite3",
        "safety_audit.readers._ros2_dir",
        "safety_audit.readers._sqlite_scan",
        "safety_audit.readers._bag2_metadata",
    )
    code = _AUDIT_PROBE.format(never=ros2)
    args = ["audit", str(bag), "--json", str(tmp_path / "o.json"), "-q"]
    run = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    )
    assert json.loads(run.stderr.strip().splitlines()[-1])[1] == []


@pytest.mark.parametrize(
    "sample", ["zarco_thruster_fault.mcap", "zarco_gps_jumps_ros1.bag", "zarco_gps_jumps_ros2"]
)
def test_no_audit_output_loads_pandas(tmp_path: Path, sample: str) -> None:
    """Every format, every output of ``audit`` (JSON, HTML, PDF, overlay, layout, CI files):
    pandas is loaded only where a user asks for a DataFrame (``AuditResult.frames()``)."""
    recording = PACKAGE.parents[1] / "sample_logs" / sample
    code = _AUDIT_PROBE.format(never=("pandas", "safety_audit.frames"))
    outputs = {
        "--json": "o.json",
        "-o": "o.html",
        "--pdf": "o.pdf",
        "--mcap-out": "o.mcap",
        "--foxglove-layout": "o.layout.json",
        "--junit": "o.xml",
        "--summary-md": "o.md",
    }
    args = ["audit", str(recording), "-q"]
    for option, name in outputs.items():
        args += [option, str(tmp_path / name)]
    run = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    )
    exit_code, loaded, _ = json.loads(run.stderr.strip().splitlines()[-1])
    assert exit_code == 0, run.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(outputs.values())
    assert loaded == []


@pytest.mark.parametrize(
    "sample", ["zarco_gps_jumps.mcap", "zarco_gps_jumps_ros1.bag", "zarco_gps_jumps_ros2"]
)
def test_no_audit_loads_numpy_masked_arrays(tmp_path: Path, sample: str) -> None:
    """``np.unique`` loads ``numpy.ma`` on its first call (10 ms of every audit); the pipeline
    takes distinct values with `safety_audit.tables.distinct` instead, in every format."""
    recording = PACKAGE.parents[1] / "sample_logs" / sample
    code = _AUDIT_PROBE.format(never=("numpy.ma",))
    args = ["audit", str(recording), "--json", str(tmp_path / "o.json"), "-q"]
    run = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    )
    exit_code, loaded, _ = json.loads(run.stderr.strip().splitlines()[-1])
    assert exit_code in (0, 1), run.stderr
    assert loaded == []


def test_the_audit_probe_sees_a_renderer(tmp_path: Path) -> None:
    """The same probe with ``-o`` too: the HTML renderer and jinja2 are loaded, and seen."""
    recording = PACKAGE.parents[1] / "sample_logs" / "zarco_nominal.mcap"
    code = _AUDIT_PROBE.format(never=AUDIT_JSON_NEVER)
    args = ["audit", str(recording), "--json", str(tmp_path / "o.json"), "-q"]
    args += ["-o", str(tmp_path / "o.html")]
    run = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    )
    _, loaded, _ = json.loads(run.stderr.strip().splitlines()[-1])
    assert {"jinja2", "safety_audit.reports._html"} <= set(loaded)


_TEARDOWN = """
import atexit, sys
class Teardown:
    def __del__(self):
        sys.__stderr__.write("teardown ran\\n")
keep = Teardown()  # freed only when the interpreter tears __main__ down
atexit.register(lambda: sys.__stderr__.write("exit handler ran\\n"))
from safety_audit.cli import main
print("before main", flush=True)
main()
print("after main: never")
"""


@pytest.mark.parametrize(
    ("args", "code"),
    [
        (["--version"], 0),
        (["audit", "{sample}", "--json", "-", "-q"], 0),
        (["audit", "{missing}", "--json", "-", "-q"], 3),
        (["audit", "--nosuch"], 2),
    ],
)
def test_the_program_ends_without_the_interpreters_teardown(
    tmp_path: Path, args: list[str], code: int
) -> None:
    """``main()`` without arguments ends the process itself once the command is done: its
    output flushed, the exit handlers run, the exit code kept, the teardown skipped."""
    sample = PACKAGE.parents[1] / "sample_logs" / "zarco_nominal.mcap"
    argv = [a.format(sample=sample, missing=tmp_path / "missing.mcap") for a in args]
    run = subprocess.run(
        [sys.executable, "-c", _TEARDOWN, *argv],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "SOURCE_DATE_EPOCH": "1780000000"},
    )
    assert run.returncode == code, run.stderr
    assert run.stdout.startswith("before main\n")
    assert "after main" not in run.stdout
    assert "exit handler ran" in run.stderr
    assert "teardown ran" not in run.stderr
    if "--json" in argv and code == 0:
        assert json.loads(run.stdout.removeprefix("before main\n"))["verdict"]  # all of it


def test_main_with_arguments_returns_the_code() -> None:
    from safety_audit.cli import main  # noqa: PLC0415

    assert main(["--version"]) == 0
