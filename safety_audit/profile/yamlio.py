"""The one YAML reader and the one number reader for everything a user gives the product.

Profiles, ``--set`` values, overrides files, ``--sweep`` values and simulator scenarios are all
read here, with the same limits, so that no input can take the machine down or slip a number
past a check that it cannot hold:

- a file is read up to `MAX_FILE_BYTES` and must be UTF-8 text;
- a mapping may not repeat a key (the error names the key and both lines);
- aliases may not expand the document beyond `MAX_NODES` nodes (a "billion laughs" is refused
  before anything walks it) and may not refer to themselves;
- collections may not nest deeper than `MAX_DEPTH`;
- an integer may not have more than `MAX_INT_DIGITS` digits;
- a number must be finite: NaN and infinities are refused whether written ``.nan``, ``.inf``,
  ``inf`` or ``1e400``, with the key path (``supervisor.zcrit must be a finite number, got
  .nan``).

A document's structure is read by `Node`, the one typed reader of a YAML value by key path
(mappings with unknown-key rejection, lists, strings, booleans, choices, and numbers through
`read_number` and `read_integer`), for profiles and scenarios alike.

Every message shows a value cut to at most `MAX_SHOWN` characters (`shorten`). As YAML 1.2
does, ``1e3`` (an exponent without a decimal point) is read as the number 1000.0, not the
string YAML 1.1 makes of it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Hashable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NoReturn, Protocol

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.events import Event
from yaml.nodes import CollectionNode, MappingNode, ScalarNode, SequenceNode
from yaml.nodes import Node as _YamlNode
from yaml.parser import Parser
from yaml.reader import Reader
from yaml.resolver import Resolver
from yaml.scanner import Scanner

from safety_audit.errors import ConfigError, SafetyAuditError

__all__ = [
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "MAX_INT_DIGITS",
    "MAX_NODES",
    "MAX_SHOWN",
    "Issue",
    "Node",
    "NodeError",
    "YamlError",
    "clip",
    "load_yaml",
    "read_integer",
    "read_number",
    "read_text",
    "shorten",
]

MAX_FILE_BYTES = 1024 * 1024
"""The largest YAML file read. [bytes]"""
MAX_NODES = 100_000
"""The most nodes a document may have once its aliases are expanded."""
MAX_DEPTH = 100
"""The deepest nesting of collections in a document."""
MAX_INT_DIGITS = 30
"""The most digits of an integer (a float holds about 17 significant digits)."""
MAX_SHOWN = 200
"""The most characters of a value an error message shows."""

_NON_FINITE = {math.inf: ".inf", -math.inf: "-.inf"}


def shorten(value: object, limit: int = MAX_SHOWN) -> str:
    """A value as an error message shows it: its ``repr``, at most ``limit`` characters.

    Nested values are walked only as far as the limit needs, so a huge list costs no more than
    a short one; non-finite floats are spelled as YAML spells them (``.nan``, ``-.inf``).

    Args:
        value: Any value.
        limit: The most characters returned. [characters]
    """
    if isinstance(value, float) and not math.isfinite(value):
        return ".nan" if math.isnan(value) else _NON_FINITE[value]
    text = _bounded_repr(value, limit + 1)
    return text if len(text) <= limit else text[: max(limit - 3, 0)] + "..."


def clip(text: str, limit: int = MAX_SHOWN) -> str:
    """A text cut to at most ``limit`` characters, ``...`` marking the cut (a key, a path).

    Args:
        text: The text.
        limit: The most characters returned. [characters]
    """
    return text if len(text) <= limit else text[: max(limit - 3, 0)] + "..."


def _bounded_repr(value: object, budget: int) -> str:
    """``repr(value)``, stopping once ``budget`` characters are written."""
    if isinstance(value, bool) or value is None:
        return repr(value)
    if isinstance(value, int):
        if value.bit_length() > 3 * MAX_SHOWN:  # str() of a huge int is slow, or refused
            return f"<an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits>"
        return repr(value)
    if isinstance(value, str | bytes):
        return repr(value[:budget]) if len(value) > budget else repr(value)
    if isinstance(value, list | tuple | dict | set | frozenset):
        return _bounded_collection(value, budget)
    try:
        text = repr(value)
    except Exception:  # a value whose repr fails is still shown
        text = f"<{type(value).__name__}>"
    return text[:budget]


def _bounded_collection(
    value: list[object]
    | tuple[object, ...]
    | dict[object, object]
    | set[object]
    | frozenset[object],
    budget: int,
) -> str:
    brackets = {list: "[]", tuple: "()"}.get(type(value), "{}")
    entries: Iterator[tuple[object, ...]] = (
        iter(value.items()) if isinstance(value, dict) else ((v,) for v in value)
    )
    parts: list[str] = [brackets[0]]
    used = 1
    for i, entry in enumerate(entries):
        if used >= budget:
            parts.append(", ...")
            break
        text = (", " if i else "") + ": ".join(_bounded_repr(e, budget - used) for e in entry)
        parts.append(text)
        used += len(text)
    parts.append(brackets[1])
    return "".join(parts)


class YamlError(ConfigError):
    """A YAML document that cannot be read: not YAML, or beyond one of the limits.

    Attributes:
        source: Where the document came from (a file, ``--set``...).
        problem: What is wrong, without the source (``duplicate key name: lines 1 and 3``).
    """

    def __init__(self, source: str, problem: str) -> None:
        self.source = source
        self.problem = problem
        super().__init__(f"{source}: {problem}" if source else problem)


class _Mark(Protocol):
    """Where in a document: PyYAML's and libyaml's marks alike."""

    line: int
    column: int


class _Refused(yaml.YAMLError):
    """Raised inside the loader; `load_yaml` turns it into a `YamlError`."""

    def __init__(self, problem: str, mark: _Mark | None = None) -> None:
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        super().__init__(problem + where)


_INT_PREFIX = re.compile(r"^[-+]?(0b|0x|0o|0)?")


class _Limits(Composer, SafeConstructor, Resolver):
    """PyYAML's safe composer and constructor with the limits of this module.

    The parser under them is libyaml's where PyYAML has it (four times faster than PyYAML's
    own, which matters for a document of `MAX_NODES` nodes), else PyYAML's.
    """

    def _start(self) -> None:
        Composer.__init__(self)
        SafeConstructor.__init__(self)
        Resolver.__init__(self)
        self._depth = 0
        self._nodes = 0
        self._root: _YamlNode | None = None

    if TYPE_CHECKING:  # the parser under the limits gives these

        def peek_event(self) -> Event: ...
        def dispose(self) -> None: ...

    # --- nesting: bounded before the composer recurses ------------------------------------

    def compose_node(self, parent: _YamlNode | None, index: int) -> _YamlNode | None:
        self._depth += 1
        try:
            self._nodes += 1  # every node written, before any alias is expanded
            if self._depth > MAX_DEPTH or self._nodes > MAX_NODES:
                mark = self.peek_event().start_mark
                problem = (
                    f"nested deeper than {MAX_DEPTH} levels"
                    if self._depth > MAX_DEPTH
                    else f"more than {MAX_NODES} nodes"
                )
                raise _Refused(problem, mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    # --- aliases: the expanded size, before anything is constructed ------------------------

    def get_single_node(self) -> _YamlNode | None:
        node = super().get_single_node()
        if node is not None:
            _expanded_size(node)
        self._root = node
        return node

    def _at(self, node: _YamlNode) -> str:
        """``key.path: `` of a node, for a message; empty when it is the document itself."""
        path = _path_to(self._root, node) if self._root is not None else ""
        return f"{path}: " if path else ""

    # --- mappings: no key twice -------------------------------------------------------------

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Hashable, Any]:
        if isinstance(node, MappingNode):
            seen: dict[object, _YamlNode] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # merged keys may be overridden: that is what a merge is for
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:
                    continue  # an unhashable key: the base constructor says so
                if first is not key_node:
                    was, now = first.start_mark, key_node.start_mark
                    where = (
                        f"lines {was.line + 1} and {now.line + 1}"
                        if was.line != now.line
                        else f"line {now.line + 1}, columns {was.column + 1} and {now.column + 1}"
                    )
                    problem = f"{self._at(node)}duplicate key {shorten(key)} at {where}"
                    raise _Refused(problem)
        return super().construct_mapping(node, deep=deep)

    # --- integers: bounded digits ------------------------------------------------------------

    def construct_yaml_int(self, node: ScalarNode) -> int:
        raw = str(node.value).replace("_", "")
        digits = len(_INT_PREFIX.sub("", raw).replace(":", ""))
        if digits > MAX_INT_DIGITS:
            problem = (
                f"an integer of {digits} digits (at most {MAX_INT_DIGITS}): {shorten(raw, 40)}"
            )
            raise _Refused(self._at(node) + problem, node.start_mark)
        return super().construct_yaml_int(node)


_Limits.add_constructor("tag:yaml.org,2002:int", _Limits.construct_yaml_int)  # type: ignore[type-var]
# YAML 1.2 reads 1e3 as a number; YAML 1.1 (PyYAML) as the string "1e3".
_Limits.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


class _PureLoader(Reader, Scanner, Parser, _Limits):
    """The limits over PyYAML's own reader, scanner and parser."""

    def __init__(self, stream: str) -> None:
        Reader.__init__(self, stream)
        Scanner.__init__(self)
        Parser.__init__(self)
        self._start()

    def fetch_flow_collection_start(self, token_class: type[yaml.Token]) -> None:
        # The scanner reads ahead; a long run of [ or { must stop here, not in the composer.
        if self.flow_level >= MAX_DEPTH:
            raise _Refused(f"nested deeper than {MAX_DEPTH} levels", self.get_mark())
        super().fetch_flow_collection_start(token_class)


