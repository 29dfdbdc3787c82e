"""What a profile's numbers can do, before any recording: the paper's Table 3 for each primitive.

The paper builds Table 3 at design time "to aid in quickly calculating any Safety State for any
situation": per primitive its factors, the formula filled in and the range of scores it can
reach. `explain_profile` builds that table for any profile, and goes on from it:

- per fault source (hardware, software, unknown) the χ the profile gives a fault, and the scores
  that follows, since a profile fixes χ where the paper's table leaves it free;
- the scores each primitive and skill can actually reach, given which rules raise its faults
  (a monitor without ``permanent_after_s`` never raises a permanent fault), and their levels;
- per task the sums S the supervisor can see, and each threshold against them: one that sits in
  a gap of reachable values acts as the next reachable value (under the paper's factors no score
  lies between 61 and 71, so Zcrit = 61 acts as 72), and one that nothing reaches never fires;
- the findings a designer needs: a primitive that can never reach Fatal, hysteresis that holds
  no reachable value, Zmin below Xcrit, one fault counted in several skills through a shared
  resource or ``feeds``. Percent-mode thresholds are resolved first, as the replay does.

"Reachable" is what the model allows when every counted skill can be faulty at the same time; a
recording shows a subset. The analysis is pure: no recording, no clock.

Reference:
    A. Leite, A. Pinto, A. Matos, "A Safety Monitoring Model for a Faulty Mobile Robot",
    Robotics 7(3), 32, 2018. doi:10.3390/robotics7030032. Section 4, Table 3.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import product
from typing import Literal

from safety_audit.domains import Availability, FaultSource, Occurrence, Persistence
from safety_audit.model.score import Level, leite2018_score, level_of, reachable_scores
from safety_audit.profile import PrimitiveSpec, Profile, ResourceSpec, SkillSpec
from safety_audit.supervisor.machine import Thresholds

__all__ = [
    "Finding",
    "PrimitiveTable",
    "ProfileExplanation",
    "SkillTable",
    "SourceRow",
    "TaskTable",
    "ThresholdCheck",
    "explain_profile",
    "num",
    "num_set",
    "unit_coefficients",
]

GOTO_SKILL = "goto"
"""The skill that gets the paper's own GoTo rules (``safety_audit.detectors``)."""

GOTO_RULES: Mapping[str, str] = {
    "line": "p1_distance",
    "rotation": "p1_orientation",
    "acceleration_control": "p2_acceleration",
}
"""The GoTo primitive each rule of MODEL.md 4.3 raises faults on (``detectors/goto.py``)."""

_SOURCES = (FaultSource.HARDWARE, FaultSource.SOFTWARE, FaultSource.UNKNOWN)
_BOTH = (Persistence.INTERMITTENT, Persistence.PERMANENT)
_FACTORS = ("severity", "extent", "availability", "persistence", "occurrence")


@dataclass(frozen=True, slots=True)
class SourceRow:
    """What a fault of one source scores on a primitive.

    Attributes:
        source: ``hardware``, ``software`` or ``unknown``.
        chi: The χ values such a fault can have (several when resources decide it).
        chi_from: Where they come from: ``chi_by_source``, ``not listed: Singular`` or the
            resources (``resources drives: 2 units, need 2``).
        raised: Whether some rule of the profile raises faults of this source on the primitive.
        persistence: The persistences those rules give them (1 intermittent, 2 permanent);
            empty when none is raised.
        scores: Υ × (χ + P × O) over ``chi`` and P in {1, 2}: what such a fault scores.
    """

    source: str
    chi: tuple[int, ...]
    chi_from: str
    raised: bool
    persistence: tuple[int, ...]
    scores: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class PrimitiveTable:
    """The paper's Table 3 row of one primitive, with what this profile makes of it.

    Attributes:
        skill: The skill.
        name: The primitive.
        severity: Its severity (0, 2, 6).
        extent: Its extent (1, 2).
        occurrence: Its occurrence levels: the declared one, or 1 to 4 when the model scores
            with the level observed in a recording.
        upsilon: Υ = Severity × Extent (coefficients applied).
        formula: Eq. (1) with the static factors filled in, as Table 3 prints it.
        table3: Every score with χ free in {0, 1, 2} and P in {1, 2}: Table 3's range, as a set.
        sources: The score per fault source, with this profile's χ.
        raised_by: What raises its faults, one phrase each (``monitor gps1_silent (watchdog,
            hardware, intermittent or permanent)``); empty when nothing does.
        reachable: 0 (no fault) and every score its rules can produce.
        levels: The levels of ``reachable``.
        unknown_worst: The score the replay uses while it is UNKNOWN under
            ``unknown_policy: worst`` (Singular and permanent); None under ``hold``.
    """

    skill: str
    name: str
    severity: int
    extent: int
    occurrence: tuple[int, ...]
    upsilon: float
    formula: str
    table3: tuple[float, ...]
    sources: tuple[SourceRow, ...]
    raised_by: tuple[str, ...]
    reachable: tuple[float, ...]
    levels: tuple[str, ...]
    unknown_worst: float | None


