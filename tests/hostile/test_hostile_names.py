"""Hostile names: control characters in file names, topics and log strings never reach the
terminal raw.

A generator builds names from every class of dangerous character (C0 controls and newline, ESC
sequences, DEL, C1 controls, bidirectional overrides and isolates, line separators, undecodable
bytes); every line the CLI prints for them (summaries, errors, warnings, batch progress) must
hold none of them, and the escape must show what was there.
"""

from __future__ import annotations

import os
import unicodedata
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from safety_audit.cli import main
from safety_audit.cli._common import name, printable

ROOT = Path(__file__).resolve().parents[2]
NOMINAL = ROOT / "sample_logs" / "zarco_nominal.mcap"

DANGEROUS = (
    [chr(c) for c in range(0x20)]
    + ["\x7f"]
    + [chr(c) for c in range(0x80, 0xA0)]
    + ["\u061c", "\u200e", "\u200f", "\u2028", "\u2029"]
    + [chr(c) for c in range(0x202A, 0x202F)]
    + [chr(c) for c in range(0x2066, 0x206A)]
    + ["\ufeff", "\udcff"]
)
"""Every character that could move the cursor, recolour, or reorder a terminal line."""

hostile_text = st.lists(
    st.one_of(st.sampled_from(DANGEROUS), st.text(max_size=3), st.just("\x1b[31m")),
    max_size=12,
).map("".join)


def raw_controls(text: str) -> list[str]:
    """The dangerous characters still in ``text``."""
    return [
        ch
        for ch in text
        if ch in DANGEROUS or unicodedata.category(ch) in {"Cc", "Cf", "Zl", "Zp", "Cs"}
    ]


@given(hostile_text)
def test_printable_leaves_no_control_character(text: str) -> None:
    shown = printable(text)
    assert raw_controls(shown) == []
    assert shown == printable(shown)  # escaping is idempotent on its output
    if "\x1b" in text:
        assert "\\x1b" in shown
    if "\u202e" in text:
        assert "\\u202e" in shown
    if "\n" in text:
        assert "\\n" in shown


@given(st.text(alphabet=st.characters(categories=["L", "N", "P", "S"]), max_size=30))
def test_printable_keeps_ordinary_text(text: str) -> None:
    assert printable(text) == text


def test_a_file_name_is_escaped() -> None:
    assert name("a\x1b[31mb\nc\u202ed.mcap") == "a\\x1b[31mb\\nc\\u202ed.mcap"


def _hostile_names() -> list[str]:
    return [
        "evil\x1b[31m\nred.mcap",
        "rtl\u202egpj.mcap",
        "bell\x07\x9b2J.mcap",
        "sep\u2028line\x7f.mcap",
    ]


@dataclass(frozen=True)
class Run:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> Callable[..., Run]:
    """Run the command line in this process (fast), in a folder, and capture what it prints."""

    def run(*args: str, cwd: Path) -> Run:
        monkeypatch.chdir(cwd)
        capsys.readouterr()
        code = main(list(args))
        out, err = capsys.readouterr()
        return Run(code, out, err)

    return run


def _clean(out: str) -> None:
    for line in out.splitlines():
        assert raw_controls(line) == [], repr(line)


@pytest.mark.parametrize("bad", _hostile_names())
def test_audit_summary_and_outputs_escape_the_name(
    tmp_path: Path, bad: str, cli: Callable[..., Run]
) -> None:
    recording = tmp_path / bad
    recording.write_bytes(NOMINAL.read_bytes())
    proc = cli("audit", bad, "-q", "--json", f"{bad}.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    _clean(proc.stdout)
    _clean(proc.stderr)
    assert printable(bad) in proc.stdout
    assert "\x1b" not in proc.stdout + proc.stderr


@pytest.mark.parametrize("bad", _hostile_names())
def test_errors_escape_the_name(tmp_path: Path, bad: str, cli: Callable[..., Run]) -> None:
    (tmp_path / bad).write_bytes(b"not a recording at all" * 10)
    for args in (
        ["audit", bad],
        ["info", bad],
        ["audit", "missing" + bad],
        ["audit", str(NOMINAL), "--json", str(NOMINAL) + bad[:0], "--profile", bad],
    ):
        proc = cli(*args, cwd=tmp_path)
        assert proc.returncode in {2, 3}, (args, proc.stderr)
        _clean(proc.stdout)
        _clean(proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert "Traceback" not in proc.stderr


def test_batch_progress_and_summary_escape_the_names(
    tmp_path: Path, cli: Callable[..., Run]
) -> None:
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    for bad in _hostile_names()[:2]:
        (fleet / bad).write_bytes(NOMINAL.read_bytes())
    (fleet / "broken\x1b]0;title\x07.mcap").write_bytes(b"junk")
    proc = cli("batch", "fleet", "-o", "out", "-j", "1", cwd=tmp_path)
    assert proc.returncode == 3, proc.stderr
    _clean(proc.stdout)
    _clean(proc.stderr)
    # The progress line shows the mission (its name escaped, or made safe by the batch).
    assert "[31m" in proc.stderr
    assert "\x1b" not in proc.stdout + proc.stderr
    assert "\\x1b]0;title\\x07" in proc.stdout + proc.stderr


def test_an_undecodable_file_name_is_escaped(tmp_path: Path, cli: Callable[..., Run]) -> None:
    raw = os.fsencode(tmp_path) + b"/bad\xff\x1b.mcap"
    with open(raw, "wb") as fh:
        fh.write(NOMINAL.read_bytes())
    proc = cli("audit", os.fsdecode(raw), "-q", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    _clean(proc.stdout)
    assert "\\x1b" in proc.stdout


def test_topic_names_in_the_summary_are_escaped(tmp_path: Path, cli: Callable[..., Run]) -> None:
    """A topic name (here from a profile) reaches the summary's not-assessed lines escaped."""
    from safety_audit.profile import default_profile_path  # noqa: PLC0415

    text = default_profile_path().read_text(encoding="utf-8")
    evil = text.replace("topic: /zarco/imu/data", 'topic: "/zarco/imu\\e[31m\\u202edata"', 1)
    assert evil != text
    profile = tmp_path / "evil.yaml"
    profile.write_text(evil, encoding="utf-8")
    proc = cli("audit", str(NOMINAL), "-q", "--profile", str(profile), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    _clean(proc.stdout)
    _clean(proc.stderr)
    assert "/zarco/imu\\x1b[31m\\u202edata" in proc.stdout


def test_click_usage_errors_are_escaped(tmp_path: Path, cli: Callable[..., Run]) -> None:
    for args in (
        ["audit", str(NOMINAL), "--bogus\x1b[2J"],
        ["audit", str(NOMINAL), "--fail-on", "abort,\x1b[31mred"],
        ["simulate", "--format", "\u202emcap", "nominal", "-o", "x.mcap"],
    ):
        proc = cli(*args, cwd=tmp_path)
        assert proc.returncode == 2, (args, proc.stderr)
        _clean(proc.stderr)
        assert "\\x1b" in proc.stderr or "\\u202e" in proc.stderr


def test_profile_validate_escapes_the_file_name(tmp_path: Path, cli: Callable[..., Run]) -> None:
    from safety_audit.profile import default_profile_path  # noqa: PLC0415

    bad = "p\x1b[31m\u202e.yaml"
    (tmp_path / bad).write_text(default_profile_path().read_text(encoding="utf-8"))
    proc = cli("profile", "validate", bad, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    _clean(proc.stdout)
    assert "p\\x1b[31m\\u202e.yaml: valid" in proc.stdout
