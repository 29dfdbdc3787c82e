"""The change test: does a recent rate of fault episodes depart from its baseline?

Fault episodes on a primitive are taken as a Poisson process in the skill's assessed running
time. Given ``n_b`` episodes in ``t_b`` hours of the baseline and ``n_r`` in ``t_r`` hours of
the recent window, under the hypothesis that both share one rate the recent count, given the
total ``N = n_b + n_r``, is binomial: ``n_r ~ Binomial(N, t_r / (t_b + t_r))`` (the conditional
test of two Poisson rates, Przyborowski and Wilenski 1940). Its two-sided p-value is twice the
smaller tail (at most 1), computed exactly; a change is flagged when it is below ``alpha``. The
counts and hours are kept beside the p-value, so the reader sees what the flag rests on: no
episodes at all, or no time in either window, is never a flag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ALPHA", "ChangeTest", "binomial_tails", "poisson_change"]

ALPHA = 0.01
"""The default significance level of a change flag."""


@dataclass(frozen=True, slots=True)
class ChangeTest:
    """One comparison of a recent rate with its baseline.

    Attributes:
        baseline: What the baseline is (``missions 1-9``, a tool version and profile).
        recent: What the recent window is.
        baseline_episodes: Episodes in the baseline.
        baseline_h: Assessed skill time in the baseline. [h]
        recent_episodes: Episodes in the recent window.
        recent_h: Assessed skill time in the recent window. [h]
        p_value: Two-sided p-value of "the same rate" (1.0 when nothing can be tested).
        alpha: The significance level.
    """

    baseline: str
    recent: str
    baseline_episodes: int
    baseline_h: float
    recent_episodes: int
    recent_h: float
    p_value: float
    alpha: float

    @property
    def baseline_rate(self) -> float | None:
        """Episodes per hour in the baseline, or None without time. [1/h]."""
        return self.baseline_episodes / self.baseline_h if self.baseline_h > 0 else None

    @property
    def recent_rate(self) -> float | None:
        """Episodes per hour in the recent window, or None without time. [1/h]."""
        return self.recent_episodes / self.recent_h if self.recent_h > 0 else None

    @property
    def flagged(self) -> bool:
        """Whether the recent rate departs from the baseline (p-value below alpha)."""
        return self.p_value < self.alpha

    @property
    def direction(self) -> str | None:
        """``up`` (worse), ``down`` (better) where flagged, else None."""
        if not self.flagged or self.baseline_rate is None or self.recent_rate is None:
            return None
        return "up" if self.recent_rate > self.baseline_rate else "down"


def _log_pmf(k: int, n: int, p: float) -> float:
    return (
        math.lgamma(n + 1)
        - math.lgamma(k + 1)
        - math.lgamma(n - k + 1)
        + k * math.log(p)
        + (n - k) * math.log1p(-p)
    )


def binomial_tails(k: int, n: int, p: float) -> tuple[float, float]:
    """``P(X <= k)`` and ``P(X >= k)`` for ``X ~ Binomial(n, p)``, exactly (log-space sums).

    Args:
        k: The count, ``0 <= k <= n``.
        n: Trials.
        p: Success probability, ``0 < p < 1``.
    """
    logs = [_log_pmf(i, n, p) for i in range(n + 1)]
    top = max(logs)
    weights = [math.exp(v - top) for v in logs]
    total = math.fsum(weights)
    lower = math.fsum(weights[: k + 1]) / total
    upper = math.fsum(weights[k:]) / total
    return min(lower, 1.0), min(upper, 1.0)


def poisson_change(
    baseline: tuple[str, int, float],
    recent: tuple[str, int, float],
    alpha: float = ALPHA,
) -> ChangeTest:
    """Compare two Poisson rates: (label, episodes, hours) of the baseline and the recent one.

    Args:
        baseline: Its label, episodes, and assessed skill time. [-, -, h]
        recent: The same for the recent window.
        alpha: Significance level of the flag.
    """
    (b_label, n_b, t_b), (r_label, n_r, t_r) = baseline, recent
    p_value = 1.0
    total = n_b + n_r
    if total > 0 and t_b > 0 and t_r > 0:
        share = t_r / (t_b + t_r)
        lower, upper = binomial_tails(n_r, total, share)
        p_value = min(1.0, 2.0 * min(lower, upper))
    return ChangeTest(b_label, r_label, n_b, t_b, n_r, t_r, p_value, alpha)
