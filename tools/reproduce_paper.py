#!/usr/bin/env python
"""Regenerate every study of the paper's section 6, and the studies around it, into one folder.

    python tools/reproduce_paper.py --out out/paper --figures docs/figures   # full size
    python tools/reproduce_paper.py --out out/quick --runs-scale 0.04 --steps 10 --horizon 4
    python tools/reproduce_paper.py --out out/paper --only tradeoff,sensitivity

Studies (``--only`` takes a comma list of their names; default: all of them):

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
  verdicts move.

Monte Carlo runs go through ``nbo_casadi.montecarlo`` (the engine of ``nbo-mc``): resumable
results files under ``OUT/<scene>``, one per scenario file, holding the cells of every study
selected (a cell several studies share -- policy, beta and scenario overrides -- runs once,
with the largest run count asked for). Seeds come from the study seed and the run index, the
same on any engine; run i uses the same seed in every cell and every scene (paired).

Writes PNGs (``--figures DIR`` also saves small copies there, e.g. ``docs/figures``),
``summary.md`` and ``summary.json`` on the studies of this pass: for each claim the paper's
section 6 makes (Figs 4-9, its decision time), whether our numbers reproduce it; the targets
the shipped objective (docs/model.md, 9: the truncated sum plus the ECTG) is held to
(PASS/FAIL, with the numbers, under both objectives); the per-beta comparison of the two
objectives; the trade-off curves; the sensitivity table; wall times and an estimate of a
full-size pass.

Paper choices not stated there: beta = 1 for Figs 6-9 (the scene of Fig 1); 50 runs for
Fig 9; 20 runs per trade-off and sensitivity point.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nbo_casadi.montecarlo import (  # noqa: E402
    Engine,
    StudyError,
    Task,
    code_versions,
    fingerprint,
    format_table,
    group_by_cell,
    make_study,
    plot_ecdf,
    run_study,
    run_trajectory,
    summarize_cells,
)
from nbo_casadi.results import to_jsonable, write_json  # noqa: E402
from nbo_casadi.scenario import SEARCHES, ScenarioError, load_scenario, parse_set  # noqa: E402

SCENARIOS = ROOT / "scenarios"
BETAS = (1, 50, 100)
TRADEOFF_BETAS = (0, 0.5, 1, 2, 5, 10, 20, 30, 50, 70, 100, 200)
SENS_BETAS = (1, 100)
PAPER = {
    "runs_beta": 50,
    "runs_greedy": 200,
    "runs_fixed": 50,
    "runs_central": 50,
    "runs_tradeoff": 20,  # not the paper's: per trade-off point
    "runs_sens": 20,  # not the paper's: per sensitivity cell
    "H": 6,
}
STUDIES = ("trajectories", "paper", "tradeoff", "sensitivity")
STUDY_NAMES = {  # scene -> the name of its Monte Carlo study (results in OUT/<scene>)
    "two_uav": "paper_two_uav",
    "three_uav": "paper_three_uav",
    "two_uav_far_start": "paper_two_uav_far_start",
}
OBJECTIVES = {"shipped": "shipped objective (with the ECTG)", "none": "Eq. 6 (ECTG none)"}
DPI, SMALL_DPI = 110, 80
ERR, COMM, DIST = "avg_location_error", "avg_comm_cost", "avg_target_uav_distance"


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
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
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    return ap.parse_args(argv)


def scaled(n: int, scale: float) -> int:
    return max(2, int(round(n * scale)))


def ok(recs):
    return [r for r in recs if r["status"] == "ok"]


def first(recs, n):
    return [r for r in recs if r["index"] < n]


def values(recs, metric):
    return [r["metrics"][metric] for r in ok(recs)]


def mean(recs, metric):
    vals = values(recs, metric)
    return float(np.mean(vals)) if vals else float("nan")


def sem(recs, metric):
    vals = values(recs, metric)
    return float(np.std(vals, ddof=1) / math.sqrt(len(vals))) if len(vals) > 1 else float("nan")


def ratio(a, b):
    return a / b if b > 0 else float("nan")


def nbo(beta, ectg: str = "shipped") -> dict:
    """A cell's overrides: nbo at ``beta``; the shipped objective unless ``ectg`` says so."""
    over = {"policy": "nbo", "planner.beta": float(beta)}
    if ectg != "shipped":
        over["planner.ectg"] = ectg
    return over


GREEDY, FIXED, CENTRAL = {"policy": "greedy"}, {"policy": "fixed"}, {"policy": "centralized"}


# ----- the plan: which cells of which scene, how many runs -----------------------------------
class Planned:
    """A cell of the plan: its overrides and run counts (a plain class: the tool is also
    loaded from its file, outside ``sys.modules``, where dataclasses cannot resolve it)."""

    def __init__(self, over: dict, runs: int, full_runs: int, steps_factor: int = 1):
        self.over = over
        self.runs = runs
        self.full_runs = full_runs  # at runs-scale 1
        self.steps_factor = steps_factor  # run length relative to the scene's (2: the variant)


def _key(over: dict) -> tuple:
    return tuple(sorted(over.items()))


def sensitivity_variants(base_steps: int) -> list[dict]:
    """One alternative value each for what the paper does not give (on two_uav)."""
    base = load_scenario(SCENARIOS / "two_uav.yaml")
    far = load_scenario(SCENARIOS / "two_uav_far_start.yaml")
    return [
        {
            "name": "process_noise",
            "what": "target process noise q [m^2/s^3]",
            "base": base.q_tilde,
            "alt": 0.2,
            "scene": "two_uav",
            "over": {"target_motion.process_noise": 0.2},
        },
        {
            "name": "comm_range",
            "what": "comm range d_c [m]",
            "base": base.comm_range,
            "alt": 300.0,
            "scene": "two_uav",
            "over": {"network.comm_range": 300.0},
        },
        {
            "name": "speed_min",
            "what": "Vmin [m/s]",
            "base": base.v_min,
            "alt": 18.0,
            "scene": "two_uav",
            "over": {"uav.speed_min": 18.0},
        },
        {
            "name": "far_start",
            "what": "UAV start y [m], two_uav_far_start.yaml",
            "base": base.uav_states[0][1],
            "alt": far.uav_states[0][1],
            "scene": "two_uav_far_start",
            "over": {},
        },
        {
            "name": "steps",
            "what": "run length [steps]",
            "base": base_steps,
            "alt": 2 * base_steps,
            "scene": "two_uav",
            "over": {"steps": 2 * base_steps},
            "steps_factor": 2,
        },
    ]


