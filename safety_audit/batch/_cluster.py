"""Connecting to a Dask cluster, or one line (a usage error, exit 2) within seconds.

``distributed.Client(address, timeout=...)`` bounds the TCP connect only: a server that accepts
the connection and then says nothing (an HTTP server, the dashboard's port 8787 given by
mistake) keeps it waiting for the handshake for ever, and one that answers with foreign bytes
can make it try to allocate exabytes. A Dask listener speaks first on accept (its handshake,
framed as a little-endian count of frames), so :func:`probe` reads those first eight bytes with
a deadline and a sanity bound before the client is made.
"""

from __future__ import annotations

import socket
import struct
import time
from typing import Any
from urllib.parse import urlsplit

from safety_audit.errors import ConfigError, one_line

__all__ = ["CONNECT_TIMEOUT_S", "connect", "probe"]

CONNECT_TIMEOUT_S = 5.0
"""How long ``--scheduler`` waits for the Dask scheduler to answer. [s]"""

_MAX_FRAMES = 1 << 16
"""A handshake message has a handful of frames; a larger count is not a Dask scheduler."""


def _refuse(address: str, why: str) -> ConfigError:
    return ConfigError(
        f"cannot connect to the Dask scheduler at {one_line(address, 200)} within "
        f"{CONNECT_TIMEOUT_S:g} s: {one_line(why, 200)}"
    )


def _host_port(address: str) -> tuple[str, int] | None:
    """The TCP endpoint of ``tcp://host:port`` or ``host:port``; None for other schemes."""
    text = address if "://" in address else f"tcp://{address}"
    parts = urlsplit(text)
    if parts.scheme != "tcp":
        return None
    try:
        port = parts.port
    except ValueError:
        raise ConfigError(f"--scheduler {one_line(address, 200)}: not a valid port") from None
    if not parts.hostname:
        raise ConfigError(f"--scheduler {one_line(address, 200)}: no host")
    return parts.hostname, port if port is not None else 8786


def probe(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Check that a TCP address answers as a Dask scheduler does, within ``timeout_s``.

    Other schemes (``tls://``, ``inproc://``, ``ucx://``) are left to the client's own connect.

    Raises:
        ConfigError: Nothing listens there, it does not answer in time, or it answers with
            something that is not a Dask handshake.
    """
    endpoint = _host_port(address)
    if endpoint is None:
        return
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection(endpoint, timeout=timeout_s)
    except TimeoutError:
        raise _refuse(address, "no answer (is the scheduler running? is it the port?)") from None
    except OSError as err:
        raise _refuse(address, err.strerror or str(err)) from None
    head = b""
    with sock:
        while len(head) < 8:
            left = deadline - time.monotonic()
            try:
                if left <= 0:
                    raise TimeoutError
                sock.settimeout(left)
                part = sock.recv(8 - len(head))
            except TimeoutError:
                why = "it accepted the connection but sent no Dask handshake (a dashboard port?)"
                raise _refuse(address, why) from None
            except OSError as err:
                raise _refuse(address, err.strerror or str(err)) from None
            if not part:
                raise _refuse(address, "it closed the connection without a handshake")
            head += part
    (frames,) = struct.unpack("<Q", head)
    if not 0 < frames <= _MAX_FRAMES:
        raise _refuse(address, "it answered, but not as a Dask scheduler does")


def connect(distributed: Any, address: str) -> Any:
    """A ``distributed.Client`` on ``address``, after :func:`probe` has found a scheduler there.

    Raises:
        ConfigError: The client could not complete its connection (call :func:`probe`
            first: the client's own connect may wait for ever on a silent peer).
    """
    try:
        return distributed.Client(address, set_as_default=False, timeout=f"{CONNECT_TIMEOUT_S:g}s")
    except Exception as err:  # a peer that passed the probe can still fail in any way
        raise _refuse(address, f"{type(err).__name__}: {err}") from None
