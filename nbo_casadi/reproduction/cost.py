"""What a full-size pass would cost: the per-run wall times measured in this pass, scaled to
the run counts at runs-scale 1 and the scenarios' full run length."""

from __future__ import annotations

import numpy as np

from ..montecarlo import Study, StudyOutcome
from ..scenario import load_scenario
from .plan import Planned
from .stats import ok


def full_size_estimate(
    studies: dict[str, Study],
    outcomes: dict[str, StudyOutcome],
    plan: dict[str, dict[tuple, Planned]],
    workers: int,
    horizon: int,
) -> dict:
    """Serial seconds per run measured per cell, scaled to the run counts at runs-scale 1 and
    the scenario's default run length; divided by the worker count. ``horizon``: the H of
    this pass (the estimate holds for it only)."""
    cells, serial = [], 0.0
    for scene, study in studies.items():
        planned = list(plan[scene].values())
        default_steps = load_scenario(study.source).steps
        for p, cl in zip(planned, study.cells, strict=True):
            recs = ok([r for r in outcomes[scene].records if r["cell"] == cl.name])
            if not recs:
                continue
            per_run = float(np.mean([r["timing"]["wall_time"] for r in recs]))
            steps = cl.scenario.steps
            full_steps = default_steps * p.steps_factor
            per_full_run = per_run * full_steps / steps
            serial += p.full_runs * per_full_run
            cells.append(
                {
                    "study": study.name,
                    "cell": cl.name,
                    "measured_run_s": per_run,
                    "steps": steps,
                    "full_steps": full_steps,
                    "full_runs": p.full_runs,
                    "est_full_cell_serial_h": p.full_runs * per_full_run / 3600,
                }
            )
    return {
        "horizon_measured": horizon,
        "note": "per-run wall times measured here (concurrent workers, shared machine), scaled "
        "linearly to the run counts at runs-scale 1 and the scenarios' full run length, for "
        "the studies run; valid for the horizon measured only (trajectories not included)",
        "serial_hours": serial / 3600,
        "workers": workers,
        "wall_hours_with_workers": serial / 3600 / max(workers, 1),
        "cells": cells,
    }
