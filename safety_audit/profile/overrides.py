"""Overrides: values set by key path over a profile (``--set``, an overrides file, ``tune``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import yaml

from safety_audit.errors import ConfigError
from safety_audit.profile.spec import SkillSpec
from safety_audit.profile.yamlio import (
    YamlError,
    clip,
    load_yaml,
    read_text,
    shorten,
)

__all__ = [
    "apply_overrides",
    "parse_override",
    "pin_parameters",
    "read_overrides",
    "resolve_override_path",
    "with_overrides",
]


def _dump_value(value: object, limit: int | None = None) -> str:
    """An override's value as YAML text; cut to ``limit`` characters where one is given."""
    if limit is not None and not isinstance(value, str | int | float | bool | None):
        return shorten(value, limit)  # a large list is not dumped whole to be cut
    try:
        text = (
            yaml.safe_dump(value, default_flow_style=True, width=10_000)
            .strip()
            .removesuffix("...")
            .strip()
        )
    except (yaml.YAMLError, ValueError):  # not a YAML value, or an integer too long to print
        text = shorten(value)
    return text if limit is None or len(text) <= limit else text[: limit - 3] + "..."


def parse_override(assignment: str) -> tuple[str, object]:
    """Split ``PATH=VALUE`` as the command line gives it; VALUE is read as YAML (``30`` is 30).

    The value is read as a profile is (`safety_audit.profile.yamlio`), with the same limits; a
    non-finite number (``.nan``, ``.inf``, ``1e400``) is refused here with its key path.

    Raises:
        ConfigError: There is no ``=``, the path is empty, the value is not YAML, or it is a
            number that is not finite.
    """
    path, eq, raw = assignment.partition("=")
    path = path.strip()
    if not eq or not path:
        msg = f"--set {shorten(assignment)}: expected PATH=VALUE, for example supervisor.xcrit=30"
        raise ConfigError(msg)
    try:
        value = load_yaml(raw) if raw.strip() else ""
    except YamlError as err:
        msg = f"--set {shorten(path)}: the value is not YAML: {err.problem}"
        raise ConfigError(msg) from None
    if isinstance(value, float) and not math.isfinite(value):  # as the user typed it
        msg = f"--set {clip(path)} must be a finite number, got {clip(raw.strip())}"
        raise ConfigError(msg)
    _check_finite(value, path, "--set ")
    return path, value


def read_overrides(path: Path | str) -> dict[str, object]:
    """Read an overrides file: a YAML mapping of key paths to values (what ``tune`` writes).

    The file is read as a profile is (`safety_audit.profile.yamlio`): bounded in size, UTF-8, no key
    twice, no alias bomb; a non-finite number is refused with its key path.

    Args:
        path: The file (``recommended.yaml``).

    Returns:
        Key path to value, as `load_profile`'s ``overrides`` takes them; empty for an empty
        file.

    Raises:
        ConfigError: The file cannot be read, is not YAML, is not a mapping of key paths to
            values, or holds a number that is not finite.
    """
    text = read_text(path, "overrides file")
    doc = load_yaml(text, str(path))
    if doc is None:
        return {}
    if not isinstance(doc, Mapping) or not all(isinstance(k, str) and k for k in doc):
        msg = f"{path}: an overrides file must be a YAML mapping of key paths to values"
        raise ConfigError(msg)
    out = {str(k): v for k, v in doc.items()}
    for key, value in out.items():
        _check_finite(value, key, f"{path}: ")
    return out


def _check_finite(value: object, path: str, prefix: str) -> None:
    """Refuse a non-finite number in an override's value, however deep in a list."""
    stack: list[tuple[object, str]] = [(value, path)]
    while stack:
        item, where = stack.pop()
        if isinstance(item, float) and not math.isfinite(item):
            msg = f"{prefix}{clip(where)} must be a finite number, got {shorten(item)}"
            raise ConfigError(msg)
        if isinstance(item, list):
            stack.extend((v, f"{where}[{i}]") for i, v in enumerate(item))


