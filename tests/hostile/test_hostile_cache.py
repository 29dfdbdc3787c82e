"""The replay's detection cache on hostile ground: its entries are data, never code.

An entry is an npz of arrays and one versioned JSON document; it round-trips the detection of
every sample log exactly (the replay is the same with and without the cache), and a planted or
damaged file (a symlink, a folder others may write to, a file of another owner, garbage, a cut
entry, another version, a pickle) is refused with a warning and recomputed: never executed,
never a traceback.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import pickle
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import safety_audit.counterfactual as cf
from safety_audit.counterfactual import Recording, counterfactual
from safety_audit.errors import SafetyAuditWarning
from safety_audit.profile import load_profile
from safety_audit.readers._types import Signals
from safety_audit.reports import replay_to_dict
from safety_audit.tables import Table

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_logs"
THRUSTER = SAMPLES / "zarco_thruster_fault.mcap"
SAMPLE_LOGS = sorted(
    p for p in SAMPLES.iterdir() if p.suffix in (".mcap", ".bag") or (p / "metadata.yaml").is_file()
)
OTHER_UID = 12345


@pytest.fixture(autouse=True)
def private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    cache = tmp_path / "xdg-cache"
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache))
    return cache / "safety-audit"


def _frames_equal(a: Signals, b: Signals) -> None:
    assert list(a.frames) == list(b.frames)
    for name, table in a.frames.items():
        other = b.frames[name]
        assert type(other) is Table
        assert other.columns == table.columns
        assert other.t_ns.dtype == np.int64
        for column, values in table.items():
            assert other[column].dtype == values.dtype, (name, column)
        pd.testing.assert_frame_equal(table.to_pandas(), other.to_pandas(), check_exact=True)


@pytest.mark.parametrize("sample", SAMPLE_LOGS, ids=lambda p: p.name)
def test_an_entry_round_trips_the_detection_of_every_sample_exactly(sample: Path) -> None:
    signals, detection = Recording(sample, use_disk_cache=False).detected(load_profile())
    entry = cf._decode(cf._encode(cf._Entry("k" * 64, signals, detection)), "k" * 64, sample)
    assert entry.detection == detection
    assert entry.signals.path == sample
    assert entry.signals.integrity == signals.integrity
    assert dict(entry.signals.topics) == dict(signals.topics)
    assert (entry.signals.format, entry.signals.start_ns, entry.signals.end_ns) == (
        signals.format,
        signals.start_ns,
        signals.end_ns,
    )
    _frames_equal(signals, entry.signals)


def test_the_replay_is_the_same_with_and_without_the_cache() -> None:
    changes = {"supervisor.xcrit": 30}
    without = counterfactual(THRUSTER, changes, use_disk_cache=False)
    counterfactual(THRUSTER, changes)  # fills the cache
    cached = counterfactual(THRUSTER, changes)
    assert (cached.reads, cached.detections) == (0, 0)
    assert replay_to_dict(cached) == replay_to_dict(without)


@pytest.fixture(scope="module")
def stored(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, bytes]:
    """The key and bytes of one real entry (the thruster fault's baseline detection)."""
    root = tmp_path_factory.mktemp("cache")
    Recording(THRUSTER, cache_dir=root).detected(load_profile())
    (entry,) = root.rglob("*.npz")
    return entry.stem, entry.read_bytes()


def _plant(root: Path, stored: tuple[str, bytes], data: bytes | None = None) -> Path:
    """A private cache folder holding the entry (or ``data`` in its place)."""
    folder = root / cf._CACHE_LAYOUT
    folder.mkdir(parents=True, mode=0o700)
    entry = folder / f"{stored[0]}.npz"
    entry.write_bytes(stored[1] if data is None else data)
    entry.chmod(0o600)
    return entry


def _refused(root: Path, key: str, match: str) -> None:
    with pytest.warns(SafetyAuditWarning, match=match) as record:
        assert cf._DiskCache(root).load(key) is None
    assert len(record) == 1
    assert "\n" not in str(record[0].message)


class _Boom:
    """Unpickling this runs code: the test fails if it ever does."""

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.system, (f"touch {MARKER}",))


MARKER = Path("/tmp/safety-audit-cache-pwned")


def _npz(meta: object) -> bytes:
    return _raw_npz(json.dumps(meta).encode())


def _raw_npz(text: bytes) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.frombuffer(text, dtype=np.uint8))
    return buffer.getvalue()


def _object_npz() -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array([_Boom()], dtype=object), allow_pickle=True)
    return buffer.getvalue()


def _compressed_npz() -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("meta.npy", b"\0" * (1 << 20))
    return buffer.getvalue()