def run_counts(scale: float, tradeoff_runs: int | None, sens_runs: int | None) -> dict[str, int]:
    """Runs per kind of cell: the paper's counts times ``scale``; the trade-off and
    sensitivity counts (ours, not the paper's) may be given outright."""
    n = {k: scaled(v, scale) for k, v in PAPER.items() if k.startswith("runs_")}
    if tradeoff_runs is not None:
        n["runs_tradeoff"] = tradeoff_runs
    if sens_runs is not None:
        n["runs_sens"] = sens_runs
    return n


def plan_cells(selected, n: dict[str, int], base_steps) -> dict[str, dict[tuple, Planned]]:
    plan: dict[str, dict[tuple, Planned]] = {}

    def add(scene, over, runs_key, steps_factor=1):
        cells = plan.setdefault(scene, {})
        runs, full = n[runs_key], PAPER[runs_key]
        cell = cells.get(_key(over))
        if cell is None:
            cells[_key(over)] = Planned(dict(over), runs, full, steps_factor)
        else:
            cell.runs, cell.full_runs = max(cell.runs, runs), max(cell.full_runs, full)

    if "paper" in selected:
        add("two_uav", nbo(1), "runs_greedy")  # Figs 4, 5 (first 50) and Fig 8 (200)
        for b in BETAS:
            add("two_uav", nbo(b), "runs_beta")
            add("two_uav", nbo(b, "none"), "runs_beta")
        add("two_uav", GREEDY, "runs_greedy")
        add("two_uav", FIXED, "runs_beta")
        add("two_uav", CENTRAL, "runs_central")
        add("three_uav", FIXED, "runs_fixed")
        add("three_uav", nbo(1), "runs_fixed")
        add("three_uav", nbo(50), "runs_fixed")  # beyond: how beta moves Fig 9
    if "tradeoff" in selected:
        for scene in ("two_uav", "three_uav"):
            for b in TRADEOFF_BETAS:
                add(scene, nbo(b), "runs_tradeoff")
            for ref in (GREEDY, FIXED, CENTRAL):
                add(scene, ref, "runs_tradeoff")
    if "sensitivity" in selected:
        for v in [None, *sensitivity_variants(base_steps)]:
            scene = "two_uav" if v is None else v["scene"]
            extra = {} if v is None else v["over"]
            factor = 1 if v is None else v.get("steps_factor", 1)
            for over in (*(nbo(b) for b in SENS_BETAS), GREEDY):
                add(scene, {**over, **extra}, "runs_sens", factor)
    return plan


# ----- trajectories ---------------------------------------------------------------------------
def trajectory_specs() -> dict[str, dict]:
    specs = {f"nbo_beta{b}": nbo(b) for b in BETAS}
    specs.update({f"nbo_beta{b}_ectg_none": nbo(b, "none") for b in BETAS[1:]})
    specs["greedy"], specs["centralized"] = GREEDY, CENTRAL
    return specs


def trajectories(engine, base_overrides, out: Path, quiet: bool) -> dict[str, dict]:
    """One full run per figure (the scenario's own seed), cached in OUT/trajectories."""
    folder = out / "trajectories"
    folder.mkdir(parents=True, exist_ok=True)
    done, tasks = {}, []
    for name, over in trajectory_specs().items():
        sc = load_scenario(SCENARIOS / "two_uav.yaml", {**base_overrides, **over})
        raw = to_jsonable(sc.to_dict())
        fp = fingerprint(raw, sc.seed)
        path = folder / f"{name}.json"
        if path.exists():
            data = json.loads(path.read_text())
            if data.get("fingerprint") == fp:
                done[name] = data
                continue
        tasks.append(Task("trajectories", name, 0, sc.seed, raw, sc.source, fp, over))
    if not quiet:
        print(f"trajectories: {len(done)} cached, {len(tasks)} to run on {engine.describe()}")
    for result in engine.map_unordered(_named_trajectory, tasks):
        write_json(result, folder / f"{result['name']}.json")
        done[result["name"]] = result
    return done


def _named_trajectory(task: Task) -> dict:
    result = run_trajectory(task)
    result["name"], result["fingerprint"] = task.cell, task.fingerprint
    return result


# ----- figures --------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path, small: Path | None) -> Path:
    """``path`` at DPI; with ``small``, a small copy of the same figure there too."""
    plt = _plt()
    fig.savefig(path, dpi=DPI)
    if small is not None:
        fig.savefig(small / path.name, dpi=SMALL_DPI)
    plt.close(fig)
    return path


def trajectory_figure(panels, path: Path, small: Path | None) -> Path:
    """panels: list of (run, title), drawn side by side."""
    from nbo_casadi.plots import plot_trajectories

    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 5.2), squeeze=False)
    for ax, (run, title) in zip(axes[0], panels, strict=True):
        plot_trajectories(run["steps"], path, title=title, ax=ax)
    fig.tight_layout()
    return save(fig, path, small)


