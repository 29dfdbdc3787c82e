"""Hypothesis properties of the supervisor over random event sequences."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from safety_audit.profile import SupervisorParams
from safety_audit.supervisor import Mode, ReconfigResult, Supervisor, Thresholds, Update
from safety_audit.supervisor.machine import Event

SKILLS = ("a", "b", "c")
score = st.sampled_from([0, 8, 12, 16, 20, 24, 36, 42, 43, 48, 60, 61, 72, 96, 120])


@st.composite
def events(draw: st.DrawFn) -> list[Event]:
    out: list[Event] = []
    for t in range(draw(st.integers(min_value=1, max_value=25))):
        if draw(st.booleans()):
            names = draw(st.lists(st.sampled_from(SKILLS), min_size=1, unique=True))
            out.append(Update(t, {n: draw(score) for n in names}))
        else:
            out.append(ReconfigResult(t, draw(st.booleans())))
    return out


params = st.builds(
    SupervisorParams,
    zcrit=st.just(61),
    zzcrit=st.sampled_from([61, 100, 150]),
    zmin=st.just(42),
    xcrit=st.just(20),
    ycrit=st.just(11),
    w=st.integers(min_value=0, max_value=3),
    abort_on_exhausted=st.booleans(),
)


def machine(p: SupervisorParams) -> Supervisor:
    return Supervisor(Thresholds.from_params(p, len(SKILLS)), SKILLS)


@settings(max_examples=300)
@given(params, events())
def test_run_to_completion_and_consistent_chain(p: SupervisorParams, evs: list[Event]) -> None:
    m = machine(p)
    previous = Mode.NORMAL
    for event in evs:
        m.process(event)
        # Assessment is never a resting state: each event runs to completion.
        assert m.mode is not Mode.ASSESSMENT
    for tr in m.transitions:
        assert tr.src is previous
        previous = tr.dst
    assert previous is m.mode


@settings(max_examples=300)
@given(params, events())
def test_fatal_aborts_and_abort_absorbs(p: SupervisorParams, evs: list[Event]) -> None:
    m = machine(p)
    aborted = False
    for event in evs:
        m.process(event)
        if isinstance(event, Update) and max(m.r.values()) >= p.zcrit:
            assert m.mode is Mode.ABORT
        if aborted:
            assert m.mode is Mode.ABORT
        aborted = m.mode is Mode.ABORT
    assert sum(t.dst is Mode.ABORT for t in m.transitions) <= 1


@settings(max_examples=300)
@given(params, events())
def test_budget_is_respected(p: SupervisorParams, evs: list[Event]) -> None:
    m = machine(p)
    for event in evs:
        m.process(event)
        assert m.fails <= max(p.w, 0) or m.mode is Mode.ABORT
    if p.w == 0:
        assert m.requests == []


@given(params, events())
def test_deterministic(p: SupervisorParams, evs: list[Event]) -> None:
    one, two = machine(p), machine(p)
    for event in evs:
        one.process(event)
        two.process(event)
    assert one.transitions == two.transitions
    assert one.requests == two.requests


@settings(max_examples=300)
@given(params, events())
def test_normal_only_below_entry_threshold(p: SupervisorParams, evs: list[Event]) -> None:
    m = machine(p)
    for event in evs:
        m.process(event)
        if m.mode is Mode.NORMAL:
            assert m.s <= p.xcrit
