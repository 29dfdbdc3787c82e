"""MODEL.md section 5: the SC- and LV- golden cases, one test per ID."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from safety_audit.detectors._records import Detection, FaultRecord
from safety_audit.domains import (
    Availability,
    Extent,
    FaultSource,
    Occurrence,
    Persistence,
    Severity,
)
from safety_audit.errors import ScoringError
from safety_audit.model import (
    Level,
    leite2018_psi,
    leite2018_score,
    level_of,
    levels_of,
    reachable_scores,
    score,
)
from safety_audit.profile import load_profile

PROFILE = load_profile()
GOTO = PROFILE.skills["goto"]
LINE, ROTATION, ACC = (
    GOTO.primitive("line"),
    GOTO.primitive("rotation"),
    GOTO.primitive("acceleration_control"),
)
P_ALL = (Persistence.INTERMITTENT, Persistence.PERMANENT)


def goto_scores(chi: dict[str, int], persistence: Persistence) -> dict[str, float]:
    """Score each GoTo primitive with the paper's static factors."""
    return {
        p.name: leite2018_score(
            int(p.severity), int(p.extent), chi[p.name], int(persistence), int(p.occurrence)
        )
        for p in GOTO.primitives
    }


def test_SC_01_psi_table1_rows() -> None:
    rows = [(p, o) for p in (1, 2) for o in (1, 2, 3, 4)]
    psi = [float(leite2018_psi(p, o)) for p, o in rows]
    assert psi == [1, 2, 3, 4, 2, 4, 6, 8]  # the printed table says 5 for High/Permanent (E1)


def test_SC_02_high_permanent_chi_plus_psi() -> None:
    psi = float(leite2018_psi(Persistence.PERMANENT, Occurrence.HIGH))
    assert [chi + psi for chi in (0, 1, 2)] == [6, 7, 8]


@pytest.mark.parametrize(
    ("upsilon", "s", "expected"),
    [((6, 2), 10, 120), ((6, 1), 7, 42), ((2, 2), 10, 40), ((2, 1), 10, 20), ((0, 1), 5, 0)],
)
def test_SC_03_table2_cells(upsilon: tuple[int, int], s: int, expected: float) -> None:
    severity, extent = upsilon
    # Decompose s = χ + ψ into domain values: find any (χ, P, O) giving s.
    combos = [
        (c, p, o)
        for c, p, o in itertools.product((0, 1, 2), (1, 2), (1, 2, 3, 4))
        if c + p * o == s
    ]
    assert combos, s
    for c, p, o in combos:
        assert leite2018_score(severity, extent, c, p, o) == expected


def test_SC_04_line_range() -> None:
    values = reachable_scores(LINE.severity, LINE.extent, LINE.occurrence, persistence=P_ALL)
    assert (min(values), max(values)) == (12, 48)
    assert values == {12, 24, 36, 48}


def test_SC_05_rotation_range() -> None:
    values = reachable_scores(ROTATION.severity, ROTATION.extent, ROTATION.occurrence)
    assert (min(values), max(values)) == (8, 24)
    assert values == {8, 12, 16, 20, 24}


def test_SC_06_acceleration_control_range() -> None:
    values = reachable_scores(ACC.severity, ACC.extent, ACC.occurrence)
    assert (min(values), max(values)) == (36, 96)
    assert values == {36, 48, 60, 72, 84, 96}


def hardware_faults(persistence: Persistence, t0: int = 0) -> Detection:
    """A thruster (hardware) fault on every GoTo primitive."""
    return Detection(
        faults=tuple(
            FaultRecord(
                id=f"F{i:03d}",
                skill="goto",
                primitive=p.name,
                rule="test",
                persistence=persistence,
                source=FaultSource.HARDWARE,
                raised_ns=t0,
                cleared_ns=None,
            )
            for i, p in enumerate(GOTO.primitives, start=1)
        )
    )


def test_SC_07_thruster_intermittent() -> None:
    timeline = score(hardware_faults(Persistence.INTERMITTENT), PROFILE, 0, 10)
    row = timeline.primitives.to_pandas().iloc[0]
    assert row["goto.line"] == 36  # the paper prints 24 (E2)
    assert row["goto.rotation"] == 16  # the paper prints 8 (E3)
    assert row["goto.acceleration_control"] == 60
    assert timeline.skills["goto"][0] == 60
    assert level_of(60) is Level.SERIOUS
    assert timeline.argmax["goto"][0] == "acceleration_control"


def test_SC_08_thruster_after_timeout() -> None:
    timeline = score(hardware_faults(Persistence.PERMANENT), PROFILE, 0, 10)
    row = timeline.primitives.to_pandas().iloc[0]
    assert (row["goto.line"], row["goto.rotation"], row["goto.acceleration_control"]) == (
        48,
        24,
        96,
    )
    assert timeline.skills["goto"][0] == 96
    assert level_of(96) is Level.FATAL


