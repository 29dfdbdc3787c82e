"""The fault-supervision state machine of paper §3.3, rebuilt in MODEL.md 2a and 4.8.

Deterministic and event driven: each event is processed to completion before the next. Every
transition is recorded with its guard, the cumulative score S, the worst skill and its R, and
the failed-reconfiguration count, so a replay can show exactly why the mode changed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import Enum

from safety_audit.errors import ReplayError
from safety_audit.model.score import Level, level_of
from safety_audit.profile import SupervisorParams

__all__ = [
    "ADVISORY",
    "Anomaly",
    "Event",
    "Guard",
    "Mode",
    "ReconfigRequest",
    "ReconfigResult",
    "Supervisor",
    "Thresholds",
    "Transition",
    "Update",
]


class Mode(Enum):
    """Supervisor modes (MODEL.md 2a)."""

    NORMAL = "NORMAL"
    """No or negligible cumulative risk; nothing changes."""
    FAULT = "FAULT"
    """Risk high enough to need evaluation; preventive measures are decided here."""
    ASSESSMENT = "ASSESSMENT"
    """Considers every skill's safety state and orders them for reconfiguration."""
    RECONFIGURING = "RECONFIGURING"
    """Reconfigures skills in Assessment's order and waits for the outcome."""
    ABORT = "ABORT"
    """Mission aborted; terminal."""

    def __str__(self) -> str:
        """The mode's name (``NORMAL``), for people."""
        return self.name


class Guard(Enum):
    """Why a transition was taken."""

    ABORT_SINGLE = "ABORT_SINGLE"
    """Some skill's R ≥ Zcrit (T1): any skill at Fatal ends the mission."""
    ABORT_CUM = "ABORT_CUM"
    """S ≥ ZZcrit (T2): the cumulative risk is intolerable."""
    ENTER = "ENTER"
    """S > Xcrit (T3): enter Fault Mode."""
    BACK = "BACK"
    """S < Ycrit (T6): the episode ends, back to Normal."""
    ASSESS = "ASSESS"
    """S ≥ Ycrit in Fault Mode (T5): assess the skills."""
    REEVALUATE = "REEVALUATE"
    """S ≤ Zmin in Assessment (T8): hold in Fault Mode, no reconfiguration needed."""
    RECONFIGURE = "RECONFIGURE"
    """S > Zmin and fails < W (T7): request a reconfiguration."""
    EXHAUSTED = "EXHAUSTED"
    """S > Zmin but fails ≥ W: hold in Fault Mode, or abort with ``abort_on_exhausted``."""
    RECONFIG_SUCCESS = "RECONFIG_SUCCESS"
    """The reconfiguration succeeded (T9): continue in Fault Mode."""
    RECONFIG_FAIL = "RECONFIG_FAIL"
    """The reconfiguration failed (T10/T11)."""


ADVISORY: Mapping[Level, str] = {
    Level.HIGH: "none",
    Level.MEDIUM: "Reconfiguration",
    Level.WEAK: "Adaptation",
    Level.SERIOUS: "Autonomy adjustment / Safety waiting",
    Level.FATAL: "Definitive stop",
}
"""§3.3's decision primitive per level of the worst skill. Advisory only (erratum E10)."""


@dataclass(frozen=True, slots=True)
class Update:
    """New scores for some skills (MODEL.md 4.8 ``update``).

    Attributes:
        t_ns: Event time. [ns]
        scores: Skill name to its new R; skills not named keep their R.
        shared: How much of the sum of the counted skills' R is one physical fault counted
            again in another skill, which S leaves out (``model.dedupe_shared_faults``,
            MODEL.md 6.2); 0 counts every skill's R, as the paper's sum does.
    """

    t_ns: int
    scores: Mapping[str, float]
    shared: float = 0.0


@dataclass(frozen=True, slots=True)
class ReconfigResult:
    """The outcome of a reconfiguration attempt (MODEL.md 4.8 ``reconfig_result``)."""

    t_ns: int
    success: bool


Event = Update | ReconfigResult


@dataclass(frozen=True, slots=True)
class Transition:
    """One mode change.

    Attributes:
        t_ns: Time of the event that caused it. [ns]
        src: Mode before.
        dst: Mode after.
        guard: Why.
        s: Cumulative score S at that moment.
        max_r: The worst skill's R.
        skill: The worst skill ('' when every R is 0).
        fails: Failed reconfigurations in the current episode.
    """

    t_ns: int
    src: Mode
    dst: Mode
    guard: Guard
    s: float
    max_r: float
    skill: str
    fails: int


