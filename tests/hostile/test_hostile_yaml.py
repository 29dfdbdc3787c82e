"""Hostile YAML: generators for every class of document a user (or an attacker) can hand us.

Profiles, overrides files, ``--set`` and ``--sweep`` values and simulator scenarios are read by
one reader (`safety_audit.profile.yamlio`). Each generated document must be refused as a
`ConfigError` by the library, and as exit 2 with one line on stderr by every command that reads
it, quickly and in bounded memory: billion laughs at several depths (sequences, mappings, merge
keys), self-referencing aliases, duplicate keys at several levels, deep nesting of ``[``, ``{`` and
blocks, huge integers, non-UTF-8 bytes, oversized files, and NaN/inf in every numeric field of
the profile (the fields discovered from the shipped profiles and checked against the JSON
schema, so that a new numeric field is covered or this test fails).
"""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from safety_audit.cli import main
from safety_audit.errors import ConfigError
from safety_audit.profile import (
    load_profile,
    parse_override,
    parse_profile,
    read_overrides,
    read_profile_text,
    validate_profile_text,
    yamlio,
)
from safety_audit.profile.yamlio import MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES, MAX_SHOWN, load_yaml
from safety_audit.sim import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "sample_logs" / "zarco_thruster_fault.mcap"
SCHEMA = ROOT / "safety_audit" / "profile.schema.json"
ZARCO = read_profile_text("zarco")[0]
SCENARIO = (ROOT / "safety_audit" / "sim" / "scenarios" / "bridge_inspection.yaml").read_text(
    encoding="utf-8"
)

SECONDS = 5.0
"""The most one hostile case may take in-process (the target is 10 s, on a loaded machine)."""
LONGEST_LINE = 800
"""The longest error line accepted: a source path, a key path and values cut to 200."""


# --- the generators ----------------------------------------------------------------------------


def laughs(depth: int, width: int = 10, style: str = "seq") -> str:
    """A billion laughs of ``width ** depth`` leaves, as lines to put under a mapping."""
    lines = ['  l0: &l0 "lol"']
    for i in range(1, depth + 1):
        refs = [f"*l{i - 1}"] * width
        if style == "seq":
            body = "[" + ", ".join(refs) + "]"
        elif style == "map":
            body = "{" + ", ".join(f"k{j}: {r}" for j, r in enumerate(refs)) + "}"
        else:  # merge keys: each level merges the one below ten times
            body = "{<<: [" + ", ".join(refs) + "]}" if i > 1 else "{k: *l0}"
        lines.append(f"  l{i}: &l{i} {body}")
    return "\n".join(lines)


def with_description(body: str) -> str:
    """The Zarco profile with ``description`` holding ``body`` (a YAML value)."""
    folded = re.compile(r"(?m)^description:.*\n(?:  .*\n)*")
    assert folded.search(ZARCO)
    return folded.sub(lambda _: f"description: {body}\n", ZARCO, count=1)


def bomb_profile(depth: int, style: str = "seq") -> str:
    """A profile whose description is a billion laughs (the issue's reproduction)."""
    return f"x-laughs:\n{laughs(depth, style=style)}\n" + with_description(f"*l{depth}")


def deep(opening: str, closing: str, levels: int) -> str:
    return opening * levels + closing * levels


def block_nest(levels: int) -> str:
    return "".join(" " * i + f"k{i}:\n" for i in range(levels)) + " " * levels + "v\n"


def duplicate(level: str) -> str:
    """The Zarco profile with one key given twice at ``level``."""
    edits = {
        "top": ("name: zarco\n", "name: zarco\nname: other\n"),
        "supervisor": ("  zcrit: 61\n", "  zcrit: 61\n  zcrit: 1000\n"),
        "skill": ("      p1_s: 5.0\n", "      p1_s: 5.0\n      p1_s: 50.0\n"),
        "flow": (
            "  cutpoints: [5, 20, 42, 60]\n",
            "  x: {a: 1, a: 2}\n  cutpoints: [5, 20, 42, 60]\n",
        ),
        "task": ("  - name: ", "  - name: t\n    name: "),
    }
    old, new = edits[level]
    assert old in ZARCO, old
    return ZARCO.replace(old, new, 1)


