"""Reading a profile: the shipped ones, a file, a text, with its overrides, into a `Profile`."""

from __future__ import annotations

import dataclasses
import hashlib
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

from safety_audit.errors import ConfigError, SafetyAuditWarning
from safety_audit.profile.overrides import with_overrides
from safety_audit.profile.sections import parse_document
from safety_audit.profile.spec import Profile, ProfileIssue
from safety_audit.profile.yamlio import (
    YamlError,
    load_yaml,
    read_text,
)

__all__ = [
    "default_profile_path",
    "load_profile",
    "parse_profile",
    "read_profile_text",
    "shipped_profiles",
    "validate_profile_text",
]


_PROFILES = Path(__file__).resolve().parents[1] / "profiles"
"""The shipped profiles' folder. The package is installed as files (a wheel, or in place with
``-e``), so it is a path beside this module; ``importlib.resources`` would find the same one,
for 8 ms of every command's start-up."""


def default_profile_path() -> Path:
    """Return the path of the shipped Zarco profile."""
    return _PROFILES / "zarco.yaml"


def shipped_profiles() -> tuple[str, ...]:
    """Return the names of the profiles shipped with the package (``zarco``...)."""
    return tuple(sorted(p.name[:-5] for p in _PROFILES.iterdir() if p.name.endswith(".yaml")))


def read_profile_text(path: Path | str | None = None) -> tuple[str, str]:
    """Read a profile's YAML text without validating it.

    Args:
        path: A YAML file, a shipped profile's name, or None for the shipped Zarco profile.

    Returns:
        The text, and its source as messages and provenance name it (a shipped profile by its
        package path, so that reports are the same bytes on every machine).

    Raises:
        ConfigError: The file cannot be read, is larger than `yamlio.MAX_FILE_BYTES`, or is not
            UTF-8 text (the same errors, and so the same exit code, as `load_profile`'s).
    """
    file, source = _profile_file(path)
    return _read_profile_file(file), source


def _read_profile_file(file: Path) -> str:
    try:
        return read_text(file, "profile")
    except YamlError as err:
        if not file.is_file():
            shipped = ", ".join(shipped_profiles())
            msg = f"{err} (shipped profiles: {shipped})"
            raise ConfigError(msg) from None
        raise


def _profile_file(path: Path | str | None) -> tuple[Path, str]:
    """The file a profile argument names, and its source as messages and provenance say it."""
    name = None if path is not None else "zarco"
    if path is not None and not Path(path).is_file() and str(path) in shipped_profiles():
        name = str(path)
    file = _PROFILES / f"{name}.yaml" if name else Path(str(path))
    # A shipped profile is named by its package path, not by where it was installed, so that
    # reports of the same recording are the same bytes on every machine.
    source = str(file) if name is None else f"safety_audit/profiles/{name}.yaml (shipped)"
    return file, source


def load_profile(
    path: Path | str | None = None, overrides: Mapping[str, object] | None = None
) -> Profile:
    """Read and validate a profile: a YAML file, a shipped profile's name, or None for Zarco.

    Args:
        path: The YAML file, a shipped profile's name, or None for the shipped Zarco profile.
        overrides: Values to set before validation, by key path (see `apply_overrides`).

    Raises:
        ConfigError: The file is missing, not YAML, or not a valid profile (every message names
            the key path).
    """
    file, source = _profile_file(path)
    text = _read_profile_file(file)
    profile = parse_profile(text, source=source, overrides=overrides)
    if not profile.types:
        return profile
    # types: paths are relative to the profile file, as a profile's author writes them.
    return dataclasses.replace(profile, types=tuple(file.parent / p for p in profile.types))


def parse_profile(
    text: str, source: str = "<string>", overrides: Mapping[str, object] | None = None
) -> Profile:
    """Validate a profile's YAML text.

    Args:
        text: The YAML document.
        source: Where it came from, for messages and provenance.
        overrides: Values to set before validation, by key path (see `apply_overrides`). The
            profile's ``sha256`` then covers them too, and ``source`` lists them.

    Raises:
        ConfigError: The text is not a valid profile, or an override names no key. The message
            lists every error found, each with its key path.
    """
    profile, issues, source = _parse(text, source, overrides)
    errors = [i for i in issues if i.severity == "error"]
    if errors or profile is None:
        raise ConfigError(_message(source, errors))
    for issue in issues:
        warnings.warn(f"{source}: {issue.message}", SafetyAuditWarning, stacklevel=2)
    return profile


def validate_profile_text(
    text: str, source: str = "<string>", overrides: Mapping[str, object] | None = None
) -> tuple[ProfileIssue, ...]:
    """Every problem of a profile's YAML text at once: its errors, then its warnings.

    It checks exactly what `parse_profile` checks, but does not stop at the first error: the
    sections, keys and list items around a bad value are still checked. An error that only
    follows from another (a task naming a skill that is declared but invalid) is not repeated.

    Args:
        text: The YAML document.
        source: Where it came from (not part of the messages).
        overrides: Values to set first, by key path, as `parse_profile` takes them.

    Returns:
        The issues in document order, errors first; empty for a valid profile without warnings.

    Raises:
        ConfigError: An override names no key of the profile.
    """
    _, issues, _ = _parse(text, source, overrides)
    return (
        *(i for i in issues if i.severity == "error"),
        *(i for i in issues if i.severity == "warning"),
    )


def _message(source: str, errors: Sequence[ProfileIssue]) -> str:
    if len(errors) == 1:
        return f"{source}: {errors[0].message}"
    listed = "; ".join(e.message for e in errors)
    return f"{source}: {len(errors)} errors: {listed}"


def _parse(
    text: str, source: str, overrides: Mapping[str, object] | None
) -> tuple[Profile | None, list[ProfileIssue], str]:
    """The profile (None when there is an error), every issue, and the source with overrides."""
    try:
        doc = load_yaml(text)
    except YamlError as err:
        return None, [ProfileIssue("", err.problem)], source
    if overrides:
        doc, text, source = with_overrides(doc, text, source, overrides)
    sha256 = hashlib.sha256(text.encode("utf-8")).hexdigest()
    profile, issues = parse_document(doc, source, sha256, overrides or {})
    return profile, issues, source
