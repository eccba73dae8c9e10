"""Writing run results: ``results.json`` (strict JSON: NaN/inf become null), atomically.

Layout of ``results.json``, in this order: ``scenario`` (resolved), ``seed``, ``policy``,
``metrics``, ``error``, ``steps`` (the per-step log, one step per line) and last
``timing``, the only wall-clock fields: ``wall_time`` (the run), ``decision_time_median``
and ``decision_time_p95`` and their ``_warm`` forms after the first step (of the metrics)
and ``decision_seconds`` (per step, per agent:
the ``seconds`` each decision took). Everything before ``timing`` depends only on the
scenario and the seed: two runs give byte-identical text up to the ``"timing"`` line.

Every file goes to a temporary file in the same folder, is fsynced and then renamed over
the target, so a reader (or a process killed mid-write) never sees half a file. A long
run's per-step log can be streamed to disk as it is made (:class:`StepLog`) and copied
into ``results.json`` step by step, so neither holds the whole log in memory.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import socket
import tempfile
from array import array
from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

TIMING_SECTION = "timing"


def to_jsonable(obj: Any) -> Any:
    """Plain JSON types: numpy -> lists/floats, tuples -> lists, non-finite floats -> None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. not permitted on this platform
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; on success it is fsynced and renamed
    over ``path`` (atomic), on an exception removed. ``suffix`` keeps an extension that a
    writer needs (``.png`` for matplotlib)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.fchmod(fd, 0o666 & ~_umask())  # the mode a plain open() would give (mkstemp: 0600)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json(data: Any, path: str | Path) -> Path:
    """Write strict JSON atomically (:func:`atomic_path`): a crash never leaves half a file."""
    return atomic_write_text(path, json.dumps(to_jsonable(data), indent=1, allow_nan=False) + "\n")


# ----- the per-step log and results.json ------------------------------------------------------
class StepLog:
    """A run's per-step log streamed to a JSON-lines file instead of held in memory.

    ``append`` writes one record per line (as :func:`to_jsonable` makes it); iterating reads
    them back one at a time, as often as asked (JSON keeps every float exactly), so metrics
    and plots work on it as on a list. ``len`` is the number of records. A pickled log
    arrives in another process as a read-only view of the records written so far (the
    figures drawn in a second process read it there)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w", encoding="utf-8")  # noqa: SIM115
        self._count = 0

    def append(self, record: dict) -> None:
        if self._file is None:
            raise ValueError(f"{self.path}: a read-only copy of a step log cannot be appended to")
        self._file.write(json.dumps(to_jsonable(record), allow_nan=False) + "\n")
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __getstate__(self) -> dict:
        if self._file is not None and not self._file.closed:
            self._file.flush()
        return {"path": self.path, "count": self._count}

    def __setstate__(self, state: dict) -> None:
        self.path, self._count, self._file = state["path"], state["count"], None

    def __iter__(self) -> Iterator[dict]:
        if self._file is not None and not self._file.closed:
            self._file.flush()
        with open(self.path, encoding="utf-8") as fh:
            for n, line in enumerate(fh):
                if n >= self._count:
                    break
                yield json.loads(line)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self._count))]
        if index < 0:
            index += self._count
        if not 0 <= index < self._count:
            raise IndexError("step log index out of range")
        for n, record in enumerate(self):
            if n == index:
                return record
        raise IndexError("step log index out of range")  # pragma: no cover

    def close(self, remove: bool = False) -> None:
        if self._file is not None:
            self._file.close()
        if remove:
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> StepLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close(remove=True)


def split_timing(metrics: dict) -> tuple[dict, dict]:
    """(metrics without wall-clock fields, those fields) by ``metrics.TIMING_KEYS``."""
    from .metrics import TIMING_KEYS

    kept = {k: v for k, v in metrics.items() if k not in TIMING_KEYS}
    timing = {k: v for k, v in metrics.items() if k in TIMING_KEYS}
    return kept, timing


def _step_without_timing(step: dict) -> tuple[dict, list]:
    """A step record with its decisions' ``seconds`` taken out, and those seconds."""
    seconds = []
    if "decisions" in step:
        decisions = []
        for d in step["decisions"]:
            d = dict(d)
            seconds.append(d.pop("seconds", None))
            decisions.append(d)
        step = {**step, "decisions": decisions}
    return step, seconds


def _head(result) -> tuple[dict, dict]:
    metrics, timing = split_timing(dict(result.metrics))
    head = {
        "scenario": result.scenario.to_dict(),
        "seed": result.seed,
        "policy": result.policy,
        "metrics": metrics,
        "error": result.error,
    }
    return head, {"wall_time": result.wall_time, **timing}


def results_dict(result) -> dict:
    """A run result (``simulation.RunResult``) as the ``results.json`` mapping (module
    docstring), in memory."""
    head, timing = _head(result)
    steps, seconds = [], []
    for step in result.steps:
        clean, secs = _step_without_timing(step)
        steps.append(clean)
        seconds.append(secs)
    return to_jsonable(
        {**head, "steps": steps, TIMING_SECTION: {**timing, "decision_seconds": seconds}}
    )


