"""A rosbag2 ``metadata.yaml``, read as untrusted input: every field type-checked.

rosbags reads ``metadata.yaml`` trusting its types: ``ros_distro: true`` or a text message count
surface later as tracebacks. Here the document is parsed under bounds (file size, nesting depth,
the size of the document once its aliases are expanded: a billion-laughs document is refused
before anything walks it), then each field is checked against the type rosbag2 writes.

Two kinds of field are told apart:

- Fields the bag cannot be read without (``version``, ``storage_identifier``,
  ``relative_file_paths``, ``compression_format``/``compression_mode``, and each topic's
  ``name``, ``type`` and ``serialization_format``): a wrong type or value is a
  :class:`MetadataError`, one line naming the field and what it holds, and the bag is not
  assessed (exit 3).
- Fields that only describe the bag (``duration``, ``starting_time``, ``message_count``, each
  topic's ``message_count``, ``offered_qos_profiles`` and ``type_description_hash``, ``files``,
  ``custom_data``, ``ros_distro``): a wrong one is ignored, its value taken from the storage
  files instead (or, for ``ros_distro``, the default type store used), and a note says so; the
  reader turns each note into an integrity record.

Both the library path and the sqlite fast path read the metadata through :func:`read_metadata`,
so they agree on what a bag holds.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePath

import yaml

from safety_audit.errors import one_line

__all__ = [
    "MAX_METADATA_BYTES",
    "Bag2Metadata",
    "Bag2Topic",
    "MetadataError",
    "parse_bounded",
    "read_metadata",
]

MAX_METADATA_BYTES = 16 << 20
"""Largest ``metadata.yaml`` read (16 MiB): rosbag2 writes about 400 bytes per topic and file."""

_MAX_DEPTH = 32
"""Deepest nesting accepted: rosbag2 nests at most 6 levels (a QoS time inside a topic)."""

_MAX_NODES = 1_000_000
"""Most YAML nodes accepted once aliases are expanded (a 10,000-topic bag has about 200,000)."""

_MAX_VERSION = 9
_STORAGES = ("sqlite3", "mcap")
_INT64_MIN = -(2**63)
_INT64_MAX = 2**63 - 1
_SHOWN = 40
_ROOT = "rosbag2_bagfile_information"


class MetadataError(Exception):
    """``metadata.yaml`` cannot be read, or a field the bag cannot be read without is wrong."""


@dataclass(frozen=True, slots=True)
class Bag2Topic:
    """One entry of ``topics_with_message_count``.

    Attributes:
        name: Topic name.
        msgtype: Message type.
        serialization_format: ``cdr`` for every bag this package reads (the reader checks).
        offered_qos_profiles: As rosbags' ``parse_qos`` takes it (a YAML string or a list);
            ``""`` when absent or of a wrong type.
        digest: ``type_description_hash``; ``""`` when absent or of a wrong type.
        message_count: Its count; None when absent or of a wrong type.
    """

    name: str
    msgtype: str
    serialization_format: str
    offered_qos_profiles: str | list[object]
    digest: str
    message_count: int | None


@dataclass(frozen=True, slots=True)
class Bag2Metadata:
    """What ``metadata.yaml`` says, checked.

    Attributes:
        version: Metadata version (1 to 9).
        storage_identifier: ``sqlite3`` or ``mcap``.
        relative_file_paths: Storage file names, in split order (their folder part dropped).
        compression_format: ``zstd``, or None for an uncompressed bag.
        compression_mode: ``file``, ``message`` or None.
        topics: Its topics, in order.
        start_ns: ``starting_time``; None when absent or wrong. [ns]
        duration_ns: ``duration``; None when absent or wrong. [ns]
        message_count: ``message_count``; None when absent or wrong.
        ros_distro: ``ros_distro``; None when absent or wrong.
        notes: One line per descriptive field that was wrong and is ignored.
    """

    version: int
    storage_identifier: str
    relative_file_paths: tuple[str, ...]
    compression_format: str | None
    compression_mode: str | None
    topics: tuple[Bag2Topic, ...]
    start_ns: int | None
    duration_ns: int | None
    message_count: int | None
    ros_distro: str | None
    notes: tuple[str, ...]


def _shown(value: object) -> str:
    """Name a YAML value's type and show a bounded piece of it."""
    kinds = {
        type(None): "null",
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a mapping",
        bytes: "binary data",
    }
    kind = kinds.get(type(value), f"a {type(value).__name__}")
    if isinstance(value, (list, dict)):
        return f"{kind} of {len(value)} items"
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 64:
        return f"{kind} of {len(str(value))} digits"
    text = repr(value)
    if len(text) > _SHOWN:
        text = text[: _SHOWN - 3] + "..."
    return f"{kind} ({text})" if value is not None else kind


