"""The CLI stays light: --help must not load the plotting or templating stacks."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest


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
        "safety_audit.pipeline",
    ),
    "detectors": (
        "safety_audit.model",
        "safety_audit.supervisor",
        "safety_audit.reports",
        "safety_audit.pipeline",
    ),
    "model": ("safety_audit.supervisor", "safety_audit.reports", "safety_audit.pipeline"),
    "supervisor": ("safety_audit.reports", "safety_audit.pipeline"),
    # Injection writes recordings: it reads them and the profile, never scores or draws.
    "inject": (
        "safety_audit.detectors",
        "safety_audit.model",
        "safety_audit.supervisor",
        "safety_audit.reports",
        "safety_audit.pipeline",
        "safety_audit.cli",
    ),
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


PACKAGE = Path(__file__).resolve().parent.parent / "safety_audit"


def _module_name(path: Path, root: Path) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _kind(name: str, root: Path) -> str | None:
    """``package``, ``module`` or None (not a module of the tree) for a dotted name."""
    base = root.parent.joinpath(*name.split("."))
    if (base / "__init__.py").is_file():
        return "package"
    return "module" if base.with_suffix(".py").is_file() else None


def _imported(path: Path, package: str) -> list[str]:
    """Every dotted name a module imports: modules, and ``module.name`` for ``from`` imports."""
    names: list[str] = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the package, one level up per extra dot
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            names.extend(f"{base}.{alias.name}" for alias in node.names)
    return names


def private_reach_ins(root: Path = PACKAGE) -> list[str]:
    """Imports of another package's underscore module, or underscore name.

    A private module (``safety_audit.detectors._records``) belongs to its package: the modules
    of that package (and of the packages below it) may import it; others import what the
    package's face exports. Likewise a private name belongs to its module's package.
    """
    top = root.name
    offences: list[str] = []
    for path in sorted(root.rglob("*.py")):
        module = _module_name(path, root)
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for name in _imported(path, package):
            parts = name.split(".")
            if parts[0] != top:
                continue
            for i, part in enumerate(parts[1:], start=1):
                if not part.startswith("_") or part.startswith("__"):
                    continue
                owner = ".".join(parts[:i])
                kind = _kind(owner, root)
                if kind is None:
                    break  # an attribute of a name, not a module's
                if kind == "module":  # a name of a module: its package owns it
                    owner = owner.rpartition(".")[0]
                if package != owner and not package.startswith(owner + "."):
                    what = "module" if _kind(".".join(parts[: i + 1]), root) else "name"
                    offences.append(f"{module} imports {'.'.join(parts[: i + 1])} ({what})")
                break
    return sorted(set(offences))


def test_the_reach_in_check_finds_private_modules_and_names(tmp_path: Path) -> None:
    root = tmp_path / "pkg"
    files = {
        "__init__.py": "",
        "_root_helper.py": "",
        "a/__init__.py": "from pkg.a._inner import thing\n",
        "a/_inner.py": "",
        "a/face.py": "from pkg.a._inner import x\nfrom . import _inner\nfrom .face import _y\n",
        "a/deep/__init__.py": "from pkg.a import _inner\n",
        "b/__init__.py": "",
        "b/user.py": (
            "import pkg.a._inner\n"
            "from pkg.a import _inner\n"
            "from pkg.a.face import _y, z\n"
            "from ..a._inner import w\n"
            "from pkg import _root_helper\n"
            "from pkg.a.face import thing\n"
        ),
    }
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)
    assert private_reach_ins(root) == [
        "pkg.b.user imports pkg.a._inner (module)",
        "pkg.b.user imports pkg.a.face._y (name)",
    ]


OWN = ("safety_audit.profile", "safety_audit.profile.yamlio", "safety_audit.sim._scenarios")
"""Modules already held to the rule (issue 15): the profile package and the YAML readers."""


def test_the_profile_and_the_yaml_readers_reach_into_no_private_module() -> None:
    offences = [o for o in private_reach_ins() if o.startswith(OWN)]
    assert offences == [], "private reach-ins:\n" + "\n".join(offences)


def test_no_module_imports_another_packages_private_module() -> None:
    offences = private_reach_ins()
    assert offences == [], f"{len(offences)} private reach-ins:\n" + "\n".join(offences)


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


HEAVY = (
    "pandas",
    "numpy",
    "matplotlib",
    "jinja2",
    "mcap",
    "rosbags",
    "safety_audit.pipeline",
)
"""What ``import safety_audit`` and the command line's help and version never load."""


def _heavy_after(code: str) -> list[str]:
    """The heavy modules (`HEAVY`) a fresh interpreter holds after running ``code``."""
    probe = f"{code}\nimport sys\nprint(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return [m for m in run.stdout.strip().split(",") if m]


def test_import_safety_audit_loads_nothing_heavy() -> None:
    """Like click's own test of what ``import click`` loads: the package face is lazy."""
    assert _heavy_after("import safety_audit; dir(safety_audit); safety_audit.ConfigError") == []


def test_the_heavy_check_sees_a_heavy_import() -> None:
    loaded = _heavy_after("import safety_audit; safety_audit.audit")
    assert {"numpy", "safety_audit.pipeline"} <= set(loaded)
    assert "pandas" not in loaded  # the pipeline's tables are numpy's
    assert "pandas" in _heavy_after("import safety_audit; safety_audit.Frames")


def _lazy_table() -> tuple[dict[str, str], set[str], list[str]]:
    """``_LAZY``, the names the ``TYPE_CHECKING`` block imports, and ``__all__``, from the AST."""
    tree = ast.parse((PACKAGE / "__init__.py").read_text(encoding="utf-8"))
    lazy: dict[str, str] = {}
    typed: set[str] = set()
    public: list[str] = []
    for node in tree.body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for stmt in node.body:
                assert isinstance(stmt, ast.ImportFrom)
                for alias in stmt.names:
                    assert alias.asname == alias.name  # re-exported, as mypy wants it
                    typed.add(alias.name)
                    lazy[alias.name] = str(stmt.module)
        elif isinstance(node, ast.AnnAssign | ast.Assign):
            target = node.target if isinstance(node, ast.AnnAssign) else node.targets[0]
            if isinstance(target, ast.Name) and target.id == "__all__":
                public = list(ast.literal_eval(node.value))  # type: ignore[arg-type]
    return lazy, typed, public


def test_every_public_name_is_typed_and_lazy() -> None:
    """mypy and IDEs see every public name (the ``TYPE_CHECKING`` block), and each one resolves
    on first use to the object its module defines."""
    import safety_audit  # noqa: PLC0415
    from safety_audit import errors  # noqa: PLC0415

    typed_from, typed, public = _lazy_table()
    eager = {name for name in public if hasattr(errors, name)}
    assert typed | eager == set(public)
    assert typed == set(safety_audit._LAZY)
    for name in typed:
        assert safety_audit._LAZY[name] == typed_from[name], name
        source = importlib.import_module(typed_from[name])
        assert getattr(safety_audit, name) is getattr(source, name), name
    assert set(dir(safety_audit)) >= set(public)


def test_an_unknown_name_is_an_attribute_error_and_submodules_still_import() -> None:
    import safety_audit  # noqa: PLC0415

    with pytest.raises(AttributeError, match="has no attribute 'nosuch'"):
        safety_audit.nosuch  # type: ignore[attr-defined]  # noqa: B018
    from safety_audit import outputs  # noqa: PLC0415 - a submodule, not a lazy name

    assert outputs.__name__ == "safety_audit.outputs"
