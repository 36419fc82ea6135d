"""Where the runs of a sweep fly: this process, local worker processes, or a Dask cluster.

Each executor calls ``on_row(row)`` in the calling process as every run finishes, in any
order; the caller writes the row at once. Worker processes keep their loaded models between
runs (:mod:`slungload.sweep.run`) and run BLAS on one thread: with one worker per core, BLAS
threads only compete with the flights (on a shared 2-core machine they made a flight about
twice as slow). Dask's nanny already sets the same variables for its workers.
"""

from __future__ import annotations

import multiprocessing
import os
import re
import select
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from slungload.derive.errors import UserError
from slungload.derive.validation import shown
from slungload.feedback import warning_line
from slungload.sweep import run
from slungload.sweep.samples import Sample
from slungload.sweep.spec import SweepSpec

OnRow = Callable[[dict[str, Any]], None]
ONE_THREAD = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
MAX_ATTEMPTS = 3
"""A run whose worker died this many times is recorded as failed (it may be what kills it)."""


class Executor(Protocol):
    """Flies samples and hands back their rows."""

    def run(self, spec: SweepSpec, samples: Sequence[Sample], on_row: OnRow) -> None:
        """Fly every sample of ``samples``, calling ``on_row`` with each row."""


class InProcess:
    """Fly one run after another in this process (no start-up cost; tests and small sweeps)."""

    def run(self, spec: SweepSpec, samples: Sequence[Sample], on_row: OnRow) -> None:
        """Fly ``samples`` in order."""
        for s in samples:
            on_row(run.fly(spec, s))


_SPEC: SweepSpec | None = None
WATCH_PERIOD_S = 0.5
"""How often a worker without pidfds checks that the sweep's main process is alive."""


def _init(spec: SweepSpec, parent: int) -> None:
    global _SPEC
    _SPEC = spec
    warnings.showwarning = warning_line
    die_with(parent)


def die_with(parent: int) -> threading.Thread:
    """Exit this process as soon as process ``parent`` (the sweep's main process) ends.

    A worker is a child of the fork server, not of the main process, so ``PR_SET_PDEATHSIG``
    would tie it to the wrong process, and a killed main process (SIGKILL, SIGTERM) leaves
    its workers blocked forever on queues they hold both ends of. A daemon thread waits on a
    pidfd of ``parent`` (Linux 5.3+; else it polls every :data:`WATCH_PERIOD_S`) and ends the
    process with ``os._exit``; with the workers gone the fork server and the resource tracker,
    whose pipes they held, exit too.
    """
    try:
        fd: int | None = os.pidfd_open(parent)
    except (AttributeError, OSError):  # not Linux, an old kernel, or already gone
        fd = None

    def watch() -> None:
        if fd is not None:
            select.select([fd], [], [])
        else:
            while _alive(parent):
                time.sleep(WATCH_PERIOD_S)
        os._exit(1)

    thread = threading.Thread(target=watch, name="slungload-die-with-parent", daemon=True)
    thread.start()
    return thread


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, as another user
        return True
    return True


def _fly_here(sample: Sample) -> dict[str, Any]:
    assert _SPEC is not None
    return run.fly(_SPEC, sample)


