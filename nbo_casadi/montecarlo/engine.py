"""Where a study's tasks run: in process (``workers=1``), a local process pool
(``workers>1``), or dask.distributed (an existing scheduler, or a local cluster started
here). A task carries only the resolved scenario mapping and the seed; each worker builds
(and caches) its NLPs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from .study import StudyError, Task


def interrupt_on_sigterm() -> None:
    """Let SIGTERM interrupt the command as Ctrl-C does (KeyboardInterrupt): the study then
    shuts its worker pool down and keeps its finished runs, where the default action killed
    the main process alone and left the pool's workers behind. For the command-line tools
    (main thread only); a library caller keeps its own handlers."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, signal.default_int_handler)


@dataclass
class Engine:
    """Where tasks run: ``workers`` processes locally, or a dask cluster.

    ``scheduler``: address of an existing dask scheduler; ``dask=True``: start a local dask
    cluster of ``workers`` single-threaded worker processes on 127.0.0.1 (stopped at close).
    """

    workers: int = 0  # 0: the machine's cores
    scheduler: str | None = None
    dask: bool = False
    restarts: int = 3  # how often a task lost to a worker fault is run again
    _client: Any = None
    _cluster: Any = None

    def __post_init__(self):
        if isinstance(self.workers, bool) or not isinstance(self.workers, int):
            raise StudyError(f"--workers must be an integer, got {self.workers!r}")
        if self.workers < 0:
            raise StudyError(f"--workers must be >= 1, got {self.workers}")
        if self.workers == 0:
            self.workers = os.cpu_count() or 1
        if self.scheduler and self.dask:
            raise StudyError("--scheduler and --dask exclude each other")

    def describe(self) -> str:
        if self.scheduler:
            return f"dask scheduler {self.scheduler}"
        if self.dask:
            return f"local dask cluster, {self.workers} worker processes"
        if self.workers == 1:
            return "1 worker (in process)"
        return f"local process pool, {self.workers} workers"

    def client(self):
        if self._client is None and (self.scheduler or self.dask):
            import logging

            from distributed import Client, LocalCluster

            if self.scheduler:
                try:
                    self._client = Client(self.scheduler, timeout=15)
                except (OSError, TimeoutError) as exc:
                    raise StudyError(
                        f"cannot connect to the dask scheduler at {self.scheduler}: {exc}"
                    ) from None
            else:
                self._cluster = LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
                self._client = Client(self._cluster)
        return self._client

    def map_unordered(self, fn: Callable[[Task], dict], tasks: Sequence[Task]) -> Iterator[dict]:
        """Results of ``fn`` over ``tasks`` as each finishes, each task's result once.

        Worker faults lose no task. On dask the scheduler reruns the tasks of a worker that
        died (its nanny starts a new one); a task that dask gives up on (``KilledWorker``:
        every worker it ran on died) is submitted again, up to ``restarts`` times. A local
        pool whose worker process died (``BrokenProcessPool``) is replaced by a new one that
        runs the tasks not yet returned, up to ``restarts`` times."""
        if not tasks:
            return
        client = self.client()
        if client is not None:
            yield from self._map_dask(client, fn, tasks)
            return
        if self.workers == 1 or len(tasks) == 1:
            for t in tasks:
                yield fn(t)
            return
        yield from self._map_pool(fn, tasks)

    def _map_dask(self, client, fn, tasks) -> Iterator[dict]:
        from distributed import KilledWorker, as_completed

        def submit(t: Task, attempt: int):
            key = f"{fn.__name__}-{t.study}-{t.cell}-{t.index}-{t.seed}"
            return client.submit(fn, t, key=key if attempt == 0 else f"{key}-again{attempt}")

        futures = {submit(t, 0): (t, 0) for t in tasks}
        queue = as_completed(list(futures))
        try:
            for fut in queue:
                t, attempt = futures.pop(fut)
                try:
                    result = fut.result()
                except KilledWorker:
                    if attempt >= self.restarts:
                        raise
                    again = submit(t, attempt + 1)
                    futures[again] = (t, attempt + 1)
                    queue.add(again)
                    continue
                yield result
        finally:
            for fut in futures:
                fut.cancel()

    def _map_pool(self, fn, tasks) -> Iterator[dict]:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        left = list(tasks)
        for attempt in range(self.restarts + 1):
            pool = ProcessPoolExecutor(
                max_workers=min(self.workers, len(left)),
                mp_context=multiprocessing.get_context("spawn"),
            )
            futures = {pool.submit(fn, t): t for t in left}
            returned: set[int] = set()
            try:
                for fut in as_completed(futures):
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        if attempt >= self.restarts:
                            raise
                        break  # a worker died: keep what finished, rerun the rest
                    returned.add(id(fut))
                    yield result
                else:
                    return
                for fut in futures:  # finished before the pool broke
                    if id(fut) not in returned and fut.done() and fut.exception() is None:
                        returned.add(id(fut))
                        yield fut.result()
                left = [t for fut, t in futures.items() if id(fut) not in returned]
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
            if not left:
                return

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
