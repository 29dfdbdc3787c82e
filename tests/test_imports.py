"""The CLI stays light: --help must not load the plotting or templating stacks."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path


def test_cli_import_does_not_load_matplotlib_or_jinja2() -> None:
    code = (
        "import sys, safety_audit.cli, safety_audit; "
        "heavy = [m for m in ('matplotlib', 'jinja2') if m in sys.modules]; "
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


FORBIDDEN = {
    "readers": (
        "safety_audit.model",
        "safety_audit.supervisor",
        "safety_audit.reports",
        "safety_audit.detectors",
        "safety_audit.audit",
    ),
    "detectors": (
        "safety_audit.model",
        "safety_audit.supervisor",
        "safety_audit.reports",
        "safety_audit.audit",
    ),
    "model": ("safety_audit.supervisor", "safety_audit.reports", "safety_audit.audit"),
    "supervisor": ("safety_audit.reports", "safety_audit.audit"),
}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_stages_import_one_way() -> None:
    """Data flows one way: readers -> detectors -> model -> supervisor -> reports."""
    package = Path(__file__).resolve().parent.parent / "safety_audit"
    offences = []
    for stage, forbidden in FORBIDDEN.items():
        for module in sorted((package / stage).rglob("*.py")):
            offences += [
                f"{module.relative_to(package)} imports {name}"
                for name in sorted(_imports(module))
                if name.startswith(forbidden)
            ]
    assert offences == []


RENDERING = ("jinja2", "matplotlib")
"""The templating and plotting stacks: only ``safety_audit/reports/`` draws pages."""


def _rendering_imports(path: Path) -> list[str]:
    """Every import of jinja2 or matplotlib in a module, at module level or in a function.

    ``importlib.import_module("...")`` and ``__import__("...")`` with a literal name count too.
    """

    def rendering(name: str) -> bool:
        return any(name == top or name.startswith(f"{top}.") for top in RENDERING)

    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Call) and node.args:
            func, first = node.func, node.args[0]
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if called in {"import_module", "__import__"} and isinstance(first, ast.Constant):
                names = [str(first.value)]
        found += [(node.lineno, name) for name in names if rendering(name)]
    return [f"line {line}: {name}" for line, name in sorted(found)]


def _rendering_outside_reports(package: Path) -> list[str]:
    offences = []
    for module in sorted(package.rglob("*.py")):
        relative = module.relative_to(package)
        if relative.parts[0] == "reports":
            continue
        offences += [f"{relative.as_posix()} {where}" for where in _rendering_imports(module)]
    return offences


def test_only_reports_imports_jinja2_or_matplotlib() -> None:
    """Every page renders in reports/: no other module imports the templating or plotting stack."""
    package = Path(__file__).resolve().parent.parent / "safety_audit"
    assert _rendering_outside_reports(package) == []


def test_the_rendering_scan_finds_every_form_of_import(tmp_path: Path) -> None:
    package = tmp_path / "safety_audit"
    (package / "reports").mkdir(parents=True)
    (package / "tuning").mkdir()
    (package / "reports" / "_page.py").write_text("import jinja2\nimport matplotlib.pyplot\n")
    (package / "tuning" / "report.py").write_text(
        "from __future__ import annotations\n"
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from matplotlib.axes import Axes\n"
        "def draw() -> None:\n"
        "    import matplotlib as mpl\n"
        "    from jinja2 import Environment\n"
        "    importlib.import_module('jinja2.sandbox')\n"
        "from matplotlibish import x\n"
    )
    (package / "batch.py").write_text("def page() -> None:\n    __import__('jinja2')\n")
    assert _rendering_outside_reports(package) == [
        "batch.py line 2: jinja2",
        "tuning/report.py line 4: matplotlib.axes",
        "tuning/report.py line 6: matplotlib",
        "tuning/report.py line 7: jinja2",
        "tuning/report.py line 8: jinja2.sandbox",
    ]