def cdf_figure(path: Path, panels, small: Path | None, suptitle: str = "") -> Path:
    """panels: list of (cells {label: records}, metric, title)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 4.2), squeeze=False)
    for ax, (cells, metric, title) in zip(axes[0], panels, strict=True):
        plot_ecdf(ax, cells, metric)
        ax.set_title(title)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return save(fig, path, small)


def objectives_figure(path: Path, cells, small: Path | None) -> Path:
    """CDFs of error and comm cost per beta, both objectives: colour = beta, dashed = Eq. 6."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11.2, 4.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    panels = (
        (axes[0], ERR, "location error", "average target-location error [m^2]"),
        (axes[1], COMM, "comm cost", "average communication cost"),
    )
    for ax, metric, title, xlabel in panels:
        for n, b in enumerate(BETAS):
            for ectg, style in (("shipped", "-"), ("none", "--")):
                vals = values(cells[(b, ectg)], metric)
                if vals:
                    label = f"beta {b}, {OBJECTIVES[ectg]} (n={len(vals)})"
                    ax.ecdf(vals, color=colors[n % len(colors)], linestyle=style, label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("cumulative frequency")
        ax.set_title(f"two UAVs: {title}, shipped objective vs Eq. 6")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    return save(fig, path, small)


def tradeoff_figure(path: Path, curve: dict, small: Path | None) -> Path:
    """x = mean comm cost, y = mean location error; nbo points joined and labelled by beta."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    pts = curve["nbo"]
    _mean_points(ax, pts, fmt="o-", ms=4, lw=1.2, label="nbo (labels: beta)")
    at: dict[tuple, list] = {}  # points that coincide share one label
    for p in pts:
        at.setdefault((round(p["comm"], 9), round(p["error"], 9)), []).append(p["beta"])
    for (x, y), betas in at.items():
        label = ", ".join(f"{b:g}" for b in betas)
        ax.annotate(label, (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8)
    for name, marker in (("greedy", "s"), ("fixed", "^"), ("centralized", "D")):
        p = curve["references"].get(name)
        if p is not None and math.isfinite(p["error"]):
            _mean_points(ax, [p], fmt=marker, ms=6, label=name)
    ax.set_xlabel("mean communication cost")
    ax.set_ylabel("mean location error [m^2]")
    ax.set_title(f"{curve['scene']}: error vs comm cost ({curve['runs']} runs per point, SEM bars)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return save(fig, path, small)


def _mean_points(ax, pts, **style):
    """Mean (comm, error) points with their SEM as error bars."""
    ax.errorbar(
        [p["comm"] for p in pts],
        [p["error"] for p in pts],
        xerr=[_nan0(p["comm_sem"]) for p in pts],
        yerr=[_nan0(p["error_sem"]) for p in pts],
        capsize=2,
        **style,
    )


def _nan0(x):
    return 0.0 if x is None or not math.isfinite(x) else x


def verdict(ok_parts: list[bool]) -> str:
    if all(ok_parts):
        return "reproduced"
    if any(ok_parts):
        return "partly reproduced"
    return "not reproduced"


def pass_fail(passed: bool) -> str:
    return "PASS" if passed else "FAIL"


# ----- the run --------------------------------------------------------------------------------
def main(argv=None) -> int:
    args = parse_args(argv)
    if not args.runs_scale > 0 or not math.isfinite(args.runs_scale):
        print("reproduce_paper: error: --runs-scale must be > 0", file=sys.stderr)
        return 2
    for flag, value in (("--tradeoff-runs", args.tradeoff_runs), ("--sens-runs", args.sens_runs)):
        if value is not None and value < 2:
            print(f"reproduce_paper: error: {flag} must be >= 2, got {value}", file=sys.stderr)
            return 2
    selected = STUDIES if args.only is None else tuple(s.strip() for s in args.only.split(","))
    unknown = [s for s in selected if s not in STUDIES]
    if unknown or not selected:
        print(
            f"reproduce_paper: error: --only takes a comma list of {', '.join(STUDIES)}; "
            f"got {args.only!r}",
            file=sys.stderr,
        )
        return 2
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
        print(f"reproduce_paper: error: {exc}", file=sys.stderr)
        return 2
    n = run_counts(args.runs_scale, args.tradeoff_runs, args.sens_runs)
    try:
        base_steps = args.steps or load_scenario(SCENARIOS / "two_uav.yaml").steps
        plan = plan_cells(selected, n, base_steps)
        studies, names = {}, {}
        for scene, cells in plan.items():
            planned = list(cells.values())
            study = make_study(
                SCENARIOS / f"{scene}.yaml",
                [{**p.over, "runs": p.runs} for p in planned],
                max(p.runs for p in planned),
                args.seed,
                STUDY_NAMES[scene],
                out / scene,
                common,
            )
            studies[scene] = study
            for p, cell in zip(planned, study.cells, strict=True):
                names[(scene, _key(p.over))] = cell.name
        engine = Engine(args.workers, args.scheduler, args.dask)
    except (StudyError, ScenarioError) as exc:
        print(f"reproduce_paper: error: {exc}", file=sys.stderr)
        return 2
    walls, trajs, outcomes = {}, {}, {}
    with engine:
        if "trajectories" in selected:
            t0 = time.perf_counter()
            trajs = trajectories(engine, common, out, args.quiet)
            walls["trajectories"] = time.perf_counter() - t0
        for scene, study in studies.items():
            t0 = time.perf_counter()
            outcomes[scene] = run_study(
                study, engine, progress=not args.quiet, log=None if args.quiet else print
            )
            walls[study.name] = time.perf_counter() - t0
    grouped = {scene: group_by_cell(o.records) for scene, o in outcomes.items()}

    def cell(scene, over, runs=None):
        """Records of a cell (its first ``runs`` run indices), or None if not planned."""
        name = names.get((scene, _key(over)))
        if name is None:
            return None
        recs = grouped[scene].get(name, [])
        return recs if runs is None else first(recs, runs)

    figs = {}
    if trajs:
        figs.update(trajectory_figures(trajs, out, small))
    claims, targets, objectives, tradeoff, sensitivity = [], [], None, {}, None
    if "paper" in selected:
        claims = paper_claims(cell, n, common, studies, outcomes)
        objectives = objective_rows(cell, n)
        targets = issue_targets(cell, n)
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

    rows = {
        studies[s].name: summarize_cells(outcomes[s].records, [c.name for c in studies[s].cells])
        for s in studies
    }
    estimate = _full_size_estimate(studies, outcomes, plan, engine.workers, args)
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
        "claims": claims,
        "targets": targets,
        "objectives": objectives,
        "tradeoff": tradeoff,
        "sensitivity": sensitivity,
        "cells": rows,
        "wall_time_s": {**walls, "total": total},
        "runs_computed": {studies[s].name: o.computed for s, o in outcomes.items()},
        "runs_reused": {studies[s].name: o.skipped for s, o in outcomes.items()},
        "code_versions": {studies[s].name: code_versions(o.records) for s, o in outcomes.items()},
        "run_seconds_in_results": {  # summed over all runs, whichever pass computed them
            studies[s].name: float(sum(r["timing"]["wall_time"] for r in o.records))
            for s, o in outcomes.items()
        },
        "full_size_estimate": estimate,
        "figures": {k: str(v.name) for k, v in figs.items()},
        "small_figures": str(small) if small is not None else None,
    }
    write_json(summary, out / "summary.json")
    (out / "summary.md").write_text(_markdown(summary))
    if not args.quiet:
        print((out / "summary.md").read_text())
    return 0


def trajectory_figures(trajs, out, small) -> dict[str, Path]:
    figs = {}
    title = "nbo, beta = {}, {}"
    for k, b in enumerate(BETAS, start=1):
        panels = [(trajs[f"nbo_beta{b}"], title.format(b, OBJECTIVES["shipped"]))]
        off = trajs.get(f"nbo_beta{b}_ectg_none")
        if off is not None:
            panels.append((off, title.format(b, OBJECTIVES["none"])))
        figs[f"fig{k}"] = trajectory_figure(panels, out / f"fig{k}_trajectory_beta{b}.png", small)
    figs["fig6"] = trajectory_figure(
        [(trajs["nbo_beta1"], "Dec-POMDP (nbo, beta = 1)")], out / "fig6_trajectory_nbo.png", small
    )
    figs["fig7"] = trajectory_figure(
        [(trajs["greedy"], "greedy (no communication)")], out / "fig7_trajectory_greedy.png", small
    )
    figs["beyond_traj"] = trajectory_figure(
        [(trajs["centralized"], "centralized NBO")],
        out / "beyond_trajectory_centralized.png",
        small,
    )
    return figs


def paper_figures(cell, n, out, small) -> dict[str, Path]:
    figs = {}
    n50, n200, ncen = n["runs_beta"], n["runs_greedy"], n["runs_central"]
    beta_cells = {f"beta = {b}": cell("two_uav", nbo(b), n50) for b in BETAS}
    figs["fig4"] = cdf_figure(
        out / "fig4_error_cdf_beta.png",
        [(beta_cells, ERR, "Fig 4: location error vs beta")],
        small,
    )
    figs["fig5"] = cdf_figure(
        out / "fig5_comm_cdf_beta.png",
        [(beta_cells, COMM, "Fig 5: communication cost vs beta")],
        small,
    )
    both = {(b, e): cell("two_uav", nbo(b, e), n50) for b in BETAS for e in OBJECTIVES}
    figs["objectives"] = objectives_figure(out / "beyond_objectives_cdf.png", both, small)
    nbo1, greedy = cell("two_uav", nbo(1), n200), cell("two_uav", GREEDY, n200)
    figs["fig8"] = cdf_figure(
        out / "fig8_error_cdf_nbo_vs_greedy.png",
        [({"Dec-POMDP (nbo)": nbo1, "greedy": greedy}, ERR, "Fig 8")],
        small,
    )
    nfix = n["runs_fixed"]
    fig9 = {
        "fixed communication": cell("three_uav", FIXED, nfix),
        "optimised communication (nbo, beta = 1)": cell("three_uav", nbo(1), nfix),
        "optimised communication (nbo, beta = 50)": cell("three_uav", nbo(50), nfix),
    }
    figs["fig9"] = cdf_figure(
        out / "fig9_three_uav_fixed_vs_nbo.png",
        [(fig9, ERR, "Fig 9: error"), (fig9, COMM, "Fig 9: comm")],
        small,
    )
    central = {
        "nbo (decentralized)": cell("two_uav", nbo(1), ncen),
        "centralized": cell("two_uav", CENTRAL, ncen),
    }
    figs["beyond"] = cdf_figure(out / "beyond_centralized_vs_nbo.png", [(central, ERR, "")], small)
    return figs


# ----- claims of the paper --------------------------------------------------------------------
def paper_claims(cell, n, common, studies, outcomes) -> list[dict]:
    n50, n200, nfix, ncen = n["runs_beta"], n["runs_greedy"], n["runs_fixed"], n["runs_central"]
    claims = []
    beta_cells = {b: cell("two_uav", nbo(b), n50) for b in BETAS}
    e = {b: mean(beta_cells[b], ERR) for b in BETAS}
    c = {b: mean(beta_cells[b], COMM) for b in BETAS}
    err_up = e[1] <= e[50] <= e[100]
    comm_down = c[1] >= c[50] >= c[100]
    claims.append(
        {
            "claim": "beta up -> location error up, comm cost down (Figs 4, 5)",
            "verdict": verdict([err_up, comm_down]),
            "numbers": {
                "runs_per_beta": {b: len(ok(beta_cells[b])) for b in BETAS},
                "mean_location_error": e,
                "mean_comm_cost": c,
                "error_nondecreasing": err_up,
                "comm_nonincreasing": comm_down,
            },
        }
    )
    nbo1, greedy = cell("two_uav", nbo(1), n200), cell("two_uav", GREEDY, n200)
    eg, en = mean(greedy, ERR), mean(nbo1, ERR)
    r = ratio(eg, en)
    claims.append(
        {
            "claim": "Dec-POMDP vs greedy: about 3x smaller average location error (Fig 8)",
            "verdict": "reproduced"
            if r >= 2.5
            else ("partly reproduced (nbo better, by less)" if r > 1.0 else "not reproduced"),
            "numbers": {
                "runs": {"nbo": len(ok(nbo1)), "greedy": len(ok(greedy))},
                "mean_location_error": {"nbo": en, "greedy": eg},
                "ratio_greedy_over_nbo": r,
                "paired_fraction_nbo_better": _paired(nbo1, greedy, ERR),
            },
        }
    )
    fixed = cell("three_uav", FIXED, nfix)

    def fig9_claim(claim: str, opt_records: list, name: str) -> dict:
        """Fixed comm slightly better error, optimised comm (``name``) at most half the cost."""
        ef, eo = mean(fixed, ERR), mean(opt_records, ERR)
        cf, co = mean(fixed, COMM), mean(opt_records, COMM)
        slightly, much = ef <= eo, co <= 0.5 * cf
        return {
            "claim": claim,
            "verdict": verdict([slightly, much]),
            "numbers": {
                "runs": {"fixed": len(ok(fixed)), name: len(ok(opt_records))},
                "mean_location_error": {"fixed": ef, name: eo},
                "error_ratio_nbo_over_fixed": ratio(eo, ef),
                "mean_comm_cost": {"fixed": cf, name: co},
                "comm_ratio_nbo_over_fixed": ratio(co, cf),
                "fixed_error_not_worse": slightly,
                "nbo_comm_at_most_half": much,
            },
        }

    claims.append(
        fig9_claim(
            "3 UAVs: fixed comm slightly better error, optimised comm much lower comm cost (Fig 9)",
            cell("three_uav", nbo(1), nfix),
            "nbo",
        )
    )
    claims.append(
        fig9_claim(
            "the same Fig 9 claim with optimised comm at beta = 50 (the paper does not state "
            "its beta for Fig 9)",
            cell("three_uav", nbo(50), nfix),
            "nbo_beta50",
        )
    )

    def t_median(scene):
        study = studies[scene]
        rows = summarize_cells(outcomes[scene].records, [cl.name for cl in study.cells])
        name = next(cl.name for cl in study.cells if _key(dict(cl.overrides)) == _key(nbo(1)))
        return next(r for r in rows if r["cell"] == name)["decision_time_median"]

    claims.append(
        {
            "claim": "5.2 s per UAV per decision, H = 6, MATLAB fmincon, Intel i7-860",
            "verdict": "measured (different hardware and solver: not a reproduction target)",
            "numbers": {
                "horizon": common["planner.horizon"],
                "median_decision_time_two_uav_nbo_s": t_median("two_uav"),
                "median_decision_time_three_uav_nbo_s": t_median("three_uav"),
                "note": "decisions ran concurrently with --workers processes on a shared machine",
            },
        }
    )
    central, nbo_c = cell("two_uav", CENTRAL, ncen), cell("two_uav", nbo(1), ncen)
    ecn, ecd = mean(central, ERR), mean(nbo_c, ERR)
    claims.append(
        {
            "claim": "beyond the paper: centralized NBO (upper reference) <= decentralized error",
            "verdict": "as expected" if ecn <= ecd else "not as expected",
            "numbers": {
                "runs": {"centralized": len(ok(central)), "nbo": len(ok(nbo_c))},
                "mean_location_error": {"centralized": ecn, "nbo": ecd},
                "ratio_nbo_over_centralized": ratio(ecd, ecn),
            },
        }
    )
    return claims


def _stats_row(label, recs) -> dict:
    return {
        "cell": label,
        "runs": len(ok(recs)),
        "error": mean(recs, ERR),
        "comm": mean(recs, COMM),
        "distance": mean(recs, DIST),
    }


def objective_rows(cell, n) -> dict:
    """Per beta, the shipped objective beside Eq. 6 (paired seeds), and the references."""
    n50 = n["runs_beta"]
    rows = []
    for b in BETAS:
        shipped, none = cell("two_uav", nbo(b), n50), cell("two_uav", nbo(b, "none"), n50)
        for ectg, recs in (("shipped", shipped), ("none", none)):
            row = _stats_row(f"nbo, beta = {b}, {OBJECTIVES[ectg]}", recs)
            row["beta"], row["ectg"] = b, ectg
            rows.append(row)
        rows[-2]["paired_fraction_lower_error_than_other"] = _paired(shipped, none, ERR)
        rows[-1]["paired_fraction_lower_error_than_other"] = _paired(none, shipped, ERR)
    refs = [
        _stats_row(name, cell("two_uav", over, n50))
        for name, over in (("greedy", GREEDY), ("fixed", FIXED), ("centralized", CENTRAL))
    ]
    return {"scene": "two_uav", "runs": n50, "nbo": rows, "references": refs}


# ----- the targets the shipped objective is held to -------------------------------------------
def issue_targets(cell, n) -> list[dict]:
    n50, n200, ncen = n["runs_beta"], n["runs_greedy"], n["runs_central"]
    greedy50 = cell("two_uav", GREEDY, n50)
    targets = []

    def per_objective(name, fn):
        out = {"target": name, "by_objective": {}}
        for ectg in OBJECTIVES:
            passed, numbers = fn(ectg)
            out["by_objective"][ectg] = {"status": pass_fail(passed), "numbers": numbers}
        out["status"] = out["by_objective"]["shipped"]["status"]
        targets.append(out)

    def monotone(ectg):
        e = {b: mean(cell("two_uav", nbo(b, ectg), n50), ERR) for b in BETAS}
        c = {b: mean(cell("two_uav", nbo(b, ectg), n50), COMM) for b in BETAS}
        up, down = e[1] < e[50] < e[100], c[1] > c[50] > c[100]
        return up and down, {
            "mean_location_error": e,
            "mean_comm_cost": c,
            "error_strictly_up": up,
            "comm_strictly_down": down,
        }

    per_objective(
        "beta 1 -> 50 -> 100: mean error strictly up and mean comm strictly down", monotone
    )

    def below_greedy(ectg):
        eg = mean(greedy50, ERR)
        e = {b: mean(cell("two_uav", nbo(b, ectg), n50), ERR) for b in BETAS}
        return all(v <= eg for v in e.values()), {
            "mean_location_error_nbo": e,
            "mean_location_error_greedy": eg,
            "runs": n50,
        }

    per_objective("nbo mean error <= greedy's at every beta in {1, 50, 100}", below_greedy)

    def forty_percent(ectg):
        runs = n200 if ectg == "shipped" else n50  # Eq. 6 has the beta cells' runs only
        en = mean(cell("two_uav", nbo(1, ectg), runs), ERR)
        eg = mean(cell("two_uav", GREEDY, runs), ERR)
        return en <= 0.4 * eg, {
            "mean_location_error": {"nbo": en, "greedy": eg},
            "ratio_nbo_over_greedy": ratio(en, eg),
            "runs": runs,
        }

    per_objective("beta 1: nbo mean error <= 0.4 x greedy's", forty_percent)

    def distance(ectg):
        return distance_within_2x(
            cell("two_uav", nbo(1, ectg), n50), cell("two_uav", nbo(100, ectg), n50)
        )

    per_objective(
        "beta 100: mean target-to-nearest-UAV distance <= 2 x beta 1's, on average and on "
        ">= 90 % of the paired seeds",
        distance,
    )
    en = mean(cell("two_uav", nbo(1), ncen), ERR)
    ec = mean(cell("two_uav", CENTRAL, ncen), ERR)
    targets.append(
        {
            "target": "beta 1: decentralized nbo mean error within 25 % of centralized's",
            "status": pass_fail(en <= 1.25 * ec),
            "by_objective": {
                "shipped": {
                    "status": pass_fail(en <= 1.25 * ec),
                    "numbers": {
                        "mean_location_error": {"nbo": en, "centralized": ec},
                        "ratio_nbo_over_centralized": ratio(en, ec),
                        "runs": ncen,
                    },
                }
            },
        }
    )
    return targets


def tradeoff_curve(cell, scene, runs) -> dict:
    def point(recs):
        return {
            "runs": len(ok(recs)),
            "error": mean(recs, ERR),
            "error_sem": sem(recs, ERR),
            "comm": mean(recs, COMM),
            "comm_sem": sem(recs, COMM),
            "distance": mean(recs, DIST),
        }

    pts = [{"beta": b, **point(cell(scene, nbo(b), runs))} for b in TRADEOFF_BETAS]
    refs = {
        name: point(cell(scene, over, runs))
        for name, over in (("greedy", GREEDY), ("fixed", FIXED), ("centralized", CENTRAL))
    }
    return {"scene": scene, "runs": runs, "nbo": pts, "references": refs}


def fig9_tradeoff_target(curve: dict) -> dict:
    """A beta where nbo has <= half of fixed's comm cost and <= 1.1 x its error (three_uav)."""
    fixed = curve["references"]["fixed"]
    good = [
        p["beta"]
        for p in curve["nbo"]
        if p["comm"] <= 0.5 * fixed["comm"] and p["error"] <= 1.1 * fixed["error"]
    ]
    status = pass_fail(bool(good))
    return {
        "target": "Fig 9 trade-off (three_uav curve): a beta where nbo has <= 0.5 x fixed's "
        "comm cost and <= 1.1 x its error",
        "status": status,
        "by_objective": {
            "shipped": {
                "status": status,
                "numbers": {
                    "betas_satisfying": good,
                    "fixed": {"error": fixed["error"], "comm": fixed["comm"]},
                    "nbo_error_ratio_by_beta": {
                        p["beta"]: ratio(p["error"], fixed["error"]) for p in curve["nbo"]
                    },
                    "nbo_comm_ratio_by_beta": {
                        p["beta"]: ratio(p["comm"], fixed["comm"]) for p in curve["nbo"]
                    },
                    "runs": curve["runs"],
                },
            }
        },
    }


def distance_within_2x(r1, r100) -> tuple[bool, dict]:
    """The distance target on paired runs: beta 100's mean target-to-nearest-UAV distance at
    most 2 x beta 1's, on average and on >= 90 % of the seeds both cells ran."""
    d1 = {r["index"]: r["metrics"][DIST] for r in ok(r1)}
    d100 = {r["index"]: r["metrics"][DIST] for r in ok(r100)}
    common = sorted(set(d1) & set(d100))
    m1 = float(np.mean([d1[i] for i in common])) if common else float("nan")
    m100 = float(np.mean([d100[i] for i in common])) if common else float("nan")
    frac = float(np.mean([d100[i] <= 2 * d1[i] for i in common])) if common else float("nan")
    return m100 <= 2 * m1 and frac >= 0.9, {
        "mean_target_uav_distance": {1: m1, 100: m100},
        "ratio_100_over_1": ratio(m100, m1),
        "paired_fraction_within_2x": frac,
        "paired_runs": len(common),
    }


# ----- sensitivity ----------------------------------------------------------------------------
SENS_VERDICTS = {
    "beta_up": "beta 1 -> 100: error up and comm down",
    "nbo1_le_greedy": "nbo (beta 1) error <= greedy's",
    "nbo100_le_greedy": "nbo (beta 100) error <= greedy's",
    "nbo1_le_0.4_greedy": "nbo (beta 1) error <= 0.4 x greedy's",
    "dist100_le_2x": "beta 100: target-to-nearest-UAV distance <= 2 x beta 1's, on average "
    "and on >= 90 % of the paired seeds",
}


def sensitivity_table(cell, runs, base_steps) -> dict:
    variants = [
        {"name": "baseline", "what": "scenarios/two_uav.yaml", "base": None, "alt": None}
    ] + sensitivity_variants(base_steps)
    rows = []
    for v in variants:
        scene, extra = v.get("scene", "two_uav"), v.get("over", {})
        r1 = cell(scene, {**nbo(1), **extra}, runs)
        r100 = cell(scene, {**nbo(100), **extra}, runs)
        rg = cell(scene, {**GREEDY, **extra}, runs)
        e1, e100, eg = mean(r1, ERR), mean(r100, ERR), mean(rg, ERR)
        c1, c100 = mean(r1, COMM), mean(r100, COMM)
        verdicts = {
            "beta_up": e100 > e1 and c100 < c1,
            "nbo1_le_greedy": e1 <= eg,
            "nbo100_le_greedy": e100 <= eg,
            "nbo1_le_0.4_greedy": e1 <= 0.4 * eg,
            "dist100_le_2x": distance_within_2x(r1, r100)[0],
        }
        rows.append(
            {
                "variant": v["name"],
                "what": v["what"],
                "base": v["base"],
                "alt": v["alt"],
                "runs": {"nbo1": len(ok(r1)), "nbo100": len(ok(r100)), "greedy": len(ok(rg))},
                "error": {"nbo1": e1, "nbo100": e100, "greedy": eg},
                "comm": {"nbo1": c1, "nbo100": c100},
                "distance": {"nbo1": mean(r1, DIST), "nbo100": mean(r100, DIST)},
                "ratio_nbo1_over_greedy": ratio(e1, eg),
                "ratio_nbo100_over_greedy": ratio(e100, eg),
                "verdicts": verdicts,
            }
        )
    base = rows[0]["verdicts"]
    for row in rows:
        row["moved"] = [k for k, val in row["verdicts"].items() if val != base[k]]
    return {"runs": runs, "verdicts": SENS_VERDICTS, "rows": rows}


def _paired(a, b, metric):
    """Fraction of common run indices where ``a`` has the smaller metric."""
    ia = {r["index"]: r["metrics"][metric] for r in ok(a)}
    ib = {r["index"]: r["metrics"][metric] for r in ok(b)}
    common = sorted(set(ia) & set(ib))
    return float(np.mean([ia[i] < ib[i] for i in common])) if common else float("nan")


# ----- cost -----------------------------------------------------------------------------------
def _full_size_estimate(studies, outcomes, plan, workers, args):
    """Serial seconds per run measured per cell, scaled to the run counts at runs-scale 1 and
    the scenario's default run length; divided by the worker count."""
    cells, serial = [], 0.0
    for scene, study in studies.items():
        planned = list(plan[scene].values())
        default_steps = load_scenario(study.source).steps
        for p, cl in zip(planned, study.cells, strict=True):
            recs = [r for r in outcomes[scene].records if r["cell"] == cl.name]
            recs = [r for r in recs if r["status"] == "ok"]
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
        "horizon_measured": (args.horizon or PAPER["H"]),
        "note": "per-run wall times measured here (concurrent workers, shared machine), scaled "
        "linearly to the run counts at runs-scale 1 and the scenarios' full run length, for "
        "the studies run; valid for the horizon measured only (trajectories not included)",
        "serial_hours": serial / 3600,
        "workers": workers,
        "wall_hours_with_workers": serial / 3600 / max(workers, 1),
        "cells": cells,
    }


