"""The recording's fingerprint, hashed on a second thread while the recording is read."""

from __future__ import annotations

import hashlib
import threading
from pathlib import Path

import pytest

from safety_audit.errors import LogReadError
from safety_audit.pipeline import _Fingerprinting, audit, fingerprint

SAMPLES = Path(__file__).resolve().parents[1] / "sample_logs"


def test_threaded_fingerprint_is_the_files_sha256(tmp_path: Path) -> None:
    for size in (0, 1, (1 << 20) - 1, 1 << 20, (3 << 20) + 5):
        file = tmp_path / f"f{size}.bin"
        file.write_bytes(bytes(i % 251 for i in range(size)))
        with _Fingerprinting(file) as hashing:
            pass
        assert hashing.result() == (hashlib.sha256(file.read_bytes()).hexdigest(), size)
        assert hashing.result() == fingerprint(file)


def test_bag_directory_fingerprint_matches_the_one_call() -> None:
    bag = SAMPLES / "zarco_gps_jumps_ros2"
    with _Fingerprinting(bag) as hashing:
        pass
    assert hashing.result() == fingerprint(bag)


def test_a_hash_error_is_raised_in_the_callers_thread(tmp_path: Path) -> None:
    with _Fingerprinting(tmp_path / "absent.mcap") as hashing:
        pass
    with pytest.raises(FileNotFoundError):
        hashing.result()


def test_an_error_while_reading_stops_the_hash_and_leaves_no_thread(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not a recording" * 100_000)
    with pytest.raises(LogReadError):
        audit(bad, progress=False)
    assert not [t for t in threading.enumerate() if t.name == "safety-audit-sha256"]


def test_audit_records_the_files_sha256() -> None:
    sample = SAMPLES / "zarco_nominal.mcap"
    result = audit(sample, progress=False)
    digest = hashlib.sha256(sample.read_bytes()).hexdigest()
    assert (result.recording.sha256, result.recording.size_bytes) == (digest, sample.stat().st_size)
