"""What every test shares: the reports' "audit run" time is pinned, so outputs compare as bytes.

Reports show when the audit ran: the wall clock, unless ``SOURCE_DATE_EPOCH`` pins it
(reproducible-builds.org). Tests that compare outputs byte for byte (a batch against a single
audit, a report rendered twice, the gold JSON) need the pin; it is set here for the whole run,
child processes included. The tests of the clock default itself remove it with ``monkeypatch``.
"""

from __future__ import annotations

import os

PINNED_EPOCH = "1767225600"
"""2026-01-01T00:00:00Z: far from every recording's log time, so the two cannot be confused."""

os.environ.setdefault("SOURCE_DATE_EPOCH", PINNED_EPOCH)
