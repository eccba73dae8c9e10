"""What a pass costs: the time its runs took over every invocation that computed them
(:func:`run_time`), and what a full-size pass would cost (:func:`full_size_estimate`: the
per-run wall times measured in this pass, scaled to the run counts at runs-scale 1 and the
scenarios' full run length)."""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime, timezone

import numpy as np

from ..montecarlo import Study, StudyOutcome
from ..scenario import load_scenario
from .plan import Planned
from .stats import ok

BREAK_S = 60.0  # s: a longer time with no run in progress ends a stretch (a stopped pass)


def run_time(records: Iterable[dict], break_s: float = BREAK_S) -> dict:
    """The wall time during which the runs of ``records`` were computed, over however many
    invocations computed them: each run occupies [finished - wall_time, finished]; the
    intervals are merged into stretches where no gap exceeds ``break_s``, and the time is the
    stretches' summed length (a pass stopped and resumed counts its running time only; the
    set-up before the first run and the figures after the last are not in it)."""
    spans = sorted(
        (t - ((r.get("timing") or {}).get("wall_time") or 0.0), t)
        for r in records
        if r.get("finished")
        for t in [datetime.fromisoformat(r["finished"]).timestamp()]
    )
    stretches: list[list[float]] = []
    for start, end in spans:
        if stretches and start <= stretches[-1][1] + break_s:
            stretches[-1][1] = max(stretches[-1][1], end)
        else:
            stretches.append([start, end])

    def iso(t: float) -> str:
        return datetime.fromtimestamp(t, timezone.utc).isoformat(timespec="seconds")

    return {
        "seconds": float(sum(end - start for start, end in stretches)),
        "stretches": len(stretches),
        "first_start": iso(stretches[0][0]) if stretches else None,
        "last_finish": iso(stretches[-1][1]) if stretches else None,
    }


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
