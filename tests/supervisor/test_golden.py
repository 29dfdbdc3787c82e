"""MODEL.md section 5: the GT- and MS- golden cases, one test per ID."""

from __future__ import annotations

from collections.abc import Sequence

from safety_audit.profile import SupervisorParams
from safety_audit.supervisor import (
    Guard,
    Mode,
    ReconfigResult,
    Supervisor,
    Thresholds,
    Update,
)
from safety_audit.supervisor.machine import Event as _Event

N, F, A, RC, AB = Mode.NORMAL, Mode.FAULT, Mode.ASSESSMENT, Mode.RECONFIGURING, Mode.ABORT

GOTO = SupervisorParams(zcrit=61, zzcrit=61, zmin=42, xcrit=20, ycrit=11, w=1)
MULTI = SupervisorParams(zcrit=61, zzcrit=100, zmin=42, xcrit=20, ycrit=11, w=1)


def goto(**overrides: object) -> Supervisor:
    params = SupervisorParams(**{**_asdict(GOTO), **overrides})  # type: ignore[arg-type]
    return Supervisor(Thresholds.from_params(params, 1), ["goto"])


def _asdict(p: SupervisorParams) -> dict[str, object]:
    return {name: getattr(p, name) for name in p.__slots__}  # type: ignore[attr-defined]


def run(machine: Supervisor, events: Sequence[_Event]) -> list[list[tuple[Mode, Mode]]]:
    """Process events; return the transitions each one caused."""
    out = []
    for event in events:
        before = len(machine.transitions)
        machine.process(event)
        out.append([(t.src, t.dst) for t in machine.transitions[before:]])
    return out


def r(t: int, value: float) -> Update:
    return Update(t, {"goto": value})


def ok(t: int) -> ReconfigResult:
    return ReconfigResult(t, success=True)


def fail(t: int) -> ReconfigResult:
    return ReconfigResult(t, success=False)


def test_GT_01_paper_narrative() -> None:
    m = goto()
    steps = run(m, [r(1, 60), ok(2), r(3, 96)])
    assert steps == [[(N, F), (F, A), (A, RC)], [(RC, F)], [(F, AB)]]
    assert m.requests[0].skills == ("goto",)
    assert m.transitions[-1].guard is Guard.ABORT_SINGLE
    assert m.mode is AB


def test_GT_02_reconfiguration_fails_and_exhausts() -> None:
    m = goto()
    steps = run(m, [r(1, 60), fail(2), r(3, 96)])
    assert steps == [[(N, F), (F, A), (A, RC)], [(RC, F)], [(F, AB)]]
    assert m.transitions[3].guard is Guard.EXHAUSTED
    assert m.transitions[3].fails == 1
    assert m.mode is AB


def test_GT_03_software_fault_hold_then_clear() -> None:
    m = goto()
    steps = run(m, [r(1, 36), r(2, 0)])
    assert steps == [[(N, F), (F, A), (A, F)], [(F, N)]]
    assert m.transitions[2].guard is Guard.REEVALUATE
    assert m.requests == []


def test_GT_04_xcrit_is_strict() -> None:
    m = goto()
    steps = run(m, [r(1, 16), r(2, 20), r(3, 24)])
    assert steps == [[], [], [(N, F), (F, A), (A, F)]]
    assert m.mode is F


def test_GT_05_hysteresis() -> None:
    m = goto()
    steps = run(m, [r(1, 24), r(2, 12), r(3, 8)])
    assert steps == [[(N, F), (F, A), (A, F)], [(F, A), (A, F)], [(F, N)]]


def test_GT_06_fatal_goes_straight_to_abort() -> None:
    m = goto()
    assert run(m, [r(1, 72)]) == [[(N, AB)]]
    assert m.transitions[0].guard is Guard.ABORT_SINGLE


def test_GT_07_abort_absorbs() -> None:
    m = goto()
    assert run(m, [r(1, 96), r(2, 0)]) == [[(N, AB)], []]
    assert m.mode is AB
    assert m.events_after_abort == 1


def test_GT_08_result_while_normal_is_anomaly() -> None:
    m = goto()
    assert run(m, [ok(1)]) == [[]]
    assert len(m.anomalies) == 1
    assert m.anomalies[0].kind == "unexpected_reconfig_result"


def test_GT_09_duplicate_update_is_noop() -> None:
    m = goto()
    steps = run(m, [r(1, 60), r(2, 60)])
    assert steps[1] == []
    assert len(m.requests) == 1


def test_GT_10_fatal_while_reconfiguring() -> None:
    m = goto()
    assert run(m, [r(1, 60), r(2, 96)])[1] == [(RC, AB)]
    assert m.transitions[-1].guard is Guard.ABORT_SINGLE


