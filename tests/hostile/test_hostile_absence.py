"""Missing data is not safety: a recording with nothing assessed never reads as safe anywhere.

A generator of recordings that hold nothing to assess (the nominal MCAP sample cut after its
header, an MCAP of foreign topics, and third-party MCAP, ROS 1 and ROS 2 recordings under the
default profile) goes through every output of ``audit`` and ``batch``: the text summary, JSON,
HTML, PDF, the ``--export`` tables, the MCAP overlay (read back with the mcap library) and the
fleet CSV and index. Each test asserts that no HIGH, no score of 0, no "no abort" and no green
badge appears where nothing was assessed, and that the "not run" and UNKNOWN labels do.

Before issue 14 each of these showed ``worst_level`` HIGH (a green badge under "No skill could
be assessed at any time"), a skill score of 0, and S = 0."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import re
import shutil
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from safety_audit.cli import EXIT_UNASSESSABLE, main

ROOT = Path(__file__).resolve().parents[2]
NOMINAL = ROOT / "sample_logs" / "zarco_nominal.mcap"
REALDATA = ROOT.parent / "shared" / "realdata"
REAL = (
    ("nav2", REALDATA / "mcap" / "evo" / "nav2_turtlebot.mcap"),
    ("ros1_empty", REALDATA / "ros1" / "rosbag.js" / "no-messages.bag"),
    ("ros2_talker", REALDATA / "ros2" / "rosbag2" / "talker_sqlite3"),
)
"""Third-party recordings (MCAP, ROS 1, ROS 2) with none of the Zarco profile's topics."""

CUTS = (5000,)
"""Byte counts to cut the nominal sample at (issue 14's reproduction): the header, no message."""

SAFE_LEVEL = re.compile(r"\bHIGH\b")


def _foreign_topics(path: Path) -> None:
    """An intact MCAP with messages, none on a topic the Zarco profile maps."""
    with path.open("wb") as fh:
        writer = Writer(fh)
        writer.start(profile="", library="test")
        schema = writer.register_schema(name="Note", encoding="jsonschema", data=b"{}")
        channel = writer.register_channel(
            topic="/chatter", message_encoding="json", schema_id=schema
        )
        for i in range(50):
            t = 1_700_000_000_000_000_000 + i * 100_000_000
            writer.add_message(channel, log_time=t, data=b"{}", publish_time=t)
        writer.finish()  # type: ignore[no-untyped-call]


@dataclass(frozen=True)
class Audited:
    """One recording with nothing to assess, audited with every output."""

    name: str
    recording: Path
    code: int
    stdout: str
    out: Path

    @property
    def doc(self) -> dict[str, Any]:
        doc: dict[str, Any] = json.loads((self.out / "r.json").read_text(encoding="utf-8"))
        return doc

    @property
    def html(self) -> str:
        return (self.out / "r.html").read_text(encoding="utf-8")


def _recordings(base: Path) -> Iterator[tuple[str, Path]]:
    data = NOMINAL.read_bytes()
    for n in CUTS:
        cut = base / f"cut{n}.mcap"
        cut.write_bytes(data[:n])
        yield f"cut{n}", cut
    foreign = base / "foreign.mcap"
    _foreign_topics(foreign)
    yield "foreign", foreign
    for name, path in REAL:
        if path.exists():
            yield name, path


@pytest.fixture(scope="module")
def audited(tmp_path_factory: pytest.TempPathFactory) -> list[Audited]:
    base = tmp_path_factory.mktemp("absent")
    out: list[Audited] = []
    for name, recording in _recordings(base):
        where = base / f"{name}-out"
        where.mkdir()
        args = [
            "audit",
            str(recording),
            "--json",
            str(where / "r.json"),
            "-o",
            str(where / "r.html"),
            "--mcap-out",
            str(where / "r.overlay.mcap"),
            "--export",
            str(where / "tables"),
        ]
        if shutil.which("pdftotext"):
            args += ["--pdf", str(where / "r.pdf")]
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = main(args)
        out.append(Audited(name, recording, code, stdout.getvalue(), where))
    return out


