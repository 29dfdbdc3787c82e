"""Field paths compiled into getters, and the two value kinds a frame column holds."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safety_audit.readers._fields import (
    FieldError,
    compile_path,
    describe_failure,
    header_stamp_ns,
    leaf,
)

MSG = SimpleNamespace(
    pose=SimpleNamespace(pose=SimpleNamespace(position=SimpleNamespace(x=1.5))),
    data=np.array([0.25, 0.75]),
    items=[SimpleNamespace(name="a", values=[1, 2, 3])],
    text="hello",
)


@pytest.mark.parametrize(
    ("path", "expected"),
    [
        ("pose.pose.position.x", 1.5),
        ("data[0]", 0.25),
        ("data[1]", 0.75),
        ("data[-1]", 0.75),
        ("items[0].name", "a"),
        ("items[0].values[2]", 3),
        ("text", "hello"),
    ],
)
def test_paths_reach_their_field(path: str, expected: object) -> None:
    assert compile_path(path)(MSG) == expected


@pytest.mark.parametrize(
    "bad", ["", "pose..x", ".x", "x.", "data[]", "data[a]", "a b", "1x", "x[0"]
)
def test_malformed_paths_are_rejected(bad: str) -> None:
    with pytest.raises(ValueError, match="invalid field path"):
        compile_path(bad)


@pytest.mark.parametrize(
    ("path", "words"),
    [
        ("pose.twist.x", "no field"),
        ("data[5]", "index out of range"),
        ("text[0].x", "no field"),
        ("pose[0]", "cannot index"),
    ],
)
def test_failures_are_described(path: str, words: str) -> None:
    with pytest.raises((AttributeError, IndexError, TypeError, KeyError)) as err:
        compile_path(path)(MSG)
    assert isinstance(err.value, Exception)
    assert words in describe_failure(path, err.value)


def test_leaf_values_are_float_or_text() -> None:
    assert leaf(3) == 3.0
    assert type(leaf(3)) is float
    assert leaf(True) == 1.0
    assert type(leaf(np.int8(-2))) is float
    assert type(leaf(np.float32(0.5))) is float
    assert leaf("x") == "x"
    assert math.isnan(leaf(None))  # type: ignore[arg-type]
    for nested in (MSG.pose, MSG.data, [1, 2]):
        with pytest.raises(FieldError, match="not a number or text"):
            leaf(nested)


def test_header_stamp_from_header_or_bare_header() -> None:
    ros2 = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=2, nanosec=5)))
    bare = SimpleNamespace(stamp=SimpleNamespace(sec=1, nsec=7))
    assert header_stamp_ns(ros2) == 2_000_000_005
    assert header_stamp_ns(bare) == 1_000_000_007
    with pytest.raises(FieldError, match=r"header\.stamp"):
        header_stamp_ns(SimpleNamespace(data=1))


_names = st.from_regex(r"[a-z_][a-z0-9_]{0,6}", fullmatch=True)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(_names, st.none() | st.integers(0, 3)), min_size=1, max_size=6))
def test_compiled_path_matches_a_plain_walk(steps: list[tuple[str, int | None]]) -> None:
    """Any chain of names and indexes reaches the value planted at its end."""
    leaf_value = object()
    value: object = leaf_value
    for name, index in reversed(steps):
        if index is not None:
            value = [None] * index + [value]
        value = SimpleNamespace(**{name: value})
    path = ".".join(name + ("" if index is None else f"[{index}]") for name, index in steps)
    assert compile_path(path)(value) is leaf_value
