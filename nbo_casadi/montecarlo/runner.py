"""Running a study: the unfinished runs of its log, on an engine, appended as they finish."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from ..results import FolderInUse, OutputLock
from .engine import Engine
from .log import ResultsLog, pending_tasks, read_results
from .study import Study, StudyError
from .worker import run_task


@dataclass
class StudyOutcome:
    records: list[dict]  # this study's records, in task order
    computed: int  # runs computed by this call
    skipped: int  # runs found finished in the results file
    note: str | None  # a repaired interrupted write, if any
    seconds: float

    @property
    def failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.records)


def run_study(
    study: Study,
    engine: Engine,
    progress: bool = True,
    log: Callable[[str], None] | None = print,
    retry_failed: bool = False,
) -> StudyOutcome:
    """Run every unfinished run of ``study`` on ``engine``, appending results as they finish
    (with ``retry_failed``, also the runs whose last record is a failure).

    The study's output folder is locked for the call (:class:`~nbo_casadi.results.OutputLock`;
    a second process on it gets :class:`StudyError` naming the holder), and each run is
    appended once, even if an engine delivered it twice."""
    try:
        lock = OutputLock(study.out, "nbo-mc").acquire()
    except FolderInUse as exc:
        raise StudyError(str(exc)) from None
    try:
        return _run_locked(study, engine, progress, log, retry_failed)
    finally:
        lock.release()


def finished_runs(study: Study) -> StudyOutcome:
    """The runs of ``study`` already in its results file, in task order, running none.

    Reads without the lock, so it also reads a study another process is still running (its
    last line, if cut short mid-write, is left out and the file left as it is)."""
    records, note = read_results(study.results_path)
    _todo, done = pending_tasks(study, records)
    return StudyOutcome(done, 0, len(done), note, 0.0)


def _run_locked(study, engine, progress, log, retry_failed) -> StudyOutcome:
    start = time.perf_counter()
    results = ResultsLog(study.results_path)  # locks the file before reading it
    try:
        records, note = read_results(study.results_path, repair=True)
        todo, done = pending_tasks(study, records, retry_failed)
    except BaseException:
        results.close()
        raise
    say = log or (lambda _msg: None)
    if note:
        say(note)
    total = len(todo) + len(done)
    say(
        f"{study.name}: {len(study.cells)} cell(s), {total} run(s); {len(done)} already in "
        f"{study.results_path}, {len(todo)} to run on {engine.describe()}"
    )
    finished: dict[tuple[str, int], dict] = {(r["cell"], r["index"]): r for r in done}
    wanted = {t.key for t in todo}
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=len(done), desc=study.name, unit="run", smoothing=0.1)
    try:
        for rec in engine.map_unordered(run_task, todo):
            key = (rec["cell"], rec["index"])
            if key not in wanted:  # delivered twice (a task rerun after a worker fault)
                continue
            wanted.discard(key)
            results.append(rec)
            finished[key] = rec
            if bar is not None:
                bar.update(1)
    finally:
        results.close()
        if bar is not None:
            bar.close()
    ordered = [finished[t.key] for t in study.tasks()]
    return StudyOutcome(ordered, len(todo), len(done), note, time.perf_counter() - start)
