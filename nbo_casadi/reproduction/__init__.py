"""The paper's section 6, reproduced (``nbo-reproduce``): its studies run as Monte Carlo
cells through :mod:`nbo_casadi.montecarlo`, with statistics, verdicts, figures and a summary.

The parts, one concept each:

- :mod:`.paper` -- the paper's numbers: betas, run counts, horizon, scenes, objectives, the
  overrides of each kind of cell;
- :mod:`.plan` -- the cells the selected studies need and their run counts, the sensitivity
  variants, the Monte Carlo study per scene, the records of a planned cell;
- :mod:`.trajectories` -- the single runs the trajectory figures draw, cached;
- :mod:`.stats` -- means, standard errors, ratios and paired comparisons of a cell's runs, the
  rows per objective and the trade-off curves;
- :mod:`.verdicts` -- the verdict on each claim of the paper, PASS/FAIL on each target, the
  sensitivity table;
- :mod:`.figures` -- the trajectory, cumulative-frequency and trade-off figures;
- :mod:`.network_study` -- the delayed and lost messages study: its cells, statistics,
  figures and summary section;
- :mod:`.sensing_study` -- the limited range, missed detections and clutter study: its
  cells, statistics, figures and summary section;
- :mod:`.scaling_study` -- the team sizes 2 to 64 in each coordination mode: its cells,
  statistics, figure and summary section;
- :mod:`.cost` -- what a pass costs: its results' run time over every invocation, and the
  estimate of a full-size pass from the measured run times;
- :mod:`.summary` -- ``summary.json`` and ``summary.md``;
- :mod:`.cli` -- the command line, ``main(argv) -> int``.

Every public name is re-exported here: ``from nbo_casadi.reproduction import main``.
"""

from .cli import main, parse_args
from .cost import full_size_estimate, run_time
from .figures import (
    DPI,
    SMALL_DPI,
    cdf_figure,
    objectives_figure,
    paper_figures,
    save,
    tradeoff_figure,
    trajectory_figure,
    trajectory_figures,
)
from .network_study import (
    NETWORK_DELAYS,
    NETWORK_LOSSES,
    NETWORK_SCENES,
    faults,
    network_cells,
    network_figures,
    network_markdown,
    network_results,
    policy_cell,
)
from .paper import (
    BETAS,
    CENTRAL,
    COMM,
    DIST,
    ERR,
    FIXED,
    GREEDY,
    OBJECTIVES,
    PAPER,
    REFERENCES,
    SCENARIOS,
    SENS_BETAS,
    STUDIES,
    STUDY_NAMES,
    TRADEOFF_BETAS,
    nbo,
)
from .plan import (
    Planned,
    cell_key,
    cell_records,
    make_studies,
    plan_cells,
    run_counts,
    scaled,
    sensitivity_variants,
)
from .scaling_study import (
    SCALING_MODES,
    SCALING_SIZES,
    scaling_cells,
    scaling_figures,
    scaling_markdown,
    scaling_results,
)
from .sensing_study import (
    SENSING_AXES,
    SENSING_BASE,
    SENSING_SCENES,
    sensing_cells,
    sensing_figures,
    sensing_markdown,
    sensing_results,
    sensor_overrides,
)
from .stats import (
    CellRecords,
    first,
    mean,
    objective_rows,
    ok,
    paired,
    paired_fraction_lower,
    pass_fail,
    ratio,
    sem,
    stats_row,
    tradeoff_curve,
    tradeoff_point,
    values,
)
from .summary import summary_markdown, write_summary_files
from .trajectories import run_trajectories, trajectory_specs
from .verdicts import (
    SENS_VERDICTS,
    distance_within_2x,
    fig9_tradeoff_target,
    paper_claims,
    reproduction_targets,
    sensitivity_table,
    verdict,
)

__all__ = [
    "NETWORK_DELAYS",
    "NETWORK_LOSSES",
    "NETWORK_SCENES",
    "faults",
    "network_cells",
    "network_figures",
    "network_markdown",
    "network_results",
    "policy_cell",
    "SCALING_MODES",
    "SCALING_SIZES",
    "scaling_cells",
    "scaling_figures",
    "scaling_markdown",
    "scaling_results",
    "SENSING_AXES",
    "SENSING_BASE",
    "SENSING_SCENES",
    "sensing_cells",
    "sensing_figures",
    "sensing_markdown",
    "sensing_results",
    "sensor_overrides",
    "BETAS",
    "CENTRAL",
    "COMM",
    "CellRecords",
    "DIST",
    "DPI",
    "ERR",
    "FIXED",
    "GREEDY",
    "OBJECTIVES",
    "PAPER",
    "Planned",
    "REFERENCES",
    "SCENARIOS",
    "SENS_BETAS",
    "SENS_VERDICTS",
    "SMALL_DPI",
    "STUDIES",
    "STUDY_NAMES",
    "TRADEOFF_BETAS",
    "cdf_figure",
    "cell_key",
    "cell_records",
    "distance_within_2x",
    "fig9_tradeoff_target",
    "first",
    "full_size_estimate",
    "main",
    "make_studies",
    "mean",
    "nbo",
    "objective_rows",
    "objectives_figure",
    "ok",
    "paired",
    "paired_fraction_lower",
    "paper_claims",
    "paper_figures",
    "parse_args",
    "pass_fail",
    "plan_cells",
    "ratio",
    "reproduction_targets",
    "run_counts",
    "run_time",
    "run_trajectories",
    "save",
    "scaled",
    "sem",
    "sensitivity_table",
    "sensitivity_variants",
    "stats_row",
    "summary_markdown",
    "tradeoff_curve",
    "tradeoff_figure",
    "tradeoff_point",
    "trajectory_figure",
    "trajectory_figures",
    "trajectory_specs",
    "values",
    "verdict",
    "write_summary_files",
]