@dataclass(frozen=True, slots=True)
class SkillTable:
    """One skill: R is the maximum over its primitives.

    Attributes:
        name: The skill.
        essential: Whether its R counts in S.
        active: ``events`` or ``always``.
        primitives: Its primitives' tables, in id order.
        reachable: Every R it can take (0 included).
        levels: The levels of ``reachable``.
        supervisor_view: The R values the replay can see: ``reachable``, plus the UNKNOWN
            stand-ins under ``unknown_policy: worst``.
    """

    name: str
    essential: bool
    active: str
    primitives: tuple[PrimitiveTable, ...]
    reachable: tuple[float, ...]
    levels: tuple[str, ...]
    supervisor_view: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class ThresholdCheck:
    """One supervisor threshold against the values its guard compares.

    Attributes:
        key: ``zcrit``, ``zzcrit``, ``xcrit``, ``ycrit`` or ``zmin``.
        guard: The guard, as MODEL.md 4.8 writes it (``R >= Zcrit``).
        value: The profile's value (a percentage for xcrit and ycrit in percent mode).
        resolved: The absolute threshold the replay uses.
        first: The first reachable value the guard passes: the smallest for ``>=`` and ``>``,
            the largest for ``<``; None when no reachable value passes (it never fires).
        acts_as: The reachable value the threshold is equivalent to (the same guard outcome on
            every reachable value); equal to ``resolved`` when that is reachable itself.
        gap: The reachable values just below and above ``resolved`` when it sits strictly
            between two of them; None otherwise.
    """

    key: str
    guard: str
    value: float
    resolved: float
    first: float | None
    acts_as: float | None
    gap: tuple[float, float] | None


@dataclass(frozen=True, slots=True)
class TaskTable:
    """One task: S is the sum of its essential skills' R.

    Attributes:
        name: The task.
        skills: Its skills, as the profile lists them.
        counted: The skills that add up to S (essential ones; a skill listed twice counts
            twice).
        sums: Every S the supervisor can see (from the skills' ``supervisor_view``).
        r_values: Every R of the task's skills, essential or not, that Zcrit is compared with.
        threshold_mode: ``absolute`` or ``percent``.
        percent_reference: The reference percent mode resolves against; None in absolute mode.
        thresholds: Each threshold against the values it is compared with.
    """

    name: str
    skills: tuple[str, ...]
    counted: tuple[str, ...]
    sums: tuple[float, ...]
    r_values: tuple[float, ...]
    threshold_mode: str
    percent_reference: float | None
    thresholds: tuple[ThresholdCheck, ...]


@dataclass(frozen=True, slots=True)
class Finding:
    """Something a profile's designer should know.

    Attributes:
        code: A stable id (``zcrit_gap``, ``never_fatal``...).
        path: The profile key it is about.
        message: What it means, in one sentence or two.
    """

    code: str
    path: str
    message: str


@dataclass(frozen=True, slots=True)
class ProfileExplanation:
    """Everything `explain_profile` found, as plain data.

    Attributes:
        profile: The profile's name.
        source: Where it was read from.
        sha256: SHA-256 of its text.
        cutpoints: The level cut points.
        coefficients: The per-factor multipliers (all 1: the paper).
        occurrence: ``declared`` or ``observed``.
        skills: One table per skill, in id order.
        tasks: One table per task, in profile order.
        findings: The warnings, in a stable order.
    """

    profile: str
    source: str
    sha256: str
    cutpoints: tuple[float, float, float, float]
    coefficients: Mapping[str, float]
    occurrence: str
    skills: tuple[SkillTable, ...]
    tasks: tuple[TaskTable, ...]
    findings: tuple[Finding, ...]


