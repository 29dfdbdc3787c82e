"""Every page renders in reports/: one environment, one stylesheet, and each page from its face.

The replay page, the fleet page, the tuning report and the ``profile explain`` text are drawn by
``safety_audit.reports`` from the data their analysis returns; the analysis modules keep no
renderer, and only ``reports/_templates.py`` builds the Jinja2 environment or reads the CSS.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

from safety_audit import reports
from safety_audit.reports._templates import environment, stylesheet

PACKAGE = Path(__file__).resolve().parents[2] / "safety_audit"
TEMPLATES = PACKAGE / "reports" / "_templates.py"

PAGES = {
    "render_replay_html": "safety_audit.counterfactual",
    "replay_to_dict": "safety_audit.counterfactual",
    "replay_text": "safety_audit.counterfactual",
    "render_fleet_html": "safety_audit.batch",
    "build_tuning_report": "safety_audit.tuning",
    "render_tuning_html": "safety_audit.tuning",
    "write_tuning_outputs": "safety_audit.tuning",
    "format_explanation": "safety_audit.supervisor.explain",
    "explanation_to_dict": "safety_audit.supervisor.explain",
}
"""Each page's renderer, and the analysis module it used to live in."""


@pytest.mark.parametrize(("name", "analysis"), sorted(PAGES.items()))
def test_each_page_is_rendered_from_the_reports_face_only(name: str, analysis: str) -> None:
    assert name in reports.__all__
    assert getattr(reports, name).__module__.startswith("safety_audit.reports._")
    module = importlib.import_module(analysis)
    assert name not in module.__all__
    # A caller may import it there (batch writes its fleet page), never define it.
    there = getattr(module, name, None)
    assert there is None or there is getattr(reports, name)


def test_the_tuning_report_module_is_gone_from_tuning() -> None:
    assert not (PACKAGE / "tuning" / "report.py").exists()


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if p != TEMPLATES)


def test_only_templates_reads_the_stylesheet() -> None:
    readers = [
        p.relative_to(PACKAGE).as_posix() for p in _modules() if "report.css" in p.read_text()
    ]
    assert readers == []
    assert "report.css" in TEMPLATES.read_text()


def test_only_templates_builds_a_jinja2_environment() -> None:
    builders = []
    for module in _modules():
        for node in ast.walk(ast.parse(module.read_text())):
            if isinstance(node, ast.Call):
                func = node.func
                name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
                if name in {"Environment", "PackageLoader", "FileSystemLoader"}:
                    builders.append(f"{module.relative_to(PACKAGE).as_posix()}:{node.lineno}")
    assert builders == []


def test_the_stylesheet_is_the_shipped_css_and_the_pages_inline_it() -> None:
    shipped = PACKAGE / "reports" / "static" / "report.css"
    assert stylesheet() == shipped.read_text(encoding="utf-8")
    assert environment().undefined.__name__ == "StrictUndefined"
    # The tuning report carries its own small style block (its bytes stay the same).
    for name in ("fleet", "gallery", "replay", "report"):
        template = PACKAGE / "reports" / "templates" / f"{name}.html.j2"
        assert "{{ css|safe }}" in template.read_text(encoding="utf-8"), name
