"""The reports package imports a writer's modules only when that writer is used."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from safety_audit import reports

SAMPLE = Path(__file__).resolve().parents[2] / "sample_logs" / "zarco_nominal.mcap"

PAGES = (
    "safety_audit.reports._explain",
    "safety_audit.reports._export",
    "safety_audit.reports._fleet",
    "safety_audit.reports._gallery",
    "safety_audit.reports._html",
    "safety_audit.reports._overlay",
    "safety_audit.reports._pdf",
    "safety_audit.reports._replay",
    "safety_audit.reports._templates",
    "safety_audit.reports._tuning",
    "safety_audit.supervisor.explain",
    "jinja2",
    "matplotlib",
)
"""What the JSON result needs none of: the other pages' modules and the rendering stacks."""


def _loaded_after(code: str) -> list[str]:
    probe = (
        f"import json, sys\n{code}\n"
        "print(json.dumps(sorted(m for m in sys.modules)), file=sys.stderr)\n"
    )
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    loaded = set(json.loads(run.stderr.strip().splitlines()[-1]))
    return [m for m in PAGES if m in loaded or any(n.startswith(m + ".") for n in loaded)]


def test_importing_the_package_loads_no_page() -> None:
    assert _loaded_after("import safety_audit.reports") == []


def test_audit_to_json_loads_no_other_page(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    code = (
        "from safety_audit.cli import main\n"
        f"assert main(['audit', {str(SAMPLE)!r}, '--json', {str(out)!r}, '-q']) == 0\n"
    )
    assert _loaded_after(code) == []
    assert json.loads(out.read_text())["verdict"]


def test_the_probe_sees_a_page_loaded() -> None:
    assert "safety_audit.reports._html" in _loaded_after(
        "from safety_audit.reports import render_html"
    )


def test_every_public_name_resolves_to_its_module() -> None:
    for name in reports.__all__:
        value = getattr(reports, name)
        assert value is not None
        if name != "schema_path" and hasattr(value, "__module__"):
            assert value.__module__.startswith("safety_audit.reports")
    assert set(reports.__all__) <= set(dir(reports))