# --- the analysis ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Producer:
    """Something that raises faults on a primitive: which sources, which persistences."""

    label: str
    sources: frozenset[FaultSource]
    persistence: frozenset[Persistence]
    kind: Literal["monitor", "goto", "propagated", "timeout"]

    @property
    def propagates(self) -> bool:
        """Whether its hardware faults impair what the primitive feeds (the rules' own do)."""
        return self.kind in ("monitor", "goto")


def explain_profile(profile: Profile) -> ProfileExplanation:
    """Build the design-time explanation of a validated profile.

    Args:
        profile: The profile, as `safety_audit.load_profile` returns it.

    Returns:
        Table 3 per primitive with its reachable scores and levels, per skill and task the
        reachable R and S, each supervisor threshold against them, and the findings.
    """
    coefficients = dict(profile.model.coefficients)
    producers = _producers(profile)
    skills = tuple(
        _skill_table(profile, profile.skills[name], producers, coefficients)
        for name in profile.skill_order()
    )
    by_name = {s.name: s for s in skills}
    tasks = tuple(_task_table(profile, task.name, task.skills, by_name) for task in profile.tasks)
    findings = [
        *_primitive_findings(profile, skills),
        *_unwatched_findings(profile),
        *_resource_findings(profile),
        *_feeds_findings(profile, producers, coefficients),
        *(f for t in tasks for f in _threshold_findings(profile, t)),
    ]
    if profile.model.occurrence == "observed":
        findings.append(
            Finding(
                "occurrence_observed",
                "model.occurrence",
                "model.occurrence is observed: a recording decides each primitive's occurrence, "
                "so every set here takes all four levels (1 to 4)",
            )
        )
    return ProfileExplanation(
        profile=profile.name,
        source=profile.source,
        sha256=profile.sha256,
        cutpoints=profile.model.cutpoints,
        coefficients=coefficients,
        occurrence=profile.model.occurrence,
        skills=skills,
        tasks=tasks,
        findings=tuple(findings),
    )


def unit_coefficients(coefficients: Mapping[str, float]) -> bool:
    """Whether every factor's coefficient is 1 (the paper's formula, unscaled)."""
    return all(float(coefficients.get(k, 1.0)) == 1.0 for k in _FACTORS)


def _scores(
    prim: PrimitiveSpec,
    occurrences: Sequence[Occurrence],
    chi: Iterable[Availability],
    persistence: Iterable[Persistence],
    coefficients: Mapping[str, float],
) -> frozenset[float]:
    """Every Υ × (χ + P × O) over the given factor values (Eq. 1-3)."""
    chis, pers = tuple(chi), tuple(persistence)
    if not chis or not pers:
        return frozenset()
    if unit_coefficients(coefficients):
        out: set[float] = set()
        for occ in occurrences:
            out |= reachable_scores(prim.severity, prim.extent, occ, chis, pers)
        return frozenset(out)
    return frozenset(
        leite2018_score(
            int(prim.severity),
            int(prim.extent),
            int(c),
            int(p),
            int(o),
            coefficients=coefficients,
        )
        for c, p, o in product(chis, pers, occurrences)
    )


def _availability(healthy: int, resource: ResourceSpec) -> Availability:
    # The rule of safety_audit.detectors.generic.resource_chi: more than need healthy is
    # Redundant, exactly need Eminent, fewer Singular.
    if healthy > resource.need:
        return Availability.REDUNDANT
    if healthy == resource.need:
        return Availability.EMINENT
    return Availability.SINGULAR


