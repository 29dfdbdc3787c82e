"""The HTML report in a real browser: headless Chromium loads it with no console message and no
network request, and its first screen shows the verdict banner.

Chromium runs as a plain subprocess (no driver, no DevTools protocol): ``--enable-logging=stderr``
prints every console message as a ``CONSOLE`` line, ``--log-net-log`` records every request the
network stack starts, and ``--screenshot`` writes a PNG whose pixels are counted. Each check is
first shown to catch a page that does log, fetch or paint. The tests skip where Chromium is not
installed (``.ci/run`` installs Debian's package).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from safety_audit.pipeline import AuditResult, audit
from safety_audit.reports import build_report, render_html

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
GALLERY = ROOT / "reports"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")

SCREEN = (1300, 900)
"""The first screen: a laptop browser window. [px]"""

BANNER_BAR = {
    "abort": (0xB3, 0x14, 0x1B),
    "ok": (0x1F, 0x7A, 0x33),
    "unassessable": (0xC0, 0x8A, 0x00),
}
"""The left bar of each verdict banner, as report.css colours it."""


@dataclass(frozen=True, slots=True)
class Visit:
    """What Chromium did with one page."""

    console: list[str]
    requests: list[str]
    screenshot: Path


def visit(page: Path, tmp_path: Path, *, window: tuple[int, int] = SCREEN) -> Visit:
    """Load a page in headless Chromium, offline, and record console, requests and pixels."""
    assert CHROMIUM is not None
    profile = tmp_path / f"profile-{page.stem}"
    netlog = tmp_path / f"{page.stem}.netlog.json"
    shot = tmp_path / f"{page.stem}.png"
    run = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--hide-scrollbars",
            # Nothing can leave the machine even if something asked to.
            "--host-resolver-rules=MAP * ~NOTFOUND",
            f"--user-data-dir={profile}",
            "--enable-logging=stderr",
            "--v=0",
            f"--log-net-log={netlog}",
            f"--screenshot={shot}",
            f"--window-size={window[0]},{window[1]}",
            page.resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert shot.is_file(), run.stderr[-2000:]
    console = [line for line in run.stderr.splitlines() if ":CONSOLE" in line]
    return Visit(console, page_requests(netlog), shot)


def page_requests(netlog: Path) -> list[str]:
    """URLs of the requests a page started (the browser's own background ones excluded).

    Chromium's net log marks a request the browser makes for itself (update checks, account
    probes) with the initiator ``not an origin``; a page's requests carry the page's origin.
    """
    log = json.loads(netlog.read_text(encoding="utf-8"))
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    urls: list[str] = []
    for event in log["events"]:
        params = event.get("params", {})
        # The begin event carries the URL; the end event only the outcome.
        if (
            event["type"] == start
            and "url" in params
            and params.get("initiator") != "not an origin"
        ):
            urls.append(str(params["url"]))
    return urls


def read_png(path: Path) -> npt.NDArray[np.uint8]:
    """Decode a screenshot into an array of RGB bytes, rows first.

    matplotlib (a dependency of the report) reads PNG; the array is checked for its shape, so a
    decoding surprise fails here rather than in a pixel count.
    """
    from matplotlib.image import imread  # noqa: PLC0415 - only this test needs it

    image = np.asarray(imread(path))
    assert image.ndim == 3
    assert image.shape[2] in (3, 4)
    return np.asarray(np.rint(image[:, :, :3] * 255.0), dtype=np.uint8)


def matching(
    image: npt.NDArray[np.uint8], colour: tuple[int, int, int], tolerance: int = 3
) -> npt.NDArray[np.bool_]:
    """Mask of the pixels within ``tolerance`` of ``colour``."""
    diff = np.abs(image.astype(np.int16) - np.asarray(colour, dtype=np.int16)).max(axis=2)
    return np.asarray(diff <= tolerance, dtype=np.bool_)


def bar_rows(image: npt.NDArray[np.uint8], colour: tuple[int, int, int]) -> npt.NDArray[np.intp]:
    """Rows of the tallest vertical run of ``colour``: a banner's bar, not a glyph of text."""
    mask = matching(image, colour)
    column = int(np.argmax(mask.sum(axis=0)))
    return np.nonzero(mask[:, column])[0]


def distinct_colours(image: npt.NDArray[np.uint8]) -> int:
    return len(np.unique(image.reshape(-1, 3), axis=0))


