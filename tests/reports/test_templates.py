"""Templates compile once per process, into memory; every page renders as if compiled anew."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import jinja2
import pytest

from safety_audit.pipeline import AuditResult
from safety_audit.reports import _templates, build_report
from safety_audit.reports._html import render_html_text

_AT = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)


def _render(result: AuditResult) -> str:
    return render_html_text(build_report(result), generated_at=_AT)


def test_a_second_report_reuses_the_compiled_template_and_is_the_same(
    abort_result: AuditResult, ok_result: AuditResult, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_templates, "_COMPILED", {})
    compiled: list[object] = []
    compile_: Any = jinja2.Environment.compile

    def counting(self: jinja2.Environment, *args: Any, **kwargs: Any) -> Any:
        compiled.append(args[:1])
        return compile_(self, *args, **kwargs)

    monkeypatch.setattr(jinja2.Environment, "compile", counting)
    first = _render(abort_result)
    assert compiled  # compiled from source the first time
    assert _templates._COMPILED
    compiled.clear()
    again = _render(abort_result)
    other = _render(ok_result)
    assert not compiled  # never again in this process
    assert again == first
    monkeypatch.setattr(_templates, "_COMPILED", {})
    assert _render(ok_result) == other  # as compiled from source


def test_nothing_is_written_to_disk(
    abort_result: AuditResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    _render(abort_result)
    assert not list(tmp_path.iterdir())