def _chi(
    profile: Profile, prim: PrimitiveSpec, source: FaultSource
) -> tuple[tuple[Availability, ...], str]:
    """The χ a fault of ``source`` can have on ``prim``, and where it comes from (MODEL.md 3)."""
    if prim.resources and source is not FaultSource.SOFTWARE:
        # As safety_audit.detectors.generic.resource_chi: a fault takes out its own unit, or
        # counts as one unit lost; beside it, only the units some monitor of the profile can
        # take out can be down at the same time.
        targeted = {
            m.unit for s in profile.skills.values() for p in s.primitives for m in p.monitors
        }
        values: set[Availability] = set()
        parts = []
        for name in prim.resources:
            res = profile.resources[name]
            whole = name in targeted  # a monitor that takes out every unit at once
            most = len(res.units) if whole else sum(f"{name}.{u}" in targeted for u in res.units)
            most = max(1, most)
            values |= {_availability(len(res.units) - lost, res) for lost in range(1, most + 1)}
            parts.append(f"{name}: {len(res.units)} units, need {res.need}")
        outside = {m.unit.partition(".")[0] for m in prim.monitors if m.unit is not None}
        if outside - set(prim.resources):
            # A fault taking out a unit of a resource the primitive does not list leaves its own
            # resources whole: it takes nothing away.
            values.add(Availability.REDUNDANT)
        return tuple(sorted(values)), "resources " + "; ".join(parts)
    if source in prim.chi_by_source:
        return (prim.chi_by_source[source],), "chi_by_source"
    return (Availability.SINGULAR,), "not listed: Singular"


def _producers(profile: Profile) -> dict[tuple[str, str], list[_Producer]]:
    """What raises faults on each primitive, from the rules the detectors run."""
    out: dict[tuple[str, str], list[_Producer]] = {
        (s.name, p.name): [] for s in profile.skills.values() for p in s.primitives
    }
    once = frozenset({Persistence.INTERMITTENT})
    for skill in profile.skills.values():
        for prim in skill.primitives:
            own = out[(skill.name, prim.name)]
            for mon in prim.monitors:
                pers = frozenset(_BOTH) if mon.permanent_after_s is not None else once
                label = f"monitor {mon.name} ({mon.rule}, {mon.source.value})"
                own.append(_Producer(label, frozenset({mon.source}), pers, "monitor"))
            if skill.name == GOTO_SKILL and prim.name in GOTO_RULES:
                own.append(
                    _Producer(
                        f"GoTo rule {GOTO_RULES[prim.name]}", frozenset(_SOURCES), once, "goto"
                    )
                )
    # A feeding primitive's hardware fault with no redundancy left impairs what it feeds; a
    # propagated fault propagates no further (the detectors propagate the rules' own faults).
    own_rules = {key: list(found) for key, found in out.items()}
    for skill in profile.skills.values():
        for prim in skill.primitives:
            chis, _ = _chi(profile, prim, FaultSource.HARDWARE)
            hardware = [
                p
                for p in own_rules[(skill.name, prim.name)]
                if FaultSource.HARDWARE in p.sources and p.propagates
            ]
            if Availability.SINGULAR not in chis or not hardware:
                continue
            pers = frozenset().union(*(p.persistence for p in hardware))
            for fed in prim.feeds:
                fed_skill, dot, fed_prim = fed.partition(".")
                if dot and (fed_skill, fed_prim) in out:
                    out[(fed_skill, fed_prim)].append(
                        _Producer(
                            f"propagated from {skill.name}.{prim.name} (hardware)",
                            frozenset({FaultSource.HARDWARE}),
                            pers,
                            "propagated",
                        )
                    )
    # The GoTo /timeout makes primitives permanent, keeping the source of their last fault.
    goto = profile.skills.get(GOTO_SKILL)
    if goto is not None:
        for prim in goto.primitives:
            own = out[(goto.name, prim.name)]
            sources = frozenset().union(*(p.sources for p in own))
            if profile.model.timeout_scope == "all":
                sources |= {FaultSource.UNKNOWN}
            if sources:
                label = "GoTo /timeout" + (
                    "" if profile.model.timeout_scope == "all" else " (active faults only)"
                )
                own.append(_Producer(label, sources, frozenset({Persistence.PERMANENT}), "timeout"))
    return out