_Loader: Callable[[str], _Limits] = _PureLoader
try:
    from yaml._yaml import CParser

    class _FastLoader(_Limits, CParser):
        """The limits over libyaml's parser (the composer above it is this module's)."""

        def __init__(self, stream: str) -> None:
            CParser.__init__(self, stream)
            self._start()

    _Loader = _FastLoader
except ImportError:  # PyYAML without libyaml
    pass


def _path_to(root: _YamlNode, target: _YamlNode) -> str:
    """The key path of ``target`` in the document (``supervisor.zcrit``, ``tasks[0]``).

    A mapping's key is shown as the path of the mapping (a key has no path of its own). Each
    node is visited once; `_expanded_size` has bounded the document already.
    """
    stack: list[tuple[_YamlNode, str]] = [(root, "")]
    seen: set[int] = set()
    while stack:
        node, path = stack.pop()
        if node is target:
            return path
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, MappingNode):
            for key, value in node.value:
                if key is target:
                    return path
                name = clip(str(key.value), 80) if isinstance(key, ScalarNode) else "?"
                stack.append((value, f"{path}.{name}" if path else name))
        elif isinstance(node, SequenceNode):
            stack.extend((v, f"{path}[{i}]") for i, v in enumerate(node.value))
    return ""


def _expanded_size(root: _YamlNode) -> None:
    """Refuse a document whose aliases expand it too far: a bomb, a cycle, or too deep.

    Each node is visited once (an alias is the node it names) and its expanded size and
    height kept, so a billion laughs is measured in microseconds and refused before anything
    walks it; the recursion is never deeper than `MAX_DEPTH`.

    Raises:
        _Refused: The expanded document has more than `MAX_NODES` nodes, is nested deeper than
            `MAX_DEPTH` levels, or an alias refers to a collection that contains it.
    """
    known: dict[int, tuple[int, int]] = {}  # id -> (expanded size, height)
    open_: set[int] = set()

    def measure(node: _YamlNode, depth: int) -> tuple[int, int]:
        key = id(node)
        if key in open_:
            raise _Refused("an alias refers to a collection that contains it", node.start_mark)
        if key not in known:
            size, height = 1, 0
            if isinstance(node, CollectionNode):
                open_.add(key)
                children: list[_YamlNode] = (
                    [n for pair in node.value for n in pair]
                    if isinstance(node, MappingNode)
                    else list(node.value)
                    if isinstance(node, SequenceNode)
                    else []
                )
                for child in children:
                    sub, below = measure(child, depth + 1)
                    size += sub
                    height = max(height, below + 1)
                    if size > MAX_NODES:
                        problem = f"aliases expand the document beyond {MAX_NODES} nodes"
                        raise _Refused(problem, node.start_mark)
                open_.discard(key)
            known[key] = (size, height)
        if depth + known[key][1] > MAX_DEPTH:
            raise _Refused(
                f"aliases nest the document deeper than {MAX_DEPTH} levels", node.start_mark
            )
        return known[key]

    measure(root, 0)


