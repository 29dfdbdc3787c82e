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
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from safety_audit.reports._data import RunTime, recording_span, run_time
from safety_audit.reports._format import display, factor_label, fmt
from safety_audit.reports._json import report_to_dict
from safety_audit.reports._templates import environment, stylesheet

if TYPE_CHECKING:
    from datetime import datetime

    from safety_audit.reports._data import ReportData

__all__ = ["TEMPLATE", "render_html", "render_html_text"]

TEMPLATE = "report.html.j2"
"""The report template, in ``safety_audit/reports/templates``."""


def render_html_text(data: ReportData, *, generated_at: datetime | RunTime | None = None) -> str:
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
    run = run_time(generated_at)
    result = report_to_dict(data, run_at=run)
    result["report"] = {"generated_at": run.iso}
    # A round trip makes sure the embedded result is plain JSON (and fails here, not in the page).
    result = json.loads(json.dumps(result, allow_nan=False))
    return env.get_template(TEMPLATE).render(
        data=data,
        css=css,
        figures=figures,
        result=result,
        run=run,
        recording_span=recording_span(data.provenance),
    )


def render_html(
    data: ReportData, path: Path | str, *, generated_at: datetime | RunTime | None = None
) -> None:
    """Write the report as one self-contained HTML file.

    Args:
        data: The report data from :func:`~safety_audit.reports.build_report`.
        path: Output file; overwritten.
        generated_at: When the audit ran, as the report shows it; defaults to
            ``SOURCE_DATE_EPOCH`` if set (for byte-identical output), else the wall clock now
            (see :func:`~safety_audit.reports._data.run_time`). The recording's own start and
            end (log time) are shown beside it, labelled as such.

    Raises:
        ConfigError: ``SOURCE_DATE_EPOCH`` is malformed.
    """
    text = render_html_text(data, generated_at=generated_at)
    # ASCII with character references, as coverage.py writes its pages: no encoding surprises.
    from safety_audit.outputs import write_bytes  # noqa: PLC0415 - atomic, never truncated

    write_bytes(path, text.encode("ascii", "xmlcharrefreplace"))
