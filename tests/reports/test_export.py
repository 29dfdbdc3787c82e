"""The timeline export: CSV tables (and Parquet with pyarrow) that agree with the JSON result."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from safety_audit.cli import EXIT_FINDING, EXIT_OK, EXIT_USAGE, main
from safety_audit.detectors._records import Unknown
from safety_audit.pipeline import AuditResult, audit
from safety_audit.reports import PARQUET_HINT, _export, build_report, export_tables, result_to_dict
from safety_audit.reports._export import TABLES, safe_cell

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
THRUSTER = SAMPLES / "zarco_thruster_fault.mcap"
NO_IMU = SAMPLES / "zarco_nominal_no_imu.mcap"
HAS_PYARROW = importlib.util.find_spec("pyarrow") is not None


@pytest.fixture(scope="module")
def thruster() -> AuditResult:
    return audit(THRUSTER, progress=False)


@pytest.fixture(scope="module")
def no_imu() -> AuditResult:
    return audit(NO_IMU, progress=False)


def read(directory: Path, name: str) -> pd.DataFrame:
    return pd.read_csv(directory / f"{name}.csv")


def cells(path: Path) -> list[list[str]]:
    """The raw cells of a CSV file."""
    with path.open(encoding="utf-8", newline="") as fh:
        return list(csv.reader(fh))


def text(value: object) -> str:
    """A string cell as pandas reads it: empty cells are NaN."""
    return "" if isinstance(value, float) and math.isnan(value) else str(value)


def number(value: object) -> float | None:
    assert isinstance(value, int | float)
    return None if math.isnan(value) else float(value)


def step_at(timeline: list[dict[str, Any]], t_s: float) -> dict[str, Any]:
    """The JSON timeline step holding at t_s."""
    return [step for step in timeline if step["t_s"] <= t_s][-1]


@pytest.mark.parametrize("which", ["thruster", "no_imu"])
def test_skills_csv_agrees_with_the_json_timelines(
    which: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    result: AuditResult = request.getfixturevalue(which)
    export_tables(result, tmp_path)
    doc: dict[str, Any] = result_to_dict(result)
    table = read(tmp_path, "skills")
    duration = doc["recording"]["duration_s"]
    assert list(table["t_s"]) == sorted(table["t_s"])
    assert table["t_s"].iloc[0] == 0.0
    assert list(table["end_t_s"].iloc[:-1]) == list(table["t_s"].iloc[1:])
    assert table["end_t_s"].iloc[-1] == duration
    for skill in doc["skills"]:
        name, timeline = skill["name"], skill["timeline"]
        assert {step["t_s"] for step in timeline} <= set(table["t_s"])
        for _, row in table.iterrows():
            step = step_at(timeline, row["t_s"])
            assert number(row[f"{name}.R"]) == step["score"]
            assert row[f"{name}.level"] == step["level"]
            assert text(row[f"{name}.primitive"]) == step["primitive"]
            assert bool(row[f"{name}.partial_unknown"]) is step["partial_unknown"]


def test_unknown_r_is_an_empty_cell(no_imu: AuditResult, tmp_path: Path) -> None:
    export_tables(no_imu, tmp_path)
    table = read(tmp_path, "skills")
    unknown = table[table["goto.level"] == "UNKNOWN"]
    assert len(unknown) == 1
    assert unknown["goto.R"].isna().all()
    assert unknown["goto.partial_unknown"].all()
    prims = read(tmp_path, "primitives")
    assert prims["goto.acceleration_control.R"].isna().any()
    rows = cells(tmp_path / "skills.csv")
    assert ["2.0", "96.1", "", "UNKNOWN", "", "true"] in rows


def test_primitives_and_tasks_add_up(thruster: AuditResult, tmp_path: Path) -> None:
    export_tables(thruster, tmp_path)
    skills, prims, tasks = (read(tmp_path, n) for n in ("skills", "primitives", "tasks"))
    names = [c for c in prims.columns if c.endswith(".R")]
    assert names == [f"{c}.R" for c in thruster.scores.primitives.columns]
    for t_s, r in zip(skills["t_s"], skills["goto.R"], strict=True):
        at = prims[prims["t_s"] <= t_s].iloc[-1]
        assert max(at[n] for n in names) == r
    s_steps = build_report(thruster).tasks[0].s_steps
    assert list(zip(tasks["t_s"], tasks["inspection.S"], strict=True)) == list(s_steps)


def test_modes_faults_and_unknown_match_the_json(
    thruster: AuditResult, no_imu: AuditResult, tmp_path: Path
) -> None:
    export_tables(thruster, tmp_path / "t")
    doc: dict[str, Any] = result_to_dict(thruster)
    modes = read(tmp_path / "t", "modes")
    expected = [
        (t["name"], m["start_t_s"], m["end_t_s"], m["mode"], t["assessed"])
        for t in doc["tasks"]
        for m in t["modes"]
    ]
    assert list(modes.itertuples(index=False, name=None)) == expected
    assert modes["mode"].iloc[-1] == "ABORT"
    assert modes["start_t_s"].iloc[-1] == 122.0
    faults = read(tmp_path / "t", "faults")
    json_faults: list[dict[str, Any]] = doc["faults"]
    assert list(faults["id"]) == [f["id"] for f in json_faults]
    for (_, row), f in zip(faults.iterrows(), json_faults, strict=True):
        for key in ("skill", "primitive", "rule", "persistence", "source", "level"):
            assert row[key] == f[key]
        for key in ("score", "raised_t_s", "cleared_t_s", "permanent_t_s"):
            assert number(row[key]) == f[key], key
        assert int(row["chi"]) == f["chi"]
        assert json.loads(row["evidence"]) == f["evidence"]
    assert read(tmp_path / "t", "unknown").empty

    export_tables(no_imu, tmp_path / "n")
    unknown = read(tmp_path / "n", "unknown")
    assert [tuple(r) for r in unknown.itertuples(index=False, name=None)] == [
        (u["skill"], u["primitive"], u["start_t_s"], u["end_t_s"], u["reason"])
        for u in result_to_dict(no_imu)["unknown"]
    ]


@pytest.mark.parametrize(
    ("raw", "safe"),
    [
        ("=1+1", "'=1+1"),
        ("+1", "'+1"),
        ("-2+3", "'-2+3"),
        ("@SUM(A1)", "'@SUM(A1)"),
        ("\t=1", "'\t=1"),
        ("no imu data", "no imu data"),
        ("a=1", "a=1"),
        ("", ""),
    ],
)
def test_safe_cell(raw: str, safe: str) -> None:
    assert safe_cell(raw) == safe


def test_formula_injection_is_defused(cases: Any, tmp_path: Path) -> None:
    reasons = ['=HYPERLINK("http://x","y")', "+cmd|' /C calc'!A0", "-2+3", "@SUM(1+1)"]
    result = cases.make_result(
        unknown=[
            Unknown("goto", "acceleration_control", cases.at(5.0 + n), cases.at(5.5 + n), r)
            for n, r in enumerate(reasons)
        ],
        faults=cases.thruster_faults(evidence_text="=1+1"),
    )
    exported = export_tables(result, tmp_path)
    rows = cells(tmp_path / "unknown.csv")
    assert [row[-1] for row in rows[1:]] == ["'" + r for r in reasons]
    for name in TABLES:
        for row in cells(tmp_path / f"{name}.csv"):
            assert not any(cell[:1] in {"=", "+", "-", "@"} for cell in row), (name, row)
    # The evidence cell is JSON text starting with '{', and keeps the text inside as data.
    faults = read(tmp_path, "faults")
    assert json.loads(faults["evidence"].iloc[0])["why"] == "=1+1"
    if exported.parquet:  # typed data, not a spreadsheet: Parquet keeps the text as it is
        assert list(pd.read_parquet(tmp_path / "unknown.parquet")["reason"]) == reasons


def test_same_inputs_give_the_same_bytes(thruster: AuditResult, tmp_path: Path) -> None:
    first = export_tables(thruster, tmp_path / "a")
    second = export_tables(audit(THRUSTER, progress=False), tmp_path / "b")
    assert [p.name for p in first.files] == [p.name for p in second.files]
    for a, b in zip(first.files, second.files, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_without_pyarrow_only_csv(
    thruster: AuditResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_export, "_pyarrow", lambda: None)
    exported = export_tables(thruster, tmp_path / "new" / "dir")
    assert exported.parquet is False
    assert [p.name for p in exported.files] == [f"{n}.csv" for n in TABLES]
    assert sorted(p.name for p in (tmp_path / "new" / "dir").iterdir()) == sorted(
        f"{n}.csv" for n in TABLES
    )


@pytest.mark.skipif(not HAS_PYARROW, reason="pyarrow is not installed")
def test_parquet_has_the_same_tables(thruster: AuditResult, tmp_path: Path) -> None:
    exported = export_tables(thruster, tmp_path)
    assert exported.parquet is True
    for name in TABLES:
        from_csv = read(tmp_path, name)
        from_parquet = pd.read_parquet(tmp_path / f"{name}.parquet")
        assert list(from_parquet.columns) == list(from_csv.columns)
        assert len(from_parquet) == len(from_csv)
        for column in from_csv.columns:
            if pd.api.types.is_float_dtype(from_csv[column]):
                pd.testing.assert_series_equal(
                    from_csv[column], from_parquet[column], check_dtype=False
                )


def test_cli_export(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "tables"
    monkeypatch.setattr(_export, "_pyarrow", lambda: None)
    assert main(["audit", str(THRUSTER), "-q", "--export", str(out)]) == EXIT_OK
    captured = capsys.readouterr()
    assert f"  tables: {out}" in captured.out.splitlines()
    hint = [line for line in captured.err.splitlines() if "arquet" in line]
    assert len(hint) == 1
    assert "pip install 'safety-audit[parquet]'" in hint[0]
    assert PARQUET_HINT in hint[0]
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{n}.csv" for n in TABLES)
    code = main(["audit", str(THRUSTER), "-q", "--export", str(out), "--fail-on", "abort"])
    assert code == EXIT_FINDING


def test_cli_export_with_everything(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = [
        "audit",
        str(THRUSTER),
        "-q",
        "-o",
        str(tmp_path / "r.html"),
        "--json",
        str(tmp_path / "r.json"),
        "--mcap-out",
        str(tmp_path / "r.mcap"),
        "--export",
        str(tmp_path / "tables"),
    ]
    assert main(args) == EXIT_OK
    lines = capsys.readouterr().out.splitlines()
    labels = [line.split(":")[0].strip() for line in lines[2:]]
    assert labels == ["report", "json", "mcap", "tables"]
    for name in ("r.html", "r.json", "r.mcap"):
        assert (tmp_path / name).stat().st_size > 0
    assert (tmp_path / "tables" / "skills.csv").exists()


def test_cli_export_to_a_file_is_a_usage_error(tmp_path: Path) -> None:
    clash = tmp_path / "taken"
    clash.write_text("not a directory")
    assert main(["audit", str(THRUSTER), "-q", "--export", str(clash)]) == EXIT_USAGE
