"""Primitive, skill and task scores over time, from fault records (MODEL.md 4.2-4.6).

Scores are step functions: they change only where a fault is raised or cleared or an UNKNOWN
interval starts or ends. So the timeline is evaluated on those change points, vectorised over
them with numpy, never sample by sample.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from safety_audit.detectors import Detection, FaultRecord
from safety_audit.errors import SafetyAuditWarning
from safety_audit.model.cause import Cause, fault_chi, fault_peak, fault_pieces, fault_score
from safety_audit.model.occurrence import ObservedOccurrence, observed_occurrence, with_observed
from safety_audit.model.score import Level, levels_of
from safety_audit.profile import PrimitiveSpec, Profile
from safety_audit.tables import Table, distinct

__all__ = [
    "Cause",
    "ScoreTimeline",
    "assessed_skills",
    "fault_chi",
    "fault_score",
    "known_sum",
    "ran_skills",
    "score",
]


@dataclass(frozen=True, slots=True)
class ScoreTimeline:
    """Scores as step functions over the recording, with what each score is made of.

    Row k of every table holds from ``t_ns[k]`` until ``t_ns[k + 1]`` (the last row until
    ``end_ns``). Every table is a `~safety_audit.tables.Table` on the time axis ``t_ns``
    (int64 nanoseconds, log time); ``AuditResult.frames()`` gives them as DataFrames.

    The timeline carries its own explanation, computed where the scores are: the profile the
    scores used, the observed occurrence, which skills ran and were assessed, and for every R
    the fault that gives it with its factors. A report reads these; it never scores again.

    Attributes:
        t_ns: Change points, sorted, the first at the recording start. [ns]
        end_ns: End of the recording. [ns]
        primitives: Table of one float64 column per ``skill.primitive``; NaN where UNKNOWN.
        skills: Table of one float64 column per skill, R = max over its primitives; NaN where
            UNKNOWN (some primitive UNKNOWN and none with a known fault).
        argmax: Table of one text (object) column per skill, the primitive giving R ('' when
            R is 0 or UNKNOWN); ties go to the first primitive in id order.
        partial_unknown: Table of one bool column per skill, True where any primitive is
            UNKNOWN.
        tasks: Table of one float64 column per task, S = Σ R over its essential skills,
            UNKNOWN counted as 0.
        cutpoints: The level cut points used.
        start_ns: Start of the recording, ``t_ns[0]``. [ns]
        profile: The profile the scores used: the audit's, with the observed occurrence
            levels under ``model.occurrence: observed``.
        occurrence: Declared and observed occurrence of every primitive, in skill then
            primitive order.
        level_codes: Table of one int8 column per skill, the level code of R (0-4, -1
            UNKNOWN), on the same time axis.
        causes: Per skill, one entry per row of ``t_ns``: the fault piece whose score is R
            there, with its factors; None where R is 0 or UNKNOWN. Among equal scores the
            primitive first in id order gives R, and within it the fault raised first (then by
            id).
        fault_peaks: One per fault record of the detection, in its order: the fault at its
            worst (its highest piece, the first on a tie); None for a fault on a primitive the
            profile does not have.
        ran: Skills that ran (see :func:`ran_skills`).
        assessed: Skills assessed while they ran (see :func:`assessed_skills`).
    """

    t_ns: npt.NDArray[np.int64]
    end_ns: int
    primitives: Table
    skills: Table
    argmax: Table
    partial_unknown: Table
    tasks: Table
    cutpoints: tuple[float, float, float, float]
    start_ns: int
    profile: Profile
    occurrence: tuple[ObservedOccurrence, ...]
    level_codes: Table
    causes: Mapping[str, tuple[Cause | None, ...]]
    fault_peaks: tuple[Cause | None, ...]
    ran: frozenset[str]
    assessed: frozenset[str]

    def levels(self) -> Table:
        """Return a copy of the skill level codes (0-4, -1 UNKNOWN) on the same time axis."""
        codes = self.level_codes
        return Table(codes.t_ns.copy(), {name: values.copy() for name, values in codes.items()})

    def worst_level(self, skill: str) -> Level | None:
        """Return the skill's worst level; None (UNKNOWN) when it was never fully assessed.

        A skill whose only known level is High but which was UNKNOWN at some time is reported
        UNKNOWN: missing data is not safety.
        """
        values = np.asarray(self.skills[skill], dtype=np.float64)
        codes = np.asarray(self.level_codes[skill], dtype=np.int64)
        known = ~np.isnan(values)
        any_unknown = bool(self.partial_unknown[skill].any()) or not bool(known.all())
        if not known.any():
            return None
        # Levels rise with the score, so the level of the highest score is the highest level.
        worst = Level(int(codes[known].max()))
        if worst is Level.HIGH and any_unknown:
            return None
        return worst


def ran_skills(detection: Detection, end_ns: int) -> frozenset[str]:
    """Skills that ran: an execution that lasted some time, or a fault record of their own.

    A skill with neither is "not run": the 0 the timeline gives it is the arithmetic of S
    (MODEL.md 4.6), never a score, a level or High.

    Args:
        detection: The detectors' runs and faults.
        end_ns: Recording end, where a run with no skill_end stops. [ns]
    """
    ran = {f.skill for f in detection.faults}
    for run in detection.runs:
        stop = run.end_ns if run.end_ns is not None else end_ns
        if stop > run.start_ns:
            ran.add(run.skill)
    return frozenset(ran)


def assessed_skills(timeline: ScoreTimeline, detection: Detection) -> frozenset[str]:
    """Skills with some primitive score known while they ran (or with a fault record).

    A skill that ran but whose primitives were all UNKNOWN through all of its runs was not
    assessed, even though the timeline holds 0 for it outside them. One whose R is UNKNOWN
    because one primitive lacks its inputs, while the others are known, was assessed in part.

    Args:
        timeline: The score timeline.
        detection: The runs and faults it was scored from.
    """
    return _assessed(
        timeline.t_ns, timeline.end_ns, set(timeline.skills.columns), timeline.primitives, detection
    )


def _assessed(
    t_ns: npt.NDArray[np.int64],
    end_ns: int,
    skills: set[str],
    primitives: Table,
    detection: Detection,
) -> frozenset[str]:
    out = {f.skill for f in detection.faults if f.skill in skills}
    if len(t_ns) == 0:
        return frozenset(out)
    holds_until = np.append(t_ns[1:], np.int64(end_ns))
    for run in detection.runs:
        if run.skill in out or run.skill not in skills:
            continue
        stop = run.end_ns if run.end_ns is not None else end_ns
        if stop <= run.start_ns:
            continue
        rows = (t_ns < stop) & (holds_until > run.start_ns)
        columns = [c for c in primitives.columns if c.partition(".")[0] == run.skill]
        if any(bool((~np.isnan(primitives[c][rows])).any()) for c in columns):
            out.add(run.skill)
    return frozenset(out)


def _active(
    grid: npt.NDArray[np.int64], start: npt.NDArray[np.int64], end: npt.NDArray[np.int64]
) -> npt.NDArray[np.bool_]:
    """Mask (intervals × grid) of grid points inside [start, end)."""
    return (grid[None, :] >= start[:, None]) & (grid[None, :] < end[:, None])


def score(detection: Detection, profile: Profile, start_ns: int, end_ns: int) -> ScoreTimeline:
    """Score every primitive, skill and task over the recording.

    Args:
        detection: Fault records and UNKNOWN intervals.
        profile: Static factors, task composition and scoring options.
        start_ns: Recording start. [ns]
        end_ns: Recording end. [ns]

    Returns:
        The score timeline, with the profile it used and the fault behind every R.
    """
    occurrence = observed_occurrence(detection, profile, end_ns)
    profile = with_observed(profile, occurrence)
    never = np.iinfo(np.int64).max
    points = [start_ns]
    for f in detection.faults:
        points.append(f.raised_ns)
        if f.cleared_ns is not None:
            points.append(f.cleared_ns)
        if f.permanent_ns is not None:
            points.append(f.permanent_ns)
        points.extend(t for t, _ in f.chi_steps)
    for u in detection.unknown:
        points.extend((u.start_ns, u.end_ns))
    grid = distinct(np.asarray(points, dtype=np.int64))
    # A change at the very end would make a row of zero length: it holds for no time.
    grid = grid[(grid >= start_ns) & (grid < end_ns)]
    if len(grid) == 0 or grid[0] != start_ns:
        grid = np.concatenate([np.asarray([start_ns], dtype=np.int64), grid])
    coefficients = dict(profile.model.coefficients)
    unit = all(v == 1.0 for v in coefficients.values())
    cutpoints = profile.model.cutpoints

    prim_cols: dict[str, npt.NDArray[np.float64]] = {}
    skill_cols: dict[str, npt.NDArray[np.float64]] = {}
    argmax_cols: dict[str, npt.NDArray[np.object_]] = {}
    partial_cols: dict[str, npt.NDArray[np.bool_]] = {}
    causes: dict[str, tuple[Cause | None, ...]] = {}
    scored: dict[int, list[Cause]] = {}

    def pieces_of(fault: FaultRecord, prim: PrimitiveSpec) -> list[Cause]:
        """The fault's pieces, scored once however often they are asked for."""
        key = id(fault)
        if key not in scored:
            scored[key] = fault_pieces(fault, prim, None if unit else coefficients, cutpoints)
        return scored[key]

    def peak(fault: FaultRecord) -> Cause | None:
        """The fault at its worst, or None when the profile has no such primitive."""
        prim = _spec(profile, fault)
        if prim is None:
            return None
        pieces = pieces_of(fault, prim)
        return fault_peak(fault, prim, None if unit else coefficients, cutpoints, pieces)

    def block_of(
        skill_name: str, faults_of: Sequence[FaultRecord], *, causes: bool = False
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], list[list[Cause | None]]]:
        """Primitive scores (rows in id order), UNKNOWN masks and the pieces giving the scores.

        The pieces (one list per primitive, one entry per grid point) only when ``causes``.
        """
        skill = profile.skills[skill_name]
        block = np.zeros((len(skill.primitives), len(grid)), dtype=np.float64)
        unknown = np.zeros((len(skill.primitives), len(grid)), dtype=np.bool_)
        givers: list[list[Cause | None]] = []
        for row, prim in enumerate(skill.primitives):
            # Raise order, then id: on equal scores the fault raised first gives the score.
            faults = sorted(
                (f for f in faults_of if f.skill == skill_name and f.primitive == prim.name),
                key=lambda f: (f.raised_ns, f.id),
            )
            given: list[Cause | None] = [None] * len(grid) if causes else []
            if faults:
                pieces = [piece for f in faults for piece in pieces_of(f, prim)]
                values = np.asarray([p.score for p in pieces], dtype=np.float64)
                start = np.asarray([p.start_ns for p in pieces], dtype=np.int64)
                end = np.asarray(
                    [never if p.end_ns is None else p.end_ns for p in pieces], dtype=np.int64
                )
                active = np.where(_active(grid, start, end), values[:, None], 0.0)
                block[row] = active.max(axis=0)
                if causes:
                    first = active.argmax(axis=0)  # the first piece with the highest score
                    given = [
                        pieces[int(k)] if v > 0.0 else None
                        for k, v in zip(first.tolist(), block[row].tolist(), strict=True)
                    ]
            givers.append(given)
            gaps = [
                u for u in detection.unknown if u.skill == skill_name and u.primitive == prim.name
            ]
            if gaps:
                start = np.asarray([u.start_ns for u in gaps], dtype=np.int64)
                end = np.asarray([u.end_ns for u in gaps], dtype=np.int64)
                unknown[row] = _active(grid, start, end).any(axis=0)
        return block, unknown, givers

    for skill_name in profile.skill_order():
        names = [p.name for p in profile.skills[skill_name].primitives]
        block, unknown, givers = block_of(skill_name, detection.faults, causes=True)
        # A detected fault is known even where some input is missing; no fault is not.
        prim_values = np.where(unknown & (block == 0.0), np.nan, block)
        for row, name in enumerate(names):
            prim_cols[f"{skill_name}.{name}"] = prim_values[row]
        best = block.max(axis=0)
        first = block.argmax(axis=0)  # first maximum, so ties go to the first id
        any_unknown = np.asarray(unknown.any(axis=0), dtype=np.bool_)
        skill_cols[skill_name] = np.where((best == 0.0) & any_unknown, np.nan, best)
        labels = np.asarray(names, dtype=object)[first]
        argmax_cols[skill_name] = np.where(best > 0.0, labels, "")
        partial_cols[skill_name] = any_unknown
        causes[skill_name] = tuple(
            givers[int(row)][col] if value > 0.0 else None
            for col, (row, value) in enumerate(zip(first.tolist(), best.tolist(), strict=True))
        )

    skills = Table(grid, skill_cols)
    task_cols: dict[str, npt.NDArray[np.float64]] = {}
    for task in profile.tasks:
        counted = [s for s in task.skills if profile.skills[s].essential]
        if not counted:
            task_cols[task.name] = np.zeros(len(grid))
        elif profile.model.dedupe_shared_faults:
            # Each physical fault counts once in S, in the first counted skill (task order) that
            # sees it: the records of one fault are its id's, and those linked by
            # shared_fault_groups (a shared unit, or a feed).
            # A record is left out only while a record of its fault is active in an earlier
            # skill: before GoTo's rule sees a stalled thruster, Energy's record is the only
            # one of it, and counts.
            group = shared_fault_groups(detection.faults, profile)
            total = np.zeros(len(grid))
            covered: dict[str, npt.NDArray[np.bool_]] = {}
            for name in counted:
                mine = [f for f in detection.faults if f.skill == name]
                r = np.zeros(len(grid))
                for f in mine:
                    value = block_of(name, [f])[0].max(axis=0)
                    mask = covered.get(group[f.id])
                    r = np.maximum(r, value if mask is None else np.where(mask, 0.0, value))
                for f in mine:
                    end = never if f.cleared_ns is None else f.cleared_ns
                    span = _active(grid, np.asarray([f.raised_ns]), np.asarray([end]))[0]
                    key = group[f.id]
                    covered[key] = covered[key] | span if key in covered else span
                total += r
            task_cols[task.name] = total
        else:
            task_cols[task.name] = known_sum(skills, counted)
    _warn_shared(detection.faults, deduped=profile.model.dedupe_shared_faults)
    _warn_shared_resources(detection.faults, profile, deduped=profile.model.dedupe_shared_faults)
    primitives = Table(grid, prim_cols)
    codes = {name: levels_of(values, cutpoints) for name, values in skills.items()}
    return ScoreTimeline(
        t_ns=grid,
        end_ns=end_ns,
        primitives=primitives,
        skills=skills,
        argmax=Table(grid, argmax_cols),
        partial_unknown=Table(grid, partial_cols),
        tasks=Table(grid, task_cols),
        cutpoints=cutpoints,
        start_ns=start_ns,
        profile=profile,
        occurrence=occurrence,
        level_codes=Table(grid, codes),
        causes=causes,
        fault_peaks=tuple(peak(f) for f in detection.faults),
        ran=ran_skills(detection, end_ns),
        assessed=_assessed(grid, end_ns, set(skills.columns), primitives, detection),
    )


