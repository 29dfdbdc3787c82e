"""The change test: exact binomial tails, and a Poisson rate comparison that holds its level."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safety_audit.fleet import ALPHA, binomial_tails, poisson_change


def _pmf(k: int, n: int, p: float) -> float:
    return math.comb(n, k) * p**k * (1 - p) ** (n - k)


@pytest.mark.parametrize("n", [1, 2, 7, 30])
@pytest.mark.parametrize("p", [0.05, 0.3, 0.5, 0.9])
def test_tails_are_exact(n: int, p: float) -> None:
    for k in range(n + 1):
        lower, upper = binomial_tails(k, n, p)
        assert lower == pytest.approx(sum(_pmf(i, n, p) for i in range(k + 1)), rel=1e-9)
        assert upper == pytest.approx(sum(_pmf(i, n, p) for i in range(k, n + 1)), rel=1e-9)


def test_tails_of_large_counts_stay_finite() -> None:
    lower, upper = binomial_tails(4000, 5000, 0.5)
    assert lower == pytest.approx(1.0)
    assert 0.0 <= upper < 1e-100


def test_nothing_to_test_is_never_a_flag() -> None:
    for base, recent in [
        (("b", 0, 1.0), ("r", 0, 1.0)),  # no episodes
        (("b", 5, 0.0), ("r", 50, 1.0)),  # no baseline time
        (("b", 5, 1.0), ("r", 50, 0.0)),  # no recent time
    ]:
        test = poisson_change(base, recent)
        assert test.p_value == 1.0
        assert not test.flagged
        assert test.direction is None


def test_a_clear_step_is_flagged_both_ways() -> None:
    up = poisson_change(("b", 10, 10.0), ("r", 30, 2.0))
    assert up.flagged
    assert up.direction == "up"
    assert up.baseline_rate == 1.0
    assert up.recent_rate == 15.0
    down = poisson_change(("b", 300, 10.0), ("r", 2, 2.0))
    assert down.flagged
    assert down.direction == "down"


def test_the_false_flag_rate_is_at_most_alpha() -> None:
    """Under one rate, the two-sided exact test flags at most alpha of the histories."""
    rng = np.random.default_rng(19)
    flagged = 0
    trials = 3000
    for _ in range(trials):
        rate = rng.uniform(0.5, 20.0)
        t_b, t_r = rng.uniform(1.0, 20.0), rng.uniform(0.2, 5.0)
        n_b, n_r = int(rng.poisson(rate * t_b)), int(rng.poisson(rate * t_r))
        flagged += poisson_change(("b", n_b, t_b), ("r", n_r, t_r)).flagged
    assert flagged / trials <= ALPHA + 0.005  # the exact test is conservative


def test_the_power_grows_with_the_step() -> None:
    rng = np.random.default_rng(7)

    def power(factor: float) -> float:
        hits = 0
        for _ in range(400):
            n_b, n_r = int(rng.poisson(5.0 * 10.0)), int(rng.poisson(5.0 * factor * 3.0))
            hits += poisson_change(("b", n_b, 10.0), ("r", n_r, 3.0)).flagged
        return hits / 400

    assert power(1.0) < power(2.0) < power(4.0)
    assert power(4.0) > 0.95