# ----- summary.md -----------------------------------------------------------------------------
def _fmt(x, digits=2):
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return "nan" if not math.isfinite(x) else f"{x:.{digits}f}"
    if isinstance(x, dict):
        if not x:
            return "none"
        return ", ".join(f"{k}: {_fmt(v, digits)}" for k, v in x.items())
    if isinstance(x, list):
        return "[" + ", ".join(_fmt(v, digits) for v in x) + "]"
    return str(x)


def _markdown(summary) -> str:
    cfg = summary["config"]
    lines = [
        "# The paper's section 6, reproduced",
        "",
        f"Studies: {', '.join(cfg['studies'])}. Configuration: runs-scale {cfg['runs_scale']} "
        f"(runs: {_fmt(cfg['runs'])}), steps {cfg['steps']}, H = {cfg['horizon']}, search "
        f"{cfg['search']}, study seed {cfg['seed']}, {cfg['engine']}.",
        "",
    ]
    if not cfg["paper_size"]:
        lines += [
            "**This is a reduced-size pass** (fewer runs, shorter runs or a shorter horizon "
            "than the paper): the verdicts below are indications, not a reproduction at the "
            "paper's size.",
            "",
        ]
    fewer = [
        f"{cfg['runs'][kind]} per {what} (default {PAPER['runs_' + kind]})"
        for kind, study, what in (
            ("tradeoff", "tradeoff", "trade-off point"),
            ("sens", "sensitivity", "sensitivity cell"),
        )
        if study in cfg["studies"] and cfg["runs"][kind] < PAPER["runs_" + kind]
    ]
    if fewer:
        lines += ["Fewer runs than this tool's defaults: " + "; ".join(fewer) + ".", ""]
    mixed = {k: v for k, v in summary["code_versions"].items() if len(v) > 1}
    if mixed:
        lines += [
            "**Warning:** runs of " + ", ".join(mixed) + " were computed by more than one "
            f"version of the code (resumed across a code change): {_fmt(mixed)}.",
            "",
        ]
    if summary["claims"]:
        lines += [
            "## Claims of the paper",
            "",
            "| claim | verdict | numbers |",
            "| --- | --- | --- |",
        ]
        for c in summary["claims"]:
            nums = "; ".join(f"{k}: {_fmt(v, 3)}" for k, v in c["numbers"].items())
            lines.append(f"| {c['claim']} | **{c['verdict']}** | {nums} |")
        lines.append("")
    if summary["targets"]:
        lines += [
            "## Targets",
            "",
            "Held to the shipped objective (with the ECTG); the Eq. 6 column is the same target "
            "evaluated on the truncated objective's cells (paired seeds), for comparison.",
            "",
            f"| target | {OBJECTIVES['shipped']} | {OBJECTIVES['none']} |",
            "| --- | --- | --- |",
        ]
        for t in summary["targets"]:
            cols = []
            for ectg in OBJECTIVES:
                res = t["by_objective"].get(ectg)
                if res is None:
                    cols.append("-")
                    continue
                nums = "; ".join(f"{k}: {_fmt(v, 3)}" for k, v in res["numbers"].items())
                cols.append(f"**{res['status']}** ({nums})")
            lines.append(f"| {t['target']} | {cols[0]} | {cols[1]} |")
        lines.append("")
    obj = summary["objectives"]
    if obj:
        lines += [
            "## Shipped objective vs Eq. 6, per beta",
            "",
            f"two_uav, the first {obj['runs']} runs of each cell (paired seeds); references "
            "(greedy, fixed, centralized) use the shipped objective. 'paired better' = fraction "
            "of seeds where this objective's error is below the other's at the same beta.",
            "",
            "| cell | runs | error mean | comm mean | target-UAV distance mean [m] | "
            "paired better |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for r in obj["nbo"] + obj["references"]:
            pb = r.get("paired_fraction_lower_error_than_other")
            lines.append(
                f"| {r['cell']} | {r['runs']} | {_fmt(r['error'])} | {_fmt(r['comm'], 3)} | "
                f"{_fmt(r['distance'], 1)} | {'-' if pb is None else _fmt(pb)} |"
            )
        lines.append("")
    if summary["tradeoff"]:
        lines += ["## Trade-off: error vs comm cost", ""]
        for scene, curve in summary["tradeoff"].items():
            lines += [
                f"{scene} ({curve['runs']} runs per point, paired seeds):",
                "",
                "| point | runs | error mean (SEM) | comm mean (SEM) | distance mean [m] |",
                "| --- | --- | --- | --- | --- |",
            ]
            pts = [(f"nbo, beta = {p['beta']:g}", p) for p in curve["nbo"]]
            pts += list(curve["references"].items())
            for label, p in pts:
                lines.append(
                    f"| {label} | {p['runs']} | {_fmt(p['error'])} ({_fmt(p['error_sem'])}) | "
                    f"{_fmt(p['comm'], 3)} ({_fmt(p['comm_sem'], 3)}) | "
                    f"{_fmt(p['distance'], 1)} |"
                )
            lines.append("")
        fig9 = next((t for t in summary["targets"] if t["target"].startswith("Fig 9")), None)
        if fig9 is not None:
            good = fig9["by_objective"]["shipped"]["numbers"]["betas_satisfying"]
            lines += [
                "Fig 9 claim on the three_uav curve (nbo comm <= 0.5 x fixed's and error <= "
                f"1.1 x fixed's): **{fig9['status']}** -- "
                + (
                    "betas satisfying it: " + ", ".join(f"{b:g}" for b in good)
                    if good
                    else "no beta of the curve satisfies it"
                )
                + ".",
                "",
            ]
    sens = summary["sensitivity"]
    if sens:
        lines += [
            "## Sensitivity: which verdicts move",
            "",
            f"two_uav, {sens['runs']} paired runs per cell; one value the paper does not give "
            "changed per row. Verdicts: "
            + "; ".join(f"({n + 1}) {v}" for n, v in enumerate(sens["verdicts"].values()))
            + ". 'moved' lists the verdicts that differ from the baseline row.",
            "",
        ]
        columns = [
            "variant",
            "value",
            "err nbo b1",
            "err nbo b100",
            "err greedy",
            "comm b1",
            "comm b100",
            "dist b1 [m]",
            "dist b100 [m]",
            "nbo1/greedy",
            *(f"({n + 1})" for n in range(len(sens["verdicts"]))),
            "moved",
        ]
        lines += ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
        for r in sens["rows"]:
            value = "-" if r["base"] is None else f"{_fmt(r['base'])} -> {_fmt(r['alt'])}"
            vs = " | ".join(_fmt(v) for v in r["verdicts"].values())
            moved = ", ".join(f"({list(sens['verdicts']).index(k) + 1})" for k in r["moved"]) or (
                "-" if r["variant"] == "baseline" else "none"
            )
            lines.append(
                f"| {r['variant']} ({r['what']}) | {value} | {_fmt(r['error']['nbo1'])} | "
                f"{_fmt(r['error']['nbo100'])} | {_fmt(r['error']['greedy'])} | "
                f"{_fmt(r['comm']['nbo1'], 3)} | {_fmt(r['comm']['nbo100'], 3)} | "
                f"{_fmt(r['distance']['nbo1'], 1)} | {_fmt(r['distance']['nbo100'], 1)} | "
                f"{_fmt(r['ratio_nbo1_over_greedy'])} | {vs} | {moved} |"
            )
        lines.append("")
    lines += ["## Per cell", ""]
    for name, rows in summary["cells"].items():
        lines += [f"{name}:", "", "```", format_table(rows), "```", ""]
    lines += ["## Figures", ""]
    lines += [f"- {k}: `{v}`" for k, v in summary["figures"].items()]
    if summary["small_figures"]:
        lines += ["", f"Small copies (dpi {SMALL_DPI}) in `{summary['small_figures']}`."]
    w = summary["wall_time_s"]
    est = summary["full_size_estimate"]
    lines += [
        "",
        "## Cost",
        "",
        f"Wall time of this pass: {w['total']:.0f} s ("
        + ", ".join(f"{k} {v:.0f} s" for k, v in w.items() if k != "total")
        + f"); runs computed {_fmt(summary['runs_computed'])}, reused from earlier passes "
        f"{_fmt(summary['runs_reused'])}. Run wall times summed over every run in the results "
        f"(whichever pass computed it): {_fmt(summary['run_seconds_in_results'], 0)} s.",
        "",
        f"Estimated runs-scale 1 pass of these studies (full run length, H = "
        f"{est['horizon_measured']}): {est['serial_hours']:.1f} h serial, "
        f"{est['wall_hours_with_workers']:.1f} h with {est['workers']} workers. {est['note']}.",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