def _primitive_table(
    profile: Profile,
    skill: SkillSpec,
    prim: PrimitiveSpec,
    producers: Sequence[_Producer],
    coefficients: Mapping[str, float],
) -> PrimitiveTable:
    observed = profile.model.occurrence == "observed"
    occurrences = _occurrences(profile, prim)
    k = {f: float(coefficients.get(f, 1.0)) for f in _FACTORS}
    table3 = _scores(prim, occurrences, Availability, _BOTH, coefficients)
    rows: list[SourceRow] = []
    reachable: set[float] = {0.0}
    for source in _SOURCES:
        chis, chi_from = _chi(profile, prim, source)
        pers = frozenset().union(*(p.persistence for p in producers if source in p.sources))
        rows.append(
            SourceRow(
                source=source.value,
                chi=tuple(int(c) for c in chis),
                chi_from=chi_from,
                raised=bool(pers),
                persistence=tuple(sorted(int(p) for p in pers)),
                scores=tuple(sorted(_scores(prim, occurrences, chis, _BOTH, coefficients))),
            )
        )
        reachable |= _scores(prim, occurrences, chis, sorted(pers), coefficients)
    worst = None
    if profile.supervisor.unknown_policy == "worst":
        # As the replay does (safety_audit.supervisor.replay): Singular, permanent, declared
        # occurrence.
        worst = leite2018_score(
            int(prim.severity),
            int(prim.extent),
            int(Availability.SINGULAR),
            int(Persistence.PERMANENT),
            int(prim.occurrence),
        )
    values = tuple(sorted(reachable))
    return PrimitiveTable(
        skill=skill.name,
        name=prim.name,
        severity=int(prim.severity),
        extent=int(prim.extent),
        occurrence=tuple(int(o) for o in occurrences),
        upsilon=k["severity"] * int(prim.severity) * k["extent"] * int(prim.extent),
        formula=_formula(prim, k, observed=observed),
        table3=tuple(sorted(table3)),
        sources=tuple(rows),
        raised_by=tuple(_describe(p) for p in producers),
        reachable=values,
        levels=_levels(values, profile.model.cutpoints),
        unknown_worst=worst,
    )


def _describe(p: _Producer) -> str:
    pers = " or ".join(
        name
        for name, member in (
            ("intermittent", Persistence.INTERMITTENT),
            ("permanent", Persistence.PERMANENT),
        )
        if member in p.persistence
    )
    if p.kind == "monitor":
        return f"{p.label[:-1]}, {pers})"
    return f"{p.label} ({_or([s.value for s in _SOURCES if s in p.sources])}, {pers})"


def _or(words: Sequence[str]) -> str:
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} or {words[-1]}"


def _formula(prim: PrimitiveSpec, k: Mapping[str, float], *, observed: bool) -> str:
    def scaled(name: str, text: str) -> str:
        return text if k[name] == 1.0 else f"{num(k[name])}·{text}"

    occ = "Occurrence" if observed else str(int(prim.occurrence))
    severity = scaled("severity", str(int(prim.severity)))
    extent = scaled("extent", str(int(prim.extent)))
    return (
        f"({severity} × {extent}) × [{scaled('availability', 'Availability')} + "
        f"({scaled('persistence', 'Persistence')} × {scaled('occurrence', occ)})]"
    )


def _levels(values: Iterable[float], cutpoints: Sequence[float]) -> tuple[str, ...]:
    found = {level_of(v, cutpoints) for v in values}
    return tuple(level.name for level in Level if level in found)


def _skill_table(
    profile: Profile,
    skill: SkillSpec,
    producers: Mapping[tuple[str, str], Sequence[_Producer]],
    coefficients: Mapping[str, float],
) -> SkillTable:
    prims = tuple(
        _primitive_table(profile, skill, p, producers[(skill.name, p.name)], coefficients)
        for p in skill.primitives
    )
    reachable = sorted({0.0}.union(*(p.reachable for p in prims)))
    view = set(reachable) | {p.unknown_worst for p in prims if p.unknown_worst is not None}
    return SkillTable(
        name=skill.name,
        essential=skill.essential,
        active=skill.active,
        primitives=prims,
        reachable=tuple(reachable),
        levels=_levels(reachable, profile.model.cutpoints),
        supervisor_view=tuple(sorted(view)),
    )


