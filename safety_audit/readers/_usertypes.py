"""Message definitions the user gives (``--types``, a profile's ``types:``), read bounded.

A ROS 2 sqlite3 bag from Humble or earlier carries no message definitions: its standard types
come from rosbags' type store of its distribution, and a robot's own types only from the
definitions the user gives. They are found the way rosbags' type tools find them
(``rosbags.typesys``'s ``get_types_from_path``): every ``.msg`` and ``.idl`` file under a
folder, a ``.msg`` named by its place (``PKG/msg/Name.msg`` is ``PKG/msg/Name``, and so is
``PKG/Name.msg``), an ``.idl`` by the modules it declares, a folder holding ``.rosbags_ignore``
skipped. So a folder of ``.msg`` files, a ROS workspace's ``share/`` tree and an ``install/``
prefix all work. An ``.idl`` beside a ``.msg`` of the same name (``share/`` holds both) is the
same type generated again, and is not read.

The files are untrusted input, read within bounds: at most :data:`MAX_FILES` definition files
of at most :data:`MAX_FILE_BYTES` each and :data:`MAX_TOTAL_BYTES` in all, types of at most
:data:`MAX_FIELDS` fields, :data:`MAX_ENTRIES` directory entries visited, folders no deeper
than :data:`MAX_DEPTH`, and no symbolic link followed out of the folder given (a linked folder
is never followed). A file that does not parse, a type used but defined nowhere,
two files of one folder defining one type differently: each is one
:class:`~safety_audit.errors.ConfigError` line naming the file and the cause. Across the paths
given, a later path's definition of a type wins (as a ROS overlay does).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import stat
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import cache, lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from safety_audit.errors import ConfigError, one_line

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict

__all__ = [
    "MAX_DEPTH",
    "MAX_ENTRIES",
    "MAX_FIELDS",
    "MAX_FILES",
    "MAX_FILE_BYTES",
    "MAX_TOTAL_BYTES",
    "TypesArg",
    "UserTypes",
    "field_difference",
    "load_types",
    "merge",
    "references",
    "resolve_types",
]

MAX_FILES = 5000
"""The most ``.msg``/``.idl`` files read under one path (a whole ROS distribution's ``share/``
holds about 3,000; a robot's own packages a few dozen)."""
MAX_FILE_BYTES = 256 << 10
"""The largest definition file read (256 KiB; a real one is a few KiB, rosbags parses about
5 s a MiB)."""
MAX_TOTAL_BYTES = 16 << 20
"""The most bytes of definitions read under one path (16 MiB; a whole distribution's
``share/`` holds a few)."""
MAX_FIELDS = 1000
"""The most fields of one message type (a real one has tens; rosbags takes about a second to
generate the code of a thousand, a minute for sixty thousand)."""
MAX_ENTRIES = 200_000
"""The most directory entries (files and folders) visited under one path."""
MAX_DEPTH = 16
"""The deepest folder searched below the path given (``install/PKG/share/PKG/msg`` is 5)."""

_CAUSE_CHARS = 200
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_SUFFIXES = (".msg", ".idl")
_IGNORE_MARK = ".rosbags_ignore"
_PREPROCESSOR = re.compile(r"^[ \t]*#[^\n]*$", re.MULTILINE)


@dataclass(frozen=True, slots=True, eq=False)
class UserTypes:
    """Message definitions given by the user, parsed.

    Attributes:
        definitions: Type name (``pkg/msg/Name``) to its rosbags definition (constants,
            fields), as ``Typestore.register`` takes them.
        files: Type name to the file that defined it (as given, for messages).
        digest: SHA-256 of the definitions' fields (what decoding depends on; not the files'
            comments, layout or constants): what a cache key holds, so that a reading is never
            reused under other definitions.
    """

    definitions: Mapping[str, Any]
    files: Mapping[str, str]
    digest: str

    def __len__(self) -> int:
        return len(self.definitions)

    def file_of(self, name: str) -> str:
        """The file that defined ``name`` ('' when none did)."""
        return self.files.get(name, "")


TypesArg: TypeAlias = "UserTypes | Path | str | Iterable[Path | str] | None"
"""What ``types=`` takes: parsed definitions, one path, several paths, or None."""


def _make(definitions: Mapping[str, Any], files: Mapping[str, str]) -> UserTypes:
    ordered = dict(sorted(definitions.items()))
    shape = [(name, _normalised(definition)) for name, definition in ordered.items()]
    digest = hashlib.sha256(repr(shape).encode("utf-8")).hexdigest()
    return UserTypes(ordered, {k: files[k] for k in ordered}, digest)


def _normalised(definition: Any) -> list[tuple[str, object]]:
    """A definition's fields as rosbags compares them (constants and comments do not count)."""
    return [(str(name).lower(), desc) for name, desc in definition[1]]


def field_difference(
    ours: Any, theirs: Any, *, first: str = "the first", second: str = "the second"
) -> str | None:
    """How two definitions of one type differ in their fields (None: they do not).

    Args:
        ours: A rosbags definition (constants, fields).
        theirs: Another.
        first: What ``ours`` is, for the phrase.
        second: What ``theirs`` is.

    Returns:
        The first difference, as one short phrase, or None.
    """
    a, b = _normalised(ours), _normalised(theirs)
    if a == b:
        return None
    for i, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return f"field {i + 1} is {_show(x)} in {first}, {_show(y)} in {second}"
    return f"{first} has {len(a)} fields, {second} {len(b)}"


def _show(field: tuple[str, object]) -> str:
    name, desc = field
    return f"{_type_text(desc)} {name}"


def _type_text(desc: object) -> str:
    """A rosbags field description as a short type text (``float64``, ``pkg/msg/T[]``)."""
    if not isinstance(desc, tuple) or len(desc) != 2:
        return repr(desc)
    kind, rest = desc
    code = getattr(kind, "value", kind)
    if code == 1 and isinstance(rest, tuple):  # BASE: (name, bound)
        return str(rest[0])
    if code == 2:  # NAME
        return str(rest)
    if code in (3, 4) and isinstance(rest, tuple):  # ARRAY (inner, n), SEQUENCE (inner, bound)
        inner, size = rest
        return f"{_type_text(inner)}[{size if code == 3 else ''}]"
    return repr(desc)


def references(definition: Any) -> Iterator[str]:
    """The type names a definition's fields use (nested messages)."""
    for _, desc in definition[1]:
        yield from _names_in(desc)


def _names_in(desc: object) -> Iterator[str]:
    if not isinstance(desc, tuple) or len(desc) != 2:
        return
    kind, rest = desc
    code = getattr(kind, "value", kind)
    if code == 2 and isinstance(rest, str):
        yield rest
    elif code in (3, 4) and isinstance(rest, tuple):
        yield from _names_in(rest[0])


# --- finding and parsing the files ------------------------------------------------------------


@dataclass(slots=True)
class _Walk:
    origin: str
    root: Path
    entries: int = 0
    found: int = 0
    too_deep: int = 0
    links_out: int = 0


def _fail(origin: str, where: Path | str, cause: str) -> ConfigError:
    return ConfigError(one_line(f"{origin} {where}: {cause}", 600))


def _inside(real: str, root: str) -> bool:
    try:
        return os.path.commonpath([real, root]) == root
    except ValueError:
        return False


def _definition_files(walk: _Walk) -> list[Path]:
    """Every definition file under the walk's root, in a stable order, within the bounds."""
    root = walk.root
    if root.is_file():
        if root.suffix not in _SUFFIXES:
            raise _fail(walk.origin, root, "not a .msg or .idl file, nor a folder")
        return [root]
    out: list[Path] = []
    real_root = os.path.realpath(root)
    stack: list[tuple[Path, int]] = [(root, 0)]
    while stack:
        folder, depth = stack.pop()
        try:
            with os.scandir(folder) as it:
                entries = sorted(it, key=lambda e: e.name)
        except OSError as err:
            raise _fail(walk.origin, folder, f"cannot list: {err.strerror or err}") from None
        if any(e.name == _IGNORE_MARK for e in entries):
            continue
        walk.entries += len(entries)
        if walk.entries > MAX_ENTRIES:
            raise _fail(
                walk.origin,
                root,
                f"more than {MAX_ENTRIES} files and folders to search; give the share/ folders "
                "of your own message packages",
            )
        stems = {e.name[:-4] for e in entries if e.name.endswith(".msg")}
        below: list[tuple[Path, int]] = []
        for entry in entries:
            path = Path(entry.path)
            if entry.name.startswith("."):
                continue
            try:
                link = entry.is_symlink()
                mode = os.stat(entry.path).st_mode if link else entry.stat().st_mode
            except OSError:
                continue  # a dangling link, or a file gone since the listing
            if stat.S_ISDIR(mode):
                if link:
                    walk.links_out += 1  # a linked folder is never followed (loops, escapes)
                elif depth + 1 > MAX_DEPTH:
                    walk.too_deep += 1
                else:
                    below.append((path, depth + 1))
                continue
            if not stat.S_ISREG(mode) or path.suffix not in _SUFFIXES:
                continue
            if path.suffix == ".idl" and path.stem in stems:
                continue  # the .msg beside it is its source
            if link and not _inside(os.path.realpath(entry.path), real_root):
                walk.links_out += 1
                continue
            out.append(path)
            walk.found += 1
            if walk.found > MAX_FILES:
                raise _fail(
                    walk.origin,
                    root,
                    f"more than {MAX_FILES} .msg/.idl files; give the share/ folders of your "
                    "own message packages (the standard types are built in)",
                )
        stack.extend(reversed(below))
    return out


def _read(origin: str, path: Path) -> str:
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
    except OSError as err:
        raise _fail(origin, path, f"cannot read: {err.strerror or err}") from None
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise _fail(origin, path, "not a regular file")
        data = fh.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise _fail(origin, path, f"over {MAX_FILE_BYTES >> 10} KiB, not a message definition file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise _fail(origin, path, f"not UTF-8 text (byte {err.start})") from None


def _msg_name(path: Path) -> str | None:
    """``PKG/msg/Name`` for ``PKG/msg/Name.msg`` (or ``PKG/Name.msg``); None if not names."""
    folder = path.parent
    package = folder.parent.name if folder.name == "msg" else folder.name
    stem = path.stem
    if _NAME.match(package) is None or _NAME.match(stem) is None:
        return None
    return f"{package}/msg/{stem}"


@lru_cache(maxsize=8192)
def _parse_text(kind: str, name: str, text: str) -> Typesdict:
    """Rosbags' parse of one file's text (cached: a warm batch worker parses each once)."""
    if kind == ".msg":
        return get_types_from_msg(text, name)
    # rosidl writes #include lines, which rosbags' IDL parser does not take: the types they
    # name are found by name, as the other definitions given or a standard store's.
    return get_types_from_idl(_PREPROCESSOR.sub("", text))


def _parse_file(origin: str, path: Path) -> Typesdict:
    text = _read(origin, path)
    name = ""
    if path.suffix == ".msg":
        found = _msg_name(path)
        if found is None:
            raise _fail(
                origin,
                path,
                "its folder and name are not a ROS package and message name (PKG/msg/Name.msg, "
                "letters, digits and _ only)",
            )
        name = found
    try:
        types = _parse_text(path.suffix, name, text)
    except RecursionError:
        raise _fail(origin, path, "cannot parse: nested too deeply") from None
    except Exception as err:  # rosbags raises assorted exceptions on malformed text
        raise _fail(origin, path, f"cannot parse: {one_line(err, _CAUSE_CHARS)}") from None
    if not types:
        raise _fail(origin, path, "defines no message type")
    for typename, definition in types.items():
        parts = typename.split("/")
        if len(parts) != 3 or not all(_NAME.match(p) for p in parts):
            raise _fail(origin, path, f"defines {typename[:80]!r}, not a pkg/msg/Name type name")
        if len(definition[1]) > MAX_FIELDS:
            raise _fail(
                origin,
                path,
                f"{typename} has {len(definition[1])} fields, over the {MAX_FIELDS} of any real "
                "message",
            )
    return types


def _load_one(origin: str, root: Path) -> tuple[dict[str, Any], dict[str, str]]:
    if not root.exists():
        raise _fail(origin, root, "no such file or folder")
    walk = _Walk(origin, root)
    files = _definition_files(walk)
    if not files:
        notes = []
        if walk.links_out:
            notes.append(
                f"{walk.links_out} symbolic link(s) leading out of it not followed (a "
                "--symlink-install workspace: give its src/ folder)"
            )
        if walk.too_deep:
            notes.append(f"{walk.too_deep} folder(s) deeper than {MAX_DEPTH} levels not searched")
        extra = f" ({'; '.join(notes)})" if notes else ""
        raise _fail(origin, root, f"no .msg or .idl file found{extra}")
    definitions: dict[str, Any] = {}
    where: dict[str, str] = {}
    total = 0
    for path in files:
        with contextlib.suppress(OSError):  # _read says why it cannot be read
            total += path.stat().st_size
        if total > MAX_TOTAL_BYTES:
            raise _fail(
                origin,
                root,
                f"over {MAX_TOTAL_BYTES >> 20} MiB of .msg/.idl files; give the share/ folders "
                "of your own message packages (the standard types are built in)",
            )
        for typename, definition in _parse_file(origin, path).items():
            if typename in definitions:
                differs = field_difference(
                    definitions[typename], definition, first=where[typename], second="this file"
                )
                if differs is not None:
                    raise _fail(
                        origin,
                        path,
                        f"defines {typename} unlike {where[typename]} ({differs})",
                    )
                continue
            definitions[typename] = definition
            where[typename] = str(path)
    return definitions, where


_STANDARD_STORES = (Stores.ROS2_HUMBLE, Stores.LATEST, Stores.ROS1_NOETIC)
"""Where a type a given definition uses may be defined (Humble first: a Humble bag loads it
anyway; each store takes about 0.2 s to load, so the others only when Humble lacks a type)."""


@cache
def _store_names(store: Stores) -> frozenset[str]:
    return frozenset(get_typestore(store).fielddefs)


def _standard(name: str) -> bool:
    """Whether ``name`` is a type of a rosbags standard store."""
    return any(name in _store_names(store) for store in _STANDARD_STORES)


def _check_references(
    origin: str, definitions: Mapping[str, Any], files: Mapping[str, str]
) -> None:
    for typename, definition in definitions.items():
        for used in references(definition):
            if used not in definitions and not _standard(used):
                raise _fail(
                    origin,
                    files[typename],
                    f"{typename} uses {used}, which is neither defined in the files given nor "
                    "a standard ROS message type (a misspelt type?)",
                )
    cycle = _cycle(definitions)
    if cycle:
        path = " -> ".join(cycle)
        raise _fail(origin, files[cycle[0]], f"{cycle[0]} contains itself ({path}); ROS refuses it")


def _cycle(definitions: Mapping[str, Any]) -> list[str]:
    """A chain of types that contains its own first type (empty: none does)."""
    done: set[str] = set()
    for start in definitions:
        if start in done:
            continue
        chain: list[str] = []
        on_chain: set[str] = set()
        stack: list[tuple[str, Iterator[str]]] = [(start, references(definitions[start]))]
        chain.append(start)
        on_chain.add(start)
        while stack:
            name, uses = stack[-1]
            step = next((u for u in uses if u in definitions and u not in done), None)
            if step is None:
                stack.pop()
                chain.pop()
                on_chain.discard(name)
                done.add(name)
                continue
            if step in on_chain:
                return [*chain[chain.index(step) :], step]
            stack.append((step, references(definitions[step])))
            chain.append(step)
            on_chain.add(step)
    return []


def load_types(paths: Iterable[Path | str], *, origin: str = "--types") -> UserTypes | None:
    """Read the message definitions under ``paths``; a later path's definition of a type wins.

    Args:
        paths: Folders (of ``.msg``/``.idl`` files, a ``share/`` tree, an ``install/``
            prefix) or single ``.msg``/``.idl`` files.
        origin: What gave them, for messages (``--types``, ``profile types:``).

    Returns:
        The definitions; None when ``paths`` is empty.

    Raises:
        ConfigError: A path that does not exist or holds no definition, a bound exceeded, a
            file that cannot be read or parsed, a type used but defined nowhere, or one folder
            defining a type twice, differently (one line naming the file and the cause).
    """
    roots = [Path(p) for p in paths]
    if not roots:
        return None
    definitions: dict[str, Any] = {}
    files: dict[str, str] = {}
    for root in roots:
        found, where = _load_one(origin, root)
        definitions.update(found)
        files.update(where)
    _check_references(origin, definitions, files)
    return _make(definitions, files)


def merge(first: UserTypes | None, second: UserTypes | None) -> UserTypes | None:
    """Two sets of definitions as one; ``second`` wins where both define a type."""
    if first is None or not first.definitions:
        return second
    if second is None or not second.definitions:
        return first
    return _make({**first.definitions, **second.definitions}, {**first.files, **second.files})


def _as_paths(types: object) -> Sequence[Path | str]:
    if isinstance(types, Path | str):
        return [types]
    if isinstance(types, Iterable):
        out = list(types)
        for item in out:
            if not isinstance(item, Path | str):
                msg = f"types: {item!r} is not a path"
                raise ConfigError(msg)
        return out
    msg = f"types: expected a path, paths or UserTypes, got {type(types).__name__}"
    raise ConfigError(msg)


def resolve_types(profile_types: Sequence[Path], types: object = None) -> UserTypes | None:
    """The definitions in force: the profile's ``types:``, then ``types`` (which win).

    Args:
        profile_types: The profile's ``types:`` paths (already resolved against its file).
        types: ``UserTypes``, a path, paths, or None.

    Raises:
        ConfigError: As :func:`load_types`.
    """
    own = load_types(profile_types, origin="profile types:") if profile_types else None
    if types is None:
        return own
    given = types if isinstance(types, UserTypes) else load_types(_as_paths(types))
    return merge(own, given)
