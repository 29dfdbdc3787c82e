"""Strict reading of a scenario file: every key known, every value checked, errors by key path.

Numbers are read by the product's one number reader (`safety_audit.yamlio.read_number`), as
profiles are: NaN and infinities are refused with the key path.
"""

from __future__ import annotations

from collections.abc import Mapping

from safety_audit.errors import ConfigError
from safety_audit.yamlio import clip, read_integer, read_number, shorten

__all__ = ["Node"]


class Node:
    """A YAML value with its key path, so that every error can say where it is.

    Args:
        value: The value as `safety_audit.yamlio.load_yaml` gave it.
        path: Its key path (``faults[2].duration_s``); empty for the document.
        source: The file or package resource it came from.
    """

    __slots__ = ("path", "source", "value")

    def __init__(self, value: object, path: str, source: str) -> None:
        self.value = value
        self.path = path
        self.source = source

    def error(self, problem: str) -> ConfigError:
        """Return a :class:`ConfigError` about this value."""
        return ConfigError(f"{self.source}: {self.path or 'the scenario'} {problem}")

    def fail(self, expected: str) -> ConfigError:
        """Return a :class:`ConfigError` saying what this value must be."""
        return self.error(f"must be {expected}, got {shorten(self.value)}")

    def fields(
        self, required: tuple[str, ...] = (), optional: tuple[str, ...] = ()
    ) -> dict[str, Node]:
        """Return the children of a mapping, rejecting unknown and missing keys."""
        if not isinstance(self.value, Mapping):
            raise self.fail("a mapping")
        known = (*required, *optional)
        for key in self.value:
            if key not in known:
                allowed = ", ".join(sorted(known)) or "none"
                where = self._sub(str(key) if isinstance(key, str) else shorten(key))
                msg = f"{self.source}: unknown key {where} (allowed here: {allowed})"
                raise ConfigError(msg)
        for key in required:
            if key not in self.value:
                raise ConfigError(f"{self.source}: missing key {self._sub(key)}")
        return {key: Node(self.value[key], self._sub(key), self.source) for key in self.value}

    def items(self) -> list[Node]:
        """Return the elements of a list."""
        if not isinstance(self.value, list):
            raise self.fail("a list")
        return [Node(v, f"{self.path}[{i}]", self.source) for i, v in enumerate(self.value)]

    def string(self) -> str:
        """Return a non-empty string."""
        if not isinstance(self.value, str) or not self.value.strip():
            raise self.fail("a non-empty string")
        return self.value

    def number(
        self,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        positive: bool = False,
    ) -> float:
        """Return a finite number within the given bounds (inclusive)."""
        where = self.path or "the scenario"
        try:
            return read_number(
                self.value, where, minimum=minimum, maximum=maximum, positive=positive
            )
        except ConfigError as err:
            raise ConfigError(f"{self.source}: {err}") from None

    def integer(self, *, minimum: int = 0) -> int:
        """Return an integer >= ``minimum`` of at most `yamlio.MAX_INT_DIGITS` digits."""
        try:
            return read_integer(self.value, self.path or "the scenario", minimum=minimum)
        except ConfigError as err:
            raise ConfigError(f"{self.source}: {err}") from None

    def boolean(self) -> bool:
        """Return true or false."""
        if not isinstance(self.value, bool):
            raise self.fail("true or false")
        return self.value

    def choice(self, *options: str) -> str:
        """Return one of ``options``."""
        if not isinstance(self.value, str) or self.value not in options:
            raise self.fail("one of " + ", ".join(options))
        return self.value

    def is_null(self) -> bool:
        """Whether the value is YAML null."""
        return self.value is None

    def _sub(self, key: str) -> str:
        key = clip(key, 80)  # a key too long to show is cut (messages only)
        return f"{self.path}.{key}" if self.path else key
