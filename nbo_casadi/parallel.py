"""Parallel planning of the N agents of one step, in processes.

The N plans of a step are independent (each reads only its own :class:`AgentView`), so they
can run at once. Threads would not help: IPOPT's linear solver (MUMPS) and CasADi's
evaluation hold the process, so the agents plan in worker processes, each holding its own
planner made from the run's scenario and policy name. Planning is a pure function of the
view (no random numbers, the warm start travels in the view), so the decisions are the
very ones a serial run makes; the order of the returned decisions is the agents' order.

Opt-in with the environment variable ``NBO_WORKERS`` (number of processes, e.g. 2). It pays
only when a step's plans are long against the ~1-2 ms of pickling per agent and when cores
are free (``tools/bench.py`` measures it on the whole two_uav run). With it unset, or 1, or
a planner that is not one of the registered policies, planning stays serial in-process.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor

WORKERS_ENV = "NBO_WORKERS"

_pool: ProcessPoolExecutor | None = None
_pool_key: tuple | None = None
_worker_planner = None


def workers() -> int:
    """Worker processes asked for by ``NBO_WORKERS`` (0 or 1: serial)."""
    try:
        return max(int(os.environ.get(WORKERS_ENV, "0")), 0)
    except ValueError:
        return 0


def _init(scenario, policy: str) -> None:
    global _worker_planner
    from .policies import make_planner

    _worker_planner = make_planner(scenario, policy)


def _plan(view):
    return _worker_planner.plan(view)


def _shutdown() -> None:
    global _pool, _pool_key
    if _pool is not None:
        _pool.shutdown(wait=True, cancel_futures=True)
    _pool, _pool_key = None, None


atexit.register(_shutdown)


def _get_pool(scenario, policy: str, n: int) -> ProcessPoolExecutor:
    global _pool, _pool_key
    key = (scenario, policy, n, os.environ.get("NBO_COMPILE"))
    if _pool is None or _pool_key != key:
        _shutdown()
        _pool = ProcessPoolExecutor(
            n, mp.get_context("spawn"), initializer=_init, initargs=(scenario, policy)
        )
        _pool_key = key
    return _pool


def plan_views(planner, views: list, scenario) -> list:
    """Every agent's decision for ``views``: in ``NBO_WORKERS`` processes when asked for and
    the planner is a registered policy of ``scenario``, else serially."""
    from .policies import PLANNERS

    n = min(workers(), len(views))
    if n <= 1 or planner.name not in PLANNERS:
        return [planner.plan(view) for view in views]
    pool = _get_pool(scenario, planner.name, n)
    return list(pool.map(_plan, views))
