"""One interface for per-frame work: serial, a local process pool, or a Dask cluster.

Contract
--------
``executor.map(fn, items, desc)`` applies the picklable module-level function
``fn`` to every item and returns a list of :class:`Outcome` in the order of
``items``. An exception raised by ``fn`` on one item is caught where it
happens and returned as ``Outcome(ok=False, error="<Type>: <message>")``; the
other items still run. A progress bar (tqdm) counts finished items.

* :class:`SerialExecutor`: in this process (``workers <= 1``).
* :class:`ProcessExecutor`: ``concurrent.futures.ProcessPoolExecutor``.
* :class:`DaskExecutor`: ``dask.distributed.Client`` connected to a scheduler
  address (``tcp://host:port``) or to an existing client/cluster object. The
  workers must see the same file system paths as this process.

A failure of the executor itself (a worker process died, a Dask task could
not be deserialised or was lost) is not a property of the frame: ``map``
then raises :class:`ExecutorError`, so that the stage publishes nothing and
a later run retries, instead of caching the failure.

``fn`` must be deterministic given its item (seed inside the item), so that
every executor returns the same results.
"""

from __future__ import annotations

import logging
import signal
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from tqdm import tqdm


_log = logging.getLogger("rspose.stages")


class ExecutorError(RuntimeError):
    """The executor (not the work) failed on some items."""


def _raise_on_infrastructure(errors: list[str], desc: str) -> None:
    if errors:
        raise ExecutorError(f"{desc}: the executor failed on {len(errors)} item(s); first: {errors[0]}")


@dataclass
class Outcome:
    ok: bool
    value: Any = None
    error: str = ""


def _safe_call(fn: Callable, item: Any) -> Outcome:
    try:
        return Outcome(True, fn(item))
    except Exception as e:  # one frame's failure must not stop the others
        tb = traceback.format_exc(limit=3).strip().splitlines()
        where = tb[-3].strip() if len(tb) >= 3 else ""
        return Outcome(False, None, f"{type(e).__name__}: {e} [{where}]")


def _progress(total: int, desc: str, quiet: bool):
    return tqdm(total=total, desc=desc, unit="frame", disable=quiet, leave=False, dynamic_ncols=True)


def _ignore_interrupt() -> None:
    """Worker initialiser: Ctrl-C is the main process's to handle (it stops the pool)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class SerialExecutor:
    name = "serial"

    def __init__(self, quiet: bool = False):
        self.quiet = quiet

    def map(self, fn: Callable, items: Sequence, desc: str = "") -> list[Outcome]:
        out = []
        with _progress(len(items), desc, self.quiet) as bar:
            for it in items:
                out.append(_safe_call(fn, it))
                bar.update()
        return out

    def close(self) -> None:
        pass


class ProcessExecutor:
    name = "processes"

    def __init__(self, workers: int = 2, quiet: bool = False):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers
        self.quiet = quiet
        self._pool: ProcessPoolExecutor | None = None

    def _get_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.workers, initializer=_ignore_interrupt)
        return self._pool

    def map(self, fn: Callable, items: Sequence, desc: str = "") -> list[Outcome]:
        if not items:
            return []
        pool = self._get_pool()
        futures = {pool.submit(_safe_call, fn, it): i for i, it in enumerate(items)}
        out: list[Outcome | None] = [None] * len(items)
        infra: list[str] = []
        try:
            with _progress(len(items), desc, self.quiet) as bar:
                for fut in as_completed(futures):
                    i = futures[fut]
                    try:
                        out[i] = fut.result()
                    except Exception as e:  # the worker process died
                        infra.append(f"worker failed: {type(e).__name__}: {e}")
                    bar.update()
        except KeyboardInterrupt:
            # Ctrl-C: drop the queued items; the workers (which ignore SIGINT) end after their current one.
            pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
            raise
        _raise_on_infrastructure(infra, desc)
        return out  # type: ignore[return-value]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None


def _add_sys_paths(paths: list[str]) -> None:
    import sys

    for p in reversed(paths):
        if p not in sys.path:
            sys.path.insert(0, p)


def _remote_call(fn_name: str, sys_paths: list[str], item: Any) -> Outcome:
    """Run ``module:function`` on a Dask worker; the function travels by name, so the scheduler
    (which unpickles task graphs) needs only rspose, not the stage scripts."""
    import importlib

    _add_sys_paths(sys_paths)
    mod, _, qual = fn_name.partition(":")
    fn = importlib.import_module(mod)
    for part in qual.split("."):
        fn = getattr(fn, part)
    return _safe_call(fn, item)


class ExecutorError(RuntimeError):
    """The requested executor cannot be made (one-line message)."""


class DaskExecutor:
    """``sys_paths``: folders every worker must import from (e.g. the checkout holding ``pipeline/``)."""

    name = "dask"

    def __init__(self, scheduler: Any, quiet: bool = False, sys_paths: Sequence[str] = ()):
        from dask.distributed import Client

        self.quiet = quiet
        self.sys_paths = [str(p) for p in sys_paths]
        self._own = False
        if isinstance(scheduler, Client):
            self.client = scheduler
        elif isinstance(scheduler, str):
            self.client = Client(scheduler, set_as_default=False)
            self._own = True
        else:  # a cluster object (LocalCluster, ...)
            self.client = Client(scheduler, set_as_default=False)
            self._own = True

    def map(self, fn: Callable, items: Sequence, desc: str = "") -> list[Outcome]:
        from dask.distributed import as_completed as dask_as_completed

        if not items:
            return []
        fn_name = f"{fn.__module__}:{fn.__qualname__}"
        futures = [self.client.submit(_remote_call, fn_name, self.sys_paths, it, pure=False) for it in items]
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Outcome | None] = [None] * len(items)
        infra: list[str] = []
        with _progress(len(items), desc, self.quiet) as bar:
            for fut in dask_as_completed(futures, loop=self.client.loop):
                i = index[fut.key]
                try:
                    out[i] = fut.result()
                except Exception as e:  # deserialisation on the worker, lost worker, ...
                    infra.append(f"dask task failed: {type(e).__name__}: {e}")
                fut.release()
                bar.update()
        _raise_on_infrastructure(infra, desc)
        return out  # type: ignore[return-value]

    def close(self) -> None:
        if self._own:
            self.client.close()


def make_executor(workers: int = 2, scheduler: Any = None, quiet: bool = False, sys_paths: Sequence[str] = ()):
    """Dask if ``scheduler`` is given (address, Client or cluster), else processes, else serial.

    Dask is an optional dependency (``pip install 'rspose[dask]'``); asking for it without it installed
    raises :class:`ExecutorError`."""
    if scheduler:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise ExecutorError("a Dask scheduler was given but dask.distributed is not installed "
                                "(pip install 'rspose[dask]')") from None
        _log.debug(f"executor: Dask, scheduler {scheduler}")
        return DaskExecutor(scheduler, quiet=quiet, sys_paths=sys_paths)
    if workers <= 1:
        _log.debug("executor: serial (this process)")
        return SerialExecutor(quiet=quiet)
    _log.debug(f"executor: {workers} local worker processes")
    return ProcessExecutor(workers, quiet=quiet)
