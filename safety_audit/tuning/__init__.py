"""Thresholds and occurrence levels learned from a corpus of labelled recordings.

``tune`` reads every recording once, evaluates profile variants over the corpus (detector
windows and limits re-run detection; supervisor thresholds only the replay), and recommends an
overlay of profile values under a stated objective. The HTML tuning report shows the sweeps as
curves. ``docs/tuning.md`` is the guide: inputs, truth formats, outputs, how to read the curves.
"""

from safety_audit.tuning.corpus import (
    CSV_COLUMNS,
    Corpus,
    Label,
    Mission,
    MissionTruth,
    find_recordings,
    load_truths,
    read_corpus,
)
from safety_audit.tuning.metrics import METRICS, Metrics, MissionScore
from safety_audit.tuning.recommend import (
    DEFAULT_OBJECTIVE,
    OccurrenceRow,
    TuningResult,
    overlay_yaml,
    parse_objective,
    tune,
)
from safety_audit.tuning.sweep import Parameter, Point, Sensitivity

__all__ = [
    "CSV_COLUMNS",
    "DEFAULT_OBJECTIVE",
    "METRICS",
    "Corpus",
    "Label",
    "Metrics",
    "Mission",
    "MissionScore",
    "MissionTruth",
    "OccurrenceRow",
    "Parameter",
    "Point",
    "Sensitivity",
    "TuningResult",
    "find_recordings",
    "load_truths",
    "overlay_yaml",
    "parse_objective",
    "read_corpus",
    "tune",
]
