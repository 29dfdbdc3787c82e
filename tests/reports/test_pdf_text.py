"""The PDF's words read back whole: no table cell clipped, no word broken where it need not be.

Every PDF here is read back with poppler's ``pdftotext -raw`` (the text in the order it was
drawn, so the lines of one table cell come out one after the other), and compared with what the
report handed the layout engine: every table cell and column heading must be there with every
character, broken over lines only at spaces, or inside an identifier after ``_`` / ``.`` or
before ``/``; only a piece longer than :data:`UNBREAKABLE` characters with no such boundary may
be broken between characters. The level and persistence words must be whole wherever they are.

The reports are the shipped samples and generated hostile ones: long skill, primitive, task,
rule and topic names, long unbroken tokens, every level and persistence word, many rows.
"""

from __future__ import annotations

import random
import re
import shutil
import subprocess
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

from safety_audit.detectors._records import FaultRecord, SkillRun, Unknown
from safety_audit.domains import FaultSource, Persistence
from safety_audit.errors import SafetyAuditWarning
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import Profile, default_profile_path, parse_profile
from safety_audit.readers._types import IntegrityIssue, IntegrityKind
from safety_audit.reports import build_report, render_pdf
from safety_audit.reports._pdf_layout import Cell, Col, Flow
from safety_audit.reports._text import FONT, MONO, clean

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = sorted((ROOT / "sample_logs").glob("*.mcap"))

pytestmark = pytest.mark.skipif(
    not all(shutil.which(tool) for tool in ("pdftotext", "pdffonts")),
    reason="poppler-utils (pdftotext, pdffonts) is not installed",
)

LEVEL_WORDS = ("HIGH", "MEDIUM", "WEAK", "SERIOUS", "FATAL", "UNKNOWN")
PERSISTENCE_WORDS = ("INTERMITTENT", "PERMANENT")
NOT_RUN = "not run"
"""How the PDF prints the level of a skill that never ran."""

UNBREAKABLE = 16
"""An identifier piece up to this long is never broken between its characters."""

BOUNDARY = re.compile(r"(?<=[_.])(?=[^_.])|(?<=[^/])(?=/)")
"""Where an identifier may break: after ``_`` or ``.``, before ``/`` (written out here, not
imported, so that the test is an independent reading of the rule)."""


def pieces_of(word: str) -> list[str]:
    return [piece for piece in BOUNDARY.split(word) if piece]


def pdftotext(path: Path, *args: str) -> str:
    out = subprocess.run(
        ["pdftotext", *args, str(path), "-"], capture_output=True, text=True, check=True
    )
    return out.stdout


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, str]]:
    """Every table cell and column heading the report hands the layout, with its font."""
    seen: list[tuple[str, str]] = []
    table = Flow.table

    def spy(
        self: Flow,
        cols: Sequence[Col],
        rows: Sequence[Sequence[Cell | str]],
        *,
        empty: str | None = None,
    ) -> None:
        if rows or empty is None:
            seen.extend((col.title, FONT) for col in cols)
        for row in rows:
            for col, cell in zip(cols, row, strict=True):
                if isinstance(cell, Cell):
                    seen.append((cell.text, FONT if cell.bg is not None or not col.mono else MONO))
                else:
                    seen.append((cell, MONO if col.mono else FONT))
        table(self, cols, rows, empty=empty)

    monkeypatch.setattr(Flow, "table", spy)
    return seen


def cell_pattern(text: str) -> str:
    """A regex for ``text`` as pdftotext gives it back from a wrapped cell.

    Spaces may become line breaks; inside a word, a line break may fall only at an identifier
    boundary, or anywhere inside a piece longer than :data:`UNBREAKABLE`.
    """
    words = []
    for word in text.split():
        pieces = []
        for piece in pieces_of(word):
            if len(piece) > UNBREAKABLE:
                pieces.append(r"\n?".join(re.escape(ch) for ch in piece))
            else:
                pieces.append(re.escape(piece))
        words.append(r"\n?".join(pieces))
    return r"(?<!\S)" + r"\s+".join(words) + r"(?!\S)"


def check_pdf(path: Path, drawn: list[tuple[str, str]]) -> None:
    raw = pdftotext(path, "-raw")
    assert drawn, "the report drew no table"
    missing = [
        text
        for text, family in drawn
        if clean(text, family).strip() and not re.search(cell_pattern(clean(text, family)), raw)
    ]
    assert not missing, f"{len(missing)} cell(s) clipped or broken mid-word, e.g. {missing[:5]}"
    tokens = set(raw.split())
    fragments = {
        word[:k] for word in (*LEVEL_WORDS, *PERSISTENCE_WORDS) for k in range(2, len(word))
    }
    broken = sorted(tokens & fragments)
    assert not broken, f"level or persistence words cut: {broken}"


