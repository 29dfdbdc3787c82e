"""The batch on a Dask distributed cluster gives the same files as the local process pool."""

from __future__ import annotations

import contextlib
import json
import shutil
import socket
import struct
import threading
import time
from pathlib import Path

import dask
import pytest
from distributed import LocalCluster

from safety_audit.batch import run_batch
from safety_audit.batch._cluster import probe
from safety_audit.cli import EXIT_UNASSESSABLE, EXIT_USAGE, main
from safety_audit.errors import ConfigError
from safety_audit.profile import load_profile

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "sample_logs"


def files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_dask_on_a_local_cluster_writes_what_the_local_pool_writes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for name in ("zarco_thruster_fault.mcap", "zarco_onboard_misconfigured.mcap"):
        shutil.copyfile(SAMPLES / name, corpus / name)
    (corpus / "cut.mcap").write_bytes(b"#ROSBAG V2.0\n" + bytes(64))
    local = run_batch([corpus], tmp_path / "local", load_profile(), jobs=2)
    assert [r.status for r in local.rows] == ["error", "ok", "ok"]

    # In-process workers keep the test quick; two threads run two tasks at once.
    with LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=":0"
    ) as cluster:
        out = tmp_path / "dask"
        code = main(
            ["batch", str(corpus), "-o", str(out), "--scheduler", cluster.scheduler_address]
        )
        # A relative path is sent absolute: workers do not run in this directory.
        monkeypatch.chdir(tmp_path)
        rel = tmp_path / "relative"
        args = ["batch", "corpus/zarco_thruster_fault.mcap", "-o", str(rel)]
        assert main([*args, "--scheduler", cluster.scheduler_address]) == 0
        recorded = json.loads((rel / "zarco_thruster_fault.json").read_text())["recording"]
        assert recorded["path"] == str(corpus / "zarco_thruster_fault.mcap")
    assert code == EXIT_UNASSESSABLE  # the cut file, reported, not fatal
    assert files(out) == files(tmp_path / "local")
    assert "[3/3]" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    recording = str(SAMPLES / "zarco_nominal.mcap")
    args = ["batch", recording, "-o", str(tmp_path), "--scheduler", "tcp://127.0.0.1:1"]
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code = main(args)
    assert code == EXIT_USAGE  # the address is the user's: a usage error, not the recording's
    err = capsys.readouterr().err
    assert "tcp://127.0.0.1:1" in err
    assert len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())  # refused before anything is written
    assert main([*args, "--jobs", "2"]) == EXIT_USAGE


class _Peer:
    """A TCP listener on a free port that answers each connection with ``reply`` (or not)."""

    def __init__(self, reply: bytes | None) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.reply = reply
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.conns: list[socket.socket] = []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        with contextlib.suppress(OSError):
            while True:
                conn, _ = self.sock.accept()
                self.conns.append(conn)  # kept open: a silent peer holds the line
                if self.reply is not None:
                    conn.sendall(self.reply)

    def close(self) -> None:
        for conn in self.conns:
            conn.close()
        self.sock.close()


@pytest.mark.parametrize(
    ("reply", "why"),
    [
        (None, "sent no Dask handshake"),  # an HTTP server, the dashboard port
        (b"HTTP/1.1 400 Bad Request\r\n\r\n", "not as a Dask scheduler"),
        (struct.pack("<Q", 3_543_824_036_068_086_856), "not as a Dask scheduler"),
        (struct.pack("<Q", 0), "not as a Dask scheduler"),
        (b"\x01\x00", "without a handshake"),  # then closed
    ],
)
def test_a_peer_that_is_not_a_scheduler_is_refused_in_time(reply: bytes | None, why: str) -> None:
    peer = _Peer(reply)
    try:
        if reply == b"\x01\x00":
            peer.reply = None

            def close_after_two_bytes() -> None:
                while not peer.conns:
                    time.sleep(0.01)
                peer.conns[0].sendall(b"\x01\x00")
                peer.conns[0].close()

            threading.Thread(target=close_after_two_bytes, daemon=True).start()
        start = time.monotonic()
        with pytest.raises(ConfigError, match=why):
            probe(peer.address, timeout_s=0.5)
        assert time.monotonic() - start < 3.0
    finally:
        peer.close()


def test_a_scheduler_handshake_passes_the_probe() -> None:
    peer = _Peer(struct.pack("<Q", 2) + b"rest of the handshake")
    try:
        probe(peer.address, timeout_s=2.0)
        probe(peer.address.removeprefix("tcp://"), timeout_s=2.0)  # host:port is tcp too
    finally:
        peer.close()
    probe("inproc://10.0.0.1/1/2")  # other schemes: the client's own connect decides


@pytest.mark.parametrize("address", ["tcp://host:99999", "tcp://:8786"])
def test_a_malformed_address_is_a_usage_error(address: str) -> None:
    with pytest.raises(ConfigError, match="--scheduler"):
        probe(address)


def test_a_real_scheduler_passes_the_probe() -> None:
    with LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=0, processes=False, protocol="tcp", dashboard_address=":0"
    ) as cluster:
        probe(cluster.scheduler_address, timeout_s=5.0)