def write_results(result, path: str | Path) -> Path:
    """Write ``result`` as ``results.json`` (module docstring) atomically, one step at a
    time: the steps are read from ``result.steps`` (a list or a :class:`StepLog`) and
    written as they come, so the whole log is never in memory as JSON."""
    head, timing = _head(result)
    head = to_jsonable(head)
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write("{\n")
        for key, value in head.items():
            text = json.dumps(value, indent=1, allow_nan=False).replace("\n", "\n ")
            fh.write(f" {json.dumps(key)}: {text},\n")
        fh.write(' "steps": [')
        seconds = array("d")  # every decision's seconds, flat, and how many per step
        per_step = array("l")
        for n, step in enumerate(result.steps):
            clean, secs = _step_without_timing(step)
            seconds.extend(math.nan if s is None else s for s in secs)
            per_step.append(len(secs))
            text = json.dumps(to_jsonable(clean), allow_nan=False)
            fh.write(("\n  " if n == 0 else ",\n  ") + text)
        fh.write("\n ],\n" if per_step else "],\n")
        fh.write(f" {json.dumps(TIMING_SECTION)}: {{")
        for key, value in to_jsonable(timing).items():
            fh.write(f"{json.dumps(key)}: {json.dumps(value, allow_nan=False)}, ")
        fh.write('"decision_seconds": [')
        start = 0
        for n, count in enumerate(per_step):
            row = to_jsonable(list(seconds[start : start + count]))
            fh.write((", " if n else "") + json.dumps(row, allow_nan=False))
            start += count
        fh.write("]}\n}\n")
    return Path(path)


def without_timings(obj: Any) -> Any:
    """A copy of a results structure without wall-clock fields (the ``timing`` section and
    every key of ``metrics.TIMING_KEYS``), for comparing two runs."""
    from .metrics import TIMING_KEYS

    if isinstance(obj, dict):
        return {
            k: without_timings(v)
            for k, v in obj.items()
            if k not in TIMING_KEYS and k != TIMING_SECTION
        }
    if isinstance(obj, list):
        return [without_timings(v) for v in obj]
    return obj


def results_scenario_name(path: str | Path, limit: int = 1 << 20) -> str | None:
    """The scenario name recorded in a ``results.json`` (read from its first ``limit``
    bytes: ``scenario`` is its first key), or None if the file is not one."""
    try:
        with open(path, "rb") as fh:
            text = fh.read(limit).decode("utf-8", errors="replace")
    except OSError:
        return None
    start = text.find('"scenario"')
    colon = text.find(":", start)
    if start < 0 or colon < 0 or text[:start].strip() != "{":
        return None
    try:
        scenario, _ = json.JSONDecoder().raw_decode(text[colon + 1 :].lstrip())
    except ValueError:
        return None
    name = scenario.get("name") if isinstance(scenario, dict) else None
    return name if isinstance(name, str) else None


# ----- one writer per output folder -----------------------------------------------------------
class FolderInUse(RuntimeError):
    """Another process holds the output folder's lock; the message names it."""


_HELD: dict[Path, list] = {}  # folder -> [open lock file, depth]: re-entrant in one process


class OutputLock:
    """An exclusive, non-blocking lock on an output folder (``fcntl.flock`` on ``.nbo.lock``
    in it), re-entrant within one process. The holder writes its pid, host, program and
    start time into the lock file; a second process gets :class:`FolderInUse` naming them.
    The operating system releases the lock when the holder exits, however it exits."""

    NAME = ".nbo.lock"

    def __init__(self, folder: str | Path, program: str):
        self.folder = Path(folder)
        self.program = program
        self._key: Path | None = None

    def acquire(self) -> OutputLock:
        self.folder.mkdir(parents=True, exist_ok=True)
        key = self.folder.resolve()
        if key in _HELD:
            _HELD[key][1] += 1
            self._key = key
            return self
        path = key / self.NAME
        fh = open(path, "a+", encoding="utf-8")  # noqa: SIM115
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = _read_holder(fh)
                fh.close()
                raise FolderInUse(
                    f"{self.folder} is in use by {_describe(holder)}; wait for it "
                    "to end or use another --out"
                ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(
            json.dumps(
                {
                    "pid": os.getpid(),
                    "host": socket.gethostname(),
                    "program": self.program,
                    "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                }
            )
            + "\n"
        )
        fh.flush()
        _HELD[key] = [fh, 1]
        self._key = key
        return self

    def release(self) -> None:
        if self._key is None:
            return
        entry = _HELD[self._key]
        entry[1] -= 1
        if entry[1] == 0:
            del _HELD[self._key]
            entry[0].close()  # closing the file releases the flock
        self._key = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read_holder(fh) -> str:
    """The lock file's record of its holder (which writes it right after locking)."""
    import time

    for _ in range(20):
        fh.seek(0)
        text = fh.read().strip()
        if text:
            return text
        time.sleep(0.025)
    return ""


def _describe(holder: str) -> str:
    try:
        info = json.loads(holder)
        return f"{info['program']} (pid {info['pid']} on {info['host']}, since {info['started']})"
    except (ValueError, KeyError, TypeError):
        return "another process (pid not yet recorded)"