def test_GT_11_zcrit_boundary() -> None:
    m = goto()
    steps = run(m, [r(1, 60), r(2, 61)])
    assert (N, AB) not in steps[0]
    assert AB not in [dst for _, dst in steps[0]]
    assert steps[1] == [(RC, AB)]
    assert m.transitions[-1].guard is Guard.ABORT_SINGLE  # R = 61 reaches Zcrit itself


def test_GT_12_zmin_boundary() -> None:
    m = goto()
    steps = run(m, [r(1, 42), r(2, 43)])
    assert steps[0][-1] == (A, F)
    assert m.transitions[2].guard is Guard.REEVALUATE
    assert steps[1] == [(F, A), (A, RC)]


def test_GT_13_abort_on_exhausted() -> None:
    m = goto(abort_on_exhausted=True)
    steps = run(m, [r(1, 60), fail(2)])
    assert steps[1] == [(RC, AB)]
    assert m.transitions[-1].guard is Guard.EXHAUSTED


def multi(skills: Sequence[str], counted: Sequence[str] | None = None, **kw: object) -> Supervisor:
    params = SupervisorParams(**{**_asdict(MULTI), **kw})  # type: ignore[arg-type]
    n = len(counted if counted is not None else skills)
    return Supervisor(Thresholds.from_params(params, n), skills, counted)


def test_MS_01_request_order_ties_by_id() -> None:
    m = multi(["B", "A"])
    assert run(m, [Update(1, {"A": 36, "B": 36})]) == [[(N, F), (F, A), (A, RC)]]
    assert m.requests[0].skills == ("A", "B")


def test_MS_02_cumulative_abort() -> None:
    m = multi(["A", "B"])
    assert run(m, [Update(1, {"A": 60, "B": 48})]) == [[(N, AB)]]
    assert m.transitions[0].guard is Guard.ABORT_CUM


def test_MS_03_single_guard_wins() -> None:
    m = multi(["A", "B"])
    assert run(m, [Update(1, {"A": 72, "B": 0})]) == [[(N, AB)]]
    assert m.transitions[0].guard is Guard.ABORT_SINGLE


def test_MS_04_cumulative_medium_reconfigures() -> None:
    m = multi(["A", "B", "C"], zzcrit=150)
    assert run(m, [Update(1, {"A": 16, "B": 16, "C": 16})]) == [[(N, F), (F, A), (A, RC)]]


def test_MS_05_retry_then_exhausted() -> None:
    m = multi(["A"], w=2)
    steps = run(m, [Update(1, {"A": 48}), fail(2), fail(3)])
    assert steps == [[(N, F), (F, A), (A, RC)], [(RC, A), (A, RC)], [(RC, F)]]
    assert m.transitions[-1].guard is Guard.EXHAUSTED
    assert len(m.requests) == 2


def test_MS_06_non_essential_skill() -> None:
    m = multi(["A", "B"], counted=["A"])
    assert run(m, [Update(1, {"B": 60})]) == [[]]
    assert m.s == 0
    assert m.mode is N
    assert run(m, [Update(2, {"B": 61})]) == [[(N, AB)]]
    assert m.transitions[-1].guard is Guard.ABORT_SINGLE


# Boundaries MODEL.md's table does not pin, each a guard at equality.


def test_ycrit_boundary_stays_in_fault() -> None:
    m = goto()
    steps = run(m, [r(1, 24), r(2, 11)])
    assert steps[1] == [(F, A), (A, F)]  # BACK needs S < Ycrit: 11 is not below 11


def test_failed_reconfiguration_at_zmin_reevaluates() -> None:
    m = goto(w=2)
    steps = run(m, [r(1, 43), r(2, 42), fail(3)])
    assert steps[1] == []  # waiting for the outcome
    assert steps[2] == [(RC, F)]  # S = 42 <= Zmin: no retry, although budget is left
    assert m.transitions[-1].guard is Guard.RECONFIG_FAIL


def test_failed_reconfiguration_below_ycrit_ends_the_episode() -> None:
    m = goto(w=2)
    steps = run(m, [r(1, 48), r(2, 8), fail(3)])
    assert steps[2] == [(RC, F), (F, N)]
    assert m.fails == 0


def test_success_keeps_fault_mode_until_next_update() -> None:
    m = goto()
    steps = run(m, [r(1, 48), ok(2), r(3, 60)])
    assert steps[1] == [(RC, F)]  # no re-assessment on the outcome itself
    assert steps[2] == [(F, A), (A, RC)]  # the next update re-assesses; success kept the budget


def test_zzcrit_boundary_aborts_at_equality() -> None:
    m = multi(["A", "B"])
    assert run(m, [Update(1, {"A": 50, "B": 49})]) == [[(N, F), (F, A), (A, RC)]]
    assert run(m, [Update(2, {"B": 50})]) == [[(RC, AB)]]  # S = 100 = ZZcrit
    assert m.transitions[-1].guard is Guard.ABORT_CUM