# --- the checks catch what they look for -----------------------------------------------------


def test_the_checks_catch_console_messages_requests_and_blank_pages(tmp_path: Path) -> None:
    bad = tmp_path / "bad.html"
    bad.write_text(
        "<!DOCTYPE html><html><head><title>bad</title></head><body>"
        '<div style="background:#b3141b;width:40px;height:30px"></div>'
        '<script>console.error("boom")</script>'
        '<img src="http://127.0.0.1:9/pixel.png" alt="">'
        "</body></html>",
        encoding="utf-8",
    )
    seen = visit(bad, tmp_path, window=(300, 200))
    assert any("boom" in line for line in seen.console)
    assert "http://127.0.0.1:9/pixel.png" in seen.requests
    image = read_png(seen.screenshot)
    assert matching(image, BANNER_BAR["abort"]).sum() >= 40 * 30 * 0.9
    assert len(bar_rows(image, BANNER_BAR["abort"])) == 30

    blank = tmp_path / "blank.html"
    blank.write_text("<!DOCTYPE html><html><head><title>b</title></head><body></body></html>")
    seen = visit(blank, tmp_path, window=(300, 200))
    assert seen.console == []
    assert seen.requests == []
    assert distinct_colours(read_png(seen.screenshot)) == 1


# --- the reports -----------------------------------------------------------------------------

CASES = {
    "zarco_thruster_fault": "abort",
    "zarco_nominal": "ok",
    "zarco_nominal_no_imu": "unassessable",
}
"""A sample of each verdict; the gallery test covers every shipped report."""


@pytest.fixture(scope="module")
def reports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("html")
    pages: dict[str, Path] = {}
    for name in CASES:
        recording = SAMPLES / f"{name}.mcap"
        if recording.is_file():
            pages[name] = out / f"{name}.html"
            render_html(build_report(audit(recording, progress=False)), pages[name])
    if not pages:
        pytest.skip("no sample log in this checkout")
    return pages


@pytest.mark.parametrize("name", list(CASES))
def test_report_renders_cleanly_with_the_banner_on_the_first_screen(
    name: str, reports: dict[str, Path], tmp_path: Path
) -> None:
    if name not in reports:
        pytest.skip(f"{name}.mcap is not in this checkout")
    seen = visit(reports[name], tmp_path)
    assert seen.console == [], seen.console
    assert seen.requests == [], seen.requests
    image = read_png(seen.screenshot)
    assert image.shape[:2] == (SCREEN[1], SCREEN[0])
    assert distinct_colours(image) > 50, "the first screen is (nearly) blank"
    # The banner's bar (12 px wide in report.css) is on the first screen, near its top.
    bar = bar_rows(image, BANNER_BAR[CASES[name]])
    assert len(bar) >= 60, f"no {CASES[name]} banner on the first screen"
    assert bar.min() < 60
    # No other verdict's banner is there (their colours may colour a word, never a bar).
    for status, colour in BANNER_BAR.items():
        if status != CASES[name]:
            assert len(bar_rows(image, colour)) < 30, status


def test_hostile_report_renders_cleanly(
    hostile_result: AuditResult, tmp_path: Path, cases: Any
) -> None:
    page = tmp_path / "hostile.html"
    render_html(build_report(hostile_result), page)
    seen = visit(page, tmp_path)
    assert seen.console == [], seen.console  # no script ran: nothing logged an alert
    assert seen.requests == [], seen.requests  # the <img src=x> stayed text
    assert cases.hostile not in page.read_text(encoding="ascii")


def test_every_gallery_report_loads_cleanly(tmp_path: Path) -> None:
    """One browser run over every report of reports/, each in a frame of one page."""
    pages = sorted(GALLERY.glob("*.html"))
    pages = [p for p in pages if p.name != "index.html"]
    if not pages:
        pytest.skip("the gallery is not in this checkout")
    frames = "".join(
        f'<iframe src="{p.resolve().as_uri()}" width="1200" height="600"></iframe>' for p in pages
    )
    host = tmp_path / "all.html"
    host.write_text(
        f"<!DOCTYPE html><html><head><title>all</title></head><body>{frames}</body></html>",
        encoding="utf-8",
    )
    seen = visit(host, tmp_path, window=(1300, 900))
    assert seen.console == [], seen.console
    assert seen.requests == [], seen.requests