def test_the_generator_gives_recordings_with_nothing_assessed(audited: list[Audited]) -> None:
    assert len(audited) >= len(CUTS) + 1
    for a in audited:
        assert a.code == EXIT_UNASSESSABLE, (a.name, a.stdout)
        assert a.doc["verdict"]["nothing_assessed"] is True, a.name


def test_json_has_no_level_and_no_score_on_no_data(audited: list[Audited]) -> None:
    schema = json.loads(
        (resources.files("safety_audit.reports") / "result.schema.json").read_text("utf-8")
    )
    for a in audited:
        doc = a.doc
        v = doc["verdict"]
        assert v["worst_level"] == "UNKNOWN", a.name
        assert v["not_run"] == ["goto"], a.name
        jsonschema.validate(doc, schema)
        # The schema itself refuses HIGH when nothing was assessed.
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate({**doc, "verdict": {**v, "worst_level": "HIGH"}}, schema)
        for skill in doc["skills"]:
            assert skill["ran"] is False, a.name
            assert skill["max_score"] is None, a.name
            assert skill["worst_level"] == "NOT_RUN", a.name
            for step in skill["timeline"]:
                assert step["score"] is None, a.name
                assert step["level"] == "NOT_RUN", a.name
        for task in doc["tasks"]:
            assert task["assessed"] is False, a.name
        for row in doc["advisory"]:
            assert row["level"] != "HIGH", a.name
        for p in doc["occurrence"]["primitives"]:
            assert p["observed"] is None, a.name


def test_text_summary_says_unknown_and_not_run(audited: list[Audited]) -> None:
    for a in audited:
        assert "worst level UNKNOWN" in a.stdout, a.name
        assert not SAFE_LEVEL.search(a.stdout), a.name
        assert "not run: goto" in a.stdout, a.name
        assert "no abort" not in a.stdout, a.name


def test_html_banner_is_cannot_tell_and_never_green(audited: list[Audited]) -> None:
    for a in audited:
        html = a.html
        # Only the legend of the level bands ("High 0-5") may name High; no chip says HIGH.
        assert 'chip lvl-HIGH">HIGH' not in html, a.name
        assert 'class="banner banner-nothing"' in html, a.name
        assert "banner-ok" not in html.split("<body", 1)[1], a.name
        assert "CANNOT TELL: NOTHING ASSESSED" in html, a.name
        header = html[html.index('id="verdict"') : html.index("</header>")]
        assert "lvl-HIGH" not in header, a.name
        assert 'chip lvl-UNKNOWN">UNKNOWN' in header, a.name
        assert "not run" in header, a.name
        assert "Worst level <span" not in html, a.name  # the skill shows "not run" instead
        assert "No fault was detected.</p>" not in html, a.name
        assert "stayed in NORMAL throughout" not in html, a.name
        # The JSON embedded in the report is the result's.
        assert '"worst_level": "HIGH"' not in html, a.name


