"""An index page over many audit reports: one row per report, read from their JSON results.

The index is built from the versioned JSON results (``safety-audit/result``), so it can list
reports written at another time or on another machine, and says for each what the verdict was
and links its HTML, PDF and JSON. Like the report it is one self-contained HTML file, rendered
by an autoescaping Jinja2 template, and deterministic: rows in the given order, no timestamp.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safety_audit.errors import ReportError
from safety_audit.reports._format import fmt
from safety_audit.reports._templates import environment, stylesheet

__all__ = ["GalleryEntry", "gallery_entry", "render_index"]

INDEX_TEMPLATE = "gallery.html.j2"


@dataclass(frozen=True, slots=True)
class GalleryEntry:
    """One report of the index.

    Attributes:
        name: Report name (its files' stem).
        description: What it shows, one sentence (trusted text from the gallery list).
        recording: The recording's path as audited (untrusted text).
        profile: Profile name.
        status: ``abort``, ``ok`` or ``unassessable``, as the report's banner.
        headline: The banner's headline (``ABORT at 122.000 s``).
        reason: The abort reason, or the first reason it is not fully assessable, or ''.
        worst_level: Worst skill level name, or ``UNKNOWN``.
        duration_s: Recording duration. [s]
        faults: Number of faults.
        transitions: Number of supervisor transitions.
        html: Link to the HTML report, relative to the index, or None.
        pdf: Link to the PDF report, or None.
        json: Link to the JSON result.
    """

    name: str
    description: str
    recording: str
    profile: str
    status: str
    headline: str
    reason: str
    worst_level: str
    duration_s: float
    faults: int
    transitions: int
    html: str | None
    pdf: str | None
    json: str


def gallery_entry(
    name: str, description: str, result_path: Path, links: Mapping[str, str | None]
) -> GalleryEntry:
    """Read one report's JSON result into an index row.

    Args:
        name: Report name.
        description: What it shows.
        result_path: Its JSON result.
        links: ``html``, ``pdf`` and ``json`` links relative to the index (None when absent).

    Raises:
        ReportError: The file is not a safety-audit result.
    """
    try:
        doc: dict[str, Any] = json.loads(result_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        msg = f"{result_path}: cannot read the JSON result: {err}"
        raise ReportError(msg) from err
    if doc.get("schema") != "safety-audit/result":
        msg = f"{result_path}: not a safety-audit result (schema {doc.get('schema')!r})"
        raise ReportError(msg)
    verdict = doc["verdict"]
    if verdict["aborted"]:
        status, headline = "abort", f"ABORT at {fmt(verdict['abort_t_s'])} s"
        reason = str(verdict["abort_reason"] or "")
    elif not verdict["assessable"] or verdict.get("nothing_assessed"):
        status, headline = "unassessable", "NOT FULLY ASSESSABLE"
        if verdict.get("nothing_assessed"):
            headline = "CANNOT TELL: NOTHING ASSESSED"
        reason = str(verdict["not_assessed"][0]) if verdict["not_assessed"] else ""
    else:
        status, headline, reason = "ok", "No abort", ""
    json_link = links.get("json")
    return GalleryEntry(
        name=name,
        description=description,
        recording=str(doc["recording"]["path"]),
        profile=str(doc["profile"]["name"]),
        status=status,
        headline=headline,
        reason=reason,
        # A result written before issue 14 said HIGH on no data: missing data is not safety.
        worst_level="UNKNOWN"
        if verdict.get("nothing_assessed")
        else str(verdict["worst_level"] or "UNKNOWN"),
        duration_s=float(doc["recording"].get("duration_s", 0.0)),
        faults=len(doc["faults"]),
        transitions=len(doc["transitions"]),
        html=links.get("html"),
        pdf=links.get("pdf"),
        json=json_link if json_link is not None else result_path.name,
    )


def render_index(
    entries: Sequence[GalleryEntry],
    path: Path | str,
    *,
    title: str = "safety-audit gallery",
    tool_version: str = "",
) -> None:
    """Write the index page of a set of reports.

    Args:
        entries: The rows, in the order shown.
        path: Output file; overwritten.
        title: Page title and heading.
        tool_version: The version that wrote the reports, shown in the footer.
    """
    env = environment()
    css = stylesheet()
    counts = {
        status: sum(1 for e in entries if e.status == status)
        for status in ("abort", "unassessable", "ok")
    }
    text = env.get_template(INDEX_TEMPLATE).render(
        entries=entries, css=css, title=title, tool_version=tool_version, counts=counts
    )
    from safety_audit.outputs import write_bytes  # noqa: PLC0415 - atomic, never truncated

    write_bytes(path, text.encode("ascii", "xmlcharrefreplace"))