def font_names(path: Path) -> list[str]:
    """The fonts embedded in a PDF, by name without their subset prefix, one per font object."""
    out = subprocess.run(["pdffonts", str(path)], capture_output=True, text=True, check=True)
    names = [line.split()[0] for line in out.stdout.splitlines()[2:] if line.strip()]
    return [name.split("+", 1)[-1] for name in names]


# --- the shipped samples ---------------------------------------------------------------------


@pytest.mark.parametrize("sample", SAMPLES, ids=[p.stem for p in SAMPLES])
def test_sample_pdfs_keep_every_cell_whole(
    sample: Path, drawn: list[tuple[str, str]], tmp_path: Path
) -> None:
    data = build_report(audit(sample, progress=False))
    out = tmp_path / "report.pdf"
    render_pdf(data, out)
    check_pdf(out, drawn)
    names = font_names(out)
    assert len(names) == len(set(names)), f"a font embedded more than once: {names}"


def test_the_thruster_faults_page_has_its_words_whole(
    drawn: list[tuple[str, str]], tmp_path: Path
) -> None:
    # The words the issue found cut: "SERIOU", "INTERMITTEN/T", "p2_acceleratio/n".
    data = build_report(audit(ROOT / "sample_logs" / "zarco_thruster_fault.mcap", progress=False))
    out = tmp_path / "thruster.pdf"
    render_pdf(data, out)
    words = pdftotext(out, "-raw").split()
    assert words.count("SERIOUS") >= sum(f.level == "SERIOUS" for f in data.faults)
    assert words.count("INTERMITTENT") >= sum(f.persistence == "INTERMITTENT" for f in data.faults)
    assert "p2_acceleration" in words
    assert not {"SERIOU", "INTERMITTEN", "p2_acceleratio"} & set(words)
    # Each font once: DejaVu Sans, its bold and the monospaced face.
    assert sorted(font_names(out)) == ["DejaVuSans", "DejaVuSans-Bold", "DejaVuSansMono"]
    # Every figure's caption is on the page of its figure and of the heading before it.
    pages = [" ".join(page.split()) for page in pdftotext(out).split("\f")]
    for heading, axis, caption in (
        ("Trajectory", "north [m]", "Trajectory, east [m] against north [m]"),
        ("Skill goto", "safety state R of the skill", "R of skill goto against mission time"),
    ):
        (on,) = [k for k, page in enumerate(pages) if caption in page]
        assert heading in pages[on], heading
        assert axis in pages[on], axis


# --- generated hostile reports ---------------------------------------------------------------

SKILL = "survey_of_the_north_bridge_pillar_with_the_port_side_sonar"
NEVER_RUN = "docking.approach/final_alignment_under_the_pontoon"
TASK = "inspection_of_the_whole_structure_from_the_water_line_up"
LONG_PRIMITIVES = {
    "line": "line_following_with_cross_track_error_compensation",
    "rotation": "heading.hold/yaw_rate_limiter.v2",
}


def hostile_profile() -> Profile:
    """The Zarco profile with a long-named skill (long primitives) and one that never runs."""
    text = default_profile_path().read_text(encoding="utf-8")
    goto = text[text.index("  goto:\n    essential") : text.index("\nsupervisor:")]
    survey = goto.replace("  goto:\n", f"  {SKILL}:\n", 1)
    for short, long in LONG_PRIMITIVES.items():
        survey = survey.replace(f"      {short}:", f"      {long}:")
    never = goto.replace("  goto:\n    essential: true", f'  "{NEVER_RUN}":\n    essential: false')
    text = text.replace(goto, goto + survey + never)
    text = text.replace(
        "  - name: inspection\n    skills: [goto]",
        f"  - name: {TASK}\n    skills: [goto, {SKILL}]\n  - name: docking\n"
        f'    skills: ["{NEVER_RUN}"]',
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)
        return parse_profile(text, source="hostile names")


def _token(rng: random.Random, n: int) -> str:
    return "".join(rng.choice("abcdefghijklmnopqrstuvwxyz0123456789") for _ in range(n))


def _identifier(rng: random.Random, parts: int) -> str:
    seps = "_._/"
    out = _token(rng, rng.randint(3, 12))
    for _ in range(parts - 1):
        out += rng.choice(seps) + _token(rng, rng.randint(2, 12))
    return out


