"""docs/architecture.md is held against the package tree: every room it names exists, every room
that exists is named there, and the house keeps its size rules."""

from __future__ import annotations

import re
from pathlib import Path

import safety_audit

PACKAGE = Path(safety_audit.__file__).parent
PAGE = PACKAGE.parent / "docs" / "architecture.md"

MAX_ROOT_MODULES = 8
MAX_LINES = 900

_ROW = re.compile(r"^\| `(?P<name>[A-Za-z_][\w.]*(?:/|\.py))` \|", re.MULTILINE)


def _named_rooms() -> set[str]:
    return {m["name"] for m in _ROW.finditer(PAGE.read_text(encoding="utf-8"))}


def _rooms() -> set[str]:
    rooms = {p.name for p in PACKAGE.glob("*.py")}
    rooms |= {f"{p.name}/" for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    return rooms


def test_every_room_is_on_the_page_and_every_room_on_the_page_exists() -> None:
    named, present = _named_rooms(), _rooms()
    assert named - present == set(), "docs/architecture.md names rooms the package lacks"
    assert present - named == set(), "rooms of the package that docs/architecture.md lacks"


def test_the_package_root_holds_few_modules() -> None:
    modules = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(modules) <= MAX_ROOT_MODULES, modules


def test_no_file_does_several_jobs() -> None:
    long = {
        str(p.relative_to(PACKAGE)): n
        for p in PACKAGE.rglob("*.py")
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES
    }
    assert long == {}, f"over {MAX_LINES} lines: split each by job"


def test_the_checks_see_rooms() -> None:
    # The row pattern must find the page's rooms, or the first test could not fail.
    assert {"readers/", "reports/", "cli/", "pipeline.py", "errors.py"} <= _named_rooms()
    assert "readers/" in _rooms()