def _context() -> multiprocessing.context.BaseContext:
    """Fresh processes (BLAS reads its thread count at import) that start fast.

    A fork server imports the flight code once (about 4 s: SciPy, python-control, SymPy) and
    forks every worker from that, so a pool started again after a worker died, or a second
    sweep in the same process, does not pay it again. Without fork servers: spawn.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["slungload.sweep.run", "slungload.flight"])
    return ctx


class LocalProcesses:
    """A pool of ``workers`` local processes.

    A pool broken by a dying worker is started again for the runs not yet finished; a run in
    flight during :data:`MAX_ATTEMPTS` deaths is recorded as failed.
    """

    def __init__(self, workers: int):
        self.workers = max(1, int(workers))

    def run(self, spec: SweepSpec, samples: Sequence[Sample], on_row: OnRow) -> None:
        """Fly ``samples`` on the pool."""
        todo = list(samples)
        attempts = {s.run_id: 0 for s in todo}
        while todo:
            todo, why = self._round(spec, todo, on_row)
            for s in todo:
                attempts[s.run_id] += 1
            for s in [s for s in todo if attempts[s.run_id] >= MAX_ATTEMPTS]:
                on_row(run.failed_row(spec, s, f"a worker process died {MAX_ATTEMPTS} times while "
                                               f"this run was queued or flying ({why})"))
            todo = [s for s in todo if attempts[s.run_id] < MAX_ATTEMPTS]

    def _round(self, spec: SweepSpec, todo: list[Sample], on_row: OnRow
               ) -> tuple[list[Sample], str]:
        """One pool's life: the samples left unfinished when it broke, and why it broke."""
        saved = {k: os.environ.get(k) for k in ONE_THREAD}
        os.environ.update({k: v for k, v in ONE_THREAD.items() if saved[k] is None})
        try:
            pool = ProcessPoolExecutor(self.workers, _context(), initializer=_init,
                                       initargs=(spec, os.getpid()))
            futures: dict[Future, Sample] = {pool.submit(_fly_here, s): s for s in todo}
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
        left: list[Sample] = []
        why = ""
        try:
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    try:
                        on_row(f.result())
                    except BrokenProcessPool as exc:
                        left.append(futures[f])
                        why = str(exc)[:200]
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return sorted(left, key=lambda s: s.index), why


_ADDRESS = re.compile(r"(?:(?P<scheme>tcp|tls|ws|wss|ucx)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|"
                      r"[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?)(?::(?P<port>[0-9]{1,5}))?")


def checked_address(address: str) -> str:
    """A Dask scheduler address as written, checked before any connection is tried.

    ``tcp://host:8786``, ``tls://host:8786``, ``ws://`` or ``wss://`` or ``ucx://`` with or
    without a port, or ``host:port``; the host is a name or an IP address.

    Raises
    ------
    UserError
        For anything else (``--scheduler notanaddress``), at once: not after the 20 s a
        connection attempt waits.
    """
    match = _ADDRESS.fullmatch(address.strip())
    ok = match is not None and (match["scheme"] or match["port"])
    if ok and match["port"]:
        ok = 0 < int(match["port"]) < 65536
    if not ok:
        raise UserError(f"{shown(address)} is not a scheduler address; give tcp://HOST:PORT "
                        "(e.g. tcp://10.0.0.5:8786) or HOST:PORT", entry="--scheduler")
    return address.strip()


def _fly_remote(spec: SweepSpec, sample: Sample) -> dict[str, Any]:
    return run.fly(spec, sample)


class Dask:
    """An existing Dask distributed cluster, by scheduler address (``tcp://host:8786``).

    The scheduler reschedules the runs of a worker that dies; a run whose workers died
    ``distributed.scheduler.allowed-failures`` times (default 3) comes back as a failed row.
    """

    def __init__(self, address: str):
        self.address = checked_address(address)

    def run(self, spec: SweepSpec, samples: Sequence[Sample], on_row: OnRow) -> None:
        """Submit every sample and collect the rows as they finish."""
        from distributed import Client, as_completed

        try:
            client = Client(self.address, timeout="20s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise UserError(f"cannot reach the Dask scheduler {self.address}: {exc}",
                            entry="--scheduler") from None
        try:
            shared = client.scatter(spec, broadcast=True, hash=False)
            futures = {client.submit(_fly_remote, shared, s, pure=False,
                                     key=f"slungload-sweep-{s.run_id}-{os.getpid()}"): s
                       for s in samples}
            for f in as_completed(list(futures), loop=client.loop):
                s = futures.pop(f)
                # Not f.status: a finished run whose result sat on a worker that died since is
                # "lost" for a moment; result() waits for the scheduler to fly it again.
                try:
                    row = f.result()
                except Exception as exc:  # noqa: BLE001 - run.fly never raises: the cluster did
                    row = run.failed_row(spec, s, f"the cluster gave up on this run: "
                                                  f"{type(exc).__name__}: {str(exc)[:300]}")
                on_row(row)
                f.release()
        finally:
            client.close()
