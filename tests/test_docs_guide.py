"""docs/getting-started.md works word for word, from a fresh virtual environment.

The slow test copies the repository as a user has it (every file git tracks or would track, as
in a clone, with the working tree's changes) into a temporary directory and runs every ``sh``
block of the page there, in order, in one bash session: the first block makes the virtual
environment and installs the package with its dependencies (pip's own cache is used, as on a
user's machine). A ``text`` block right after a ``sh`` block is what that block prints on stdout,
and must be exactly that. It takes about a minute; deselect it with
``-k "not getting_started_word_for_word"``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "getting-started.md"


@dataclass(frozen=True)
class Block:
    """A shell block of the page, with the stdout the page shows for it (None if none)."""

    line: int
    script: str
    expected: str | None


_FENCE = re.compile(r"^```([\w-]*)\n(.*?)^```\n", flags=re.MULTILINE | re.DOTALL)


def shell_blocks(markdown: str) -> list[Block]:
    """Every ``sh`` block in order; a ``text`` block right after one is its expected stdout."""
    fences = list(_FENCE.finditer(markdown))
    blocks = []
    for i, fence in enumerate(fences):
        if fence.group(1) != "sh":
            continue
        expected = None
        if i + 1 < len(fences):
            after = fences[i + 1]
            between = markdown[fence.end() : after.start()]
            if after.group(1) == "text" and not between.strip():
                expected = after.group(2)
        line = markdown.count("\n", 0, fence.start()) + 1
        blocks.append(Block(line, fence.group(2), expected))
    return blocks


def test_blocks_are_found_with_their_outputs() -> None:
    page = """intro

```sh
echo one
```

```text
one
```

prose

```sh
echo two
```

Between them, prose: so no output is shown for it.

```text
not an output
```

```python
print("not a shell block")
```
"""
    blocks = shell_blocks(page)
    assert [b.script for b in blocks] == ["echo one\n", "echo two\n"]
    assert [b.expected for b in blocks] == ["one\n", None]
    assert [b.line for b in blocks] == [3, 13]


def test_the_page_starts_from_nothing_and_stays_in_the_repository() -> None:
    blocks = shell_blocks(PAGE.read_text(encoding="utf-8"))
    first = blocks[0].script
    assert "python3 -m venv .venv" in first
    assert "pip install -e ." in first
    assert first.index("venv") < first.index("pip install")
    for block in blocks:
        # A new user has the repository, nothing else: no other recordings, no absolute paths.
        assert "../" not in block.script, block.script
        assert not re.search(r"(^|\s)/(work|tmp|home|root)\b", block.script), block.script
    # The page shows what the main commands print.
    shown = [b for b in blocks if b.expected is not None]
    assert any("safety-audit audit" in b.script for b in shown)


def _repository_files() -> list[str]:
    """The files a clone of the repository has, with the working tree's changes."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    run = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        capture_output=True,
        check=False,
    )
    if run.returncode != 0:
        pytest.skip("not a git work tree")
    names = [n for n in run.stdout.decode("utf-8").split("\0") if n]
    return [n for n in names if (ROOT / n).is_file()]


def _user_environment() -> dict[str, str]:
    """This process's environment without the virtual environment the tests run in."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in {"VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "PS1"}
    }
    skip = {str(Path(sys.prefix) / "bin")}
    if "VIRTUAL_ENV" in os.environ:
        skip.add(str(Path(os.environ["VIRTUAL_ENV"]) / "bin"))
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p not in skip)
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    env["PIP_NO_INPUT"] = "1"
    return env


def test_getting_started_word_for_word(tmp_path: Path) -> None:
    if shutil.which("bash") is None or shutil.which("python3") is None:
        pytest.skip("needs bash and python3, as the page does")
    blocks = shell_blocks(PAGE.read_text(encoding="utf-8"))
    repo = tmp_path / "safety-audit"
    for name in _repository_files():
        (repo / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, repo / name)
    work = tmp_path / "blocks"
    work.mkdir()
    driver = ["set -e", f"cd {repo}"]
    for i, block in enumerate(blocks):
        (work / f"{i}.sh").write_text(block.script, encoding="utf-8")
        driver += [
            f"echo {i} > {work}/reached",
            f"source {work}/{i}.sh > {work}/{i}.out 2> {work}/{i}.err",
        ]
    (work / "driver.sh").write_text("\n".join(driver) + "\n", encoding="utf-8")
    run = subprocess.run(
        ["bash", str(work / "driver.sh")],
        env=_user_environment(),
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    if run.returncode != 0:
        i = int((work / "reached").read_text().strip())
        err = (work / f"{i}.err").read_text(errors="replace")[-3000:]
        pytest.fail(
            f"the block at docs/getting-started.md line {blocks[i].line} failed "
            f"(exit {run.returncode}):\n{blocks[i].script}\nstderr:\n{err}"
        )
    for i, block in enumerate(blocks):
        if block.expected is None:
            continue
        printed = (work / f"{i}.out").read_text(encoding="utf-8")
        assert printed == block.expected, (
            f"the block at docs/getting-started.md line {block.line} printed something else"
        )
    # What the page tells the user to open is there.
    assert (repo / "report.html").read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert (repo / "overlay.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"


GUIDE = (
    "index.md",
    "getting-started.md",
    "reading-the-report.md",
    "model.md",
    "writing-a-profile.md",
    "batch.md",
    "ci.md",
)
_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
_HEADING = re.compile(r"^#{1,6} (.+)$", flags=re.MULTILINE)


def anchors(markdown: str) -> set[str]:
    """The anchors GitHub gives the headings of a page (``-1``, ``-2`` for repeats)."""
    prose = re.sub(r"^```.*?^```$", "", markdown, flags=re.MULTILINE | re.DOTALL)
    seen: dict[str, int] = {}
    found = set()
    for title in _HEADING.findall(prose):
        text = re.sub(r"[`*]", "", title.strip()).lower()
        slug = "".join(ch for ch in text if ch.isalnum() or ch in " -_").replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        found.add(slug if n == 0 else f"{slug}-{n}")
    return found


def test_anchors_follow_github() -> None:
    page = "# The score: R = Υ × (χ + ψ)\n## `--fail-on`\n## 1. Install\n## Faults\n## Faults\n"
    assert anchors(page) == {"the-score-r--υ--χ--ψ", "--fail-on", "1-install", "faults", "faults-1"}


@pytest.mark.parametrize("name", GUIDE)
def test_links_resolve(name: str) -> None:
    page = ROOT / "docs" / name
    text = page.read_text(encoding="utf-8")
    prose = re.sub(r"^```.*?^```$", "", text, flags=re.MULTILINE | re.DOTALL)
    broken = []
    for target in _LINK.findall(prose):
        if re.match(r"[a-z]+:", target):
            continue  # an external address
        file, _, anchor = target.partition("#")
        path = (page.parent / file).resolve() if file else page
        if not path.exists() or (
            anchor
            and path.suffix == ".md"
            and anchor not in anchors(path.read_text(encoding="utf-8"))
        ):
            broken.append(target)
    assert not broken, f"docs/{name}: broken links {broken}"
