"""Monte Carlo studies (``nbo-mc``): a grid of cells (policy, beta, other overrides) x runs.

The parts, one concept each:

- :mod:`.study` -- the study definition (cells, seeds, tasks) from a study or scenario file;
- :mod:`.worker` -- one run as a worker executes it, and its JSON record;
- :mod:`.engine` -- where tasks run: in process, a local process pool, or dask.distributed;
- :mod:`.log` -- the run log ``results.jsonl``: reading, appending, what is left to run;
- :mod:`.runner` -- running (or resuming) a study on an engine;
- :mod:`.report` -- per-cell statistics, the summary table and files, the CDF plots.

Every public name is re-exported here: ``from nbo_casadi.montecarlo import run_study``.
"""

from .engine import Engine, interrupt_on_sigterm
from .log import REQUIRED, ResultsLog, pending_tasks, read_results
from .report import (
    METRICS,
    code_versions,
    format_table,
    group_by_cell,
    paired_differences,
    plot_ecdf,
    plot_paired,
    plot_results,
    summarize_cells,
    write_summary,
)
from .runner import StudyOutcome, finished_runs, run_study
from .study import (
    STUDY_KEYS,
    Cell,
    Study,
    StudyError,
    Task,
    cell_name,
    expand_grid,
    fingerprint,
    load_study,
    make_study,
)
from .worker import code_version, run_task, run_trajectory

__all__ = [
    "Cell",
    "Engine",
    "interrupt_on_sigterm",
    "METRICS",
    "REQUIRED",
    "ResultsLog",
    "STUDY_KEYS",
    "Study",
    "StudyError",
    "StudyOutcome",
    "Task",
    "cell_name",
    "code_version",
    "code_versions",
    "expand_grid",
    "finished_runs",
    "fingerprint",
    "format_table",
    "group_by_cell",
    "load_study",
    "make_study",
    "paired_differences",
    "pending_tasks",
    "plot_ecdf",
    "plot_paired",
    "plot_results",
    "read_results",
    "run_study",
    "run_task",
    "run_trajectory",
    "summarize_cells",
    "write_summary",
]