def resolve_override_path(doc: Mapping[str, object], path: str) -> tuple[str, ...]:
    """The full key path an override names, with the short forms a user types.

    ``supervisor.xcrit`` and ``skills.goto.params.p1_s`` are full paths. A path that starts with
    a skill's name is short: ``goto.p1_s`` is that skill's parameter
    (``skills.goto.params.p1_s``) and ``goto.line.occurrence`` its primitive's key
    (``skills.goto.primitives.line.occurrence``).

    Raises:
        ConfigError: The path names no key of the profile, or names a section, not a value.
    """
    keys = tuple(path.split("."))
    if any(not k for k in keys):
        msg = f"override {shorten(path)}: empty key in the path"
        raise ConfigError(msg)
    skills = doc.get("skills")
    if keys[0] not in doc and isinstance(skills, Mapping) and keys[0] in skills:
        skill = skills[keys[0]]
        params = skill.get("params") if isinstance(skill, Mapping) else None
        prims = skill.get("primitives") if isinstance(skill, Mapping) else None
        if len(keys) == 2 and isinstance(params, Mapping) and keys[1] in params:
            keys = ("skills", keys[0], "params", keys[1])
        elif len(keys) >= 3 and isinstance(prims, Mapping) and keys[1] in prims:
            keys = ("skills", keys[0], "primitives", *keys[1:])
        else:
            keys = ("skills", *keys)
    node: object = doc
    for i, key in enumerate(keys[:-1]):
        if not isinstance(node, Mapping) or key not in node:
            known = clip(".".join(keys[: i + 1]))
            msg = f"override {shorten(path)}: the profile has no key {known}"
            raise ConfigError(msg)
        node = node[key]
    if not isinstance(node, Mapping):
        msg = f"override {shorten(path)}: {clip('.'.join(keys[:-1]))} is not a mapping"
        raise ConfigError(msg)
    current = node.get(keys[-1])
    # A list of values (model.cutpoints) is one value; a mapping or a list of them (tasks,
    # monitors) is a section.
    if isinstance(current, Mapping) or (
        isinstance(current, list) and any(isinstance(v, Mapping | list) for v in current)
    ):
        msg = f"override {shorten(path)}: {'.'.join(keys)} is a section; set one of its values"
        raise ConfigError(msg)
    return keys


def apply_overrides(doc: object, overrides: Mapping[str, object], source: str = "") -> object:
    """Return a copy of a profile document with values set by key path.

    A key may be new (an optional setting the profile leaves at its default, such as
    ``supervisor.threshold_mode``) if its parent exists; validation then judges it as it judges
    the file. Paths are resolved by `resolve_override_path`.

    Raises:
        ConfigError: The document is not a mapping, or a path names no key.
    """
    import copy  # noqa: PLC0415 - only overrides copy the document

    if not isinstance(doc, Mapping):
        msg = f"{source}: a profile must be a mapping at the top level"
        raise ConfigError(msg)
    out = copy.deepcopy(dict(doc))
    for path, value in overrides.items():
        try:
            keys = resolve_override_path(out, path)
        except ConfigError as err:
            msg = f"{source}: {err}" if source else str(err)
            raise ConfigError(msg) from None
        node = out
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value
    return out


def with_overrides(
    doc: object, text: str, source: str, overrides: Mapping[str, object]
) -> tuple[object, str, str]:
    """A profile document with its overrides applied, and its text and source saying so.

    Returns:
        The document (`apply_overrides`), the text with the overrides appended as a comment
        (so that the profile's ``sha256`` covers them), and the source naming them.
    """
    doc = apply_overrides(doc, overrides, source)
    ordered = sorted(overrides.items())
    listed = ", ".join(f"{k}={_dump_value(v)}" for k, v in ordered)
    text = f"{text}\n# overrides: {listed}\n"
    shown = ", ".join(f"{clip(k, 80)}={_dump_value(v, 80)}" for k, v in ordered)
    return doc, text, f"{source} with {shown}"


def pin_parameters(
    skills: dict[str, SkillSpec], doc: object, overrides: Mapping[str, object]
) -> None:
    """Mark the skill parameters an override sets as pinned, in ``skills``.

    A skill parameter set by an override is a what-if: it wins over the recording's
    skill_start values, which otherwise win over the profile's params.
    """
    if not isinstance(doc, Mapping):
        return
    for path in overrides:
        try:
            keys = resolve_override_path(doc, path)
        except ConfigError:  # a list value set whole (applied already): not a parameter
            continue
        if len(keys) == 4 and keys[0] == "skills" and keys[2] == "params":
            spec = skills[keys[1]]
            skills[keys[1]] = replace(spec, pinned=spec.pinned | {keys[3]})