@dataclass(frozen=True, slots=True)
class ReconfigRequest:
    """A reconfiguration the supervisor asked for, skills by R descending, ties by id."""

    t_ns: int
    skills: tuple[str, ...]
    scores: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Anomaly:
    """An event the machine could not use, recorded and otherwise ignored."""

    t_ns: int
    kind: str
    detail: str


@dataclass(frozen=True, slots=True)
class Thresholds:
    """The supervisor's absolute thresholds, with percent mode resolved (erratum E9)."""

    zcrit: float
    zzcrit: float
    zmin: float
    xcrit: float
    ycrit: float
    w: int
    abort_on_exhausted: bool

    @classmethod
    def from_params(cls, params: SupervisorParams, counted_skills: int) -> Thresholds:
        """Resolve profile parameters; in percent mode Xcrit and Ycrit are percentages.

        Args:
            params: The profile's supervisor parameters.
            counted_skills: How many skills count in S (for the default percent reference).
        """
        xcrit, ycrit = params.xcrit, params.ycrit
        if params.threshold_mode == "percent":
            reference = params.percent_reference or 120.0 * max(counted_skills, 1)
            xcrit, ycrit = xcrit / 100.0 * reference, ycrit / 100.0 * reference
        return cls(
            zcrit=params.zcrit,
            zzcrit=params.zzcrit,
            zmin=params.zmin,
            xcrit=xcrit,
            ycrit=ycrit,
            w=params.w,
            abort_on_exhausted=params.abort_on_exhausted,
        )


