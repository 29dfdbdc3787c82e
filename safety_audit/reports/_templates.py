"""The one Jinja2 environment every page of the package is rendered with, and its stylesheet.

The audit report, the gallery index, the fleet summary, the counterfactual replay and the tuning
report share its settings: templates from ``safety_audit/reports/templates``, autoescaping on
(recordings carry untrusted strings), undefined names an error, and JSON embedded with its keys
in the order built and no NaN. Jinja2 is imported when a page is rendered, not when the package
is (STYLE habit 3). Every page inlines the same stylesheet, ``static/report.css``, read here.
"""

from __future__ import annotations

import threading
from importlib import resources
from typing import TYPE_CHECKING

from safety_audit.reports._format import fmt

if TYPE_CHECKING:
    from jinja2 import BytecodeCache, Environment
    from jinja2.bccache import Bucket

__all__ = ["environment", "stylesheet"]


_COMPILED: dict[str, bytes] = {}
"""Compiled templates, by Jinja2's key of template name and source checksum: in memory only,
for this process (a batch renders a report per mission; compiling the report template took a
third of each report's rendering)."""
_COMPILED_LOCK = threading.Lock()


def _bytecode_cache() -> BytecodeCache:
    """Jinja2's bytecode cache over :data:`_COMPILED` (never a file: nothing to trust)."""
    from jinja2 import BytecodeCache  # noqa: PLC0415

    class _InMemory(BytecodeCache):
        def load_bytecode(self, bucket: Bucket) -> None:
            with _COMPILED_LOCK:
                code = _COMPILED.get(bucket.key)
            if code is not None:
                bucket.bytecode_from_string(code)

        def dump_bytecode(self, bucket: Bucket) -> None:
            code = bucket.bytecode_to_string()
            with _COMPILED_LOCK:
                _COMPILED[bucket.key] = code

    return _InMemory()


def environment() -> Environment:
    """Return a new environment with the package's templates and the ``fmt`` filter.

    New for each page, because pages set filters of their own on it; the templates it compiles
    are kept for the process and shared by every environment made here.
    """
    from jinja2 import Environment, PackageLoader, StrictUndefined  # noqa: PLC0415

    env = Environment(
        loader=PackageLoader("safety_audit.reports"),
        autoescape=True,
        undefined=StrictUndefined,
        keep_trailing_newline=True,
        bytecode_cache=_bytecode_cache(),
    )
    # Key order as built (schema first); ensure_ascii stays on, so a script is pure ASCII.
    env.policies["json.dumps_kwargs"] = {"sort_keys": False, "allow_nan": False}
    env.filters["fmt"] = fmt
    return env


def stylesheet() -> str:
    """Return the stylesheet every page inlines (``static/report.css``)."""
    return (resources.files("safety_audit.reports") / "static" / "report.css").read_text("utf-8")
