"""Regenerate every study of the paper's section 6, and the studies around it, into one folder.

    nbo-reproduce --out out/paper --figures docs/figures   # full size
    nbo-reproduce --out out/quick --runs-scale 0.04 --steps 10 --horizon 4
    nbo-reproduce --out out/paper --only tradeoff,sensitivity

(``python tools/reproduce_paper.py`` takes the same flags.) Studies (``--only`` takes a
comma list of their names; default: all of them):

- ``trajectories``: one run each (the scenario's own seed) on two UAVs / two targets: nbo at
  beta = 1, 50, 100 (Figs 1-3; beta 50 and 100 drawn beside the same run with
  ``planner.ectg: none``), nbo at beta 1 and greedy (Figs 6-7), the centralized planner;
- ``paper``: Figs 4-5, CDFs over 50 runs per beta of location error and comm cost, nbo at
  beta = 1, 50, 100 with the shipped objective (its cost-to-go after the horizon) and
  with the paper's truncated objective (Eq. 6, ``planner.ectg: none``), greedy, fixed and
  centralized beside as references; Fig 8, nbo (beta = 1) vs greedy over 200 runs; Fig 9,
  three UAVs, fixed vs optimised communication (nbo at beta = 1, and 50), 50 runs;
  centralized beside decentralized nbo (50 runs);
- ``tradeoff``: nbo's mean location error against its mean comm cost for beta in
  {0, 0.5, 1, 2, 5, 10, 20, 30, 50, 70, 100, 200} on two_uav and three_uav (20 runs per
  beta; 30 and 70 refine the stretch where three_uav's comm cost falls below half of fixed's),
  greedy, fixed and centralized as single points: one figure per scene;
- ``sensitivity``: one alternative value each for what the paper does not give -- process
  noise, comm range, Vmin, start geometry (``scenarios/two_uav_far_start.yaml``), run length
  (twice the scene's) -- with nbo at beta 1 and 100 and greedy (20 runs each): which
  verdicts move;
- ``network``: the question the paper leaves open, delayed and lost messages: delay d in
  {0, 1, 2, 4} steps and loss probability in {0, 0.2, 0.5} for nbo at beta 1 that books them
  and nbo that plans as if the network were perfect, fixed and greedy, on two_uav and
  three_uav, and nbo's trade-off curve at d = 2 beside d = 0 (20 runs per cell);
- ``objectives``: which objective to ship: the error-comm front over beta of Eq. 6, the team
  cost-to-go at w = 0.03, 0.1, 0.3 and the own one at 0.1, on two_uav and three_uav at their
  run length and at 3x, and from the far start, with the error at matched comm levels, each
  front's comm reach and the paired difference at the same beta (20 paired runs per point);
- ``budget``: agents that adapt their own beta to a comm budget C per agent and step
  (``planner.comm_budget``), at several C on both scenes at 1x and 3x the run length:
  whether they meet C, and their error against the fixed-beta front (20 runs per budget);
- ``fig9``: three_uav at beta 60, 70, 80, 90 against fixed, 50 paired runs each: whether a
  beta uses at most half of fixed's comm for at most 1.1x its error, with paired one-sided
  95 % bounds;
- ``sensing``: a sensor that sees only so far, misses and reports false alarms: max range
  in {250, 350, 500} m, detection probability in {0.5, 0.7, 0.9} and clutter in {0, 1, 4}
  false alarms per scan, one at a time about 350 m, 0.9, 0, beside the ideal sensor, for nbo
  at beta 1 that books Pd and q2 and nbo that does not, greedy and fixed, on two_uav and
  three_uav (20 paired runs per cell): error, GOSPA, comm, what awareness pays;
- ``scaling``: the team scenes of 2 to 64 UAVs (``scenarios/team_<N>.yaml``), nbo at beta 1
  with joint, neighbours-2 (up to 16) and shared plans, greedy, fixed with shared plans, and
  fixed and centralized up to 8 UAVs (20 paired runs per cell): error, comm, separation and
  time per decision against N.

Monte Carlo runs go through ``nbo_casadi.montecarlo`` (the engine of ``nbo-mc``): resumable
results files under ``OUT/<scene>``, one per scenario file, holding the cells of every study
selected (a cell several studies share -- policy, beta and scenario overrides -- runs once,
with the largest run count asked for). Seeds come from the study seed and the run index, the
same on any engine; run i uses the same seed in every cell and every scene (paired).
``--report`` runs nothing and summarizes the runs already there, each cell over the runs it
has (the trajectories study, which keeps no results file, is left out).

Writes PNGs (``--figures DIR`` also saves small copies there, e.g. ``docs/figures``),
``summary.md`` and ``summary.json`` on the studies of this pass: for each claim the paper's
section 6 makes (Figs 4-9, its decision time), whether our numbers reproduce it; the targets
the shipped objective (docs/model.md, 9: the truncated sum plus the ECTG) is held to
(PASS/FAIL, with the numbers, under both objectives); the per-beta comparison of the two
objectives; the trade-off curves; the sensitivity table; the wall time of this invocation,
the run time of the results over every invocation that computed them (a pass stopped and
resumed), and an estimate of a full-size pass.

Exit codes: 0 success, 2 bad input (flags, ``--set`` overrides, the cells they make, the
engine's options), each with a line ``nbo-reproduce: error: ...`` on stderr.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ..cli import EXIT_BAD_INPUT, EXIT_ERROR, EXIT_OK
from ..montecarlo import (
    Engine,
    Study,
    StudyError,
    StudyOutcome,
    code_versions,
    finished_runs,
    group_by_cell,
    interrupt_on_sigterm,
    run_study,
    summarize_cells,
)
from ..scenario import SEARCHES, ScenarioError, load_scenario, parse_set
from .budget_study import budget_figures, budget_results
from .cost import full_size_estimate, run_time
from .fig9_study import fig9_results
from .figures import paper_figures, tradeoff_figure, trajectory_figures
from .network_study import network_figures, network_results
from .objective_study import objective_figures, objective_results, objective_target
from .paper import PAPER, SCENARIOS, STUDIES
from .plan import cell_records, make_studies, plan_cells, run_counts
from .scaling_study import scaling_figures, scaling_results
from .sensing_study import sensing_figures, sensing_results
from .stats import CellRecords, objective_rows, tradeoff_curve
from .summary import record_wall_time, write_summary_files
from .trajectories import run_trajectories
from .verdicts import (
    fig9_tradeoff_target,
    paper_claims,
    reproduction_targets,
    sensitivity_table,
)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The flags (``argv``; None: ``sys.argv[1:]``)."""
    ap = argparse.ArgumentParser(prog="nbo-reproduce", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/paper", help="output folder (default: out/paper)")
    ap.add_argument("--runs-scale", type=float, default=1.0, help="fraction of the paper's runs")
    ap.add_argument(
        "--tradeoff-runs",
        type=int,
        help=f"runs per trade-off point (default: {PAPER['runs_tradeoff']} x runs-scale)",
    )
    ap.add_argument(
        "--sens-runs",
        type=int,
        help=f"runs per sensitivity cell (default: {PAPER['runs_sens']} x runs-scale)",
    )
    ap.add_argument("--steps", type=int, help="run length (default: each scenario's)")
    ap.add_argument("--horizon", type=int, help=f"H (default: the paper's {PAPER['H']})")
    ap.add_argument("--search", choices=SEARCHES, help="comm search (default: the scenario's)")
    ap.add_argument("--seed", type=int, default=2026, help="study seed (default 2026)")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override for every run, e.g. uav.min_separation=0 (repeatable)",
    )
    ap.add_argument(
        "--only", help=f"comma list of studies to run (default: all of {', '.join(STUDIES)})"
    )
    ap.add_argument("--figures", help="also save small copies of the PNGs here (e.g. docs/figures)")
    ap.add_argument("--workers", type=int, default=0, help="worker processes (default: cores)")
    ap.add_argument("--dask", action="store_true", help="start a local dask cluster")
    ap.add_argument("--scheduler", help="address of an existing dask scheduler")
    ap.add_argument(
        "--report",
        action="store_true",
        help="run nothing: write the summary and figures of the runs already in OUT (a pass "
        "stopped part way, or one still running; each cell counts the runs it has)",
    )
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    ap.add_argument(
        "--record",
        metavar="FILE",
        help="also write this invocation's wall time, the results' run time over every "
        "invocation and the configuration into FILE (e.g. docs/reproduction.md), replacing "
        "the block an earlier pass wrote there",
    )
    return ap.parse_args(argv)


