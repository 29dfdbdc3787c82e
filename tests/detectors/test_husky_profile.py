"""The shipped Husky profile on real recordings: robot_localization's test bags.

``profiles/husky.yaml`` declares only generic rules for a Clearpath Husky (GNSS fix, gyro
against wheel odometry, speed limit), every skill ``active: always``. On ``test1.bag``, the
Husky's own outdoor drive, the GNSS altitude jumps must come out as ``altitude_jump`` faults
on ``localization.gnss`` exactly where the raw altitude steps faster than the declared rate
(computed here from the bag with rosbags and numpy, not with the detector), and the nominal
drive must raise nothing else. Recordings of other robots, whose topics the profile does not
map, must come out UNKNOWN, never High.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from rosbags.highlevel import AnyReader

from safety_audit.model.score import Level
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import MonitorSpec, Profile, load_profile, shipped_profiles

REALDATA = Path(__file__).resolve().parents[2].parent / "shared" / "realdata"
BAGS = REALDATA / "ros1" / "robot_localization"
NS = 1_000_000_000
HUSKY_TOP_SPEED_MPS = 1.0
"""Clearpath's rated top speed of the Husky."""

Raw = dict[str, dict[str, npt.NDArray[np.float64]]]


def husky() -> Profile:
    return load_profile("husky")


def monitor(profile: Profile, skill: str, primitive: str, name: str) -> MonitorSpec:
    return next(m for m in profile.skills[skill].primitive(primitive).monitors if m.name == name)


@pytest.fixture(scope="module")
def bags() -> Path:
    if not (REALDATA / "SOURCES.md").is_file():
        pytest.skip(f"real recordings not available at {REALDATA}")
    return BAGS


@pytest.fixture(scope="module")
def audited(bags: Path) -> Callable[[str], AuditResult]:
    cache: dict[str, AuditResult] = {}

    def get(name: str) -> AuditResult:
        if name not in cache:
            cache[name] = audit(bags / name, husky(), progress=False)
        return cache[name]

    return get


@pytest.fixture(scope="module")
def raw_test1(bags: Path) -> Raw:
    """test1.bag's fix, IMU and odometry read straight from the bag: log times and fields."""
    fields = {
        "/fix": {"alt_m": "altitude"},
        "/imu/data": {"wy_radps": "angular_velocity.y", "wz_radps": "angular_velocity.z"},
        "/husky_velocity_controller/odom": {
            "vx_mps": "twist.twist.linear.x",
            "wz_radps": "twist.twist.angular.z",
        },
    }
    rows: dict[str, list[list[float]]] = {topic: [] for topic in fields}
    with AnyReader([bags / "test1.bag"]) as reader:
        start = reader.start_time
        conns = [c for c in reader.connections if c.topic in fields]
        for conn, t_ns, data in reader.messages(connections=conns):
            msg = reader.deserialize(data, conn.msgtype)
            values = []
            for path in fields[conn.topic].values():
                obj: Any = msg
                for part in path.split("."):
                    obj = getattr(obj, part)
                values.append(float(obj))
            rows[conn.topic].append([float(t_ns - start), *values])
    out: Raw = {}
    for topic, cols in fields.items():
        table = np.asarray(rows[topic], dtype=np.float64)
        out[topic] = {"t_ns": table[:, 0], **{c: table[:, i + 1] for i, c in enumerate(cols)}}
    return out


def expected_jump_episodes(
    t_ns: npt.NDArray[np.float64], x: npt.NDArray[np.float64], max_rate: float, heal_s: float
) -> list[tuple[int, int | None, float]]:
    """(raised, cleared, peak rate) of a jump rule, recomputed from the samples.

    A sample jumps when |x[i] - x[i-1]| / (t[i] - t[i-1]) > max_rate; a jump raises at once; the
    episode clears at the first sample at least ``heal_s`` after the first sample of an unbroken
    run of non-jumping samples.
    """
    rate = np.abs(np.diff(x)) / (np.diff(t_ns) / NS)
    bad = np.concatenate([[False], rate > max_rate])
    rates = np.concatenate([[0.0], rate])
    out: list[tuple[int, int | None, float]] = []
    raised: int | None = None
    good_since: float | None = None
    peak = 0.0
    for t, is_bad, r in zip(t_ns, bad, rates, strict=True):
        if raised is None:
            if is_bad:
                raised, good_since, peak = int(t), None, r
            continue
        if is_bad:
            good_since, peak = None, max(peak, r)
            continue
        good_since = t if good_since is None else good_since
        if t >= good_since + heal_s * NS:
            out.append((raised, int(t), peak))
            raised = None
    if raised is not None:
        out.append((raised, None, peak))
    return out