class Supervisor:
    """The fault-supervision state machine (MODEL.md 4.8).

    Args:
        thresholds: Absolute thresholds.
        skills: Every skill the supervisor watches, in id order.
        counted: The skills whose R adds up to S (the essential ones). Every skill, counted or
            not, can abort the mission on its own through ABORT_SINGLE (MS-06).
        cutpoints: Level cut points, for the advisory measure.
    """

    def __init__(
        self,
        thresholds: Thresholds,
        skills: Iterable[str],
        counted: Iterable[str] | None = None,
        cutpoints: tuple[float, float, float, float] = (5, 20, 42, 60),
    ) -> None:
        self.thresholds = thresholds
        self.skills = tuple(sorted(skills))
        self.counted = frozenset(self.skills if counted is None else counted)
        unknown = self.counted - set(self.skills)
        if unknown:
            msg = f"counted skills {sorted(unknown)} are not among the supervised skills"
            raise ReplayError(msg)
        self.cutpoints = cutpoints
        self.mode = Mode.NORMAL
        self.r: dict[str, float] = dict.fromkeys(self.skills, 0.0)
        self.fails = 0
        self.transitions: list[Transition] = []
        self.requests: list[ReconfigRequest] = []
        self.anomalies: list[Anomaly] = []
        self.advisory: list[tuple[int, Level, str]] = []
        self.abort_reason: str | None = None
        self.abort_t_ns: int | None = None
        self.events_after_abort = 0
        self._t_ns = -(2**63)
        self.shared = 0.0

    # --- derived values -------------------------------------------------------------------

    @property
    def s(self) -> float:
        """The cumulative score S over the counted skills."""
        return float(sum(r for name, r in self.r.items() if name in self.counted)) - self.shared

    def worst(self) -> tuple[str, float]:
        """Return the skill with the highest R (ties by id) and that R; ('', 0) when none."""
        best_name, best = "", 0.0
        for name in self.skills:
            if self.r[name] > best:
                best_name, best = name, self.r[name]
        return best_name, best

    # --- processing -----------------------------------------------------------------------

    def process(self, event: Event) -> list[ReconfigRequest]:
        """Process one event to completion.

        Returns:
            The reconfiguration requests this event caused (at most one).

        Raises:
            ReplayError: The event goes back in time, or names an unknown skill.
        """
        if event.t_ns < self._t_ns:
            msg = f"event at {event.t_ns} ns comes before the previous one at {self._t_ns} ns"
            raise ReplayError(msg)
        self._t_ns = event.t_ns
        if self.mode is Mode.ABORT:
            self.events_after_abort += 1
            return []
        before = len(self.requests)
        if isinstance(event, Update):
            self._update(event)
        else:
            self._result(event)
        self._note_advisory(event.t_ns)
        return self.requests[before:]

    def _update(self, event: Update) -> None:
        changed = False
        for name, value in event.scores.items():
            if name not in self.r:
                msg = f"update names skill {name!r}, not among {list(self.skills)}"
                raise ReplayError(msg)
            if value != self.r[name]:
                self.r[name] = float(value)
                changed = True
        if event.shared != self.shared:
            self.shared = float(event.shared)
            changed = True
        if not changed:
            return  # an update that leaves every R unchanged is a no-op (GT-09)
        t = event.t_ns
        if self._abort_check(t):
            return
        if self.mode is Mode.NORMAL:
            if self.s > self.thresholds.xcrit:
                self.fails = 0
                self._go(t, Mode.FAULT, Guard.ENTER)
                self._step_f(t)
        elif self.mode is Mode.FAULT:
            self._step_f(t)
        # In ASSESSMENT nothing rests; in RECONFIGURING an update waits for the outcome.

    def _result(self, event: ReconfigResult) -> None:
        t = event.t_ns
        if self.mode is not Mode.RECONFIGURING:
            outcome = "success" if event.success else "failure"
            detail = f"reconfiguration {outcome} while {self.mode.value}"
            self.anomalies.append(Anomaly(t, "unexpected_reconfig_result", detail))
            return
        if self._abort_check(t):
            return
        th = self.thresholds
        if event.success:
            self._go(t, Mode.FAULT, Guard.RECONFIG_SUCCESS)
            # Assessment is not re-run until the next update: no request loops (MODEL.md 4.8).
            if self.s < th.ycrit:
                self._back(t)
            return
        self.fails += 1
        if not self.s > th.zmin:
            self._go(t, Mode.FAULT, Guard.RECONFIG_FAIL)
            if self.s < th.ycrit:
                self._back(t)
        elif self.fails < th.w:
            self._go(t, Mode.ASSESSMENT, Guard.RECONFIG_FAIL)
            self._request(t)
        else:
            self._exhausted(t)

    def _abort_check(self, t: int) -> bool:
        th = self.thresholds
        name, worst = self.worst()
        if worst >= th.zcrit:
            self.abort_reason = (
                f"{Guard.ABORT_SINGLE.value}: skill {name} reached R = {worst:g} >= Zcrit "
                f"{th.zcrit:g} (Fatal)"
            )
            self._go(t, Mode.ABORT, Guard.ABORT_SINGLE)
            return True
        if self.s >= th.zzcrit:
            self.abort_reason = (
                f"{Guard.ABORT_CUM.value}: cumulative S = {self.s:g} >= ZZcrit {th.zzcrit:g}"
            )
            self._go(t, Mode.ABORT, Guard.ABORT_CUM)
            return True
        return False

    def _step_f(self, t: int) -> None:
        if self.s < self.thresholds.ycrit:
            self._back(t)
        else:
            self._go(t, Mode.ASSESSMENT, Guard.ASSESS)
            self._step_a(t)

    def _step_a(self, t: int) -> None:
        th = self.thresholds
        if not self.s > th.zmin:
            self._go(t, Mode.FAULT, Guard.REEVALUATE)
        elif self.fails < th.w:
            self._request(t)
        else:
            self._exhausted(t)

    def _request(self, t: int) -> None:
        self._go(t, Mode.RECONFIGURING, Guard.RECONFIGURE)
        ordered = sorted(self.skills, key=lambda name: (-self.r[name], name))
        self.requests.append(
            ReconfigRequest(t, tuple(ordered), tuple(self.r[name] for name in ordered))
        )

    def _exhausted(self, t: int) -> None:
        if self.thresholds.abort_on_exhausted:
            self.abort_reason = (
                f"{Guard.EXHAUSTED.value}: {self.fails} failed reconfiguration(s), W = "
                f"{self.thresholds.w}, and abort_on_exhausted is set"
            )
            self._go(t, Mode.ABORT, Guard.EXHAUSTED)
        else:
            self._go(t, Mode.FAULT, Guard.EXHAUSTED)

    def _back(self, t: int) -> None:
        self._go(t, Mode.NORMAL, Guard.BACK)
        self.fails = 0

    def _go(self, t: int, dst: Mode, guard: Guard) -> None:
        name, worst = self.worst()
        self.transitions.append(
            Transition(t, self.mode, dst, guard, self.s, worst, name, self.fails)
        )
        self.mode = dst
        if dst is Mode.ABORT and self.abort_t_ns is None:
            self.abort_t_ns = t

    def _note_advisory(self, t: int) -> None:
        _, worst = self.worst()
        level = level_of(worst, self.cutpoints)
        if not self.advisory or self.advisory[-1][1] is not level:
            self.advisory.append((t, level, ADVISORY[level]))
