"""Building a report reads the model's and the supervisor's results: it never scores again.

After the audit ran, every function of ``safety_audit.model`` (scores, levels, occurrence, the
effective profile, which skills ran or were assessed, the fault behind R) and the supervisor's
replay, thresholds and onboard comparison are replaced by functions that raise and record the
call: in the modules that define them and in every module that imported them (the reports
first). Then the report data, the HTML, the PDF and the JSON are built.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import json
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from safety_audit.errors import SafetyAuditWarning
from safety_audit.pipeline import AuditResult, audit
from safety_audit.profile import Profile, load_profile
from safety_audit.reports import build_report, render_html, render_pdf, write_json
from safety_audit.supervisor.machine import Supervisor, Thresholds

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"

# By name: ``safety_audit.model.score`` as an attribute is the function, not the module (and
# ``safety_audit.supervisor.replay`` likewise).
_MODEL = tuple(
    importlib.import_module(f"safety_audit.model{suffix}")
    for suffix in ("", ".score", ".timeline", ".occurrence", ".cause")
)
_SUPERVISOR = tuple(
    importlib.import_module(f"safety_audit.supervisor.{name}") for name in ("replay", "onboard")
)
_TIMELINE, _SCORE = _MODEL[2], _MODEL[1]


def _forbidden() -> dict[int, tuple[Callable[..., Any], str]]:
    """Every function the model defines, and the supervisor's replay functions, by identity."""
    out: dict[int, tuple[Callable[..., Any], str]] = {}
    for module in (*_MODEL, *_SUPERVISOR):
        for value in vars(module).values():
            if inspect.isfunction(value) and value.__module__.startswith(
                ("safety_audit.model", "safety_audit.supervisor")
            ):
                out[id(value)] = (value, f"{value.__module__}.{value.__qualname__}")
    return out


def test_the_list_of_forbidden_functions_is_complete() -> None:
    names = {name for _, name in _forbidden().values()}
    for expected in (
        "safety_audit.model.occurrence.scoring_profile",
        "safety_audit.model.occurrence.observed_occurrence",
        "safety_audit.model.score.leite2018_score",
        "safety_audit.model.score.leite2018_psi",
        "safety_audit.model.score.levels_of",
        "safety_audit.model.score.level_of",
        "safety_audit.model.timeline.score",
        "safety_audit.model.timeline.ran_skills",
        "safety_audit.model.timeline.assessed_skills",
        "safety_audit.model.cause.fault_chi",
        "safety_audit.model.cause.fault_score",
        "safety_audit.model.cause.fault_pieces",
        "safety_audit.model.cause.fault_peak",
        "safety_audit.supervisor.replay.replay",
        "safety_audit.supervisor.onboard.disagreements",
    ):
        assert expected in names


def _patch_all(patch: pytest.MonkeyPatch) -> list[str]:
    """Make every model and replay function raise, wherever it is looked up; return the calls."""
    calls: list[str] = []

    def raiser(name: str) -> Callable[..., Any]:
        def forbidden(*args: object, **kwargs: object) -> Any:
            calls.append(name)
            msg = f"the report called {name}: it must read the audit's results, not score again"
            raise AssertionError(msg)

        return forbidden

    forbidden = _forbidden()
    for module in list(sys.modules.values()):
        if not isinstance(module, ModuleType) or not module.__name__.startswith("safety_audit"):
            continue
        for attr, value in list(vars(module).items()):
            hit = forbidden.get(id(value))
            if hit is not None and hit[0] is value:
                patch.setattr(module, attr, raiser(hit[1]))
    patch.setattr(Thresholds, "from_params", raiser("Thresholds.from_params"))
    patch.setattr(Supervisor, "__init__", raiser("Supervisor"))
    patch.setattr(Supervisor, "process", raiser("Supervisor.process"))
    return calls


def _render(result: AuditResult, out: Path) -> None:
    data = build_report(result)
    render_html(data, out / "report.html")
    render_pdf(data, out / "report.pdf")
    write_json(result, out / "result.json")
    assert json.loads((out / "result.json").read_text(encoding="utf-8"))["skills"]


def _observed_weighted(profile: Profile) -> Profile:
    """The profile scoring observed occurrence, with coefficients other than 1."""
    model = dataclasses.replace(
        profile.model,
        occurrence="observed",
        coefficients={**profile.model.coefficients, "severity": 1.5, "occurrence": 1.25},
    )
    return dataclasses.replace(profile, model=model)


def _sample(name: str, profile: str) -> AuditResult:
    path = SAMPLES / f"{name}.mcap"
    if not path.is_file():
        pytest.skip(f"{path} is not in this checkout")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SafetyAuditWarning)  # zarco_mission: shared faults
        return audit(path, load_profile(profile), progress=False)


@pytest.mark.parametrize(
    ("sample", "profile"),
    [
        ("zarco_thruster_fault", "zarco"),  # the paper's example: reconfiguration, abort
        ("zarco_thruster_fault", "zarco_mission"),  # four skills, S, shared faults
        ("zarco_onboard_misconfigured", "zarco"),  # the recorded mode disagrees
        ("zarco_nominal_no_imu", "zarco"),  # UNKNOWN
    ],
)
def test_a_sample_report_does_not_score_again(
    sample: str, profile: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    result = _sample(sample, profile)
    with monkeypatch.context() as patch:
        calls = _patch_all(patch)
        _render(result, tmp_path)
        assert calls == []


def test_hand_made_reports_do_not_score_again(
    abort_result: AuditResult,
    unknown_result: AuditResult,
    multi_result: AuditResult,
    cases: Any,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    weighted = cases.make_result(
        faults=cases.thruster_faults(), profile=_observed_weighted(load_profile())
    )
    assert weighted.scores.profile is not weighted.profile  # observed occurrence in use
    results = (abort_result, unknown_result, multi_result, weighted)
    with monkeypatch.context() as patch:
        calls = _patch_all(patch)
        for n, result in enumerate(results):
            out = tmp_path / str(n)
            out.mkdir()
            _render(result, out)
        assert calls == []


def test_the_patch_catches_a_report_that_scores(
    ok_result: AuditResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The check itself can fail: scoring again while patched is seen."""
    with monkeypatch.context() as patch:
        calls = _patch_all(patch)
        with pytest.raises(AssertionError, match="score again"):
            _TIMELINE.score(
                ok_result.detection,
                ok_result.profile,
                ok_result.signals.start_ns,
                ok_result.signals.end_ns,
            )
        with pytest.raises(AssertionError, match="score again"):
            _SCORE.levels_of([1.0])
        with pytest.raises(AssertionError, match="score again"):
            Thresholds.from_params(ok_result.profile.supervisor, 1)
        assert calls == [
            "safety_audit.model.timeline.score",
            "safety_audit.model.score.levels_of",
            "Thresholds.from_params",
        ]
    assert _SCORE.levels_of([1.0]).tolist() == [0]  # restored
