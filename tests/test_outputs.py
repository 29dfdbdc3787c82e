"""Outputs are written atomically, never through a planted link, never over an input."""

from __future__ import annotations

from pathlib import Path

import pytest

from safety_audit.errors import OutputError
from safety_audit.outputs import atomic_output, check_not_input, write_bytes, write_text


def _interrupted_write(path: Path) -> None:
    with atomic_output(path) as fh:
        fh.write(b"half")
        raise RuntimeError


def test_atomic_write_replaces_whole_or_not_at_all(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    write_text(path, "old")
    with pytest.raises(RuntimeError):
        _interrupted_write(path)
    assert path.read_text() == "old"
    write_bytes(path, [b"a", b"b"])
    assert path.read_text() == "ab"
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_a_planted_symlink_is_replaced_not_followed(tmp_path: Path) -> None:
    victim = tmp_path / "victim"
    victim.write_text("keep")
    out = tmp_path / "out.html"
    out.symlink_to(victim)
    write_text(out, "new")
    assert victim.read_text() == "keep"
    assert not out.is_symlink()
    assert out.read_text() == "new"


def test_a_write_failure_names_the_output(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match=r"missing/r\.html: could not write"):
        write_text(tmp_path / "missing" / "r.html", "x")


def test_an_output_that_names_an_input_is_refused(tmp_path: Path) -> None:
    recording = tmp_path / "a.mcap"
    recording.write_bytes(b"x")
    with pytest.raises(OutputError) as info:
        check_not_input([("--json", tmp_path / "." / "a.mcap")], [recording])
    assert info.value.usage
    bag = tmp_path / "bag"
    bag.mkdir()
    with pytest.raises(OutputError):
        check_not_input([("-o", bag / "r.html")], [bag])
    check_not_input([("-o", tmp_path / "r.html"), ("--pdf", None)], [recording])
