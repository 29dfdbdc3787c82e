"""``python -m safety_audit``."""

from safety_audit.cli import main

raise SystemExit(main())