def load_yaml(text: str, source: str = "", *, error: type[SafetyAuditError] = ConfigError) -> Any:
    """Read one YAML document with the limits of this module.

    Args:
        text: The document.
        source: Where it came from, for messages (a file, ``--set supervisor.zcrit``).
        error: What a refused document raises: `YamlError` (a `ConfigError`) by default; a
            recording's metadata passes `LogReadError`.

    Returns:
        The value: a mapping, a list, a scalar, or None for an empty document.

    Raises:
        YamlError: The text is not YAML, or goes beyond a limit (``error`` when another class
            is given); the message names the line and shows at most `MAX_SHOWN` characters of
            any value.
    """
    if len(text) > MAX_FILE_BYTES:
        _raise(error, source, f"larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB")
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    except _Refused as err:
        _raise(error, source, str(err))
    except yaml.YAMLError as err:
        if "maximum nesting depth" in str(err):  # libyaml's own bound (1000), read ahead
            mark = getattr(err, "problem_mark", None)
            _raise(error, source, str(_Refused(f"nested deeper than {MAX_DEPTH} levels", mark)))
        _raise(error, source, f"not valid YAML: {_describe(err)}")
    except (RecursionError, MemoryError, ValueError, OverflowError) as err:
        # Defence in depth: the limits above should have stopped the document already.
        _raise(error, source, f"not valid YAML: {type(err).__name__}")
    finally:
        loader.dispose()


