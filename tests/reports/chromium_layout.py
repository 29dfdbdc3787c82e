"""Lay a report out in headless Chromium and read back what a harness page measured.

The reports run no script of their own, so a test writes a small harness page that frames the
report in an iframe, measures it from outside and writes the measurement as JSON into
``<pre id="out">``. :func:`measure_with` runs Chromium on that harness (no network, a profile
folder of its own) and returns the JSON.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
"""The browser, or None where it is not installed (the layout tests skip then)."""


def measure_with(page: Path, harness_html: str, suffix: str) -> dict[str, Any]:
    """Write ``harness_html`` beside ``page`` and return what it measured.

    Args:
        page: The report being measured; the harness frames it by its file name.
        harness_html: The harness page, already filled in.
        suffix: Distinguishes harness files for the same page (e.g. the width).

    Returns:
        The JSON object the harness wrote into ``<pre id="out">``.
    """
    assert CHROMIUM is not None
    harness = page.with_name(f"{page.stem}.{suffix}.html")
    harness.write_text(harness_html, encoding="utf-8")
    run = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--allow-file-access-from-files",
            "--host-resolver-rules=MAP * ~NOTFOUND",
            f"--user-data-dir={page.parent / 'chromium-profile'}",
            "--virtual-time-budget=5000",
            "--dump-dom",
            harness.resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    found = re.search(r'<pre id="out">([^<]*)</pre>', run.stdout)
    assert found, run.stderr[-2000:]
    assert found.group(1), run.stderr[-2000:]
    measured: dict[str, Any] = json.loads(found.group(1).replace("&quot;", '"'))
    return measured
