"""The coverage report of an injection campaign: ``coverage.json``, ``coverage.html``, tables.

`coverage_document` is the JSON (``schema: safety-audit/coverage``); the HTML page renders the
same document (template ``coverage.html.j2``); `coverage_markdown` is the table of
``docs/detection_real.md``. Jinja2 is imported only when the page is rendered.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from safety_audit.outputs import write_bytes, write_text
from safety_audit.pipeline import tool_version
from safety_audit.reports._templates import environment

if TYPE_CHECKING:
    from safety_audit.campaign import Coverage

__all__ = [
    "COVERAGE_SCHEMA",
    "COVERAGE_SCHEMA_VERSION",
    "coverage_document",
    "coverage_markdown",
    "render_coverage_html",
    "write_coverage_outputs",
]

COVERAGE_SCHEMA = "safety-audit/coverage"
COVERAGE_SCHEMA_VERSION = 1
_MAX_TEXT = 300


def _text(value: str) -> str:
    """An untrusted string bounded for display (file names, reasons naming topics)."""
    return value if len(value) <= _MAX_TEXT else value[: _MAX_TEXT - 1] + "…"


def _round(value: float | None, digits: int = 3) -> float | None:
    return None if value is None else round(value, digits)


def coverage_document(coverage: Coverage) -> dict[str, Any]:
    """The campaign's result as plain JSON values, in the report's order."""
    return {
        "schema": COVERAGE_SCHEMA,
        "schema_version": COVERAGE_SCHEMA_VERSION,
        "tool_version": tool_version(),
        "profile": coverage.profile,
        "profile_source": _text(coverage.profile_source),
        "times_per_kind": coverage.times,
        "seconds": round(coverage.seconds, 1),
        "blind_primitives": list(coverage.blind),
        "backgrounds": [
            {
                "recording": _text(str(b.path)),
                "format": b.format,
                "duration_s": round(b.duration_s, 2),
                "false_alarms": [_text(a) for a in b.false_alarms],
            }
            for b in coverage.backgrounds
        ],
        "cells": [
            {
                "target": c.target,
                "kind": c.kind,
                "status": c.status,
                "monitors": list(c.monitors),
                "probes": c.probes,
                "detected": c.detected,
                "late": c.late,
                "unknown": c.unknown,
                "max_delay_s": _round(c.max_delay_s),
                "window_s": _round(c.window_s),
                "sources": list(c.sources),
                "source_ok": c.source_ok,
                "persistence_ok": c.persistence_ok,
                "reasons": [_text(r) for r in c.reasons],
            }
            for c in coverage.cells
        ],
        "probes": [
            {
                "name": r.probe.name,
                "fault": _text(r.probe.fault.text),
                "kind": r.probe.fault.kind,
                "recording": r.probe.recording,
                "control": r.probe.control,
                "injected": None if r.copy is None else _text(r.copy.name),
                "error": None if r.error is None else _text(r.error),
                "unexpected": [_text(u) for u in r.unexpected],
                "outcomes": [
                    {
                        "target": o.expected.target,
                        "monitor": o.expected.monitor,
                        "rule": o.expected.rule,
                        "status": o.status,
                        "delay_s": _round(o.delay_s),
                        "window_s": _round(o.expected.window_s),
                        "rules": list(o.rules),
                        "sources": list(o.sources),
                        "persistences": list(o.persistences),
                        "truth_source": "hardware",
                        "truth_persistence": o.truth_persistence,
                        "reason": _text(o.reason),
                    }
                    for o in r.outcomes
                ],
            }
            for r in coverage.results
        ],
        "unplanned": [
            {
                "target": f"{u.skill}.{u.primitive}",
                "monitor": u.monitor,
                "rule": u.rule,
                "kind": u.kind,
                "reason": _text(u.reason),
            }
            for u in coverage.unplanned
        ],
        "unseen": [{"signal": u.signal, "reason": u.reason} for u in coverage.unseen],
    }


def render_coverage_html(coverage: Coverage) -> str:
    """The coverage page: one self-contained HTML page (no network)."""
    doc = coverage_document(coverage)
    template = environment().get_template("coverage.html.j2")
    return template.render(doc=doc)


def write_coverage_outputs(coverage: Coverage, out_dir: Path) -> dict[str, Path]:
    """Write ``coverage.html`` and ``coverage.json`` into the campaign's folder.

    Returns:
        What was written, by kind (``report``, ``json``).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"report": out_dir / "coverage.html", "json": out_dir / "coverage.json"}
    html = render_coverage_html(coverage)
    write_bytes(paths["report"], html.encode("ascii", "xmlcharrefreplace"))
    text = json.dumps(coverage_document(coverage), indent=2, allow_nan=False) + "\n"
    write_text(paths["json"], text)
    return paths


def _md(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def coverage_markdown(coverages: Sequence[Coverage]) -> str:
    """The detection table of each campaign: every primitive x fault kind, and the misses."""
    lines: list[str] = []
    for cov in coverages:
        names = ", ".join(f"`{b.path.name}`" for b in cov.backgrounds)
        lines += [f"## Profile `{cov.profile}` on {names}", ""]
        for b in cov.backgrounds:
            alarms = ", ".join(f"`{a}`" for a in b.false_alarms) or "none"
            lines.append(
                f"- `{b.path.name}` ({b.format}, {b.duration_s:.1f} s): false alarms on the "
                f"untouched recording: {alarms}"
            )
        lines += [
            "",
            "| primitive | fault kind | monitors | status | detected | max delay [s] | "
            "window [s] | source | persistence | why not |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for c in cov.cells:
            delay = "–" if c.max_delay_s is None else f"{c.max_delay_s:.2f}"
            hit = c.detected + c.late
            lines.append(
                f"| `{c.target}` | `{c.kind}` | {', '.join(c.monitors)} | {c.status} | "
                f"{c.detected}/{c.probes} | {delay} | {c.window_s:.2f} | "
                f"{('✓' if c.source_ok else '✗') if hit else '–'} | "
                f"{('✓' if c.persistence_ok else '✗') if hit else '–'} | "
                f"{_md('; '.join(c.reasons)) or ''} |"
            )
        lines.append("")
        if cov.unplanned:
            lines += ["Not probed:", ""]
            for u in cov.unplanned:
                what = "/".join(x for x in (u.monitor, u.kind) if x)
                lines.append(f"- `{u.skill}.{u.primitive}` {what}: {_md(u.reason)}")
            lines.append("")
        if cov.unseen:
            lines += ["What the profile cannot see:", ""]
            lines += [f"- `{u.signal}`: {u.reason}" for u in cov.unseen]
            lines.append("")
        controls = cov.controls
        if controls:
            lines += ["Controls (a kind no reader of the signal expects):", ""]
            for r in controls:
                said = ", ".join(r.unexpected) or "nothing raised"
                if r.error:
                    said = f"not injected: {r.error}"
                lines.append(f"- `{r.probe.fault.text}`: {_md(said)}")
            lines.append("")
        blind = ", ".join(f"`{p}`" for p in cov.blind) or "none"
        lines += [f"Primitives with no fault kind detected: {blind}.", ""]
    return "\n".join(lines)