def _bad_input(msg: str) -> int:
    print(f"nbo-reproduce: error: {msg}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _results(
    cell: CellRecords,
    selected: Sequence[str],
    n: dict[str, int],
    common: dict,
    studies: dict[str, Study],
    outcomes: dict[str, StudyOutcome],
    base_steps: int,
    out: Path,
    small: Path | None,
) -> tuple[dict, dict[str, Path]]:
    """The claims, targets, objective rows, trade-off curves and sensitivity table of the
    ``selected`` studies, and the figures of the paper and trade-off studies."""
    figs = {}
    claims, targets, objectives, tradeoff, sensitivity = [], [], None, {}, None
    if "paper" in selected:
        claims = paper_claims(cell, n, common, studies, outcomes)
        objectives = objective_rows(cell, n)
        targets = reproduction_targets(cell, n)
        figs.update(paper_figures(cell, n, out, small))
    if "tradeoff" in selected:
        for scene in ("two_uav", "three_uav"):
            tradeoff[scene] = tradeoff_curve(cell, scene, n["runs_tradeoff"])
            figs[f"tradeoff_{scene}"] = tradeoff_figure(
                out / f"tradeoff_{scene}.png", tradeoff[scene], small
            )
        targets.append(fig9_tradeoff_target(tradeoff["three_uav"]))
    if "sensitivity" in selected:
        sensitivity = sensitivity_table(cell, n["runs_sens"], base_steps)
    network = None
    if "network" in selected:
        network = network_results(cell, n["runs_network"])
        figs.update(network_figures(network, out, small))
    fronts = None
    if "objectives" in selected:
        fronts = objective_results(cell, n["runs_objectives"], common.get("steps"))
        figs.update(objective_figures(fronts, out, small))
        targets.append(objective_target(fronts))
    fig9 = fig9_results(cell, n["runs_fig9"]) if "fig9" in selected else None
    budget = None
    if "budget" in selected:
        budget = budget_results(cell, n["runs_budget"], common.get("steps"))
        figs.update(budget_figures(budget, out, small))
    sensing = None
    if "sensing" in selected:
        sensing = sensing_results(cell, n["runs_sensing"])
        figs.update(sensing_figures(sensing, out, small))
    scaling = None
    if "scaling" in selected:
        scaling = scaling_results(cell, n["runs_scaling"])
        figs.update(scaling_figures(scaling, out, small))
    results = {
        "claims": claims,
        "targets": targets,
        "objectives": objectives,
        "tradeoff": tradeoff,
        "sensitivity": sensitivity,
        "network": network,
        "objective_fronts": fronts,
        "comm_budget": budget,
        "fig9_window": fig9,
        "sensing": sensing,
        "scaling": scaling,
    }
    return results, figs