def test_SC_09_acceleration_control_permanent_any_chi() -> None:
    values = [
        leite2018_score(int(ACC.severity), int(ACC.extent), chi, 2, int(ACC.occurrence))
        for chi in (0, 1, 2)
    ]
    assert values == [72, 84, 96]
    assert all(level_of(v) is Level.FATAL for v in values)


def test_SC_10_software_intermittent() -> None:
    chi = {
        n: int(GOTO.primitive(n).chi_by_source[FaultSource.SOFTWARE])
        for n in ("line", "rotation", "acceleration_control")
    }
    assert chi == {"line": 2, "rotation": 1, "acceleration_control": 0}
    got = goto_scores(chi, Persistence.INTERMITTENT)
    assert (got["line"], got["rotation"], got["acceleration_control"]) == (36, 12, 36)
    assert max(got.values()) == 36
    assert level_of(36) is Level.WEAK


def test_SC_11_software_permanent() -> None:
    chi = {
        n: int(GOTO.primitive(n).chi_by_source[FaultSource.SOFTWARE])
        for n in ("line", "rotation", "acceleration_control")
    }
    got = goto_scores(chi, Persistence.PERMANENT)
    assert (got["line"], got["rotation"], got["acceleration_control"]) == (48, 20, 72)
    assert level_of(max(got.values())) is Level.FATAL


def test_SC_12_no_active_fault_scores_zero() -> None:
    timeline = score(Detection(faults=()), PROFILE, 0, 10)
    assert (timeline.primitives.to_pandas().iloc[0] == 0).all()
    assert timeline.skills["goto"][0] == 0
    assert timeline.worst_level("goto") is Level.HIGH
    # A naive formula would give a healthy Line Υ×(χ+ψ) = 12 (E8).
    assert leite2018_score(6, 2, 0, 1, 1) == 12


@pytest.mark.parametrize(
    ("e", "c", "p", "o"), list(itertools.product((1, 2), (0, 1, 2), (1, 2), (1, 4)))
)
def test_SC_13_severity_absence_is_zero(e: int, c: int, p: int, o: int) -> None:
    assert leite2018_score(Severity.ABSENCE, e, c, p, o) == 0


def test_SC_14_two_faults_on_one_primitive_take_max() -> None:
    faults = (
        FaultRecord(
            "F001",
            "goto",
            "acceleration_control",
            "t",
            Persistence.INTERMITTENT,
            FaultSource.HARDWARE,
            0,
            None,
            chi=Availability.SINGULAR,
        ),
        FaultRecord(
            "F002",
            "goto",
            "acceleration_control",
            "t",
            Persistence.PERMANENT,
            FaultSource.SOFTWARE,
            0,
            None,
            chi=Availability.REDUNDANT,
        ),
    )
    timeline = score(Detection(faults=faults), PROFILE, 0, 10)
    assert timeline.primitives["goto.acceleration_control"][0] == max(60, 72) == 72


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"severity": 3}, "severity"),
        ({"occurrence": 5}, "occurrence"),
        ({"availability": 3}, "availability"),
    ],
)
def test_SC_15_out_of_domain_rejected(kwargs: dict[str, int], needle: str) -> None:
    args = {"severity": 6, "extent": 2, "availability": 2, "persistence": 1, "occurrence": 3}
    args.update(kwargs)
    with pytest.raises(ScoringError, match=needle):
        leite2018_score(**args)


def test_LV_01_band_edges() -> None:
    values = [0, 5, 6, 20, 21, 42, 43, 60, 61, 120]
    expected = "HHMMWWSSFF"
    got = "".join(Level(int(c)).name[0] for c in levels_of(values))
    assert got == expected


FATAL_SET = {72, 84, 96, 108, 120}
ALL_26 = {
    0,
    2,
    4,
    6,
    8,
    10,
    12,
    14,
    16,
    18,
    20,
    24,
    28,
    30,
    32,
    36,
    40,
    42,
    48,
    54,
    60,
    72,
    84,
    96,
    108,
    120,
}


def test_LV_02_all_reachable_values() -> None:
    values = reachable_scores()
    assert values == ALL_26
    assert len(values) == 26
    assert all(v % 2 == 0 for v in values)
    assert {v for v in values if level_of(v) is Level.FATAL} == FATAL_SET


def test_LV_03_isolated_catastrophic_never_fatal() -> None:
    worst = leite2018_score(Severity.CATASTROPHIC, Extent.ISOLATED, 2, 2, 4)
    assert worst == 60
    assert level_of(worst) is Level.SERIOUS


def test_LV_04_upsilon_below_12_never_fatal() -> None:
    for s, e in itertools.product(Severity, Extent):
        if int(s) * int(e) >= 12:
            continue
        values = reachable_scores(s, e)
        assert all(level_of(v) is not Level.FATAL for v in values), (s, e)


def test_levels_unknown_is_minus_one() -> None:
    assert levels_of([np.nan]).tolist() == [-1]
