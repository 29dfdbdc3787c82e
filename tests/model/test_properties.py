"""Hypothesis properties of the score and the levels."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from safety_audit.domains import Availability, Extent, Occurrence, Persistence, Severity
from safety_audit.model import Level, leite2018_score, level_of, levels_of

severity = st.sampled_from([int(v) for v in Severity])
extent = st.sampled_from([int(v) for v in Extent])
chi = st.sampled_from([int(v) for v in Availability])
persistence = st.sampled_from([int(Persistence.INTERMITTENT), int(Persistence.PERMANENT)])
occurrence = st.sampled_from([int(v) for v in Occurrence])
FACTORS = (severity, extent, chi, persistence, occurrence)
DOMAINS = (
    sorted(int(v) for v in Severity),
    sorted(int(v) for v in Extent),
    sorted(int(v) for v in Availability),
    [1, 2],
    sorted(int(v) for v in Occurrence),
)


@given(*FACTORS)
def test_score_within_bounds(s: int, e: int, c: int, p: int, o: int) -> None:
    value = leite2018_score(s, e, c, p, o)
    assert 0 <= value <= 120
    assert value == int(value)


@given(*FACTORS, st.integers(min_value=0, max_value=4))
def test_score_monotone_in_each_factor(s: int, e: int, c: int, p: int, o: int, k: int) -> None:
    args = [s, e, c, p, o]
    domain = DOMAINS[k]
    i = domain.index(args[k])
    if i + 1 == len(domain):
        return
    higher = list(args)
    higher[k] = domain[i + 1]
    assert leite2018_score(*higher) >= leite2018_score(*args)


@given(
    st.floats(min_value=0, max_value=120, allow_nan=False),
    st.floats(min_value=0, max_value=120, allow_nan=False),
)
def test_levels_monotone_and_contiguous(a: float, b: float) -> None:
    lo, hi = sorted((a, b))
    assert level_of(lo) <= level_of(hi)
    # Contiguous bands: every level between the two is reached by some value between them.
    codes = set(levels_of([lo + (hi - lo) * i / 400 for i in range(401)]).tolist())
    assert codes == set(range(int(level_of(lo)), int(level_of(hi)) + 1))


def test_every_level_band_nonempty() -> None:
    assert {level_of(float(x)) for x in range(121)} == set(Level)


@given(st.lists(st.floats(min_value=0, max_value=120, allow_nan=False), min_size=1))
def test_vectorised_levels_match_scalar(values: list[float]) -> None:
    assert levels_of(values).tolist() == [int(level_of(v)) for v in values]
