"""The comm-budget study: do agents that adapt their own beta (``planner.comm_budget``) meet
their budget, and what error do they buy with it against the fixed-beta front?

Cells, on two_uav and three_uav at the scenario's run length and at three times it: nbo with
each budget C of COMM_BUDGETS (per agent and step), and the shipped objective's fixed-beta
front (the objective study's cells, shared when both run). Read from them: each budget's
mean comm per agent against C (the ratio, and the share of runs within 10 % of C), its error,
and its paired difference to the fixed-beta front's error interpolated at the budget runs'
mean comm (:mod:`.fronts`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..scenario import load_scenario
from .fronts import FrontPoint, error_at
from .objective_study import FRONT_BETAS, SHIPPED, objective_cell, scene_steps
from .paper import SCENARIOS, nbo
from .stats import CellRecords, mean_sem

COMM_BUDGETS = (0.25, 0.5, 1.0, 1.5, 2.0)  # C: mean comm cost per agent and step
BUDGET_SCENES = (("two_uav", 1), ("two_uav", 3), ("three_uav", 1), ("three_uav", 3))
MEET_TOL = 0.10  # a run meets its budget when its mean comm per agent is within 10 % of C


START_BETA = 1.0  # where every agent's multiplier starts (planner.beta)


def budget_cell(budget: float, factor: int, base_steps: int) -> dict:
    """A cell's overrides: nbo under the budget ``budget``, ``factor`` x the run length."""
    over = {**nbo(START_BETA), "planner.comm_budget": float(budget)}
    if factor != 1:
        over["steps"] = factor * base_steps
    return over


def budget_cells(steps: int | None) -> list[tuple[str, dict, int]]:
    """Every (scene, overrides, run-length factor) the study needs: the budgets and the
    fixed-beta front they are compared with."""
    out = []
    for scene, factor in BUDGET_SCENES:
        base = scene_steps(scene, steps)
        out += [(scene, budget_cell(c, factor, base), factor) for c in COMM_BUDGETS]
        out += [(scene, objective_cell(b, SHIPPED, factor, base), factor) for b in FRONT_BETAS]
    return out


def budget_results(cell: CellRecords, runs: int, steps: int | None) -> dict:
    """Per (scene, run length) and budget: the mean comm per agent and its ratio to C, the
    share of runs within MEET_TOL of C, the error, and the paired difference to the
    fixed-beta front at the budget runs' mean comm."""
    out = {"runs": runs, "tolerance": MEET_TOL, "panels": []}
    for scene, factor in BUDGET_SCENES:
        base = scene_steps(scene, steps)
        n_uavs = load_scenario(SCENARIOS / f"{scene}.yaml").n_uavs
        front = [
            FrontPoint.from_records(b, recs)
            for b in FRONT_BETAS
            if (recs := cell(scene, objective_cell(b, SHIPPED, factor, base), runs)) is not None
        ]
        rows = []
        for c in COMM_BUDGETS:
            recs = cell(scene, budget_cell(c, factor, base), runs)
            if recs is None:
                continue
            runs_of = FrontPoint.from_records(c, recs)  # error and comm by run index
            per_agent = np.array(list(runs_of.comm.values()), float) / n_uavs
            comm, _ = mean_sem(per_agent)
            row = {
                "budget": c,
                "runs": len(runs_of.error),
                "comm_per_agent": comm,
                "ratio": comm / c,
                "share_within": float(np.mean(np.abs(per_agent / c - 1.0) <= MEET_TOL))
                if per_agent.size
                else float("nan"),
                "error": runs_of.mean_error,
                "vs_front": float("nan"),
                "vs_front_sem": float("nan"),
            }
            at = error_at(front, comm * n_uavs) if front and per_agent.size else None
            if at:
                common = sorted(set(runs_of.error) & set(at))
                if common:
                    diffs = [runs_of.error[i] - at[i] for i in common]
                    row["vs_front"], row["vs_front_sem"] = mean_sem(diffs)
            rows.append(row)
        if rows:
            out["panels"].append(
                {"scene": scene, "steps": factor * base, "n_uavs": n_uavs, "budgets": rows}
            )
    return out


def budget_figures(results: dict, out: Path, small: Path | None) -> dict[str, Path]:
    """Mean comm per agent against the budget (the diagonal: met), per panel."""
    from .figures import _plt, save

    if not results["panels"]:
        return {}
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 4.6))
    for panel in results["panels"]:
        rows = panel["budgets"]
        ax.plot(
            [r["budget"] for r in rows],
            [r["comm_per_agent"] for r in rows],
            "o-",
            ms=3,
            label=f"{panel['scene']}, {panel['steps']} steps",
        )
    top = max(max(r["budget"] for r in p["budgets"]) for p in results["panels"])
    xs = np.linspace(0.0, top, 2)
    ax.plot(xs, xs, "k-", lw=0.8, label="met")
    ax.fill_between(xs, xs * (1 - MEET_TOL), xs * (1 + MEET_TOL), color="0.85", label="+-10 %")
    ax.set_xlabel("budget C per agent and step")
    ax.set_ylabel("mean comm cost per agent and step")
    ax.set_title(f"comm budget met? ({results['runs']} runs per budget)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    return {"budget": save(fig, out / "budget.png", small)}


def budget_markdown(results: dict, fmt) -> list[str]:
    """The study's section of ``summary.md``: per panel, a row per budget."""
    lines = [
        "## A comm budget instead of beta",
        "",
        f"{results['runs']} paired runs per budget; each agent adapts its own beta "
        "(`planner.comm_budget`). Within: the share of runs whose mean comm per agent is "
        f"within {results['tolerance']:.0%} of C. Against the front: the budget runs' error "
        "minus the fixed-beta front's (shipped objective) interpolated at their mean comm, "
        "on the same seeds.",
        "",
    ]
    for panel in results["panels"]:
        lines += [
            f"### {panel['scene']}, {panel['steps']} steps",
            "",
            "| C | runs | comm per agent | ratio | within | error | against the front |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in panel["budgets"]:
            vs = (
                "-"
                if not math.isfinite(r["vs_front"])
                else f"{r['vs_front']:+.1f} +- {fmt(r['vs_front_sem'], 1)}"
            )
            lines.append(
                f"| {r['budget']:g} | {r['runs']} | {fmt(r['comm_per_agent'])} | "
                f"{fmt(r['ratio'])} | {r['share_within']:.0%} | {fmt(r['error'], 1)} | {vs} |"
            )
        lines.append("")
    return lines
