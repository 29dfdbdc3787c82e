"""The generic-rule engine: how monitors meet the recording."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from safety_audit.detectors import detect, skill_runs
from safety_audit.detectors.generic import _series
from safety_audit.profile import parse_profile
from safety_audit.readers._types import Signals
from safety_audit.tables import Table

NS = 1_000_000_000

DOC: dict[str, Any] = {
    "name": "t",
    "signals": {
        "odom": {
            "topic": "/odom",
            "type": "nav_msgs/msg/Odometry",
            "period_s": 0.1,
            "fields": {"vx_mps": "twist.twist.linear.x", "qz": "q.z", "qw": "q.w"},
        },
        "events": {"topic": "/events", "type": "std_msgs/msg/String", "fields": {"text": "data"}},
    },
    "tasks": [{"name": "t", "skills": ["drive"]}],
    "skills": {
        "drive": {
            "active": "always",
            "primitives": {
                "speed": {
                    "severity": 2,
                    "extent": 1,
                    "occurrence": 1,
                    "monitors": [{"rule": "limit", "x": "odom.vx_mps", "hi": 1.0}],
                }
            },
        }
    },
}


def signals(vx: np.ndarray, events: list[tuple[float, dict[str, str]]]) -> Signals:
    t = np.arange(len(vx)) * NS // 10
    odom = Table(t, {"vx_mps": vx, "qz": np.zeros(len(vx)), "qw": np.ones(len(vx))})
    text = np.empty(len(events), dtype=object)
    text[:] = [json.dumps(e) for _, e in events]
    ev = Table([round(s * NS) for s, _ in events], {"text": text})
    return Signals(Path("x.mcap"), "mcap", 0, int(t[-1]), {"odom": odom, "events": ev}, ())


def test_an_always_skill_ignores_events_that_name_it() -> None:
    """One run over the whole recording, and each fault once, whatever the events say."""
    profile = parse_profile(yaml.safe_dump(DOC))
    vx = np.where((np.arange(100) >= 40) & (np.arange(100) < 50), 2.0, 0.5)
    sig = signals(
        vx,
        [
            (1.0, {"event": "skill_start", "skill": "drive"}),
            (8.0, {"event": "skill_end", "skill": "drive"}),
        ],
    )
    assert skill_runs(sig, profile) == ()
    detection = detect(sig, profile)
    assert [(r.skill, r.start_ns, r.end_ns) for r in detection.runs] == [("drive", 0, None)]
    (fault,) = detection.faults
    assert (fault.raised_ns, fault.cleared_ns) == (4 * NS, 5 * NS)


def test_yaw_from_a_quaternion_is_wrapped_to_a_half_turn() -> None:
    angles = np.asarray([0.0, 3.0, -3.0, 3.2, -3.2])
    qz = np.append(np.sin(angles / 2), -np.sin(1.0))  # the last: the same rotation as +2 rad
    qw = np.append(np.cos(angles / 2), -np.cos(1.0))
    _, yaw = _series(Table(np.arange(len(qz)), {"qz": qz, "qw": qw}), "yaw_rad")
    expected = (np.append(angles, 2.0) + np.pi) % (2 * np.pi) - np.pi
    assert np.allclose(yaw, expected)
    assert np.all((yaw > -np.pi) & (yaw <= np.pi))
