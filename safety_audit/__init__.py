"""safety-audit: offline safety audits of mobile-robot recordings.

Implements the safety monitoring model of A. Leite, A. Pinto and A. Matos, "A Safety
Monitoring Model for a Faulty Mobile Robot", Robotics 7(3), 32, 2018
(doi:10.3390/robotics7030032): recording -> signals -> fault records -> scores -> supervisor
replay -> report.

This module imports neither matplotlib nor jinja2; the report functions load them when called.
"""

from safety_audit.detectors import detect as detect
from safety_audit.errors import (
    ConfigError as ConfigError,
)
from safety_audit.errors import (
    LogReadError as LogReadError,
)
from safety_audit.errors import (
    ReplayError as ReplayError,
)
from safety_audit.errors import (
    ReportError as ReportError,
)
from safety_audit.errors import (
    SafetyAuditError as SafetyAuditError,
)
from safety_audit.errors import (
    SafetyAuditWarning as SafetyAuditWarning,
)
from safety_audit.errors import (
    ScoringError as ScoringError,
)
from safety_audit.errors import (
    TimelineError as TimelineError,
)
from safety_audit.model import score as score
from safety_audit.pipeline import AuditResult as AuditResult
from safety_audit.pipeline import audit as audit
from safety_audit.profile import Profile as Profile
from safety_audit.profile import load_profile as load_profile
from safety_audit.readers import extract_signals as extract_signals
from safety_audit.readers import open_log as open_log
from safety_audit.reports import build_report as build_report
from safety_audit.reports import render_html as render_html
from safety_audit.reports import render_pdf as render_pdf
from safety_audit.reports import write_json as write_json
from safety_audit.supervisor import replay as replay

__all__ = [
    "AuditResult",
    "ConfigError",
    "LogReadError",
    "Profile",
    "ReplayError",
    "ReportError",
    "SafetyAuditError",
    "SafetyAuditWarning",
    "ScoringError",
    "TimelineError",
    "audit",
    "build_report",
    "detect",
    "extract_signals",
    "load_profile",
    "open_log",
    "render_html",
    "render_pdf",
    "replay",
    "score",
    "write_json",
]
