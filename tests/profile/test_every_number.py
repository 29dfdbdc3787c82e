"""Every number of every shipped profile, set to NaN or an infinity, is refused with its path.

The generator walks the documents themselves, so a numeric field added to a profile is held
to the rule without a new test; the simulator's scenario files, read by the same node reader
(`safety_audit.profile.yamlio.Node`), are walked the same way (issue 15, item 4).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from safety_audit.errors import ConfigError
from safety_audit.profile import read_profile_text, shipped_profiles, validate_profile_text
from safety_audit.profile.yamlio import Issue, Node, NodeError, load_yaml
from safety_audit.sim import parse_scenario, scenario_names

NON_FINITE = (math.nan, math.inf, -math.inf)
SCENARIOS = Path(__file__).resolve().parents[2] / "safety_audit" / "sim" / "scenarios"


def scenario_text(name: str) -> str:
    return (SCENARIOS / f"{name}.yaml").read_text(encoding="utf-8")


def numbers(value: object, path: str = "") -> Iterator[tuple[str, tuple[str | int, ...]]]:
    """Every number of a document: its key path as messages name it, and the keys to it."""
    stack: list[tuple[object, str, tuple[str | int, ...]]] = [(value, path, ())]
    while stack:
        item, where, keys = stack.pop()
        if isinstance(item, dict):
            for k, v in item.items():
                stack.append((v, f"{where}.{k}" if where else str(k), (*keys, k)))
        elif isinstance(item, list):
            for i, v in enumerate(item):
                stack.append((v, f"{where}[{i}]", (*keys, i)))
        elif isinstance(item, int | float) and not isinstance(item, bool):
            yield where, keys


def with_value(doc: object, keys: tuple[str | int, ...], value: float) -> str:
    out = copy.deepcopy(doc)
    node = out
    for key in keys[:-1]:
        node = node[key]  # type: ignore[index]
    node[keys[-1]] = value  # type: ignore[index]
    return yaml.safe_dump(out, sort_keys=False)


def shown(value: float) -> str:
    return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")


def cases(docs: dict[str, object]) -> list[tuple[str, str, tuple[str | int, ...], float]]:
    """Every number of every document, each with one of NaN, +inf and -inf in turn."""
    found = [(name, path, keys) for name, doc in docs.items() for path, keys in numbers(doc)]
    return [(*case, NON_FINITE[i % 3]) for i, case in enumerate(found)]


PROFILE_CASES = cases({n: load_yaml(read_profile_text(n)[0]) for n in shipped_profiles()})
SCENARIO_CASES = cases({n: load_yaml(scenario_text(n)) for n in scenario_names()})


def test_the_generators_find_every_kind_of_number() -> None:
    paths = {p for _, p, _, _ in PROFILE_CASES}
    assert {"supervisor.zcrit", "supervisor.w", "model.cutpoints[2]"} <= paths
    assert "skills.goto.params.p1_s" in paths
    assert any(p.endswith(".severity") for p in paths)  # a domain level is a number too
    assert len(PROFILE_CASES) > 100
    assert any(p.startswith("sensors.") for _, p, _, _ in SCENARIO_CASES)
    assert any(p.startswith("faults[") for _, p, _, _ in SCENARIO_CASES)
    assert {v for *_, v in PROFILE_CASES} == {*NON_FINITE} or len(PROFILE_CASES) < 3
    assert len(SCENARIO_CASES) > 100


@pytest.mark.parametrize(("name", "path", "keys", "value"), PROFILE_CASES, ids=str)
def test_no_number_of_a_shipped_profile_may_be_non_finite(
    name: str, path: str, keys: tuple[str | int, ...], value: float
) -> None:
    text = with_value(load_yaml(read_profile_text(name)[0]), keys, value)
    errors = [i for i in validate_profile_text(text) if i.severity == "error"]
    at = [i.message for i in errors if i.path == path]
    assert at, [i.message for i in errors]
    assert all(m.startswith(f"{path} must be ") for m in at), at
    assert any(m.endswith(f"got {shown(value)}") for m in at), at


@pytest.mark.parametrize(("name", "path", "keys", "value"), SCENARIO_CASES, ids=str)
def test_no_number_of_a_shipped_scenario_may_be_non_finite(
    name: str, path: str, keys: tuple[str | int, ...], value: float
) -> None:
    text = with_value(load_yaml(scenario_text(name)), keys, value)
    with pytest.raises(ConfigError) as caught:
        parse_scenario(text, source="s.yaml", name=name)
    assert str(caught.value).startswith(f"s.yaml: {path} must be "), str(caught.value)
    assert str(caught.value).endswith(f"got {shown(value)}"), str(caught.value)


# --- the node reader itself ---------------------------------------------------------------------


def strict(value: object) -> Node:
    return Node(value, "", "f.yaml", document="the file")


def test_a_strict_node_raises_at_the_first_problem_with_the_source() -> None:
    node = strict({"a": 1, "b": 2, "c": 3})
    with pytest.raises(NodeError) as caught:
        node.mapping(required=("a", "z", "y"))
    assert str(caught.value) == "f.yaml: unknown key b (allowed here: a, y, z)"
    with pytest.raises(NodeError) as caught:
        strict({}).mapping(required=("a", "b"))
    assert str(caught.value) == "f.yaml: missing key a"
    with pytest.raises(NodeError, match=r"^f\.yaml: unknown key a \(allowed here: none\)$"):
        strict({"a": 1}).mapping()


def test_a_collecting_node_records_what_need_not_stop_it() -> None:
    sink: list[Issue] = []
    node = Node({"a": 1, "b": 2, 3: 4}, "top", "f.yaml", sink=sink)
    children = node.mapping(optional=("a",))
    assert list(children) == ["a"]
    assert children["a"].path == "top.a"
    assert children["a"].sink is sink
    assert [i.message for i in sink] == [
        "unknown key top.b (allowed here: a)",
        "top must be a mapping with string keys, got 3",
    ]
    with pytest.raises(NodeError) as caught:
        node.mapping(required=("a", "z"))
    assert [i.message for i in caught.value.issues][-1] == "missing key top.z"
    sink.clear()
    assert list(node.mapping(required=("z",), optional=("a", "b"), abort_on_missing=False)) == [
        "a",
        "b",
    ]
    assert [i.message for i in sink][-1] == "missing key top.z"


@pytest.mark.parametrize("value", [*NON_FINITE, "inf", ".nan", "1e400", 10**400, True, "3"])
def test_no_reader_of_a_number_takes_a_value_that_is_not_a_finite_number(value: object) -> None:
    node = Node({"x": [value]}, "", "f.yaml", document="the file").mapping(optional=("x",))
    item = node["x"].items()[0]
    with pytest.raises(NodeError, match=r"^f\.yaml: x\[0\] must be "):
        item.number()
    with pytest.raises(NodeError, match=r"^f\.yaml: x\[0\] must be "):
        item.number(minimum=0, maximum=1)
    with pytest.raises(NodeError, match=r"^f\.yaml: x\[0\] must be "):
        item.integer()


def test_the_readers_say_what_they_expected() -> None:
    cases = {
        "string": (lambda n: n.string(), "  ", "a non-empty string, got '  '"),
        "boolean": (lambda n: n.boolean(), 1, "true or false, got 1"),
        "choice": (lambda n: n.choice("a", "b"), "c", "one of a, b, got 'c'"),
        "list": (lambda n: n.items(), {}, "a list, got {}"),
        "mapping": (lambda n: n.mapping(), [], "a mapping, got []"),
        "bounded": (lambda n: n.number(maximum=1), 2, "a number <= 1, got 2"),
        "positive": (lambda n: n.number(positive=True), 0, "a number > 0, got 0"),
        "integer": (lambda n: n.integer(minimum=1), 0, "an integer >= 1, got 0"),
    }
    for read, value, expected in cases.values():
        with pytest.raises(NodeError) as caught:
            read(strict(value))
        assert str(caught.value) == f"f.yaml: the file must be {expected}"
    assert strict(None).is_null()
    assert strict(2).number(positive=True) == 2.0
