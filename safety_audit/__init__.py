"""safety-audit: offline safety audits of mobile-robot recordings.

Implements the safety monitoring model of A. Leite, A. Pinto and A. Matos, "A Safety
Monitoring Model for a Faulty Mobile Robot", Robotics 7(3), 32, 2018
(doi:10.3390/robotics7030032): recording -> signals -> fault records -> scores -> supervisor
replay -> report.

Importing this package is light: every name but the errors is imported on first use (PEP 562),
so ``import safety_audit`` and ``safety-audit --help`` load neither pandas, numpy nor the
pipeline, and the report functions load matplotlib and jinja2 only when called. The notebook
API is documented in ``docs/api.md``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from safety_audit.errors import ConfigError as ConfigError
from safety_audit.errors import LogReadError as LogReadError
from safety_audit.errors import OutputError as OutputError
from safety_audit.errors import ReplayError as ReplayError
from safety_audit.errors import ReportError as ReportError
from safety_audit.errors import SafetyAuditError as SafetyAuditError
from safety_audit.errors import SafetyAuditWarning as SafetyAuditWarning
from safety_audit.errors import ScoringError as ScoringError
from safety_audit.errors import TimelineError as TimelineError

if TYPE_CHECKING:  # what mypy and IDEs see; at run time __getattr__ imports each on first use
    from safety_audit.detectors import detect as detect
    from safety_audit.frames import Frames as Frames
    from safety_audit.model import score as score
    from safety_audit.model.score import Level as Level
    from safety_audit.pipeline import AuditResult as AuditResult
    from safety_audit.pipeline import audit as audit
    from safety_audit.profile import Profile as Profile
    from safety_audit.profile import load_profile as load_profile
    from safety_audit.readers import extract_signals as extract_signals
    from safety_audit.readers import open_log as open_log
    from safety_audit.reports import build_report as build_report
    from safety_audit.reports import render_html as render_html
    from safety_audit.reports import render_pdf as render_pdf
    from safety_audit.reports import write_json as write_json
    from safety_audit.supervisor import replay as replay
    from safety_audit.supervisor.machine import Mode as Mode
    from safety_audit.tables import Table as Table

__all__ = [
    "AuditResult",
    "ConfigError",
    "Frames",
    "Level",
    "LogReadError",
    "Mode",
    "OutputError",
    "Profile",
    "ReplayError",
    "ReportError",
    "SafetyAuditError",
    "SafetyAuditWarning",
    "ScoringError",
    "Table",
    "TimelineError",
    "audit",
    "build_report",
    "detect",
    "extract_signals",
    "load_profile",
    "open_log",
    "render_html",
    "render_pdf",
    "replay",
    "score",
    "write_json",
]

_LAZY = {
    "AuditResult": "safety_audit.pipeline",
    "Frames": "safety_audit.frames",
    "Level": "safety_audit.model.score",
    "Mode": "safety_audit.supervisor.machine",
    "Profile": "safety_audit.profile",
    "Table": "safety_audit.tables",
    "audit": "safety_audit.pipeline",
    "build_report": "safety_audit.reports",
    "detect": "safety_audit.detectors",
    "extract_signals": "safety_audit.readers",
    "load_profile": "safety_audit.profile",
    "open_log": "safety_audit.readers",
    "render_html": "safety_audit.reports",
    "render_pdf": "safety_audit.reports",
    "replay": "safety_audit.supervisor",
    # The package's attribute, the function: ``safety_audit.model.score`` the module is shadowed.
    "score": "safety_audit.model",
    "write_json": "safety_audit.reports",
}
"""Each public name imported on first use, and the module it comes from."""


__version__: str
"""The installed safety-audit version (read on first use)."""


def _installed_version() -> str:
    """The installed distribution's version, from its ``METADATA``.

    Found as importlib.metadata finds it, in the first ``safety_audit-*.dist-info`` folder on
    ``sys.path``, but without importing importlib.metadata: that import alone costs more CPU
    than the rest of ``safety-audit --version``. Any other layout falls back to it.
    """
    import os  # noqa: PLC0415
    import sys  # noqa: PLC0415

    for entry in sys.path:
        folder = entry or "."
        try:
            with os.scandir(folder) as found:
                names = sorted(
                    e.name
                    for e in found
                    if e.name.startswith("safety_audit-") and e.name.endswith(".dist-info")
                )
        except OSError:  # not a folder (a zip file), or gone
            continue
        for name in names:
            try:
                with open(os.path.join(folder, name, "METADATA"), encoding="utf-8") as fh:
                    for line in fh:
                        if not line.strip():
                            break  # the end of the headers
                        if line.startswith("Version:"):
                            return line.partition(":")[2].strip()
            except OSError:
                continue
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    try:
        return version("safety-audit")
    except PackageNotFoundError:  # running from a source tree without installing
        return "0+unknown"


if not TYPE_CHECKING:  # hidden from mypy, which would otherwise accept any name of the package

    def __getattr__(name: str) -> object:
        """Import a public name on first use (PEP 562), and keep it for the next."""
        if name == "__version__":
            globals()[name] = _installed_version()
            return globals()[name]
        module = _LAZY.get(name)
        if module is None:
            msg = f"module {__name__!r} has no attribute {name!r}"
            raise AttributeError(msg)
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value


def __dir__() -> list[str]:
    """The public names, the not yet imported ones too (for completion in a notebook)."""
    return sorted({*globals(), *__all__})