def parse_bounded(text: str) -> object:
    """Parse one YAML document under the depth and expanded-size bounds.

    Raises:
        MetadataError: Not YAML, nested too deep, or too large once aliases are expanded.
    """
    loader_class = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    try:
        depth = 0
        for event in yaml.parse(text, Loader=loader_class):
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                depth += 1
                if depth > _MAX_DEPTH:
                    msg = f"nested more than {_MAX_DEPTH} levels deep, as rosbag2 never writes"
                    raise MetadataError(msg)
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                depth -= 1
        loader = loader_class(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _check_size(node)
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except MetadataError:
        raise
    except yaml.YAMLError as err:
        raise MetadataError(f"not valid YAML ({one_line(err, 160)})") from None
    except ValueError as err:
        if "digits" in str(err):  # int() refuses a 5000-digit integer
            raise MetadataError("an integer is too long to read (over 4300 digits)") from None
        raise MetadataError(f"a value cannot be read ({one_line(err, 160)})") from None
    except (TypeError, OverflowError, RecursionError) as err:  # an unhashable key...
        raise MetadataError(f"a value cannot be read ({one_line(err, 160)})") from None


def _check_size(root: yaml.Node) -> None:
    """Refuse a document whose aliases expand it beyond ``_MAX_NODES`` nodes.

    Each node's expanded size is computed once (aliases share node objects), children first,
    without recursion.
    """
    sizes: dict[int, int] = {}
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        children: list[yaml.Node] = []
        if isinstance(node, yaml.SequenceNode):
            children = list(node.value)
        elif isinstance(node, yaml.MappingNode):
            children = [part for pair in node.value for part in pair]
        if not children_done:
            stack.append((node, True))
            stack.extend((child, False) for child in children if id(child) not in sizes)
            continue
        total = 1 + sum(sizes.get(id(child), 0) for child in children)
        if total > _MAX_NODES:
            msg = (
                f"expands to more than {_MAX_NODES} values through its aliases "
                "(a YAML bomb, not rosbag2 output)"
            )
            raise MetadataError(msg)
        sizes[id(node)] = total


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _in_int64(value: object) -> bool:
    return _is_int(value) and _INT64_MIN <= value <= _INT64_MAX  # type: ignore[operator]


class _Checker:
    """Field checks that either fail (needed fields) or note and ignore (descriptive ones)."""

    def __init__(self) -> None:
        self.notes: list[str] = []

    @staticmethod
    def fail(where: str, value: object, expected: str) -> MetadataError:
        return MetadataError(f"{where} must be {expected}, not {_shown(value)}")

    def note(self, where: str, value: object, expected: str, instead: str) -> None:
        self.notes.append(
            f"metadata.yaml: {where} should be {expected}, not {_shown(value)}; ignored, {instead}"
        )

    def text(self, info: dict[object, object], key: str, where: str) -> str:
        value = info.get(key)
        if not isinstance(value, str):
            raise self.fail(f"{where}.{key}" if where else key, value, "a string")
        return value

    def optional_int(
        self,
        value: object,
        where: str,
        *,
        low: int,
        instead: str,
    ) -> int | None:
        if value is None:
            return None
        if isinstance(value, int) and not isinstance(value, bool) and low <= value <= _INT64_MAX:
            return value
        bounds = "0" if low == 0 else f"{low}"
        self.note(where, value, f"an integer from {bounds} to 2^63-1", instead)
        return None

    def nested_int(
        self, info: dict[object, object], key: str, inner: str, *, low: int, instead: str
    ) -> int | None:
        if key not in info:
            return None
        value = info[key]
        if not isinstance(value, dict) or inner not in value:
            self.note(key, value, f"a mapping with {inner!r}", instead)
            return None
        found = value[inner]
        if found is None:
            self.note(f"{key}.{inner}", found, "an integer", instead)
            return None
        return self.optional_int(found, f"{key}.{inner}", low=low, instead=instead)


def read_metadata(folder: Path) -> Bag2Metadata:
    """Read and check the ``metadata.yaml`` of a rosbag2 directory.

    Args:
        folder: The bag directory.

    Returns:
        The checked metadata; its ``notes`` list each descriptive field that was ignored.

    Raises:
        MetadataError: The file cannot be read, is not bounded YAML, or a field needed to read
            the bag is missing or wrong (one line naming the field and what it holds).
    """
    path = folder / "metadata.yaml"
    try:
        with path.open("rb") as stream:
            raw = stream.read(MAX_METADATA_BYTES + 1)
    except OSError as err:
        raise MetadataError(f"metadata.yaml cannot be read ({err.strerror or err})") from None
    if len(raw) > MAX_METADATA_BYTES:
        msg = f"metadata.yaml is larger than {MAX_METADATA_BYTES} bytes, as no rosbag2 bag's is"
        raise MetadataError(msg)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise MetadataError(f"metadata.yaml is not UTF-8 text ({err.reason})") from None
    try:
        return _check(parse_bounded(text))
    except MetadataError as err:
        raise MetadataError(f"metadata.yaml: {err}") from None


def _check(document: object) -> Bag2Metadata:
    if not isinstance(document, dict) or _ROOT not in document:
        raise MetadataError(f"no {_ROOT!r} mapping at the top")
    info = document[_ROOT]
    if not isinstance(info, dict):
        raise _Checker.fail(_ROOT, info, "a mapping")
    check = _Checker()
    version = info.get("version")
    if not _is_int(version) or not 1 <= version <= _MAX_VERSION:  # type: ignore[operator]
        raise check.fail("version", version, f"an integer from 1 to {_MAX_VERSION}")
    assert isinstance(version, int)
    storage = info.get("storage_identifier")
    if storage not in _STORAGES:
        raise check.fail("storage_identifier", storage, "'sqlite3' or 'mcap'")
    assert isinstance(storage, str)
    files = info.get("relative_file_paths")
    if not isinstance(files, list) or not files:
        raise check.fail("relative_file_paths", files, "a list of file names")
    names: list[str] = []
    for i, name in enumerate(files):
        if not isinstance(name, str) or not PurePath(name).name or not name.isprintable():
            raise check.fail(f"relative_file_paths[{i}]", name, "a file name")
        if PurePath(name).name in names:  # its messages would be read twice
            raise MetadataError(f"relative_file_paths lists {PurePath(name).name!r} twice")
        names.append(PurePath(name).name)
    compression_format, compression_mode = _compression(info, check)
    topics = _topics(info, check)
    start_ns = check.nested_int(
        info,
        "starting_time",
        "nanoseconds_since_epoch",
        low=0,
        instead="the time span is taken from the storage files",
    )
    duration_ns = check.nested_int(
        info,
        "duration",
        "nanoseconds",
        low=0,
        instead="the time span is taken from the storage files",
    )
    count = check.optional_int(
        info.get("message_count"),
        "message_count",
        low=0,
        instead="the count is taken from the storage files",
    )
    if start_ns is not None and duration_ns is not None and start_ns + duration_ns > _INT64_MAX:
        check.notes.append(
            "metadata.yaml: starting_time plus duration is past 2^63-1 ns; ignored, the time "
            "span is taken from the storage files"
        )
        start_ns = duration_ns = None
    distro = info.get("ros_distro")
    if distro is not None and not (isinstance(distro, str) and distro.isprintable()):
        check.note(
            "ros_distro",
            distro,
            "a distribution name",
            "types without a stored definition decode as ROS 2 Humble's",
        )
        distro = None
    _descriptive(info, check)
    return Bag2Metadata(
        version=version,
        storage_identifier=storage,
        relative_file_paths=tuple(names),
        compression_format=compression_format,
        compression_mode=compression_mode,
        topics=tuple(topics),
        start_ns=start_ns if duration_ns is not None else None,
        duration_ns=duration_ns if start_ns is not None else None,
        message_count=count,
        ros_distro=distro if isinstance(distro, str) else None,
        notes=tuple(check.notes),
    )


def _compression(info: dict[object, object], check: _Checker) -> tuple[str | None, str | None]:
    fmt = info.get("compression_format")
    mode = info.get("compression_mode")
    if fmt is not None and not isinstance(fmt, str):
        raise check.fail("compression_format", fmt, "a string")
    if mode is not None and not isinstance(mode, str):
        raise check.fail("compression_mode", mode, "a string")
    mode = (mode or "").lower()
    if mode in ("", "none"):
        return (fmt or None), None
    if mode not in ("file", "message"):
        raise check.fail("compression_mode", mode, "'file', 'message' or 'none'")
    if fmt != "zstd":
        raise check.fail("compression_format", fmt, "'zstd' (the only format rosbag2 writes)")
    return fmt, mode


def _topics(info: dict[object, object], check: _Checker) -> list[Bag2Topic]:
    entries = info.get("topics_with_message_count", [])
    if not isinstance(entries, list):
        raise check.fail("topics_with_message_count", entries, "a list")
    topics: list[Bag2Topic] = []
    for i, entry in enumerate(entries):
        where = f"topics_with_message_count[{i}]"
        if not isinstance(entry, dict):
            raise check.fail(where, entry, "a mapping")
        meta = entry.get("topic_metadata")
        if not isinstance(meta, dict):
            raise check.fail(f"{where}.topic_metadata", meta, "a mapping")
        inner = f"{where}.topic_metadata"
        name = check.text(meta, "name", inner)
        msgtype = check.text(meta, "type", inner)
        fmt = check.text(meta, "serialization_format", inner)  # the reader refuses all but cdr
        qos = meta.get("offered_qos_profiles", "")
        if not isinstance(qos, (str, list)):
            check.note(f"{inner}.offered_qos_profiles", qos, "a string or a list", "no QoS taken")
            qos = ""
        digest = meta.get("type_description_hash", "")
        if not isinstance(digest, str):
            check.note(f"{inner}.type_description_hash", digest, "a string", "no hash taken")
            digest = ""
        count = check.optional_int(
            entry.get("message_count"),
            f"{where}.message_count",
            low=0,
            instead="the count is taken from the storage files",
        )
        topics.append(Bag2Topic(name, msgtype, fmt, qos, digest, count))
    return topics


def _descriptive(info: dict[object, object], check: _Checker) -> None:
    """Check the fields nothing is read from, so that a wrong one is at least reported."""
    custom = info.get("custom_data")
    if custom is not None and not (
        isinstance(custom, dict) and all(isinstance(k, str) for k in custom)
    ):
        check.note("custom_data", custom, "a mapping of names", "not used")
    files = info.get("files")
    if files is None:
        return
    if not isinstance(files, list):
        check.note("files", files, "a list", "not used")
        return
    for i, entry in enumerate(files):
        if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
            check.note(f"files[{i}]", entry, "a mapping with a 'path'", "not used")
            return
        for key, inner in (
            ("starting_time", "nanoseconds_since_epoch"),
            ("duration", "nanoseconds"),
        ):
            value = entry.get(key)
            if value is not None and not (isinstance(value, dict) and _in_int64(value.get(inner))):
                check.note(f"files[{i}].{key}", value, f"a mapping with {inner!r}", "not used")
                return
        count = entry.get("message_count")
        if count is not None and not (_in_int64(count) and count >= 0):
            check.note(
                f"files[{i}].message_count", count, "an integer from 0 to 2^63-1", "not used"
            )
            return