def hostile_result(cases: Any, seed: int) -> AuditResult:
    """Many faults over both skills, every persistence and source, long names and tokens."""
    rng = random.Random(seed)
    profile = hostile_profile()
    prims = {
        "goto": [prim.name for prim in profile.skills["goto"].primitives],
        SKILL: [prim.name for prim in profile.skills[SKILL].primitives],
    }
    faults = []
    t = 3.0
    for n in range(12):
        skill = rng.choice(list(prims))
        persistence = Persistence.PERMANENT if n % 7 == 6 else Persistence.INTERMITTENT
        raised = t
        t += rng.uniform(0.2, 1.2)
        evidence: dict[str, object] = {
            _identifier(rng, rng.randint(1, 5)): round(rng.uniform(-100.0, 100.0), 3),
            "why": " ".join(_token(rng, rng.randint(1, 12)) for _ in range(rng.randint(3, 12))),
        }
        if n % 5 == 0:
            evidence["blob"] = _token(rng, rng.randint(60, 200))  # no boundary anywhere
        primitive, source = rng.choice(prims[skill]), rng.choice(list(FaultSource))
        if n == 6:  # permanent on a catastrophic primitive with no redundancy: FATAL
            skill, primitive, source = "goto", "acceleration_control", FaultSource.HARDWARE
        faults.append(
            FaultRecord(
                id=f"F{n + 1:03d}",
                skill=skill,
                primitive=primitive,
                rule=_identifier(rng, rng.randint(1, 4)),
                persistence=persistence,
                source=source,
                raised_ns=cases.at(raised),
                cleared_ns=None if persistence is Persistence.PERMANENT else cases.at(t),
                evidence=evidence,
            )
        )
        t += rng.uniform(0.1, 0.6)
    topics = {
        "/" + _identifier(rng, rng.randint(2, 6)).replace("_", "/"): (
            _identifier(rng, 3),
            rng.randint(1, 10**6),
        )
        for _ in range(8)
    }
    topics["/robot/" + _token(rng, 120)] = ("x" * 90, 1)
    runs = tuple(
        SkillRun(
            skill,
            TASK,
            0,
            cases.at(1.0),
            cases.at(58.0),
            dict(profile.skills[skill].params),
            "success",
        )
        for skill in ("goto", SKILL)
    )
    unknown = [
        Unknown(SKILL, LONG_PRIMITIVES["line"], cases.at(20.0), cases.at(24.0), "odom stale"),
        Unknown("goto", "acceleration_control", cases.at(30.0), cases.at(31.0), "imu stale"),
    ]
    integrity = [
        IntegrityIssue(
            IntegrityKind.GAP,
            "/" + _identifier(rng, 8).replace("_", "/"),
            cases.at(5.0 + k),
            cases.at(5.5 + k),
            f"silent {_token(rng, 90)} {cases.hostile}",
        )
        for k in range(4)
    ]
    return cases.make_result(
        faults=faults,
        unknown=unknown,
        integrity=integrity,
        runs=runs,
        profile=profile,
        topics=topics,
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_hostile_pdfs_keep_every_cell_whole(
    seed: int, cases: Any, drawn: list[tuple[str, str]], tmp_path: Path
) -> None:
    data = build_report(hostile_result(cases, seed))
    levels = {s.level for skill in data.skills for s in skill.steps}
    assert {"HIGH", "SERIOUS", "FATAL"} <= levels  # the generator reaches most levels
    assert data.unknown
    assert {f.persistence for f in data.faults} == set(PERSISTENCE_WORDS)
    out = tmp_path / "hostile.pdf"
    render_pdf(data, out)
    check_pdf(out, drawn)
    raw = pdftotext(out, "-raw")
    assert NOT_RUN in " ".join(raw.split())  # the skill that never ran, as the PDF prints it
    names = font_names(out)
    assert len(names) == len(set(names)), names


def test_the_pattern_accepts_only_breaks_at_boundaries() -> None:
    # The checker itself: breaks at spaces and identifier boundaries pass, others do not.
    ok = re.compile(cell_pattern("p2_acceleration INTERMITTENT /zarco/thrusters/cmd"))
    assert ok.search("x p2_\nacceleration\nINTERMITTENT /zarco\n/thrusters/cmd y")
    assert not ok.search("p2_acceleratio\nn INTERMITTENT /zarco/thrusters/cmd")
    assert not ok.search("p2_acceleration INTERMITTEN\nT /zarco/thrusters/cmd")
    assert not ok.search("p2_acceleration INTERMITTEN /zarco/thrusters/cmd")  # a letter lost
    long = "x" * (UNBREAKABLE + 1)
    assert re.search(cell_pattern(long), long[:5] + "\n" + long[5:])