def test_the_husky_profile_is_shipped_and_loads() -> None:
    profile = husky()
    assert "husky" in shipped_profiles()
    assert set(profile.skills) == {"localization", "drive"}
    assert all(s.active == "always" for s in profile.skills.values())
    assert profile.tasks[0].skills == ("localization", "drive")
    assert profile.supervisor.zzcrit > profile.supervisor.zcrit
    # The IMU is mounted y-up: its yaw rate is angular_velocity.y.
    assert profile.signals["imu"].fields["wz_radps"] == "angular_velocity.y"
    gyro = monitor(profile, "localization", "heading_rate", "gyro_vs_wheels")
    assert gyro.refs == {"a": ("odom", "wz_radps"), "b": ("imu", "wz_radps")}
    # The jump and speed bounds sit above what the robot can physically do.
    jump = monitor(profile, "localization", "gnss", "altitude_jump")
    assert jump.params["max_rate"] > HUSKY_TOP_SPEED_MPS
    speed = monitor(profile, "drive", "speed", "over_speed")
    assert speed.params["hi"] > HUSKY_TOP_SPEED_MPS


def test_the_imu_yaw_axis_is_y_in_test1(raw_test1: Raw) -> None:
    """Why the profile reads angular_velocity.y: it is the one that follows the wheels."""
    imu, odom = raw_test1["/imu/data"], raw_test1["/husky_velocity_controller/odom"]
    at = np.searchsorted(imu["t_ns"], odom["t_ns"], side="right") - 1
    ok = at >= 0
    wheels = odom["wz_radps"][ok]
    gyro_y, gyro_z = imu["wy_radps"][at[ok]], imu["wz_radps"][at[ok]]
    assert np.corrcoef(gyro_y, wheels)[0, 1] > 0.8
    assert abs(np.corrcoef(gyro_z, wheels)[0, 1]) < 0.1
    gain = float(np.dot(wheels, gyro_y) / np.dot(wheels, wheels))
    assert 0.95 < gain < 1.05


def test_test1_altitude_jumps_are_gnss_faults_where_they_happen(
    audited: Callable[[str], AuditResult], raw_test1: Raw
) -> None:
    result = audited("test1.bag")
    fix = raw_test1["/fix"]
    rule = monitor(result.profile, "localization", "gnss", "altitude_jump")
    expected = expected_jump_episodes(
        fix["t_ns"], fix["alt_m"], rule.params["max_rate"], rule.heal_s
    )
    # The jumps are in the altitude's collapse after its +13.8 m peak: more than 20 m lost
    # within the 40 s after the peak, while the robot drives on level ground at 1 m/s.
    peak_at = fix["t_ns"][np.argmax(fix["alt_m"])]
    after = (fix["t_ns"] > peak_at) & (fix["t_ns"] < peak_at + 40 * NS)
    assert fix["alt_m"].max() - fix["alt_m"][after].min() > 20.0
    assert expected
    assert all(peak_at < raised < peak_at + 40 * NS for raised, _, _ in expected)

    start = result.recording.start_ns
    gnss = [f for f in result.detection.faults if f.primitive == "gnss"]
    assert all(f.skill == "localization" and f.rule == "altitude_jump" for f in gnss)
    got = [
        (f.raised_ns - start, f.cleared_ns - start if f.cleared_ns is not None else None)
        for f in gnss
    ]
    assert got == [(raised, cleared) for raised, cleared, _ in expected]
    for fault, (_, _, peak) in zip(gnss, expected, strict=True):
        assert fault.evidence["peak"] == pytest.approx(peak, rel=1e-6)
    # Intermittent on an Eminent GNSS primitive: 2×2×(1 + 1×3) = 16, Medium; no abort.
    assert np.nanmax(result.scores.skills["localization"]) == 16.0
    assert result.scores.worst_level("localization") is Level.MEDIUM
    assert not result.verdict.aborted


def test_test1_is_a_nominal_drive_for_the_other_rules(
    audited: Callable[[str], AuditResult], raw_test1: Raw
) -> None:
    result = audited("test1.bag")
    odom = raw_test1["/husky_velocity_controller/odom"]
    # Nominal: the wheels never go faster than 2 % over the rated top speed.
    assert np.abs(odom["vx_mps"]).max() < 1.02 * HUSKY_TOP_SPEED_MPS
    assert [f.rule for f in result.detection.faults if f.rule != "altitude_jump"] == []
    for column in ("localization.heading_rate", "drive.speed"):
        values = result.scores.primitives[column]
        known = values[~np.isnan(values)]
        assert (known == 0.0).all(), column
    # Their only UNKNOWN is the instant before the odometry's first message.
    first_odom = result.recording.start_ns + int(odom["t_ns"][0])
    for u in result.detection.unknown:
        if u.primitive in ("heading_rate", "speed"):
            assert u.end_ns <= first_odom, u


@pytest.mark.parametrize("name", ["test2.bag", "test1_old_xsens.bag", "test3_ardrone.bag"])
def test_recordings_without_the_husky_topics_are_unknown_never_high(
    audited: Callable[[str], AuditResult], name: str
) -> None:
    result = audited(name)
    start, end = result.recording.start_ns, result.recording.end_ns
    assert result.detection.faults == ()
    spans = [(u.start_ns, u.end_ns) for u in result.detection.unknown if u.primitive == "gnss"]
    assert spans == [(start, end)]
    assert np.isnan(result.scores.primitives["localization.gnss"]).all()
    assert result.scores.worst_level("localization") is None
    assert result.scores.worst_level("drive") is None
    assert result.verdict.worst_level is None
    assert not result.verdict.assessable