def _raise(error: type[SafetyAuditError], source: str, problem: str) -> NoReturn:
    if error is ConfigError or error is YamlError:
        raise YamlError(source, problem) from None
    raise error(f"{source}: {problem}" if source else problem) from None


def _describe(err: yaml.YAMLError) -> str:
    """PyYAML's error as one short line: what, and where (line and column)."""
    if not isinstance(err, yaml.MarkedYAMLError):
        return shorten(" ".join(str(err).split()), MAX_SHOWN)
    parts: list[str] = []
    if err.context:
        parts.append(shorten(" ".join(err.context.split()), MAX_SHOWN))
    if err.problem:
        parts.append(shorten(" ".join(err.problem.split()), MAX_SHOWN))
    text = ", ".join(parts) or "invalid"
    mark = err.problem_mark or err.context_mark
    if mark is not None:
        text += f" (line {mark.line + 1}, column {mark.column + 1})"
    return text


def read_text(path: Path | str, what: str = "file") -> str:
    """A user's YAML file as text, at most `MAX_FILE_BYTES` of UTF-8.

    Args:
        path: The file.
        what: What it is, for messages (``profile``, ``scenario``, ``overrides file``).

    Raises:
        YamlError: The file cannot be read, is larger than the limit, or is not UTF-8 text.
    """
    try:
        with Path(path).open("rb") as stream:
            data = stream.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise YamlError(str(path), f"cannot read {what}: {err.strerror or err}") from None
    if len(data) > MAX_FILE_BYTES:
        limit = MAX_FILE_BYTES // (1024 * 1024)
        raise YamlError(str(path), f"{what} is larger than {limit} MiB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        problem = f"{what} is not UTF-8 text (byte {err.start} is {data[err.start]:#04x})"
        raise YamlError(str(path), problem) from None


def read_number(
    value: object,
    where: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
) -> float:
    """A finite number within bounds (inclusive), or a `ConfigError` naming ``where``.

    Booleans are not numbers; NaN and infinities are refused however they are written
    (``.nan``, ``.inf``, the strings ``"inf"`` and ``"1e400"``, an integer too large for a
    float).

    Args:
        value: The value as YAML or the caller gave it.
        where: Its key path, as the message names it (``supervisor.zcrit``).
        minimum: The smallest value allowed.
        maximum: The largest value allowed.
        positive: Whether it must be > 0.

    Raises:
        ConfigError: ``{where} must be a finite number, got .nan`` and the like.
    """
    if isinstance(value, bool):
        raise _must(where, "a number", value)
    if isinstance(value, str):
        if _non_finite_text(value):
            raise _must(where, "a finite number", value)
        raise _must(where, "a number", value)
    if not isinstance(value, int | float):
        raise _must(where, "a number", value)
    try:
        number = float(value)
    except OverflowError:
        raise _must(where, "a finite number", value) from None
    if not math.isfinite(number):
        raise _must(where, "a finite number", value)
    if positive and not number > 0.0:
        raise _must(where, "a number > 0", value)
    if minimum is not None and number < minimum:
        raise _must(where, f"a number >= {minimum:g}", value)
    if maximum is not None and number > maximum:
        raise _must(where, f"a number <= {maximum:g}", value)
    return number


def read_integer(value: object, where: str, *, minimum: int = 0) -> int:
    """An integer >= ``minimum`` of at most `MAX_INT_DIGITS` digits, or a `ConfigError`.

    Raises:
        ConfigError: ``{where} must be an integer, got 1.5`` and the like.
    """
    if isinstance(value, bool) or not isinstance(value, int):
        raise _must(where, "an integer", value)
    if value.bit_length() > MAX_INT_DIGITS * 10 // 3 + 1:
        raise _must(where, f"an integer of at most {MAX_INT_DIGITS} digits", value)
    if value < minimum:
        raise _must(where, f"an integer >= {minimum}", value)
    return value


def _non_finite_text(text: str) -> bool:
    """Whether a string spells a number that is not finite (``inf``, ``.nan``, ``1e400``)."""
    spelled = text.strip().lower().replace("_", "")
    if len(spelled) > 400:
        return False
    if spelled.lstrip("+-") in {".inf", ".nan"}:
        return True
    try:
        return not math.isfinite(float(spelled))
    except ValueError:
        return False


def _must(where: str, expected: str, value: object) -> ConfigError:
    return ConfigError(f"{where} must be {expected}, got {shorten(value)}")


# --- typed access to a document ----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Issue:
    """One problem of a document, by key path (a profile's are `profile.ProfileIssue`).

    Attributes:
        path: Key path of the value at fault (``skills.goto.primitives.line.severity``,
            ``tasks[0].skills[1]``); empty for the document as a whole.
        message: What is wrong and what was expected, naming the path (``skills.goto.primitives
            .line.severity must be one of 0, 2, 6, got 3``).
        severity: ``error`` (the document is rejected) or ``warning`` (legal, probably not
            meant).
    """

    path: str
    message: str
    severity: Literal["error", "warning"] = "error"

    def __str__(self) -> str:
        return self.message


class NodeError(ConfigError):
    """Values a `Node` cannot use, with the issues that say why.

    Args:
        issues: What is wrong, by key path.
        source: The file the values came from; the message starts with it where given.
    """

    def __init__(self, issues: Sequence[Issue], source: str = "") -> None:
        self.issues = list(issues)
        text = "; ".join(i.message for i in self.issues) or "invalid value"
        super().__init__(f"{source}: {text}" if source else text)


class Node:
    """A YAML value with its key path, so that every error can say where it is.

    The one reader of a document's structure, for profiles and simulator scenarios alike:
    mappings with their unknown and missing keys, lists, strings, booleans, choices, and numbers
    read by `read_number` and `read_integer` (NaN and infinities refused with the key path).

    A strict node (no ``sink``) raises a `NodeError` at the first problem. A collecting node
    (a ``sink`` shared by the whole document) records the problems that need not stop the
    reading there (an unknown key) and goes on, so that one reading finds them all; a value it
    cannot use still raises, and the caller records that error and goes on with the next.

    Args:
        value: The value as `load_yaml` gave it.
        path: Its key path (``faults[2].duration_s``); empty for the document.
        source: The file or package resource it came from; a `NodeError`'s message starts
            with it.
        document: What messages call the document where the path is empty (``the profile``).
        sink: Where a collecting node records problems; None for a strict node.
    """

    __slots__ = ("collecting", "document", "path", "sink", "source", "value")

    def __init__(
        self,
        value: object,
        path: str = "",
        source: str = "",
        *,
        document: str = "the document",
        sink: list[Issue] | None = None,
    ) -> None:
        self.value = value
        self.path = path
        self.source = source
        self.document = document
        self.collecting = sink is not None
        self.sink: list[Issue] = [] if sink is None else sink

    @property
    def where(self) -> str:
        """The key path as messages name it."""
        return self.path or self.document

    def error(self, problem: str) -> NodeError:
        """Return a `NodeError` about this value: ``{where} {problem}``."""
        return NodeError([Issue(self.path, f"{self.where} {problem}")], self.source)

    def fail(self, expected: str) -> NodeError:
        """Return a `NodeError` saying what this value must be."""
        return self.error(f"must be {expected}, got {shorten(self.value)}")

    def child(self, key: str | int) -> Node:
        """Return the value at ``key`` of a mapping, or at index ``key`` of a list."""
        sub = f"{self.path}[{key}]" if isinstance(key, int) else _join(self.path, key)
        if isinstance(self.value, Mapping):
            return self._node(self.value[key], sub)
        if isinstance(self.value, list) and isinstance(key, int):
            return self._node(self.value[key], sub)
        raise self.fail("a mapping")

    def mapping(
        self,
        required: tuple[str, ...] = (),
        optional: tuple[str, ...] = (),
        *,
        abort_on_missing: bool = True,
    ) -> dict[str, Node]:
        """Return the known keys' values of a mapping.

        Unknown keys (and keys that are not strings) are problems; a missing required key too,
        and it stops here unless ``abort_on_missing`` is false. A collecting node records the
        problems that do not stop it and returns the known keys.

        Raises:
            NodeError: The value is not a mapping; a required key is missing; a strict node
                has an unknown key.
        """
        if not isinstance(self.value, Mapping):
            raise self.fail("a mapping")
        known = set(required) | set(optional)
        issues: list[Issue] = []
        for key in self.value:
            if not isinstance(key, str):
                issues.extend(self._node(key, self.path).fail("a mapping with string keys").issues)
            elif key not in known:
                where = _join(self.path, key)
                allowed = ", ".join(sorted(known)) or "none"
                issues.append(Issue(where, f"unknown key {where} (allowed here: {allowed})"))
        missing = [
            Issue(_join(self.path, key), f"missing key {_join(self.path, key)}")
            for key in required
            if key not in self.value
        ]
        if issues and not self.collecting:
            raise NodeError(issues[:1], self.source)
        if missing and (abort_on_missing or not self.collecting):
            raise NodeError([*issues, *missing] if self.collecting else missing[:1], self.source)
        self.sink.extend([*issues, *missing])
        return {key: self.child(key) for key in self.value if isinstance(key, str) and key in known}

    def free_mapping(self) -> dict[str, Node]:
        """Return the values of a mapping whose keys are names the document chooses."""
        if not isinstance(self.value, Mapping) or not all(isinstance(k, str) for k in self.value):
            raise self.fail("a mapping with string keys")
        return {key: self.child(key) for key in self.value}

    def items(self) -> list[Node]:
        """Return the elements of a list."""
        if not isinstance(self.value, list):
            raise self.fail("a list")
        return [self.child(i) for i in range(len(self.value))]

    def string(self) -> str:
        """Return a string that is not empty or blank."""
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
        """Return a finite number within the given bounds (inclusive), by `read_number`."""
        try:
            return read_number(
                self.value, self.where, minimum=minimum, maximum=maximum, positive=positive
            )
        except ConfigError as err:
            raise NodeError([Issue(self.path, str(err))], self.source) from None

    def integer(self, *, minimum: int = 0) -> int:
        """Return an integer >= ``minimum`` of at most `MAX_INT_DIGITS` digits."""
        try:
            return read_integer(self.value, self.where, minimum=minimum)
        except ConfigError as err:
            raise NodeError([Issue(self.path, str(err))], self.source) from None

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

    def _node(self, value: object, path: str) -> Node:
        sink = self.sink if self.collecting else None
        return Node(value, path, self.source, document=self.document, sink=sink)


def _join(path: str, key: str) -> str:
    """A key path one key deeper; a key too long to show is cut (messages only)."""
    key = clip(key, 80)
    return f"{path}.{key}" if path else key