def _task_table(
    profile: Profile, name: str, skills: Sequence[str], by_name: Mapping[str, SkillTable]
) -> TaskTable:
    counted = tuple(s for s in skills if profile.skills[s].essential)
    sums: set[float] = {0.0}
    for s in counted:
        sums = {a + b for a in sums for b in by_name[s].supervisor_view}
    r_values = sorted({0.0}.union(*(by_name[s].supervisor_view for s in skills)))
    params = profile.supervisor
    resolved = Thresholds.from_params(params, len(counted))
    reference = None
    if params.threshold_mode == "percent":
        reference = params.percent_reference or 120.0 * max(len(counted), 1)
    s_values = tuple(sorted(sums))
    checks = (
        _check("zcrit", "R >= Zcrit", params.zcrit, resolved.zcrit, tuple(r_values), ">="),
        _check("zzcrit", "S >= ZZcrit", params.zzcrit, resolved.zzcrit, s_values, ">="),
        _check("xcrit", "S > Xcrit", params.xcrit, resolved.xcrit, s_values, ">"),
        _check("ycrit", "S < Ycrit", params.ycrit, resolved.ycrit, s_values, "<"),
        _check("zmin", "S > Zmin", params.zmin, resolved.zmin, s_values, ">"),
    )
    return TaskTable(
        name=name,
        skills=tuple(skills),
        counted=counted,
        sums=s_values,
        r_values=tuple(r_values),
        threshold_mode=params.threshold_mode,
        percent_reference=reference,
        thresholds=checks,
    )


def _check(
    key: str,
    guard: str,
    value: float,
    resolved: float,
    values: Sequence[float],
    op: Literal[">=", ">", "<"],
) -> ThresholdCheck:
    """Where a threshold sits among the values its guard compares (sorted, ascending)."""
    below = [v for v in values if v < resolved]
    above = [v for v in values if v > resolved]
    gap = (below[-1], above[0]) if below and above and resolved not in values else None
    at_or_above = [v for v in values if v >= resolved]
    at_or_below = [v for v in values if v <= resolved]
    if op == ">=":
        first = at_or_above[0] if at_or_above else None
        acts_as = first
    elif op == ">":
        first = above[0] if above else None
        acts_as = at_or_below[-1] if at_or_below and first is not None else None
    else:
        first = below[-1] if below else None
        acts_as = at_or_above[0] if at_or_above and first is not None else None
    return ThresholdCheck(key, guard, value, resolved, first, acts_as, gap)


# --- findings ----------------------------------------------------------------------------------


def _primitive_findings(profile: Profile, skills: Sequence[SkillTable]) -> list[Finding]:
    fatal_above = profile.model.cutpoints[3]
    out: list[Finding] = []
    for skill in skills:
        for prim in skill.primitives:
            path = f"skills.{skill.name}.primitives.{prim.name}"
            if not prim.raised_by:
                out.append(
                    Finding(
                        "no_rules",
                        path,
                        f"{path}: no rule raises its faults, so it is UNKNOWN whenever "
                        f"{skill.name} runs (add a monitor, or leave the primitive out)",
                    )
                )
                continue
            top = prim.reachable[-1]
            if top <= fatal_above:
                level = level_of(top, profile.model.cutpoints).name.capitalize()
                why = ""
                if prim.upsilon > 0:
                    why = (
                        f"; Υ = {num(prim.upsilon)} and χ + Persistence × Occurrence is at "
                        f"most {num(top / prim.upsilon)}, where Fatal needs more than "
                        f"{num(fatal_above / prim.upsilon)}"
                    )
                out.append(
                    Finding(
                        "never_fatal",
                        path,
                        f"{path} can never reach Fatal: its highest score is {num(top)} "
                        f"({level}){why}",
                    )
                )
    return out


def _unwatched_findings(profile: Profile) -> list[Finding]:
    watched = {s for t in profile.tasks for s in t.skills}
    return [
        Finding(
            "unwatched_skill",
            f"skills.{name}",
            f"skills.{name} is in no task: it is scored, but no supervisor watches it, so it "
            "can never cause an abort",
        )
        for name in profile.skill_order()
        if name not in watched
    ]