def known_sum(table: Table, names: Sequence[str]) -> npt.NDArray[np.float64]:
    """Each row's sum of the columns ``names``, NaN (UNKNOWN) counted as 0 (S, MODEL.md 4.6).

    The sum is taken as pandas took ``frame[names].fillna(0.0).sum(axis=1)``, to the bit: over
    the columns stacked as pandas holds them (one column per row of memory, so numpy adds
    each row's values in column order, pairwise only where a table has a single row).

    Args:
        table: Float64 columns, R per skill. [1]
        names: The columns to add, in order; at least one.
    """
    stacked = np.stack([np.asarray(table[name], dtype=np.float64) for name in names])
    stacked[np.isnan(stacked)] = 0.0
    summed: npt.NDArray[np.float64] = stacked.T.sum(axis=1)
    return summed


def _linked(f: FaultRecord, g: FaultRecord, profile: Profile) -> bool:
    """Whether two faults of different skills are one physical fault seen twice.

    They overlap in time and either ``f`` has a unit of a resource ``g``'s primitive rests on
    (a thruster behind Energy's drives and GoTo's Line), or ``f``'s primitive feeds ``g``'s
    skill or primitive (the GNSS receivers behind GoTo's Line).
    """
    never = np.iinfo(np.int64).max
    f_end = never if f.cleared_ns is None else f.cleared_ns
    g_end = never if g.cleared_ns is None else g.cleared_ns
    if f.skill == g.skill or not (g.raised_ns < f_end and f.raised_ns < g_end):
        return False
    f_prim = _spec(profile, f)
    g_prim = _spec(profile, g)
    if f.unit is not None and g_prim is not None and f.unit.partition(".")[0] in g_prim.resources:
        return True
    if f_prim is not None:
        for fed in f_prim.feeds:
            skill, _, primitive = fed.partition(".")
            if skill == g.skill and primitive in ("", g.primitive):
                return True
    return False


