"""One run of a study, as a worker executes it: the simulation and its JSON record."""

from __future__ import annotations

import hashlib
import os
import socket
import time
from datetime import datetime, timezone
from pathlib import Path

from ..compile import COMPILE_ENV
from ..metrics import TIMING_KEYS
from ..results import to_jsonable
from ..scenario import parse_scenario
from .study import Task

_CODE_VERSION: str | None = None


def code_version() -> str:
    """Hash of this process's nbo_casadi sources (as on disk when first asked): stamped on
    every record, so a study resumed across code changes shows it mixes versions."""
    global _CODE_VERSION
    if _CODE_VERSION is None:
        h = hashlib.sha256()
        package = Path(__file__).resolve().parents[1]
        for path in sorted(package.rglob("*.py")):
            name = path.relative_to(package).as_posix()
            h.update(name.encode() + b"\0" + path.read_bytes())
        _CODE_VERSION = h.hexdigest()[:12]
    return _CODE_VERSION


def run_task(task: Task) -> dict:
    """Simulate one run and return its JSON record. Builds the NLPs in this process; unless
    ``NBO_COMPILE`` says otherwise, a structure's first solve waits for its compiled library
    (``wait``), so no run's numbers depend on when a background compile finished (compiled
    and uncompiled solves agree to about 1e-8, not to the bit)."""
    from ..simulation import run

    os.environ.setdefault(COMPILE_ENV, "wait")
    start = time.perf_counter()
    code = code_version()  # before the run imports anything more
    scenario = parse_scenario(task.scenario, task.source)
    status, error, metrics = "ok", None, {}
    try:
        result = run(scenario, seed=task.seed)
        metrics = result.metrics
    except Exception as exc:  # a run that fails is a result too (recorded, not retried)
        partial = getattr(exc, "partial", None)
        metrics = partial.metrics if partial is not None else {}
        status, error = "error", f"{type(exc).__name__}: {exc}"
    timing = {k: metrics.pop(k) for k in list(metrics) if k in TIMING_KEYS}
    timing["wall_time"] = time.perf_counter() - start
    return to_jsonable(
        {
            "study": task.study,
            "cell": task.cell,
            "index": task.index,
            "seed": task.seed,
            "fingerprint": task.fingerprint,
            "overrides": task.overrides,
            "status": status,
            "error": error,
            "metrics": metrics,
            "timing": timing,
            "worker": f"{socket.gethostname()}:{os.getpid()}",
            "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "code": code,
        }
    )


def run_trajectory(task: Task) -> dict:
    """One full run (per-step log included), for trajectory figures."""
    from ..simulation import run

    scenario = parse_scenario(task.scenario, task.source)
    return to_jsonable(run(scenario, seed=task.seed).to_dict())
