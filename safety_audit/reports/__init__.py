"""Reports of an audit: plain report data first, then HTML, PDF, JSON, MCAP and CSV/Parquet.

The outputs: the HTML report, the same report as a paginated PDF, the versioned JSON result,
an MCAP overlay to open beside the recording (and a Foxglove layout to view it with,
:func:`write_foxglove_layout`), the timelines as tables, and the CI files: JUnit XML
(:func:`write_junit`) and a Markdown job summary (:func:`write_summary_md`), both read from the
JSON result (:func:`ci_suite`). Every other page is
rendered here too, from the data its analysis returns: the counterfactual replay's page, JSON
and summary (:func:`render_replay_html`), a batch's fleet page (:func:`render_fleet_html`), the
tuning report (:func:`write_tuning_outputs`) and ``profile explain``'s text and JSON
(:func:`format_explanation`). One place, :mod:`safety_audit.reports._templates`, holds the
Jinja2 environment and the stylesheet.

Importing this package loads neither matplotlib nor Jinja2; the renderers import them when
called (STYLE habit 3). Each public name is imported on first use (PEP 562), with only the
module it comes from: the audit's ``--json`` loads the report data and the JSON writer, not the
HTML, PDF, fleet, tuning or replay pages.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # what mypy and IDEs see; at run time __getattr__ imports each on first use
    from safety_audit.reports._coverage import COVERAGE_SCHEMA as COVERAGE_SCHEMA
    from safety_audit.reports._coverage import COVERAGE_SCHEMA_VERSION as COVERAGE_SCHEMA_VERSION
    from safety_audit.reports._coverage import coverage_document as coverage_document
    from safety_audit.reports._coverage import coverage_markdown as coverage_markdown
    from safety_audit.reports._coverage import render_coverage_html as render_coverage_html
    from safety_audit.reports._coverage import write_coverage_outputs as write_coverage_outputs
    from safety_audit.reports._data import AdvisoryRow as AdvisoryRow
    from safety_audit.reports._data import AnomalyRow as AnomalyRow
    from safety_audit.reports._data import Decomposition as Decomposition
    from safety_audit.reports._data import FactorRow as FactorRow
    from safety_audit.reports._data import FaultRow as FaultRow
    from safety_audit.reports._data import IntegrityRow as IntegrityRow
    from safety_audit.reports._data import LevelBand as LevelBand
    from safety_audit.reports._data import MapMarker as MapMarker
    from safety_audit.reports._data import MissionSummary as MissionSummary
    from safety_audit.reports._data import ModeInterval as ModeInterval
    from safety_audit.reports._data import OutcomeRow as OutcomeRow
    from safety_audit.reports._data import PolicyView as PolicyView
    from safety_audit.reports._data import Provenance as Provenance
    from safety_audit.reports._data import ReportData as ReportData
    from safety_audit.reports._data import RequestRow as RequestRow
    from safety_audit.reports._data import RunRow as RunRow
    from safety_audit.reports._data import RunTime as RunTime
    from safety_audit.reports._data import SkillView as SkillView
    from safety_audit.reports._data import TaskView as TaskView
    from safety_audit.reports._data import ThresholdsView as ThresholdsView
    from safety_audit.reports._data import TimelineStep as TimelineStep
    from safety_audit.reports._data import TopicRow as TopicRow
    from safety_audit.reports._data import TrackView as TrackView
    from safety_audit.reports._data import TrajectoryView as TrajectoryView
    from safety_audit.reports._data import TransitionRow as TransitionRow
    from safety_audit.reports._data import UnknownRow as UnknownRow
    from safety_audit.reports._data import VerdictView as VerdictView
    from safety_audit.reports._data import build_report as build_report
    from safety_audit.reports._data import run_time as run_time
    from safety_audit.reports._explain import explanation_to_dict as explanation_to_dict
    from safety_audit.reports._explain import format_explanation as format_explanation
    from safety_audit.reports._export import PARQUET_HINT as PARQUET_HINT
    from safety_audit.reports._export import Exported as Exported
    from safety_audit.reports._export import csv_cell as csv_cell
    from safety_audit.reports._export import export_tables as export_tables
    from safety_audit.reports._fleet import FLEET_TEMPLATE as FLEET_TEMPLATE
    from safety_audit.reports._fleet import render_fleet_html as render_fleet_html
    from safety_audit.reports._fleet_history import (
        FLEET_HISTORY_TEMPLATE as FLEET_HISTORY_TEMPLATE,
    )
    from safety_audit.reports._fleet_history import (
        fleet_history_to_dict as fleet_history_to_dict,
    )
    from safety_audit.reports._fleet_history import (
        render_fleet_history_html as render_fleet_history_html,
    )
    from safety_audit.reports._format import fmt as fmt
    from safety_audit.reports._gallery import GalleryEntry as GalleryEntry
    from safety_audit.reports._gallery import gallery_entry as gallery_entry
    from safety_audit.reports._gallery import render_index as render_index
    from safety_audit.reports._html import render_html as render_html
    from safety_audit.reports._html import render_html_text as render_html_text
    from safety_audit.reports._json import SCHEMA as SCHEMA
    from safety_audit.reports._json import SCHEMA_VERSION as SCHEMA_VERSION
    from safety_audit.reports._json import dumps as dumps
    from safety_audit.reports._json import report_to_dict as report_to_dict
    from safety_audit.reports._json import result_to_dict as result_to_dict
    from safety_audit.reports._json import write_json as write_json
    from safety_audit.reports._junit import CiCase as CiCase
    from safety_audit.reports._junit import CiSuite as CiSuite
    from safety_audit.reports._junit import ci_error_suite as ci_error_suite
    from safety_audit.reports._junit import ci_suite as ci_suite
    from safety_audit.reports._junit import junit_xml as junit_xml
    from safety_audit.reports._junit import write_junit as write_junit
    from safety_audit.reports._layout import foxglove_layout as foxglove_layout
    from safety_audit.reports._layout import write_foxglove_layout as write_foxglove_layout
    from safety_audit.reports._overlay import write_overlay as write_overlay
    from safety_audit.reports._pdf import render_pdf as render_pdf
    from safety_audit.reports._replay import REPLAY_SCHEMA as REPLAY_SCHEMA
    from safety_audit.reports._replay import REPLAY_SCHEMA_VERSION as REPLAY_SCHEMA_VERSION
    from safety_audit.reports._replay import REPLAY_TEMPLATE as REPLAY_TEMPLATE
    from safety_audit.reports._replay import render_replay_html as render_replay_html
    from safety_audit.reports._replay import replay_text as replay_text
    from safety_audit.reports._replay import replay_to_dict as replay_to_dict
    from safety_audit.reports._summary_md import summary_markdown as summary_markdown
    from safety_audit.reports._summary_md import write_summary_md as write_summary_md
    from safety_audit.reports._tuning import METRIC_LABELS as METRIC_LABELS
    from safety_audit.reports._tuning import TUNING_SCHEMA as TUNING_SCHEMA
    from safety_audit.reports._tuning import TUNING_SCHEMA_VERSION as TUNING_SCHEMA_VERSION
    from safety_audit.reports._tuning import TUNING_TEMPLATE as TUNING_TEMPLATE
    from safety_audit.reports._tuning import TuningReport as TuningReport
    from safety_audit.reports._tuning import build_tuning_report as build_tuning_report
    from safety_audit.reports._tuning import render_tuning_html as render_tuning_html
    from safety_audit.reports._tuning import sweep_figure as sweep_figure
    from safety_audit.reports._tuning import tuning_document as tuning_document
    from safety_audit.reports._tuning import write_tuning_outputs as write_tuning_outputs

__all__ = [
    "COVERAGE_SCHEMA",
    "COVERAGE_SCHEMA_VERSION",
    "FLEET_HISTORY_TEMPLATE",
    "FLEET_TEMPLATE",
    "METRIC_LABELS",
    "PARQUET_HINT",
    "REPLAY_SCHEMA",
    "REPLAY_SCHEMA_VERSION",
    "REPLAY_TEMPLATE",
    "SCHEMA",
    "SCHEMA_VERSION",
    "TUNING_SCHEMA",
    "TUNING_SCHEMA_VERSION",
    "TUNING_TEMPLATE",
    "AdvisoryRow",
    "AnomalyRow",
    "CiCase",
    "CiSuite",
    "Decomposition",
    "Exported",
    "FactorRow",
    "FaultRow",
    "GalleryEntry",
    "IntegrityRow",
    "LevelBand",
    "MapMarker",
    "MissionSummary",
    "ModeInterval",
    "OutcomeRow",
    "PolicyView",
    "Provenance",
    "ReportData",
    "RequestRow",
    "RunRow",
    "RunTime",
    "SkillView",
    "TaskView",
    "ThresholdsView",
    "TimelineStep",
    "TopicRow",
    "TrackView",
    "TrajectoryView",
    "TransitionRow",
    "TuningReport",
    "UnknownRow",
    "VerdictView",
    "build_report",
    "build_tuning_report",
    "ci_error_suite",
    "ci_suite",
    "coverage_document",
    "coverage_markdown",
    "csv_cell",
    "dumps",
    "explanation_to_dict",
    "export_tables",
    "fleet_history_to_dict",
    "fmt",
    "format_explanation",
    "foxglove_layout",
    "gallery_entry",
    "junit_xml",
    "render_coverage_html",
    "render_fleet_history_html",
    "render_fleet_html",
    "render_html",
    "render_html_text",
    "render_index",
    "render_pdf",
    "render_replay_html",
    "render_tuning_html",
    "replay_text",
    "replay_to_dict",
    "report_to_dict",
    "result_to_dict",
    "run_time",
    "schema_path",
    "summary_markdown",
    "sweep_figure",
    "tuning_document",
    "write_coverage_outputs",
    "write_foxglove_layout",
    "write_json",
    "write_junit",
    "write_overlay",
    "write_summary_md",
    "write_tuning_outputs",
]


def schema_path() -> str:
    """Return the path of the shipped JSON Schema of the result (``result.schema.json``)."""
    return str(Path(__file__).resolve().with_name("result.schema.json"))


_LAZY = {
    "COVERAGE_SCHEMA": "safety_audit.reports._coverage",
    "COVERAGE_SCHEMA_VERSION": "safety_audit.reports._coverage",
    "coverage_document": "safety_audit.reports._coverage",
    "coverage_markdown": "safety_audit.reports._coverage",
    "render_coverage_html": "safety_audit.reports._coverage",
    "write_coverage_outputs": "safety_audit.reports._coverage",
    "AdvisoryRow": "safety_audit.reports._data",
    "AnomalyRow": "safety_audit.reports._data",
    "CiCase": "safety_audit.reports._junit",
    "CiSuite": "safety_audit.reports._junit",
    "Decomposition": "safety_audit.reports._data",
    "Exported": "safety_audit.reports._export",
    "FLEET_HISTORY_TEMPLATE": "safety_audit.reports._fleet_history",
    "FLEET_TEMPLATE": "safety_audit.reports._fleet",
    "FactorRow": "safety_audit.reports._data",
    "FaultRow": "safety_audit.reports._data",
    "GalleryEntry": "safety_audit.reports._gallery",
    "IntegrityRow": "safety_audit.reports._data",
    "LevelBand": "safety_audit.reports._data",
    "METRIC_LABELS": "safety_audit.reports._tuning",
    "MapMarker": "safety_audit.reports._data",
    "MissionSummary": "safety_audit.reports._data",
    "ModeInterval": "safety_audit.reports._data",
    "OutcomeRow": "safety_audit.reports._data",
    "PARQUET_HINT": "safety_audit.reports._export",
    "PolicyView": "safety_audit.reports._data",
    "Provenance": "safety_audit.reports._data",
    "REPLAY_SCHEMA": "safety_audit.reports._replay",
    "REPLAY_SCHEMA_VERSION": "safety_audit.reports._replay",
    "REPLAY_TEMPLATE": "safety_audit.reports._replay",
    "ReportData": "safety_audit.reports._data",
    "RequestRow": "safety_audit.reports._data",
    "RunRow": "safety_audit.reports._data",
    "RunTime": "safety_audit.reports._data",
    "SCHEMA": "safety_audit.reports._json",
    "SCHEMA_VERSION": "safety_audit.reports._json",
    "SkillView": "safety_audit.reports._data",
    "TUNING_SCHEMA": "safety_audit.reports._tuning",
    "TUNING_SCHEMA_VERSION": "safety_audit.reports._tuning",
    "TUNING_TEMPLATE": "safety_audit.reports._tuning",
    "TaskView": "safety_audit.reports._data",
    "ThresholdsView": "safety_audit.reports._data",
    "TimelineStep": "safety_audit.reports._data",
    "TopicRow": "safety_audit.reports._data",
    "TrackView": "safety_audit.reports._data",
    "TrajectoryView": "safety_audit.reports._data",
    "TransitionRow": "safety_audit.reports._data",
    "TuningReport": "safety_audit.reports._tuning",
    "UnknownRow": "safety_audit.reports._data",
    "VerdictView": "safety_audit.reports._data",
    "build_report": "safety_audit.reports._data",
    "build_tuning_report": "safety_audit.reports._tuning",
    "ci_error_suite": "safety_audit.reports._junit",
    "ci_suite": "safety_audit.reports._junit",
    "csv_cell": "safety_audit.reports._export",
    "dumps": "safety_audit.reports._json",
    "explanation_to_dict": "safety_audit.reports._explain",
    "export_tables": "safety_audit.reports._export",
    "fleet_history_to_dict": "safety_audit.reports._fleet_history",
    "fmt": "safety_audit.reports._format",
    "format_explanation": "safety_audit.reports._explain",
    "foxglove_layout": "safety_audit.reports._layout",
    "gallery_entry": "safety_audit.reports._gallery",
    "junit_xml": "safety_audit.reports._junit",
    "render_fleet_history_html": "safety_audit.reports._fleet_history",
    "render_fleet_html": "safety_audit.reports._fleet",
    "render_html": "safety_audit.reports._html",
    "render_html_text": "safety_audit.reports._html",
    "render_index": "safety_audit.reports._gallery",
    "render_pdf": "safety_audit.reports._pdf",
    "render_replay_html": "safety_audit.reports._replay",
    "render_tuning_html": "safety_audit.reports._tuning",
    "replay_text": "safety_audit.reports._replay",
    "replay_to_dict": "safety_audit.reports._replay",
    "report_to_dict": "safety_audit.reports._json",
    "result_to_dict": "safety_audit.reports._json",
    "run_time": "safety_audit.reports._data",
    "summary_markdown": "safety_audit.reports._summary_md",
    "sweep_figure": "safety_audit.reports._tuning",
    "tuning_document": "safety_audit.reports._tuning",
    "write_foxglove_layout": "safety_audit.reports._layout",
    "write_json": "safety_audit.reports._json",
    "write_junit": "safety_audit.reports._junit",
    "write_overlay": "safety_audit.reports._overlay",
    "write_summary_md": "safety_audit.reports._summary_md",
    "write_tuning_outputs": "safety_audit.reports._tuning",
}
"""Each public name imported on first use, and the module of this package it comes from."""


if not TYPE_CHECKING:  # hidden from mypy, which would otherwise accept any name of the package

    def __getattr__(name: str) -> object:
        """Import a public name on first use (PEP 562), and keep it for the next."""
        module = _LAZY.get(name)
        if module is None:
            msg = f"module {__name__!r} has no attribute {name!r}"
            raise AttributeError(msg)
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value  # the next access is a plain attribute
        return value


def __dir__() -> list[str]:
    """The public names, the not yet imported ones too (for completion in a notebook)."""
    return sorted({*globals(), *__all__})
