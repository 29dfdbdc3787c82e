"""Occurrence, declared and observed: how often each primitive failed in this recording.

The paper hard-codes each primitive's occurrence level and admits it "might be hard to
calculate". An audit has the recording: the observed level is the number of fault episodes per
hour of the skill's running time, mapped onto the four levels by the profile's
``model.occurrence_rates_per_h``. Scoring uses the declared level unless the profile sets
``model.occurrence: observed``; both go into the result, and a primitive observed to fail more
often than declared is flagged.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from safety_audit.detectors import Detection
from safety_audit.domains import Occurrence
from safety_audit.profile import Profile

__all__ = ["ObservedOccurrence", "observed_occurrence", "scoring_profile", "with_observed"]

PROMOTIONS = frozenset({"timeout"})
"""Rules that make an existing fault permanent rather than raise a new episode."""


@dataclass(frozen=True, slots=True)
class ObservedOccurrence:
    """One primitive's declared and observed occurrence.

    Attributes:
        skill: Skill.
        primitive: Primitive.
        declared: The profile's level.
        observed: The level of ``rate_per_h``; None when the skill never ran.
        episodes: Fault episodes raised on the primitive (promotions not counted).
        skill_hours: The skill's running time over the recording. [h]
        rate_per_h: ``episodes / skill_hours``; None when the skill never ran. [1/h]
    """

    skill: str
    primitive: str
    declared: Occurrence
    observed: Occurrence | None
    episodes: int
    skill_hours: float
    rate_per_h: float | None

    @property
    def worse_than_declared(self) -> bool:
        """Whether the primitive failed more often here than its declared level says."""
        return self.observed is not None and self.observed > self.declared


def level_of_rate(rate_per_h: float, bounds: tuple[float, float, float]) -> Occurrence:
    """Map a rate onto the four levels: at most ``bounds[0]`` is Very low, and so on."""
    index = int(np.searchsorted(np.asarray(bounds), rate_per_h, side="left"))
    return Occurrence(index + 1)


def observed_occurrence(
    detection: Detection, profile: Profile, end_ns: int
) -> tuple[ObservedOccurrence, ...]:
    """Declared and observed occurrence of every primitive, in skill then primitive order.

    Args:
        detection: Faults and skill runs.
        profile: Declared levels and the rate bounds.
        end_ns: The recording's end, for runs still going there. [ns]
    """
    hours: dict[str, float] = {}
    for run in detection.runs:
        stop = run.end_ns if run.end_ns is not None else end_ns
        hours[run.skill] = hours.get(run.skill, 0.0) + max(stop - run.start_ns, 0) / 3.6e12
    counts: dict[tuple[str, str], int] = {}
    for f in detection.faults:
        if f.rule not in PROMOTIONS:
            counts[(f.skill, f.primitive)] = counts.get((f.skill, f.primitive), 0) + 1
    out: list[ObservedOccurrence] = []
    for skill_name in profile.skill_order():
        for prim in profile.skills[skill_name].primitives:
            n = counts.get((skill_name, prim.name), 0)
            h = hours.get(skill_name, 0.0)
            rate = n / h if h > 0 else None
            out.append(
                ObservedOccurrence(
                    skill=skill_name,
                    primitive=prim.name,
                    declared=prim.occurrence,
                    observed=(
                        None
                        if rate is None
                        else level_of_rate(rate, profile.model.occurrence_rates_per_h)
                    ),
                    episodes=n,
                    skill_hours=h,
                    rate_per_h=rate,
                )
            )
    return tuple(out)


def scoring_profile(detection: Detection, profile: Profile, end_ns: int) -> Profile:
    """The profile the scores use: itself, or with the observed occurrence levels.

    With ``model.occurrence: observed`` every primitive whose skill ran takes its observed
    level; one whose skill never ran keeps its declared level (nothing was observed).
    """
    if profile.model.occurrence != "observed":
        return profile
    return with_observed(profile, observed_occurrence(detection, profile, end_ns))


def with_observed(profile: Profile, occurrence: tuple[ObservedOccurrence, ...]) -> Profile:
    """The profile the scores use, given the observed occurrence already computed.

    Args:
        profile: The audit's profile.
        occurrence: :func:`observed_occurrence` of the recording under it.

    Returns:
        ``profile`` itself under ``model.occurrence: declared``; else a copy whose primitives
        take their observed level where their skill ran.
    """
    if profile.model.occurrence != "observed":
        return profile
    levels = {(o.skill, o.primitive): o.observed for o in occurrence if o.observed is not None}
    skills = {
        name: dataclasses.replace(
            spec,
            primitives=tuple(
                dataclasses.replace(p, occurrence=levels.get((name, p.name), p.occurrence))
                for p in spec.primitives
            ),
        )
        for name, spec in profile.skills.items()
    }
    return dataclasses.replace(profile, skills=skills)
