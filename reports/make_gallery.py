"""Render the gallery: the report of every recording in gallery.tsv, and an index page.

Run from anywhere with the package installed (the paths in gallery.tsv are relative to the
repository root, and the reports name their recordings that way, as a user who runs
``safety-audit audit sample_logs/...`` from the root gets them)::

    python reports/make_gallery.py            # HTML, PDF and JSON of every report, and index.html
    python reports/make_gallery.py --no-pdf   # without the PDFs
    python reports/make_gallery.py zarco_nominal   # only the named reports (the index lists all)
    python reports/make_gallery.py --index-only    # only index.html, from the JSON results

gallery.tsv has one report a line: name, recording, profile and what it shows, tab-separated.
A recording that is not beside this checkout (the real Husky bag lives in ../shared/realdata) is
skipped with a note and its report, if any, is kept; the index is built from every report's JSON
result. The output is deterministic: the same recordings, profiles and tool version give the same
bytes.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

from safety_audit.pipeline import audit, tool_version
from safety_audit.profile import load_profile
from safety_audit.reports import (
    build_report,
    gallery_entry,
    render_html,
    render_index,
    render_pdf,
    write_json,
)

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def read_list(path: Path) -> list[tuple[str, str, str, str]]:
    """The reports of gallery.tsv: (name, recording, profile, what it shows)."""
    rows: list[tuple[str, str, str, str]] = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        fields = line.split("\t")
        if len(fields) != 4:
            sys.exit(f"{path}:{number}: expected 4 tab-separated fields, got {len(fields)}")
        name, recording, profile, description = fields
        rows.append((name, recording, profile, description))
    return rows


def main(argv: list[str] | None = None) -> int:
    """Render the reports asked for, then the index; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("names", nargs="*", help="render only these reports")
    parser.add_argument("--no-pdf", action="store_true", help="do not write the PDF reports")
    parser.add_argument("--index-only", action="store_true", help="only rewrite index.html")
    args = parser.parse_args(argv)
    rows = read_list(HERE / "gallery.tsv")
    unknown = set(args.names) - {name for name, _, _, _ in rows}
    if unknown:
        sys.exit(f"not in gallery.tsv: {', '.join(sorted(unknown))}")
    os.chdir(ROOT)  # the recordings' paths, and the paths the reports show, are relative to it
    for name, recording, profile, _ in rows:
        if args.index_only or (args.names and name not in args.names):
            continue
        if not Path(recording).exists():
            print(f"{name}: skipped, {recording} is not beside this checkout")
            continue
        started = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            result = audit(Path(recording), load_profile(profile), progress=False)
        for warning in caught:
            print(f"{name}: warning: {warning.message}")
        data = build_report(result)
        write_json(result, HERE / f"{name}.json")
        render_html(data, HERE / f"{name}.html")
        if not args.no_pdf:
            render_pdf(data, HERE / f"{name}.pdf")
        print(f"{name}: {time.perf_counter() - started:.1f} s")
    entries = []
    for name, _, _, description in rows:
        result_path = HERE / f"{name}.json"
        if not result_path.is_file():
            print(f"{name}: not in the index, it has no JSON result yet")
            continue
        links = {
            kind: f"{name}.{kind}" if (HERE / f"{name}.{kind}").is_file() else None
            for kind in ("html", "pdf", "json")
        }
        entries.append(gallery_entry(name, description, result_path, links))
    render_index(
        entries,
        HERE / "index.html",
        title="safety-audit gallery: the reports of the shipped sample recordings",
        tool_version=tool_version(),
    )
    print(f"index: {len(entries)} report(s) in {HERE / 'index.html'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