@pytest.mark.skipif(shutil.which("pdftotext") is None, reason="poppler-utils is not installed")
def test_pdf_text_says_cannot_tell(audited: list[Audited]) -> None:
    for a in audited:
        text = subprocess.run(
            ["pdftotext", "-layout", str(a.out / "r.pdf"), "-"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        for line in text.splitlines():
            # HIGH appears only as a primitive's declared occurrence, beside "never ran".
            if SAFE_LEVEL.search(line):
                assert "never ran" in line, (a.name, line)
        assert "CANNOT TELL: NOTHING ASSESSED" in text, a.name
        assert re.search(r"Worst level\s+UNKNOWN", text), a.name
        assert "Not run: this skill never ran" in text, a.name
        assert "No abort" not in text, a.name


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def test_export_tables_have_no_score_and_no_high(audited: list[Audited]) -> None:
    for a in audited:
        tables = a.out / "tables"
        for name in ("skills", "primitives", "tasks"):
            for row in _csv(tables / f"{name}.csv"):
                for column, cell in row.items():
                    assert cell != "HIGH", (a.name, name, column)
                    if column.endswith((".R", ".S")):
                        assert cell == "", (a.name, name, column)  # no score, never 0
                    if column.endswith(".level"):
                        assert cell == "NOT_RUN", (a.name, name, column)
        for row in _csv(tables / "modes.csv"):
            assert row["assessed"] == "false", a.name
        (verdict,) = _csv(tables / "verdict.csv")
        assert verdict["worst_level"] == "UNKNOWN", a.name
        assert verdict["nothing_assessed"] == "true", a.name
        assert verdict["not_run"] == "goto", a.name


def test_overlay_read_back_has_no_score_and_no_high(audited: list[Audited]) -> None:
    for a in audited:
        with (a.out / "r.overlay.mcap").open("rb") as fh:
            reader = make_reader(fh)
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}["safety_audit"]
            messages = [
                (channel.topic, json.loads(message.data))
                for _, channel, message in reader.iter_messages()
            ]
        assert meta["worst_level"] == "UNKNOWN", a.name
        assert meta["nothing_assessed"] == "true", a.name
        assert meta["not_run"] == "goto", a.name
        skills = [m for topic, m in messages if topic.startswith("/safety_audit/skills/")]
        assert skills, a.name
        for m in skills:
            assert "R" not in m, a.name
            assert m["level"] == "NOT_RUN", a.name
            assert m["level_code"] == -2, a.name
            assert m["ran"] is False, a.name
        assert not [m for topic, m in messages if topic.startswith("/safety_audit/tasks/")]
        log = [m["message"] for topic, m in messages if topic == "/safety_audit/log"]
        assert any("nothing assessed: cannot tell" in line for line in log), a.name
        assert any("goto: not run" in line for line in log), a.name


def test_fleet_csv_and_index_say_not_assessed(audited: list[Audited], tmp_path: Path) -> None:
    out = tmp_path / "fleet"
    # One of each kind (a cut file, a recording of other topics) keeps the batch short.
    missions = [a for a in audited if a.name in (f"cut{CUTS[0]}", "foreign")]
    code = main(["batch", *(str(a.recording) for a in missions), "-o", str(out), "--jobs", "1"])
    assert code == EXIT_UNASSESSABLE
    rows = _csv(out / "fleet.csv")
    assert len(rows) == len(missions) == 2
    for row in rows:
        assert row["status"] == "unassessable", row["mission"]
        assert row["worst_level"] == "UNKNOWN", row["mission"]
        assert row["aborted"] == "", row["mission"]  # not "false": nothing was replayed
        assert row["final_mode"] == "", row["mission"]
    index = (out / "index.html").read_text(encoding="utf-8")
    assert "banner-nothing" in index
    assert "banner-ok" not in index.split("<body", 1)[1]
    assert "CANNOT TELL" in index
    assert "No mission would have been aborted." not in index
    assert "no abort, " not in index
    levels = index[index.index('id="levels"') : index.index('id="missions"')]
    heads = re.findall(r'chip lvl-(\w+)">', levels)
    counts = re.findall(r'<td class="num">(\d+)</td>', levels)
    by_level = dict(zip(heads, (int(c) for c in counts), strict=True))
    assert by_level["HIGH"] == 0
    assert by_level["UNKNOWN"] == len(missions)


def test_a_result_written_before_the_fix_is_read_as_unknown(
    audited: list[Audited], tmp_path: Path
) -> None:
    """A JSON result of an older version (HIGH on no data) is not taken at its word."""
    from safety_audit.batch import Mission, _row_from_doc  # noqa: PLC0415
    from safety_audit.reports._gallery import gallery_entry  # noqa: PLC0415

    for a in audited:
        doc = a.doc
        doc["verdict"]["worst_level"] = "HIGH"
        doc["verdict"].pop("not_run")
        row = _row_from_doc(Mission(str(a.recording), a.name), doc)
        assert (row.status, row.worst_level, row.aborted, row.final_mode) == (
            "unassessable",
            "UNKNOWN",
            None,
            None,
        ), a.name
        old = tmp_path / f"{a.name}.json"
        old.write_text(json.dumps(doc), encoding="utf-8")
        entry = gallery_entry(a.name, "old", old, {"html": None, "pdf": None, "json": None})
        assert entry.worst_level == "UNKNOWN", a.name
        assert entry.headline == "CANNOT TELL: NOTHING ASSESSED", a.name
