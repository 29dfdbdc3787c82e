"""The skill figure's threshold labels: equal thresholds share one, close ones never overlap."""

from __future__ import annotations

import itertools
import warnings
from typing import Any

import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text

from safety_audit.errors import SafetyAuditWarning
from safety_audit.profile import load_profile
from safety_audit.reports import build_report
from safety_audit.reports._figures import (
    FIGURE_WIDTH_IN,
    THRESHOLD_LABEL,
    figure_specs,
    spread,
    style,
)

THRESHOLDS: dict[str, dict[str, float]] = {
    "shipped": {},
    "0.1 apart": {"supervisor.xcrit": 20.0, "supervisor.ycrit": 19.9, "supervisor.zmin": 20.1},
    "equal": {"supervisor.xcrit": 20.0, "supervisor.ycrit": 20.0},
    "all five at the top": {
        "supervisor.zcrit": 61.0,
        "supervisor.zzcrit": 60.9,
        "supervisor.zmin": 60.8,
        "supervisor.xcrit": 60.7,
        "supervisor.ycrit": 60.6,
    },
    "all five at the bottom": {
        "supervisor.zcrit": 0.4,
        "supervisor.zzcrit": 0.3,
        "supervisor.zmin": 0.2,
        "supervisor.xcrit": 0.1,
        "supervisor.ycrit": 0.0,
    },
}


def labels_of(cases: Any, overrides: dict[str, float]) -> list[Text]:
    """Draw the goto figure of a thruster case under these thresholds; return its labels."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)  # ZZcrit != Zcrit, on purpose
        profile = load_profile(overrides=overrides)
    result = cases.make_result(faults=cases.thruster_faults(), profile=profile)
    spec = figure_specs(build_report(result))["skill-goto"]
    with style():
        fig = Figure(figsize=(FIGURE_WIDTH_IN, spec.height_in), layout="constrained")
        FigureCanvasAgg(fig)
        spec.draw(fig)
        fig.canvas.draw()
    return [t for t in fig.findobj(Text) if (t.get_gid() or "").startswith(THRESHOLD_LABEL)]


@pytest.mark.parametrize("name", list(THRESHOLDS))
def test_threshold_labels_never_overlap(cases: Any, name: str) -> None:
    labels = labels_of(cases, THRESHOLDS[name])
    assert labels
    boxes = [t.get_window_extent() for t in labels]
    for (a, ta), (b, tb) in itertools.combinations(zip(boxes, labels, strict=True), 2):
        assert not a.overlaps(b), (name, ta.get_text(), tb.get_text())
    axes = labels[0].axes
    assert axes is not None
    frame = axes.get_window_extent()
    for box, label in zip(boxes, labels, strict=True):  # inside the plot, not on the Gantt
        assert frame.y0 - 1 <= box.y0, (name, label.get_text())
        assert box.y1 <= frame.y1 + 1, (name, label.get_text())


def test_equal_thresholds_share_a_label_and_close_ones_say_their_values(cases: Any) -> None:
    equal = [t.get_text() for t in labels_of(cases, THRESHOLDS["equal"])]
    assert "Xcrit = Ycrit = 20" in equal
    assert "Xcrit = 20" not in equal  # one label for the two, not two on one line
    close = [t.get_text() for t in labels_of(cases, THRESHOLDS["0.1 apart"])]
    assert {"Ycrit = 19.9", "Xcrit = 20", "Zmin = 20.1"} <= set(close)


def test_spread_keeps_labels_apart_and_near_their_lines() -> None:
    assert spread([0.1, 0.5, 0.9], 0.05) == [0.1, 0.5, 0.9]  # far apart: unmoved
    assert spread([0.5, 0.5, 0.5], 0.1) == pytest.approx([0.5, 0.6, 0.7])
    assert spread([0.95, 0.95], 0.1, high=0.95) == pytest.approx([0.85, 0.95])
    assert spread([-0.5], 0.1) == [0.0]
    assert spread([], 0.1) == []
    for wanted in ([0.2, 0.21, 0.22, 0.8, 0.81], [0.0] * 6, [0.9, 0.95, 0.99]):
        out = spread(wanted, 0.05, 0.0, 0.95)
        assert all(b - a >= 0.05 - 1e-12 for a, b in itertools.pairwise(out))
        assert max(out) <= 0.95 + 1e-12