def _resource_findings(profile: Profile) -> list[Finding]:
    out: list[Finding] = []
    for name in sorted(profile.resources):
        users = [
            (s.name, p.name)
            for s in profile.skills.values()
            for p in s.primitives
            if name in p.resources
        ]
        skills = sorted({s for s, _ in users})
        if len(skills) < 2:
            continue
        shared = [
            t.name
            for t in profile.tasks
            if sum(1 for s in skills if s in _counted(profile, t.skills)) > 1
        ]
        listed = ", ".join(f"{s}.{p}" for s, p in sorted(users))
        where = f" and S of task {', '.join(shared)} counts it in each" if shared else ""
        out.append(
            Finding(
                "shared_resource",
                f"resources.{name}",
                f"resources.{name} is used by {listed}: one lost unit raises the χ of faults "
                f"in {', '.join(skills)}{where} (erratum E11 in docs/model.md; see "
                "model.dedupe_shared_faults)",
            )
        )
    return out


def _counted(profile: Profile, skills: Sequence[str]) -> list[str]:
    return [s for s in skills if profile.skills[s].essential]


def _feeds_findings(
    profile: Profile,
    producers: Mapping[tuple[str, str], Sequence[_Producer]],
    coefficients: Mapping[str, float],
) -> list[Finding]:
    out: list[Finding] = []
    for skill in profile.skills.values():
        for prim in skill.primitives:
            chis, _ = _chi(profile, prim, FaultSource.HARDWARE)
            pers = frozenset[Persistence]().union(
                *(
                    p.persistence
                    for p in producers[(skill.name, prim.name)]
                    if FaultSource.HARDWARE in p.sources and p.propagates
                )
            )
            occurrences = _occurrences(profile, prim)
            for i, fed in enumerate(prim.feeds):
                path = f"skills.{skill.name}.primitives.{prim.name}.feeds[{i}]"
                fed_skill, dot, fed_prim = fed.partition(".")
                if not dot:
                    continue  # a whole skill: its sources are attributed, nothing is raised
                if Availability.SINGULAR not in chis or not pers:
                    out.append(
                        Finding(
                            "feeds_never_impairs",
                            path,
                            f"{path}: no hardware fault of {skill.name}.{prim.name} is ever "
                            f"Singular, so it never impairs {fed}",
                        )
                    )
                    continue
                target = profile.skills[fed_skill].primitive(fed_prim)
                cause = _scores(prim, occurrences, [Availability.SINGULAR], pers, coefficients)
                fed_chis, _ = _chi(profile, target, FaultSource.HARDWARE)
                effect = _scores(
                    target, _occurrences(profile, target), fed_chis, pers, coefficients
                )
                both = [
                    t.name
                    for t in profile.tasks
                    if skill.name in _counted(profile, t.skills)
                    and fed_skill in _counted(profile, t.skills)
                ]
                where = f": S of task {', '.join(both)} counts it in both" if both else ""
                out.append(
                    Finding(
                        "feeds_double_count",
                        path,
                        f"{path}: while {skill.name}.{prim.name} has no redundancy left, one "
                        f"hardware fault scores in {skill.name} ({num_set(sorted(cause))}) and, "
                        f"propagated, in {fed} ({num_set(sorted(effect))}){where}",
                    )
                )
    return out


def _occurrences(profile: Profile, prim: PrimitiveSpec) -> tuple[Occurrence, ...]:
    return tuple(Occurrence) if profile.model.occurrence == "observed" else (prim.occurrence,)