def _variant(good: bytes, name: str) -> bytes:
    meta = json.loads(np.load(io.BytesIO(good))["meta"].tobytes())
    detection = meta["detection"]
    variants = {
        "garbage": lambda: b"not an entry at all",
        "empty": lambda: b"",
        "cut": lambda: good[: len(good) // 2],
        "a pickle that runs code": lambda: pickle.dumps(_Boom()),
        "an object array": _object_npz,
        "a compressed member": _compressed_npz,
        "another version": lambda: _npz(dict(meta, version=meta["version"] + 1)),
        "no version": lambda: _npz({k: v for k, v in meta.items() if k != "version"}),
        "another key": lambda: _npz(dict(meta, key="0" * 64)),
        "an unknown record": lambda: _npz(
            dict(meta, detection={"record": "Popen", "fields": {"args": "id"}})
        ),
        "a record with other fields": lambda: _npz(
            dict(meta, detection={"record": "Detection", "fields": {"faults": 1}})
        ),
        "an unknown enum": lambda: _npz(
            dict(meta, detection=json.loads(json.dumps(detection).replace("Persistence", "os")))
        ),
        "a wrong field type": lambda: _npz(
            dict(meta, signals=dict(meta["signals"], start_ns="soon"))
        ),
        "not a mapping": lambda: _npz([1, 2, 3]),
        "deep nesting": lambda: _raw_npz(b"[" * 100_000 + b"]" * 100_000),
        "a huge integer": lambda: _raw_npz(b'{"version": ' + b"9" * 5000 + b"}"),
        "not utf-8": lambda: _raw_npz(b"\xff\xfe"),
    }
    make: Callable[[], bytes] = variants[name]
    return make()


VARIANTS = [
    "garbage",
    "empty",
    "cut",
    "a pickle that runs code",
    "an object array",
    "a compressed member",
    "another version",
    "no version",
    "another key",
    "an unknown record",
    "a record with other fields",
    "an unknown enum",
    "a wrong field type",
    "not a mapping",
    "deep nesting",
    "a huge integer",
    "not utf-8",
]


def test_the_stored_entry_is_read_back(tmp_path: Path, stored: tuple[str, bytes]) -> None:
    _plant(tmp_path, stored)
    assert cf._DiskCache(tmp_path).load(stored[0]) is not None  # the baseline of the cases below


@pytest.mark.parametrize("name", VARIANTS)
def test_a_damaged_or_planted_entry_is_refused_never_run(
    tmp_path: Path, stored: tuple[str, bytes], name: str
) -> None:
    MARKER.unlink(missing_ok=True)
    _plant(tmp_path, stored, _variant(stored[1], name))
    _refused(tmp_path, stored[0], "detection cache: entry .* is refused")
    assert not MARKER.exists()


def test_a_refused_entry_is_recomputed_and_replaced(private_cache: Path) -> None:
    counterfactual(THRUSTER, {"supervisor.xcrit": 30})
    (entry,) = private_cache.rglob("*.npz")
    entry.write_bytes(pickle.dumps(_Boom()))
    with pytest.warns(SafetyAuditWarning, match="is refused"):
        again = counterfactual(THRUSTER, {"supervisor.xcrit": 30})
    assert again.detections == 1
    assert again.baseline.verdict.aborted
    assert not MARKER.exists()
    assert cf._DiskCache(private_cache.parent / "safety-audit").load(entry.stem) is not None


def test_a_symlink_planted_as_an_entry_is_not_followed(
    tmp_path: Path, stored: tuple[str, bytes]
) -> None:
    entry = _plant(tmp_path / "c", stored)
    planted = tmp_path / "planted.npz"
    planted.write_bytes(stored[1])
    entry.unlink()
    entry.symlink_to(planted)
    _refused(tmp_path / "c", stored[0], "cannot be opened")
    # and writing replaces the link itself, never the file it points to
    cf._DiskCache(tmp_path / "c").store(cf._decode(stored[1], stored[0], THRUSTER))
    assert not entry.is_symlink()
    assert planted.read_bytes() == stored[1]


def test_a_symlinked_cache_folder_is_not_followed(
    tmp_path: Path, stored: tuple[str, bytes]
) -> None:
    folder = _plant(tmp_path / "elsewhere", stored).parent
    (tmp_path / "c").mkdir(mode=0o700)
    (tmp_path / "c" / cf._CACHE_LAYOUT).symlink_to(folder)
    _refused(tmp_path / "c", stored[0], "cannot be opened as a folder")


@pytest.mark.parametrize("mode", [0o770, 0o707, 0o777, 0o720])
def test_a_folder_group_or_others_may_write_is_not_used(
    tmp_path: Path, stored: tuple[str, bytes], mode: int
) -> None:
    folder = _plant(tmp_path, stored).parent
    folder.chmod(mode)
    _refused(tmp_path, stored[0], "may be written by group or others")
    other = dataclasses.replace(cf._decode(stored[1], stored[0], THRUSTER), key="0" * 64)
    with pytest.warns(SafetyAuditWarning, match="may be written by group or others"):
        cf._DiskCache(tmp_path).store(other)
    assert len(list(folder.iterdir())) == 1  # nothing written into it


def test_a_group_writable_entry_is_refused(tmp_path: Path, stored: tuple[str, bytes]) -> None:
    _plant(tmp_path, stored).chmod(0o620)
    _refused(tmp_path, stored[0], "may be written by group or others")


@pytest.mark.skipif(os.geteuid() != 0, reason="changing a file's owner needs root")
def test_an_entry_of_another_owner_is_refused(tmp_path: Path, stored: tuple[str, bytes]) -> None:
    os.chown(_plant(tmp_path, stored), OTHER_UID, OTHER_UID)
    _refused(tmp_path, stored[0], f"belongs to another user \\(uid {OTHER_UID}\\)")


@pytest.mark.skipif(os.geteuid() != 0, reason="changing a folder's owner needs root")
def test_a_folder_of_another_owner_is_refused(tmp_path: Path, stored: tuple[str, bytes]) -> None:
    os.chown(_plant(tmp_path, stored).parent, OTHER_UID, OTHER_UID)
    _refused(tmp_path, stored[0], "belongs to another user")


def test_a_directory_or_fifo_planted_as_an_entry_is_refused(
    tmp_path: Path, stored: tuple[str, bytes]
) -> None:
    entry = _plant(tmp_path, stored)
    entry.unlink()
    entry.mkdir()
    _refused(tmp_path, stored[0], "not a regular file")
    entry.rmdir()
    os.mkfifo(entry, 0o600)
    _refused(tmp_path, stored[0], "not a regular file")  # and does not hang


def test_a_new_cache_folder_is_private(tmp_path: Path, stored: tuple[str, bytes]) -> None:
    cache = cf._DiskCache(tmp_path / "new")
    cache.store(cf._decode(stored[1], stored[0], THRUSTER))
    for folder in (tmp_path / "new", tmp_path / "new" / cf._CACHE_LAYOUT):
        assert oct(folder.stat().st_mode & 0o777) == oct(0o700)
    (entry,) = (tmp_path / "new").rglob("*.npz")
    assert oct(entry.stat().st_mode & 0o777) == oct(0o600)
    assert entry.read_bytes() == stored[1]


# --- the signals' tables --------------------------------------------------------------------

Arrays = dict[str, np.ndarray]


def _parts(good: bytes) -> tuple[dict[str, object], Arrays]:
    with np.load(io.BytesIO(good)) as npz:
        arrays = {name: npz[name] for name in npz.files}
    return json.loads(arrays.pop("meta").tobytes()), arrays


def _pack(meta: object, arrays: Arrays) -> bytes:
    buffer = io.BytesIO()
    text = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(buffer, allow_pickle=False, meta=text, **arrays)
    return buffer.getvalue()


def _frame_list(meta: dict[str, object]) -> list[dict[str, object]]:
    signals = meta["signals"]
    assert isinstance(signals, dict)
    frames = signals["frames"]
    assert isinstance(frames, list)
    return frames


def _text_frame(frames: list[dict[str, object]]) -> int:
    """The position of the first signal with a text column (the mission events)."""
    return next(
        i
        for i, frame in enumerate(frames)
        if any("values" in c for c in frame["columns"])  # type: ignore[attr-defined]
    )


def _damage(meta: dict[str, object], arrays: Arrays, name: str) -> None:
    """One damage of the signals' tables, in place: each gives an entry that is not ours."""
    frames = _frame_list(meta)
    first = frames[0]["columns"]
    assert isinstance(first, list)
    assert "array" in first[0]
    text = frames[_text_frame(frames)]["columns"]
    assert isinstance(text, list)
    (text_column,) = [c for c in text if "values" in c]
    if name == "times not sorted":
        arrays["t0"] = arrays["t0"][::-1].copy()
    elif name == "times of floats":
        arrays["t0"] = arrays["t0"].astype(np.float64)
    elif name == "times of two dimensions":
        arrays["t0"] = arrays["t0"].reshape(1, -1)
    elif name == "no times":
        del arrays["t0"]
    elif name == "a number column cut short":
        arrays[first[0]["array"]] = arrays[first[0]["array"]][:-1]
    elif name == "a number column of text":
        arrays[first[0]["array"]] = np.asarray(["x"] * len(arrays["t0"]))
    elif name == "a number column it lacks":
        del arrays[first[0]["array"]]
    elif name == "a number column twice":
        first.append(dict(first[0]))
    elif name == "a text column with a row too many":
        text_column["values"] = [*text_column["values"], "extra"]
    elif name == "a text column holding a list":
        text_column["values"] = [[1]] * len(text_column["values"])
    elif name == "a column with another key":
        first[0]["evil"] = 1
    elif name == "a column name that is not text":
        first[0]["name"] = 7
    elif name == "a signal named twice":
        frames.append(dict(frames[0]))
    elif name == "a signal name that is not text":
        frames[0]["name"] = ["odom"]
    elif name == "a signal with an index name (version 1's layout)":
        frames[0]["index_name"] = "t_ns"
    elif name == "an array no signal holds":
        arrays["planted"] = np.zeros(3)
    elif name == "version 1, as the code before tables wrote it":
        # Version 1 held DataFrames: index arrays i{n} and an index name; else the same.
        for position, frame in enumerate(frames):
            arrays[f"i{position}"] = arrays.pop(f"t{position}")
            frame["index_name"] = "t_ns"
        meta["version"] = 1
    else:
        raise AssertionError(name)


TABLE_DAMAGES = [
    "times not sorted",
    "times of floats",
    "times of two dimensions",
    "no times",
    "a number column cut short",
    "a number column of text",
    "a number column it lacks",
    "a number column twice",
    "a text column with a row too many",
    "a text column holding a list",
    "a column with another key",
    "a column name that is not text",
    "a signal named twice",
    "a signal name that is not text",
    "a signal with an index name (version 1's layout)",
    "an array no signal holds",
    "version 1, as the code before tables wrote it",
]


def test_the_parts_repacked_are_read_back(tmp_path: Path, stored: tuple[str, bytes]) -> None:
    """The baseline of the damages below: unpacked and packed again, the entry is still read."""
    meta, arrays = _parts(stored[1])
    _plant(tmp_path, stored, _pack(meta, arrays))
    entry = cf._DiskCache(tmp_path).load(stored[0])
    assert entry is not None
    _frames_equal(cf._decode(stored[1], stored[0], THRUSTER).signals, entry.signals)


@pytest.mark.parametrize("name", TABLE_DAMAGES)
def test_a_damaged_signal_table_is_refused(
    tmp_path: Path, stored: tuple[str, bytes], name: str
) -> None:
    meta, arrays = _parts(stored[1])
    _damage(meta, arrays, name)
    _plant(tmp_path, stored, _pack(meta, arrays))
    _refused(tmp_path, stored[0], "detection cache: entry .* is refused")


def _random_table(rng: np.random.Generator) -> Table:
    """Sorted times with repeats; float columns with NaN, infinities and -0.0; text mixed with
    floats (what extraction gives a text field with missing values)."""
    n = int(rng.integers(0, 40))
    t_ns = np.sort(rng.integers(-(2**62), 2**62, n))
    if n > 2:
        t_ns[1] = t_ns[0]
    data: dict[str, np.ndarray] = {}
    for j in range(int(rng.integers(0, 4))):
        if rng.random() < 0.5:
            values = rng.normal(size=n)
            special = np.asarray([np.nan, np.inf, -np.inf, -0.0, 5e-324])
            mask = rng.random(n) < 0.3
            values[mask] = rng.choice(special, int(mask.sum()))
        else:
            values = np.empty(n, dtype=object)
            values[:] = [
                float("nan") if rng.random() < 0.2 else f"v{k}\u00e9\n{rng.integers(9)}"
                for k in range(n)
            ]
        data[f"c{j} {rng.integers(1000)}"] = values
    return Table(t_ns, data)


def test_any_table_round_trips_bit_for_bit(stored: tuple[str, bytes]) -> None:
    """Generated tables of every shape the readers give round-trip: dtypes, bits, objects."""
    entry = cf._decode(stored[1], stored[0], THRUSTER)
    rng = np.random.default_rng(24)
    for _ in range(30):
        frames = {f"s{k}": _random_table(rng) for k in range(int(rng.integers(0, 4)))}
        signals = dataclasses.replace(entry.signals, frames=frames)
        data = cf._encode(cf._Entry(stored[0], signals, entry.detection))
        again = cf._decode(data, stored[0], THRUSTER).signals
        _frames_equal(signals, again)
        for name, table in frames.items():
            assert np.array_equal(table.t_ns, again.frames[name].t_ns)
            for column, values in table.items():
                got = again.frames[name][column]
                if values.dtype == object:
                    assert [type(v) for v in got] == [type(v) for v in values]
                    assert [str(v) for v in got] == [str(v) for v in values]
                else:
                    assert np.array_equal(got.view(np.int64), values.view(np.int64))
