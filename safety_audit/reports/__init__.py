"""Reports of an audit: plain report data first, then HTML, PDF, JSON, MCAP and CSV/Parquet.

The outputs: the HTML report, the same report as a paginated PDF, the versioned JSON result,
an MCAP overlay to open beside the recording, and the timelines as tables.

Importing this package loads neither matplotlib nor Jinja2; the renderers import them when
called (STYLE habit 3).
"""

from importlib import resources

from safety_audit.reports._data import (
    AdvisoryRow as AdvisoryRow,
)
from safety_audit.reports._data import (
    AnomalyRow as AnomalyRow,
)
from safety_audit.reports._data import (
    Decomposition as Decomposition,
)
from safety_audit.reports._data import (
    FactorRow as FactorRow,
)
from safety_audit.reports._data import (
    FaultRow as FaultRow,
)
from safety_audit.reports._data import (
    IntegrityRow as IntegrityRow,
)
from safety_audit.reports._data import (
    LevelBand as LevelBand,
)
from safety_audit.reports._data import (
    MapMarker as MapMarker,
)
from safety_audit.reports._data import (
    MissionSummary as MissionSummary,
)
from safety_audit.reports._data import (
    ModeInterval as ModeInterval,
)
from safety_audit.reports._data import (
    OutcomeRow as OutcomeRow,
)
from safety_audit.reports._data import (
    PolicyView as PolicyView,
)
from safety_audit.reports._data import (
    Provenance as Provenance,
)
from safety_audit.reports._data import (
    ReportData as ReportData,
)
from safety_audit.reports._data import (
    RequestRow as RequestRow,
)
from safety_audit.reports._data import (
    RunRow as RunRow,
)
from safety_audit.reports._data import (
    SkillView as SkillView,
)
from safety_audit.reports._data import (
    TaskView as TaskView,
)
from safety_audit.reports._data import (
    ThresholdsView as ThresholdsView,
)
from safety_audit.reports._data import (
    TimelineStep as TimelineStep,
)
from safety_audit.reports._data import (
    TopicRow as TopicRow,
)
from safety_audit.reports._data import (
    TrackView as TrackView,
)
from safety_audit.reports._data import (
    TrajectoryView as TrajectoryView,
)
from safety_audit.reports._data import (
    TransitionRow as TransitionRow,
)
from safety_audit.reports._data import (
    UnknownRow as UnknownRow,
)
from safety_audit.reports._data import (
    VerdictView as VerdictView,
)
from safety_audit.reports._data import (
    build_report as build_report,
)
from safety_audit.reports._export import PARQUET_HINT as PARQUET_HINT
from safety_audit.reports._export import Exported as Exported
from safety_audit.reports._export import export_tables as export_tables
from safety_audit.reports._format import fmt as fmt
from safety_audit.reports._gallery import GalleryEntry as GalleryEntry
from safety_audit.reports._gallery import gallery_entry as gallery_entry
from safety_audit.reports._gallery import render_index as render_index
from safety_audit.reports._html import render_html as render_html
from safety_audit.reports._json import SCHEMA as SCHEMA
from safety_audit.reports._json import SCHEMA_VERSION as SCHEMA_VERSION
from safety_audit.reports._json import result_to_dict as result_to_dict
from safety_audit.reports._json import write_json as write_json
from safety_audit.reports._overlay import write_overlay as write_overlay
from safety_audit.reports._pdf import render_pdf as render_pdf

__all__ = [
    "PARQUET_HINT",
    "SCHEMA",
    "SCHEMA_VERSION",
    "AdvisoryRow",
    "AnomalyRow",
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
    "SkillView",
    "TaskView",
    "ThresholdsView",
    "TimelineStep",
    "TopicRow",
    "TrackView",
    "TrajectoryView",
    "TransitionRow",
    "UnknownRow",
    "VerdictView",
    "build_report",
    "export_tables",
    "fmt",
    "gallery_entry",
    "render_html",
    "render_index",
    "render_pdf",
    "result_to_dict",
    "schema_path",
    "write_json",
    "write_overlay",
]


def schema_path() -> str:
    """Return the path of the shipped JSON Schema of the result (``result.schema.json``)."""
    return str(resources.files("safety_audit.reports") / "result.schema.json")