def hostile_documents() -> Iterator[tuple[str, bytes, str]]:
    """(id, the bytes of a profile file, a word its error names) for every hostile class."""
    for depth in (6, 9, 12, 30):
        yield f"laughs-{depth}", bomb_profile(depth).encode(), "expand"
    for style in ("map", "merge"):
        yield f"laughs-{style}", bomb_profile(9, style).encode(), "expand"
    yield "alias-cycle", with_description("&me [*me]").encode(), "contains it"
    chain = "\n".join(f"  c{i}: &c{i} [*c{i - 1}]" if i else "  c0: &c0 [1]" for i in range(500))
    yield "alias-chain", f"x-chain:\n{chain}\n{ZARCO}".encode(), "deeper"
    for level in ("top", "supervisor", "skill", "flow", "task"):
        yield f"duplicate-{level}", duplicate(level).encode(), "duplicate key"
    for opening, closing in (("[", "]"), ("{", "}")):
        for levels in (MAX_DEPTH + 1, 20_000, 400_000):
            body = deep(opening, closing, levels)
            yield f"nest-{opening}-{levels}", with_description(body).encode(), "nested deeper"
    yield "nest-block", (ZARCO + "x:\n" + block_nest(300)).encode(), "nested deeper"
    yield "nest-dash", (ZARCO + "x:\n  " + "- " * 20_000 + "v\n").encode(), "nested deeper"
    for digits in (31, 5000, 100_000):
        yield f"int-{digits}", with_description("9" * digits).encode(), "digits"
    yield "int-hex", with_description("0x" + "f" * 5000).encode(), "digits"
    yield "int-key", (ZARCO + "9" * 100 + ": 1\n").encode(), "digits"
    yield "nodes", with_description("[" + "1, " * (MAX_NODES + 1) + "]").encode(), "nodes"
    yield "utf8-ff", ZARCO.encode() + b"\n# \xff\xfe\n", "not UTF-8"
    yield "utf8-latin1", with_description("caf\xe9").encode("latin-1"), "not UTF-8"
    yield "utf8-surrogate", ZARCO.encode() + b"\n# \xed\xa0\x80\n", "not UTF-8"
    yield "utf16", ZARCO.encode("utf-16"), "not UTF-8"
    yield "size-limit", ZARCO.encode() + b"#" * (MAX_FILE_BYTES + 1), "larger than"
    yield "size-10MB", ZARCO.encode() + b"\n#" + b"x" * (10 * 1024 * 1024) + b"\n", "larger than"
    yield "python-tag", with_description("!!python/object/apply:os.system [echo]").encode(), "tag"
    yield "long-error", ("x: [" + "a" * (MAX_FILE_BYTES // 2)).encode(), "not valid YAML"
    yield "long-value", with_description("[" + "'lol', " * 10_000 + "]").encode(), "description"


DOCUMENTS = list(hostile_documents())


@pytest.fixture(scope="module")
def hostile_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("hostile")
    for name, data, _ in DOCUMENTS:
        (folder / f"{name}.yaml").write_bytes(data)
    return folder


def timed(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def one_line_of(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err[:2000]
    assert "Traceback" not in lines[0]
    assert len(lines[0]) <= LONGEST_LINE, lines[0][:2000]
    return lines[0]


# --- the library -------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "needle"), [(n, w) for n, _, w in DOCUMENTS])
def test_every_hostile_profile_is_one_config_error(
    hostile_dir: Path, name: str, needle: str
) -> None:
    path = hostile_dir / f"{name}.yaml"
    caught: list[ConfigError] = []

    def load() -> None:
        with pytest.raises(ConfigError) as err:
            load_profile(path)
        caught.append(err.value)

    assert timed(load) < SECONDS
    message = str(caught[0])
    assert needle in message, message[:2000]
    assert "\n" not in message.strip()
    assert len(message) <= LONGEST_LINE, message[:2000]


@pytest.mark.parametrize(("name", "needle"), [(n, w) for n, _, w in DOCUMENTS])
def test_validate_reports_a_hostile_profile_as_one_issue(name: str, needle: str) -> None:
    data = next(d for n, d, _ in DOCUMENTS if n == name)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        pytest.skip("not text: refused before validation (the file test covers it)")
    if len(text) > MAX_FILE_BYTES:
        pytest.skip("too large: refused before validation (the file test covers it)")
    issues: list[Any] = []
    assert timed(lambda: issues.extend(validate_profile_text(text))) < SECONDS
    errors = [i for i in issues if i.severity == "error"]
    assert errors
    assert any(needle in i.message for i in errors), [i.message[:300] for i in errors]
    assert all(len(i.message) <= LONGEST_LINE for i in issues)


PURE_CASES = [
    (n, w)
    for n, d, w in DOCUMENTS
    if n not in {"nodes", "long-value", "long-error"} and len(d) <= MAX_FILE_BYTES
    if not n.startswith("utf")
]


@pytest.mark.parametrize(("name", "needle"), PURE_CASES)
def test_pyyaml_own_parser_has_the_same_limits(
    monkeypatch: pytest.MonkeyPatch, name: str, needle: str
) -> None:
    """Without libyaml the product falls back on PyYAML's parser: the same limits hold."""
    monkeypatch.setattr(yamlio, "_Loader", yamlio._PureLoader)
    text = next(d for n, d, _ in DOCUMENTS if n == name).decode("utf-8")
    caught: list[ConfigError] = []

    def load() -> None:
        with pytest.raises(ConfigError) as err:
            load_yaml(text, "p.yaml")
        caught.append(err.value)

    assert timed(load) < SECONDS
    message = str(caught[0])
    if needle != "description":  # refused by validation, not by the reader
        assert needle in message, message[:2000]
    assert len(message) <= LONGEST_LINE


def test_a_value_in_a_message_is_cut_to_200_characters() -> None:
    huge = "x" * 100_000
    with pytest.raises(ConfigError) as caught:
        parse_profile(with_description(f"[{huge}]"))
    message = str(caught.value)
    assert "description must be a non-empty string" in message
    shown = message.split("got ", 1)[1]
    assert len(shown) <= MAX_SHOWN
    assert shown.endswith("...")


def test_duplicate_keys_name_the_key_and_both_lines() -> None:
    lines = ZARCO.splitlines()
    first = lines.index("  zcrit: 61") + 1
    with pytest.raises(ConfigError) as caught:
        parse_profile(duplicate("supervisor"))
    assert f"supervisor: duplicate key 'zcrit' at lines {first} and {first + 1}" in str(
        caught.value
    )


def test_merge_keys_and_small_aliases_still_work() -> None:
    doc = load_yaml("base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  y: 3\nlist: [*b, *b]\n")
    assert doc["other"] == {"x": 1, "y": 3}
    assert doc["list"] == [{"x": 1, "y": 2}] * 2
    # A profile sharing a primitive's factors by an alias loads as the expanded profile.
    assert load_yaml(bomb_profile(3)) is not None


def test_the_bounds_are_close_to_the_limits() -> None:
    """Just under each limit is accepted: the limits refuse bombs, not big honest files."""
    assert len(load_yaml("[" * MAX_DEPTH + "]" * MAX_DEPTH)) == 1
    assert load_yaml("x: " + "9" * 30)["x"] == int("9" * 30)
    # A list of 1000 ones, and a list of 98 aliases of it (each expands to 1001 nodes): with the
    # mapping and its two keys, 99,103 nodes; one alias more (100,104) is too many.
    row = "&r [" + ", ".join(["1"] * 1000) + "]"
    fits = f"a: {row}\nb: [" + ", ".join(["*r"] * 98) + "]"
    assert len(load_yaml(fits)["b"]) == 98
    with pytest.raises(ConfigError, match="expand"):
        load_yaml(f"a: {row}\nb: [" + ", ".join(["*r"] * 99) + "]")


@pytest.mark.parametrize(("name", "needle"), [(n, w) for n, _, w in DOCUMENTS[:12]])
def test_an_overrides_file_is_as_hostile_proof(hostile_dir: Path, name: str, needle: str) -> None:
    with pytest.raises(ConfigError):
        read_overrides(hostile_dir / f"{name}.yaml")


@pytest.mark.parametrize(
    "value",
    [
        "[" * 20_000,
        "{" * 20_000,
        "9" * 5000,
        "[&a [1,1,1,1,1,1,1,1,1,1], &b [*a,*a,*a,*a,*a,*a,*a,*a,*a,*a], "
        + ", ".join(
            f"&c{i} [" + ",".join([f"*{'b' if i == 0 else f'c{i - 1}'}"] * 10) + "]"
            for i in range(8)
        )
        + "]",
        "{a: 1, a: 2}",
        ".nan",
        "-.inf",
        "1e999",
        "[1, .nan]",
    ],
    ids=lambda v: v[:12],
)
def test_a_hostile_set_value_is_one_config_error(value: str) -> None:
    def parse() -> None:
        with pytest.raises(ConfigError) as caught:
            parse_override(f"supervisor.zcrit={value}")
        assert len(str(caught.value)) <= LONGEST_LINE

    assert timed(parse) < SECONDS


# --- NaN and inf in every numeric field --------------------------------------------------------

PathKey = tuple[str | int, ...]

DOMAIN_KEYS = {"severity", "extent", "occurrence"}
"""A primitive's static factors: integers of a domain, not numbers."""


def full_profile() -> dict[str, Any]:
    """The richest shipped profile with every optional numeric field the others leave out."""
    doc: dict[str, Any] = yaml.safe_load(read_profile_text("zarco_mission")[0])
    doc["supervisor"]["percent_reference"] = 500.0
    doc["model"]["coefficients"] = dict.fromkeys(
        ("severity", "extent", "availability", "persistence", "occurrence"), 1.0
    )
    doc["model"]["occurrence_rates_per_h"] = [0.5, 2.0, 10.0]
    battery = doc["skills"]["energy"]["primitives"]["battery"]
    battery["monitors"].append(
        {
            "rule": "trend",
            "name": "sagging",
            "x": "battery.voltage_v",
            "window_s": 60.0,
            "margin": 0.5,
            "floor": 20.0,
        }
    )
    battery["monitors"].append(
        {"rule": "limit", "name": "overvoltage", "x": "battery.voltage_v", "hi": 30.0}
    )
    return doc


FULL = full_profile()


def numeric_leaves(node: object, path: PathKey = ()) -> Iterator[PathKey]:
    if isinstance(node, dict):
        for key, value in node.items():
            yield from numeric_leaves(value, (*path, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from numeric_leaves(value, (*path, i))
    elif isinstance(node, int | float) and not isinstance(node, bool):
        yield path


def kind_of(path: PathKey) -> str:
    """A leaf's field, whatever the names of its signal, skill, primitive or list index."""
    parts: list[str] = []
    for i, key in enumerate(path):
        parent = path[i - 1] if i else None
        if isinstance(key, int):
            parts.append("[]")
        elif parent in {"signals", "skills", "primitives", "resources", "detectors"}:
            parts.append("*")
        else:
            parts.append(key)
    return ".".join(parts)


def one_leaf_per_field() -> dict[str, PathKey]:
    out: dict[str, PathKey] = {}
    for path in numeric_leaves(FULL):
        kind = kind_of(path)
        if path[0] == "skills" and "monitors" in path:
            rule = get(FULL, path[:-1])["rule"]
            kind = f"{kind}({rule})"
        out.setdefault(kind, path)
    return out


def get(doc: Any, path: PathKey) -> Any:
    for key in path:
        doc = doc[key]
    return doc


def schema_numeric_names() -> set[str]:
    names: set[str] = set()

    def walk(node: object, key: str) -> None:
        if isinstance(node, dict):
            kind = node.get("type")
            kinds = kind if isinstance(kind, list) else [kind] if isinstance(kind, str) else []
            if {"number", "integer"} & set(kinds):
                names.add(key)
            for k, v in node.items():
                walk(v, key if k in {"items", "then", "allOf"} else k)
        elif isinstance(node, list):
            for v in node:
                walk(v, key)

    walk(json.loads(SCHEMA.read_text(encoding="utf-8")), "")
    return names


LEAVES = one_leaf_per_field()


def test_the_full_profile_is_valid() -> None:
    errors = [i for i in validate_profile_text(yaml.safe_dump(FULL)) if i.severity == "error"]
    assert errors == []


def test_every_numeric_field_of_the_schema_is_covered() -> None:
    covered = {str([k for k in p if isinstance(k, str)][-1]) for p in LEAVES.values()}
    missing = schema_numeric_names() - covered
    assert not missing, f"add these numeric fields to full_profile(): {sorted(missing)}"


def spelled_path(path: PathKey) -> str:
    out = ""
    for key in path:
        out += f"[{key}]" if isinstance(key, int) else (f".{key}" if out else str(key))
    return out


DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
HUGE = "9" * 5000
VALUES = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "huge": HUGE}


@pytest.mark.parametrize("kind", sorted(LEAVES))
@pytest.mark.parametrize("value", VALUES)
def test_nan_inf_and_huge_integers_in_every_numeric_field(kind: str, value: str) -> None:
    path = LEAVES[kind]
    doc = copy.deepcopy(FULL)
    get(doc, path[:-1])[path[-1]] = "HUGE-HERE" if value == "huge" else VALUES[value]
    text = yaml.dump(doc, Dumper=DUMPER, width=10_000).replace("HUGE-HERE", HUGE)
    with pytest.raises(ConfigError) as caught:
        parse_profile(text)
    message = str(caught.value)
    where = spelled_path(path)
    assert where in message, message[:2000]
    assert len(message) <= LONGEST_LINE
    is_domain = (path[-1] in DOMAIN_KEYS and "primitives" in path) or "chi_by_source" in path
    if value == "huge":
        assert "5000 digits" in message
    elif not is_domain and path[-1] not in {"w", "need"}:
        assert f"{where} must be a finite number, got {'.nan' if value == 'nan' else ''}" in message


# --- every command: exit 2 and one line --------------------------------------------------------

CLI_CASES = [
    "laughs-9",
    "laughs-merge",
    "alias-cycle",
    "duplicate-supervisor",
    "nest-[-20000",
    "nest-{-20000",
    "int-5000",
    "utf8-ff",
    "size-10MB",
    "long-value",
]


def cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    start = time.perf_counter()
    code = main(args)
    assert time.perf_counter() - start < SECONDS
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize("name", CLI_CASES)
@pytest.mark.parametrize(
    "command",
    [
        ["audit", str(SAMPLE), "--profile", "{p}"],
        ["profile", "explain", "{p}"],
        ["replay", str(SAMPLE), "--profile", "{p}", "--set", "supervisor.zcrit=50"],
        ["batch", str(SAMPLE), "-o", "{out}", "--profile", "{p}"],
        ["tune", str(SAMPLE), "--truth", "{truth}", "--profile", "{p}", "-o", "{out}"],
    ],
    ids=lambda c: c[0] if c[0] != "profile" else "explain",
)
def test_every_command_exits_2_with_one_line(
    hostile_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    command: list[str],
) -> None:
    truth = SAMPLE.with_suffix(".truth.json")
    args = [
        a.format(p=hostile_dir / f"{name}.yaml", out=tmp_path / "out", truth=truth) for a in command
    ]
    code, out, err = cli(args, capsys)
    assert code == 2, (out, err)
    assert out == ""
    one_line_of(err)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.parametrize("name", CLI_CASES)
def test_profile_validate_exits_2_without_a_traceback(
    hostile_dir: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    code, out, err = cli(["profile", "validate", str(hostile_dir / f"{name}.yaml")], capsys)
    assert code == 2
    lines = (out + err).splitlines()
    assert 1 <= len(lines) <= 2  # the issue and the summary, or the one error line
    assert all(len(line) <= LONGEST_LINE and "Traceback" not in line for line in lines)


@pytest.mark.parametrize(
    "assignment",
    [
        "supervisor.zcrit=.nan",
        "supervisor.zzcrit=-.inf",
        "goto.p1_s=1e400",
        "supervisor.w=.nan",
        "model.cutpoints=[5, 20, .inf, 60]",
        "supervisor.zcrit=" + "[" * 20_000,
    ],
)
@pytest.mark.parametrize("command", ["replay", "tune"])
def test_a_hostile_set_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], assignment: str, command: str
) -> None:
    truth = SAMPLE.with_suffix(".truth.json")
    extra = ["--truth", str(truth), "-o", str(tmp_path / "t")] if command == "tune" else []
    code, out, err = cli([command, str(SAMPLE), *extra, "--set", assignment], capsys)
    assert code == 2
    assert out == ""
    line = one_line_of(err)
    assert assignment.split("=", maxsplit=1)[0] in line


@pytest.mark.parametrize(
    "sweep",
    [
        "supervisor.xcrit=10,.nan",
        "supervisor.xcrit=10,inf",
        "supervisor.xcrit=1e400",
        "supervisor.xcrit=10,-.inf",
        "supervisor.xcrit=" + "9" * 5000,
        "supervisor.xcrit=[[[[[[[",
    ],
)
def test_a_hostile_sweep_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sweep: str
) -> None:
    truth = SAMPLE.with_suffix(".truth.json")
    args = ["tune", str(SAMPLE), "--truth", str(truth), "-o", str(tmp_path / "t"), "--sweep", sweep]
    code, _, err = cli(args, capsys)
    assert code == 2
    line = one_line_of(err)
    assert "--sweep" in line
    assert "supervisor.xcrit" in line


def scenario_with(old: str, new: str) -> str:
    assert old in SCENARIO, old
    return SCENARIO.replace(old, new, 1)


SCENARIO_CASES = {
    "nan": ("dwell_s: 2.0", "dwell_s: .nan", "mission.dwell_s must be a finite number"),
    "inf": ("dwell_s: 2.0", "dwell_s: .inf", "mission.dwell_s must be a finite number"),
    "huge": ("dwell_s: 2.0", "dwell_s: " + "9" * 5000, "5000 digits"),
    "duplicate": ("dwell_s: 2.0", "dwell_s: 2.0\n  dwell_s: 3.0", "duplicate key 'dwell_s'"),
    "laughs": ("\ndescription: ", f"\nlaughs:\n{laughs(9)}\ndescription: *l9\nx: ", "expand"),
}


@pytest.mark.parametrize("case", SCENARIO_CASES)
def test_a_hostile_scenario_file_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    old, new, needle = SCENARIO_CASES[case]
    text = scenario_with(old, new)
    path = tmp_path / "scenario.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=re.escape(needle)):
        load_scenario(path)
    code, _, err = cli(["simulate", str(path), "-o", str(tmp_path / "s.mcap")], capsys)
    assert code == 2
    assert needle in one_line_of(err)
    assert not (tmp_path / "s.mcap").exists()


def test_a_non_utf8_scenario_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "scenario.yaml"
    path.write_bytes(SCENARIO.encode() + b"# \xff\n")
    code, _, err = cli(["simulate", str(path), "-o", str(tmp_path / "s.mcap")], capsys)
    assert code == 2
    assert "not UTF-8" in one_line_of(err)


# --- the bombs, measured in a process of their own ---------------------------------------------

MEASURE = """
import resource, sys, time
from safety_audit.cli import main
def cpu():  # CPU seconds, not wall time: a loaded machine must not fail the bound
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime
for path in sys.argv[2:]:
    start = cpu()
    code = main(["audit", sys.argv[1], "--profile", path])
    seconds = cpu() - start
    # VmHWM is this image's own peak: ru_maxrss would keep the forking parent's across exec.
    with open("/proc/self/status") as status:
        rss_mb = next(int(x.split()[1]) for x in status if x.startswith("VmHWM:")) // 1024
    print(code, seconds, rss_mb, flush=True)
"""
BOMBS = ["laughs-9", "laughs-12", "laughs-merge", "nest-[-400000", "int-100000", "size-10MB"]


def test_the_bombs_end_in_seconds_and_megabytes(hostile_dir: Path) -> None:
    """Before this reader, laughs-9 took over 120 s and 3.2 GB (the issue).

    One process reads every bomb in turn; its peak RSS after each bounds what that bomb took
    (the first line is the process with the CLI imported, about 85 MB).
    """
    paths = [str(hostile_dir / f"{name}.yaml") for name in BOMBS]
    args = [sys.executable, "-c", MEASURE, str(SAMPLE), *paths]
    done = subprocess.run(args, capture_output=True, text=True, timeout=300, check=False)
    rows = [line.split() for line in done.stdout.splitlines()]
    assert len(rows) == len(BOMBS), done.stderr[-2000:]
    for name, (code, seconds, rss_mb) in zip(BOMBS, rows, strict=True):
        assert int(code) == 2, name
        assert float(seconds) < 10, name
        assert int(rss_mb) < 300, name
    lines = done.stderr.splitlines()
    assert len(lines) == len(BOMBS)
    assert all(len(line) <= LONGEST_LINE and "Traceback" not in line for line in lines)