def main(argv: Sequence[str] | None = None) -> int:
    """Run the selected studies (``argv``: the flags of :func:`parse_args`) and write their
    figures and summary; 0 on success, 2 on bad input."""
    args = parse_args(argv)
    if not args.runs_scale > 0 or not math.isfinite(args.runs_scale):
        return _bad_input("--runs-scale must be > 0")
    for flag, value in (("--tradeoff-runs", args.tradeoff_runs), ("--sens-runs", args.sens_runs)):
        if value is not None and value < 2:
            return _bad_input(f"{flag} must be >= 2, got {value}")
    selected = STUDIES if args.only is None else tuple(s.strip() for s in args.only.split(","))
    unknown = [s for s in selected if s not in STUDIES]
    if unknown or not selected:
        return _bad_input(f"--only takes a comma list of {', '.join(STUDIES)}; got {args.only!r}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    small = Path(args.figures) if args.figures else None
    if small is not None:
        small.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    common = {}
    if args.steps is not None:
        common["steps"] = args.steps
    common["planner.horizon"] = args.horizon or PAPER["H"]
    if args.search:
        common["planner.search"] = args.search
    try:
        common.update(parse_set(args.set))
    except ScenarioError as exc:
        return _bad_input(str(exc))
    n = run_counts(args.runs_scale, args.tradeoff_runs, args.sens_runs)
    try:
        base_steps = args.steps or load_scenario(SCENARIOS / "two_uav.yaml").steps
        plan = plan_cells(selected, n, base_steps, args.steps)
        studies, names = make_studies(plan, args.seed, out, common)
        engine = (
            Engine(1, None, False)
            if args.report
            else Engine(args.workers, args.scheduler, args.dask)
        )
    except (StudyError, ScenarioError) as exc:
        return _bad_input(str(exc))
    walls, trajs, outcomes = {}, {}, {}
    interrupt_on_sigterm()
    try:
        with engine:
            if "trajectories" in selected and not args.report:
                t0 = time.perf_counter()
                trajs = run_trajectories(engine, common, out, args.quiet)
                walls["trajectories"] = time.perf_counter() - t0
            for scene, study in studies.items():
                t0 = time.perf_counter()
                if args.report:
                    outcomes[scene] = finished_runs(study)
                else:
                    outcomes[scene] = run_study(
                        study, engine, progress=not args.quiet, log=None if args.quiet else print
                    )
                walls[study.name] = time.perf_counter() - t0
    except KeyboardInterrupt:
        print(
            "nbo-reproduce: interrupted; finished runs are saved in "
            f"{out}, re-run the same command to resume",
            file=sys.stderr,
        )
        return EXIT_ERROR
    if args.report and not any(o.records for o in outcomes.values()):
        return _bad_input(f"--report: {out} holds no finished run of the studies selected")
    cell = cell_records(names, {scene: group_by_cell(o.records) for scene, o in outcomes.items()})
    figs = trajectory_figures(trajs, out, small) if trajs else {}
    results, more_figs = _results(
        cell, selected, n, common, studies, outcomes, base_steps, out, small
    )
    figs.update(more_figs)
    rows = {
        studies[s].name: summarize_cells(outcomes[s].records, [c.name for c in studies[s].cells])
        for s in studies
    }
    estimate = full_size_estimate(
        studies, outcomes, plan, engine.workers, common["planner.horizon"]
    )
    total = time.perf_counter() - t_start
    config = {
        "studies": list(selected),
        "runs_scale": args.runs_scale,
        "runs": {k.removeprefix("runs_"): v for k, v in n.items()},
        "steps": args.steps or "scenario default (two_uav 40, three_uav 20)",
        "horizon": common["planner.horizon"],
        "search": args.search or "scenario default",
        "seed": args.seed,
        "overrides": {k: common[k] for k in (i.partition("=")[0].strip() for i in args.set)},
        "engine": engine.describe(),
        "paper_size": args.runs_scale >= 1.0
        and args.steps is None
        and common["planner.horizon"] == PAPER["H"],
    }
    summary = {
        "config": config,
        **results,
        "cells": rows,
        "wall_time_s": {**walls, "total": total},
        "runs_computed": {studies[s].name: o.computed for s, o in outcomes.items()},
        "runs_reused": {studies[s].name: o.skipped for s, o in outcomes.items()},
        "code_versions": {studies[s].name: code_versions(o.records) for s, o in outcomes.items()},
        "run_seconds_in_results": {  # summed over all runs, whichever pass computed them
            studies[s].name: float(sum(r["timing"]["wall_time"] for r in o.records))
            for s, o in outcomes.items()
        },
        # every invocation that computed these results (a pass stopped and resumed)
        "run_time": run_time(r for o in outcomes.values() for r in o.records),
        "full_size_estimate": estimate,
        "figures": {k: str(v.name) for k, v in figs.items()},
        "small_figures": str(small) if small is not None else None,
    }
    markdown = write_summary_files(summary, out)
    if args.record:
        record_wall_time(Path(args.record), summary, argv)
    if not args.quiet:
        print(markdown.read_text())
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
