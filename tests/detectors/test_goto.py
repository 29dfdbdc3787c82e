"""The GoTo rules on synthetic signals with a known truth."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from safety_audit.detectors import detect, skill_runs
from safety_audit.detectors.goto import _healed, _Source, _Thrust
from safety_audit.domains import FaultSource, Persistence
from safety_audit.profile import load_profile
from safety_audit.readers._types import IntegrityIssue, IntegrityKind, Signals
from safety_audit.tables import Table

NS = 1_000_000_000
PROFILE = load_profile()
PARAMS = {
    "tolerance_m": 1.0,
    "tolerance_deg": 5.0,
    "vn_mps": 1.0,
    "timeout_s": 120.0,
    "p1_s": 5.0,
    "p2_s": 2.0,
    "a_max_mps2": 0.5,
}


def frame(t_s: np.ndarray, **cols: np.ndarray) -> Table:
    t_ns = (t_s * NS).round().astype(np.int64)
    return Table(t_ns, {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()})


def text_column(values: list[str]) -> np.ndarray:
    column = np.empty(len(values), dtype=object)
    column[:] = values
    return column


def events(start_s: float, end_s: float | None, timeout_s: float = 120.0) -> Table:
    rows = [
        (0.0, {"event": "mission_start", "task": "inspection"}),
        (
            start_s,
            {
                "event": "skill_start",
                "task": "inspection",
                "skill": "goto",
                "params": {**PARAMS, "timeout_s": timeout_s},
            },
        ),
    ]
    if end_s is not None:
        rows.append(
            (
                end_s,
                {"event": "skill_end", "task": "inspection", "skill": "goto", "result": "success"},
            )
        )
    t_ns = [round(t * NS) for t, _ in rows]
    return Table(t_ns, {"text": text_column([json.dumps(e) for _, e in rows])})


def mission(
    x_of_t: np.ndarray | None = None,
    duration_s: float = 60.0,
    accel_burst: tuple[float, float] | None = None,
    thrust_cut: tuple[float, float] | None = None,
    drop: tuple[str, ...] = (),
    timeout_s: float = 120.0,
    end: bool = True,
) -> Signals:
    """A GoTo along +x from the origin to (50, 0), heading already aligned, final theta 0."""
    t = np.arange(0.0, duration_s, 0.02)
    x = np.minimum(50.0, 1.0 * t) if x_of_t is None else x_of_t(t)
    zeros = np.zeros_like(t)
    frames = {
        "odom": frame(
            t, x_m=x, y_m=zeros, qz=zeros, qw=np.ones_like(t), vx_mps=zeros + 1.0, wz_radps=zeros
        ),
        "goal": frame(
            np.asarray([0.0]),
            x_m=np.asarray([50.0]),
            y_m=np.asarray([0.0]),
            qz=np.asarray([0.0]),
            qw=np.asarray([1.0]),
        ),
        "events": events(0.0, duration_s - 0.5 if end else None, timeout_s),
    }
    ti = np.arange(0.0, duration_s, 0.01)
    ax = np.full_like(ti, 0.05)
    if accel_burst is not None:
        ax[(ti >= accel_burst[0]) & (ti < accel_burst[1])] = 0.9
    frames["imu"] = frame(
        ti,
        ax_mps2=ax,
        ay_mps2=np.zeros_like(ti),
        az_mps2=np.full_like(ti, 9.8),
        wz_radps=np.zeros_like(ti),
    )
    tt = np.arange(0.0, duration_s, 0.05)
    cmd = np.full_like(tt, 0.5)
    fb = cmd.copy()
    if thrust_cut is not None:
        fb[(tt >= thrust_cut[0]) & (tt < thrust_cut[1])] = 0.0
    frames["thrust_cmd"] = frame(tt, left=cmd, right=cmd)
    frames["thrust_fb"] = frame(tt, left=fb, right=cmd)
    for name in drop:
        frames.pop(name)
    integrity = tuple(
        IntegrityIssue(
            IntegrityKind.MISSING_TOPIC,
            PROFILE.signals[n].topic,
            0,
            round(duration_s * NS),
            "not in the recording",
        )
        for n in drop
    )
    return Signals(Path("synthetic.mcap"), "mcap", 0, round(duration_s * NS), frames, integrity)


def test_runs_take_event_params() -> None:
    runs = skill_runs(mission(timeout_s=90.0), PROFILE)
    assert len(runs) == 1
    assert runs[0].params["timeout_s"] == 90.0
    assert runs[0].result == "success"


def test_nominal_has_no_fault() -> None:
    detection = detect(mission(), PROFILE)
    assert detection.faults == ()
    assert detection.unknown == ()


def test_stall_raises_intermittent_line_fault_that_clears() -> None:
    def x(t: np.ndarray) -> np.ndarray:
        # Moves, stalls from 10 s to 20 s, moves again.
        return np.minimum(50.0, np.where(t < 10, t, np.where(t < 20, 10.0, t - 10.0)))

    detection = detect(mission(x_of_t=x, thrust_cut=(9.0, 20.0)), PROFILE)
    line = [f for f in detection.faults if f.primitive == "line"]
    assert len(line) == 1
    fault = line[0]
    assert fault.persistence is Persistence.INTERMITTENT
    # Raised once the distance has not fallen by 0.05 m over P1 = 5 s: about 15 s.
    assert 14.9 * NS <= fault.raised_ns <= 15.1 * NS
    assert fault.cleared_ns is not None
    assert 20.0 * NS <= fault.cleared_ns <= 20.2 * NS
    assert fault.source is FaultSource.HARDWARE
    assert fault.evidence["thrust_departed_s"] >= 0.5


def test_stall_without_thruster_departure_is_software() -> None:
    def x(t: np.ndarray) -> np.ndarray:
        return np.minimum(50.0, np.where(t < 10, t, np.where(t < 20, 10.0, t - 10.0)))

    detection = detect(mission(x_of_t=x), PROFILE)
    assert [f.source for f in detection.faults] == [FaultSource.SOFTWARE]


def test_acceleration_above_max_for_more_than_p2() -> None:
    detection = detect(mission(accel_burst=(30.0, 33.0), thrust_cut=(29.0, 33.0)), PROFILE)
    acc = [f for f in detection.faults if f.primitive == "acceleration_control"]
    assert len(acc) == 1
    assert 32.0 * NS <= acc[0].raised_ns <= 32.3 * NS
    assert acc[0].source is FaultSource.HARDWARE


def test_short_acceleration_burst_is_not_a_fault() -> None:
    detection = detect(mission(accel_burst=(30.0, 31.5)), PROFILE)
    assert detection.faults == ()


def test_timeout_makes_every_primitive_permanent() -> None:
    def crawl(t: np.ndarray) -> np.ndarray:
        return 0.2 * t  # never arrives

    detection = detect(mission(x_of_t=crawl, duration_s=40.0, timeout_s=30.0), PROFILE)
    permanent = [f for f in detection.faults if f.persistence is Persistence.PERMANENT]
    assert sorted(f.primitive for f in permanent) == ["acceleration_control", "line", "rotation"]
    assert all(f.raised_ns == 30 * NS for f in permanent)
    assert all(f.source is FaultSource.UNKNOWN for f in permanent)  # no prior fault


def test_missing_odom_makes_motion_primitives_unknown() -> None:
    detection = detect(mission(drop=("odom",)), PROFILE)
    assert {u.primitive for u in detection.unknown} == {"line", "rotation"}
    assert len(detection.unknown) == 2  # one interval per primitive, however many reasons
    assert all(u.end_ns > u.start_ns for u in detection.unknown)


@pytest.mark.parametrize("text", ["not json", "[1, 2]"])
def test_bad_event_text_is_skipped_with_a_warning(text: str) -> None:
    signals = mission()
    ev = signals.frames["events"]
    t_ns = np.append(ev.t_ns, 1)  # a row at 1 ns, between the start's events and the end's
    order = np.argsort(t_ns, kind="stable")
    ev = Table(t_ns[order], {"text": text_column([*ev["text"].tolist(), text])[order]})
    frames = {**signals.frames, "events": ev}
    bad = Signals(signals.path, signals.format, 0, signals.end_ns, frames, ())
    with pytest.warns(UserWarning, match="not JSON objects"):
        runs = skill_runs(bad, PROFILE)
    assert len(runs) == 1


def test_lapses_shorter_than_heal_join_one_fault_within_a_phase() -> None:
    t = np.arange(10, dtype=np.int64) * 100_000_000  # 0.1 s steps
    active = np.ones(10, dtype=bool)
    runs = [(0, 2), (3, 5), (8, 9)]  # lapses of 0.1 s and 0.3 s
    assert _healed(runs, t, active, 0) == runs  # the paper: a lapse clears at once
    assert _healed(runs, t, active, 150_000_000) == [(0, 5), (8, 9)]
    assert _healed(runs, t, active, 400_000_000) == [(0, 9)]
    active[6] = False  # the phase ends between them: never joined across
    assert _healed(runs, t, active, 400_000_000) == [(0, 5), (8, 9)]


def test_heal_s_is_a_goto_detector_setting() -> None:
    assert load_profile().detectors["goto"].heal_s == 0.0  # the paper's Zarco: no hysteresis
    assert load_profile("zarco_mission").detectors["goto"].heal_s == 1.0


@pytest.mark.parametrize(
    ("signal", "column", "primitives"),
    [
        ("odom", "qz", {"line", "rotation"}),
        ("goal", "y_m", {"line", "rotation"}),
        ("imu", "ay_mps2", {"acceleration_control"}),
    ],
)
def test_a_column_the_rules_read_but_the_profile_does_not_map_is_unknown(
    signal: str, column: str, primitives: set[str]
) -> None:
    """A profile that maps odom without its quaternion: UNKNOWN with the reason, no KeyError."""
    signals = mission()
    frames = dict(signals.frames)
    kept = {c: v for c, v in frames[signal].items() if c != column}
    frames[signal] = Table(frames[signal].t_ns, kept)
    detection = detect(dataclasses.replace(signals, frames=frames), PROFILE)
    gaps = {u.primitive for u in detection.unknown if f"{signal}.{column}" in u.reason}
    assert gaps == primitives
    assert not [f for f in detection.faults if f.primitive in primitives and f.rule != "timeout"]


def test_a_run_without_vn_is_still_assessed() -> None:
    """The paper gives GoTo a nominal speed that no rule reads; its absence blinds nothing."""
    signals = mission()
    events = signals.frames["events"]
    texts = [t.replace('"vn_mps": 1.0, ', "") for t in events["text"]]
    events = Table(events.t_ns, {"text": text_column(texts)})
    no_default = dataclasses.replace(
        PROFILE.skills["goto"], params={k: v for k, v in PARAMS.items() if k != "vn_mps"}
    )
    profile = dataclasses.replace(PROFILE, skills={**PROFILE.skills, "goto": no_default})
    frames = {**signals.frames, "events": events}
    detection = detect(dataclasses.replace(signals, frames=frames), profile)
    assert detection.unknown == ()
    assert "vn_mps" not in detection.runs[0].params


def _reference_decide(
    t_fb: np.ndarray, dev: np.ndarray, tolerance: float, start: int, stop: int
) -> tuple[int, float, float] | None:
    """The source window as the rule first read it: masks over the whole recording."""
    inside = (t_fb >= start) & (t_fb <= stop)
    if inside.sum() < 2:
        return None
    widths = np.diff(t_fb, append=t_fb[-1])
    seconds = float(widths[inside & (dev > tolerance)].sum()) / 1e9
    return int(inside.sum()), float(dev[inside].max()), seconds


@pytest.mark.parametrize("shuffled", [False, True])
def test_source_window_matches_the_whole_recording_masks(shuffled: bool) -> None:
    """The source decision read from one precomputed deviation equals the per-fault masks.

    Sorted times (with repeats) take the slice path, unsorted ones the mask path; windows
    start and stop on samples, between them and outside the recording.
    """
    params = PROFILE.detectors["goto"]
    rng = np.random.default_rng(17)
    for _ in range(40):
        n = int(rng.integers(2, 60))
        t_cmd = np.sort(rng.integers(0, 20 * NS, n))
        t_fb = np.sort(rng.integers(0, 20 * NS, n))
        t_fb[rng.random(n) < 0.2] = t_fb[0]  # repeated times
        t_fb.sort()
        if shuffled:
            rng.shuffle(t_fb)
        cmd = Table(t_cmd, {"left": rng.random(n), "right": rng.random(n)})
        fb = Table(t_fb, {"left": rng.random(n), "right": rng.random(n)})
        thrust = _Thrust({"thrust_cmd": cmd, "thrust_fb": fb})
        source = _Source(thrust, params)
        for _ in range(10):
            a, b = sorted(int(x) for x in rng.choice(np.concatenate([t_fb, [-NS, 30 * NS]]), 2))
            b += int(rng.integers(0, 2)) * int(rng.integers(1, NS))
            ref = _reference_decide(thrust.t_ns, thrust.dev, params.thrust_tolerance, a, b)
            got, evidence = source.decide(a, b)
            if ref is None:
                assert got is FaultSource.UNKNOWN
                continue
            assert evidence["thrust_max_deviation"] == ref[1]
            assert evidence["thrust_departed_s"] == ref[2]
            hardware = ref[2] >= params.thrust_min_s
            assert got is (FaultSource.HARDWARE if hardware else FaultSource.SOFTWARE)
