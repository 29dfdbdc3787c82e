"""The local pool's workers: how they start (warm, one BLAS thread each) and how they stop.

Every worker dies with the batch process, however the batch ends (see :func:`_worker_start`);
an interrupted batch ends its pool at once (:func:`_stop`).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import select
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

_PRELOAD = [
    "safety_audit.pipeline",
    "safety_audit.reports._html",
    "safety_audit.reports._figures",
    "safety_audit.reports._json",
]
"""What the fork server imports once, so that every worker forked from it starts warm."""


_BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""The thread pools of numpy's linear algebra: one thread each in a worker (see _workers_env)."""


@contextmanager
def _workers_env() -> Iterator[None]:
    """Start workers with one BLAS thread each, unless the user has set how many.

    The workers are the parallelism: with numpy's default of a thread per core in every worker,
    two workers on two cores oversubscribe them. Measured on 20 missions: 2 workers went from
    1.77x to 1.80-1.87x faster than 1. The fork server (or a spawned worker) takes the
    environment it starts with, so it is set only while the pool starts its processes.
    """
    saved = {name: os.environ.get(name) for name in _BLAS_THREADS}
    for name, value in saved.items():
        if value is None:
            os.environ[name] = "1"
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)


def _context() -> multiprocessing.context.BaseContext:
    # forkserver where there is one: no fork of a parent with threads, faster than spawn.
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(_PRELOAD)
    return context


_PR_SET_PDEATHSIG = 1
"""Linux ``prctl`` option: the signal a process gets when its parent dies."""

_POLL_S = 0.5
"""How often a worker without a pidfd checks that the batch still runs. [s]"""


def _die_with_parent() -> None:
    """Ask Linux to send SIGKILL to this process when its parent dies (no-op elsewhere).

    SIGKILL, not SIGTERM: a main module that turns SIGTERM into an exception (imported again
    in every worker) would have the pool's worker loop catch it and wait for more work. A
    worker has nothing to clean up: the batch process writes every output.
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes  # noqa: PLC0415 - Linux only

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass  # the lifeline thread still watches


def _lifeline(batch_pid: int) -> None:
    """End this worker as soon as the batch process ``batch_pid`` is gone (runs in a thread)."""
    pidfd_open = getattr(os, "pidfd_open", None)
    fd = None
    if pidfd_open is not None:
        try:
            fd = pidfd_open(batch_pid)
        except ProcessLookupError:
            os._exit(1)  # already gone
        except OSError:
            fd = None  # no pidfd in this kernel: poll below
    if fd is not None:
        select.select([fd], [], [])  # readable once the process has exited
        os._exit(1)
    if os.name == "nt":  # spawn: the batch is the parent, its sentinel a process handle
        parent_process = multiprocessing.parent_process()
        if parent_process is not None:
            parent_process.join()
            os._exit(1)
        return  # os.kill(pid, 0) would terminate the batch there
    parent = os.getppid()
    while True:
        time.sleep(_POLL_S)
        try:
            os.kill(batch_pid, 0)
        except ProcessLookupError:
            os._exit(1)
        except OSError:
            pass  # alive, another user's: cannot be ours, but keep going
        if os.getppid() != parent:
            os._exit(1)


def _worker_start(batch_pid: int) -> None:
    """Each worker's initializer: the worker dies with the batch, however the batch ends.

    A killed batch (SIGKILL, or SIGTERM without a handler) runs no cleanup, and its idle
    workers would wait for work forever: every worker holds the write end of the pool's call
    queue, and the fork server and the resource tracker wait for every worker's copy of their
    pipes. So each worker ends itself: Linux sends it SIGKILL when its parent (the fork server,
    or the batch under ``spawn``) dies, and a thread waits on the batch process itself (a pidfd,
    or a poll every 0.5 s where there is none) and exits the worker when it ends. Once the
    workers are gone, the fork server and the resource tracker see their pipes close and exit.
    """
    _die_with_parent()
    thread = threading.Thread(
        target=_lifeline, args=(batch_pid,), name="safety-audit-lifeline", daemon=True
    )
    thread.start()


def _stop(pool: ProcessPoolExecutor) -> None:
    """End a pool now: cancel what is queued and terminate its workers (an interrupted batch)."""
    processes = dict(getattr(pool, "_processes", None) or {})  # no public list of them
    for process in processes.values():
        with contextlib.suppress(OSError, ValueError, AttributeError):  # already gone
            process.kill()  # SIGTERM can be caught (see _die_with_parent)
    pool.shutdown(wait=False, cancel_futures=True)
