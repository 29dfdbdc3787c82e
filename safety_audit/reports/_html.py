"""Stage two of the report: report data rendered into one self-contained HTML file.

Jinja2 and matplotlib (through ``_figures``) are imported inside :func:`render_html_text`, never
at module import. The
template autoescapes everything; only our own stylesheet and our own matplotlib SVG pass
through ``|safe``, each in its own named variable. The JSON result goes through Jinja2's
``tojson``, which escapes ``<``, ``>``, ``&`` and ``'``, so no recorded text can close the
script element. The page loads nothing: no scripts, fonts, images or styles from anywhere.
"""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.errors import ReportError
from safety_audit.reports._format import display, factor_label, fmt
from safety_audit.reports._json import report_to_dict
from safety_audit.reports._templates import environment, stylesheet

if TYPE_CHECKING:
    from safety_audit.reports._data import ReportData

__all__ = ["TEMPLATE", "render_html", "render_html_text", "resolve_generated_at"]

TEMPLATE = "report.html.j2"
"""The report template, in ``safety_audit/reports/templates``."""


def resolve_generated_at(data: ReportData, generated_at: datetime | None = None) -> datetime:
    """Return the report's timestamp, in UTC.

    Args:
        data: The report data (for the recording's end time).
        generated_at: An explicit timestamp; a naive one is taken as UTC.

    Returns:
        ``generated_at`` if given, else ``SOURCE_DATE_EPOCH`` if set, else the recording's end
        (log time), so that the same inputs give the same bytes.

    Raises:
        ReportError: ``SOURCE_DATE_EPOCH`` is set but is not an integer.
    """
    if generated_at is not None:
        if generated_at.tzinfo is None:
            return generated_at.replace(tzinfo=UTC)
        return generated_at.astimezone(UTC)
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if epoch:
        try:
            return datetime.fromtimestamp(int(epoch), UTC)
        except (ValueError, OverflowError, OSError) as err:
            msg = f"SOURCE_DATE_EPOCH must be an integer number of seconds, got {epoch!r}"
            raise ReportError(msg) from err
    seconds, nanos = divmod(data.provenance.end_ns, 1_000_000_000)
    return datetime.fromtimestamp(seconds, UTC).replace(microsecond=nanos // 1000)


def render_html_text(data: ReportData, *, generated_at: datetime | None = None) -> str:
    """Render the report to HTML text (see :func:`render_html`)."""
    # Deferred so that importing safety_audit.reports loads no matplotlib.
    from safety_audit.reports._figures import figure_specs, to_svg  # noqa: PLC0415

    env = environment()
    env.filters["score"] = partial(fmt, places=data.score_places)
    env.filters["value"] = display
    env.filters["factor"] = factor_label
    css = stylesheet()
    # Keyed "skill-<name>" and "map"; each id prefix is unique in the page.
    figures = {
        key: to_svg(spec, f"fig{index}-")
        for index, (key, spec) in enumerate(figure_specs(data).items())
    }
    stamp = resolve_generated_at(data, generated_at).strftime("%Y-%m-%dT%H:%M:%SZ")
    result = report_to_dict(data)
    result["report"] = {"generated_at": stamp}
    # A round trip makes sure the embedded result is plain JSON (and fails here, not in the page).
    result = json.loads(json.dumps(result, allow_nan=False))
    return env.get_template(TEMPLATE).render(
        data=data, css=css, figures=figures, result=result, generated_at=stamp
    )


def render_html(
    data: ReportData, path: Path | str, *, generated_at: datetime | None = None
) -> None:
    """Write the report as one self-contained HTML file.

    Args:
        data: The report data from :func:`~safety_audit.reports.build_report`.
        path: Output file; overwritten.
        generated_at: Timestamp shown in the report; defaults to ``SOURCE_DATE_EPOCH`` or the
            recording's end time, never the wall clock.

    Raises:
        ReportError: ``SOURCE_DATE_EPOCH`` is malformed.
    """
    text = render_html_text(data, generated_at=generated_at)
    # ASCII with character references, as coverage.py writes its pages: no encoding surprises.
    from safety_audit.outputs import write_bytes  # noqa: PLC0415 - atomic, never truncated

    write_bytes(path, text.encode("ascii", "xmlcharrefreplace"))
