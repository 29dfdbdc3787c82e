"""The one Jinja2 environment every page of the package is rendered with, and its stylesheet.

The audit report, the gallery index, the fleet summary, the counterfactual replay and the tuning
report share its settings: templates from ``safety_audit/reports/templates``, autoescaping on
(recordings carry untrusted strings), undefined names an error, and JSON embedded with its keys
in the order built and no NaN. Jinja2 is imported when a page is rendered, not when the package
is (STYLE habit 3). Every page inlines the same stylesheet, ``static/report.css``, read here.
"""

from __future__ import annotations

from importlib import resources
from typing import TYPE_CHECKING

from safety_audit.reports._format import fmt

if TYPE_CHECKING:
    from jinja2 import Environment

__all__ = ["environment", "stylesheet"]


def environment() -> Environment:
    """Return a new environment with the package's templates and the ``fmt`` filter."""
    from jinja2 import Environment, PackageLoader, StrictUndefined  # noqa: PLC0415

    env = Environment(
        loader=PackageLoader("safety_audit.reports"),
        autoescape=True,
        undefined=StrictUndefined,
        keep_trailing_newline=True,
    )
    # Key order as built (schema first); ensure_ascii stays on, so a script is pure ASCII.
    env.policies["json.dumps_kwargs"] = {"sort_keys": False, "allow_nan": False}
    env.filters["fmt"] = fmt
    return env


def stylesheet() -> str:
    """Return the stylesheet every page inlines (``static/report.css``)."""
    return (resources.files("safety_audit.reports") / "static" / "report.css").read_text("utf-8")