def _spec(profile: Profile, f: FaultRecord) -> PrimitiveSpec | None:
    skill = profile.skills.get(f.skill)
    if skill is None:
        return None
    return next((p for p in skill.primitives if p.name == f.primitive), None)


def shared_fault_groups(faults: Sequence[FaultRecord], profile: Profile) -> dict[str, str]:
    """Fault id -> the id of the physical fault it is a record of (its group's smallest id).

    Records with one id are one fault; so are records of different skills linked by a shared
    unit or a feed while they overlap (see :func:`_linked`), transitively. What
    ``model.dedupe_shared_faults`` counts once in S (MODEL.md 6.2).
    """
    parent = {f.id: f.id for f in faults}

    def root(x: str) -> str:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for i, f in enumerate(faults):
        for g in faults[i + 1 :]:
            if _linked(f, g, profile) or _linked(g, f, profile):
                a, b = root(f.id), root(g.id)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    return {fid: root(fid) for fid in parent}


def _warn_shared_resources(
    faults: Sequence[FaultRecord], profile: Profile, *, deduped: bool = False
) -> None:
    """Warn where a unit's fault overlaps a fault of another skill resting on the same resource.

    One physical fault (a thruster) then counts once in each skill's R, and so more than once
    in S (MODEL.md 6.2: counted per skill, as the paper's sum does).
    """
    never = np.iinfo(np.int64).max
    pairs: list[str] = []
    for f in faults:
        if f.unit is None:
            continue
        res = f.unit.partition(".")[0]
        f_end = never if f.cleared_ns is None else f.cleared_ns
        for g in faults:
            if g.skill == f.skill or g is f:
                continue
            spec = profile.skills.get(g.skill)
            prim = (
                next((p for p in spec.primitives if p.name == g.primitive), None) if spec else None
            )
            if prim is None or res not in prim.resources:
                continue
            g_end = never if g.cleared_ns is None else g.cleared_ns
            if g.raised_ns < f_end and f.raised_ns < g_end:
                one = f"{f.id} ({f.skill}.{f.primitive}, {f.unit})"
                pairs.append(f"{one} with {g.id} ({g.skill}.{g.primitive})")
    if pairs:
        shown = "; ".join(pairs[:3]) + (f"; and {len(pairs) - 3} more" if len(pairs) > 3 else "")
        how = (
            "counts once in S (dedupe_shared_faults)"
            if deduped
            else "counts in several skills' S (once per skill, as the paper's sum; see "
            "model.dedupe_shared_faults)"
        )
        msg = f"one fault of a shared resource {how}: {shown}"
        warnings.warn(msg, SafetyAuditWarning, stacklevel=2)


def _warn_shared(faults: Sequence[FaultRecord], *, deduped: bool = False) -> None:
    """Warn when one fault id feeds more than one skill (erratum E11, double counting in S)."""
    skills_of: dict[str, set[str]] = {}
    for f in faults:
        skills_of.setdefault(f.id, set()).add(f.skill)
    shared = sorted(fid for fid, skills in skills_of.items() if len(skills) > 1)
    if shared:
        how = "count once in S (dedupe_shared_faults)" if deduped else "count once per skill in S"
        msg = f"faults {', '.join(shared)} feed several skills and {how}"
        warnings.warn(msg, SafetyAuditWarning, stacklevel=2)
