"""The CLI stays light: --help must not load the plotting or templating stacks."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path


def test_cli_import_does_not_load_matplotlib_or_jinja2() -> None:
    # Every command's module: the group imports only the one that runs.
    commands = ", ".join(
        f"safety_audit.cli.{name}"
        for name in ("audit", "batch", "info", "profile", "replay", "simulate", "tune")
    )
    code = (
        f"import sys, safety_audit.cli, {commands}, safety_audit.cli.reference, safety_audit; "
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