def _threshold_findings(profile: Profile, task: TaskTable) -> list[Finding]:
    out: list[Finding] = []
    by_key = {c.key: c for c in task.thresholds}
    label = f" (task {task.name})" if len(profile.tasks) > 1 else ""
    integral = all(float(v).is_integer() for v in (*task.sums, *task.r_values))

    def shown(c: ThresholdCheck) -> str:
        value = f"{num(c.value)}"
        if task.threshold_mode == "percent" and c.key in ("xcrit", "ycrit"):
            value = f"{num(c.value)} % of {num(task.percent_reference or 0)} = {num(c.resolved)}"
        return f"supervisor.{c.key} = {value}"

    def between(lo: float, hi: float) -> str:
        if integral:
            return f"between {num(lo + 1)} and {num(hi - 1)}"
        return f"strictly between {num(lo)} and {num(hi)}"

    what = {"zcrit": "R", "zzcrit": "S", "xcrit": "S", "ycrit": "S", "zmin": "S"}
    never = {
        "zcrit": "no skill of the task can abort the mission on its own",
        "zzcrit": "S never aborts the mission",
        "xcrit": "the supervisor never enters Fault Mode",
        "ycrit": "the supervisor never returns to Normal",
        "zmin": "Assessment never reconfigures",
    }
    for c in task.thresholds:
        values = task.r_values if c.key == "zcrit" else task.sums
        if c.first is None:
            edge = f"the highest reachable {what[c.key]} is {num(values[-1])}"
            if c.key == "ycrit":
                edge = f"no reachable S is below {num(c.resolved)}"
            out.append(
                Finding(
                    f"{c.key}_never",
                    f"supervisor.{c.key}",
                    f"{shown(c)}{label}: {c.guard} can never hold ({edge}): {never[c.key]}",
                )
            )
        elif c.gap is not None and c.acts_as is not None:
            lo, hi = c.gap
            name = c.guard.split()[-1]
            effect = f"{name} = {num(c.value)} acts as {num(c.acts_as)}"
            if c.key in ("xcrit", "zmin"):
                guard = c.guard.replace(name, num(c.resolved))
                effect += f" ({guard} first holds at {num(c.first)})"
            if c.key == "ycrit":
                effect += f" (S < {num(c.resolved)} holds only up to {num(c.first)})"
            out.append(
                Finding(
                    f"{c.key}_gap",
                    f"supervisor.{c.key}",
                    f"{shown(c)}{label} sits in a gap of reachable {what[c.key]}: no value lies "
                    f"{between(lo, hi)} ({num(lo)} and {num(hi)} are reachable), so {effect}",
                )
            )
    x, y, zmin, zz = by_key["xcrit"], by_key["ycrit"], by_key["zmin"], by_key["zzcrit"]
    if y.resolved > x.resolved:
        out.append(
            Finding(
                "hysteresis_inverted",
                "supervisor.ycrit",
                f"{shown(y)}{label} is above {shown(x)}: the supervisor would return to Normal "
                "above the level that enters Fault Mode",
            )
        )
    elif not any(y.resolved <= s <= x.resolved for s in task.sums):
        out.append(
            Finding(
                "hysteresis_empty",
                "supervisor.ycrit",
                f"no reachable S{label} lies in the hysteresis band [{num(y.resolved)}, "
                f"{num(x.resolved)}]: every S either enters Fault Mode or returns to Normal",
            )
        )
    if zmin.resolved < x.resolved:
        out.append(
            Finding(
                "zmin_below_xcrit",
                "supervisor.zmin",
                f"{shown(zmin)}{label} is below {shown(x)}: every S that enters Fault Mode is "
                "above Zmin, so every Fault Mode entry reconfigures",
            )
        )
    if y.resolved > zmin.resolved:
        out.append(
            Finding(
                "ycrit_above_zmin",
                "supervisor.ycrit",
                f"{shown(y)}{label} is above {shown(zmin)}: the supervisor returns to Normal "
                "above the reconfiguration threshold",
            )
        )
    if x.resolved >= zz.resolved:
        out.append(
            Finding(
                "xcrit_above_zzcrit",
                "supervisor.xcrit",
                f"{shown(x)}{label} is not below {shown(zz)}: S aborts the mission before it "
                "enters Fault Mode",
            )
        )
    if len(task.skills) == 1 and profile.supervisor.zzcrit != profile.supervisor.zcrit:
        out.append(
            Finding(
                "single_skill_zzcrit",
                "supervisor.zzcrit",
                f"supervisor.zzcrit ({num(zz.value)}) != zcrit ({num(by_key['zcrit'].value)})"
                f"{label} with a single-skill task: R and S are the same there, so the paper "
                "sets ZZcrit = Zcrit",
            )
        )
    return out


# --- numbers in words --------------------------------------------------------------------------


def num(x: float) -> str:
    """One way to print every number: integers bare, reals to two decimals."""
    if float(x).is_integer():
        return str(int(x))
    return f"{x:.2f}".rstrip("0").rstrip(".")


def num_set(values: Sequence[float]) -> str:
    """A set of numbers as the text shows it: ``{1, 2.5, 4}``."""
    return "{" + ", ".join(num(v) for v in values) + "}"
