"""The objective study: which objective to ship, decided on the error-comm front.

Cells: nbo at every beta of FRONT_BETAS under each objective of OBJECTIVE_FRONTS (Eq. 6, the
team cost-to-go at three weights, the own one), on each (scene, run length) of
OBJECTIVE_SCENES: two_uav and three_uav at their scenario's run length and at three times
it, and two_uav from the far start. All on paired seeds. Read from them: each objective's
front (mean error against mean comm, with SEM); the error at matched comm levels over the
comm range any front reaches, interpolated on each front run by run (:mod:`.fronts`), with
its paired difference to the shipped objective and the levels where that difference exceeds
two paired SEM; each front's comm reach; and the paired difference at the same beta.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..scenario import load_scenario
from .fronts import FrontPoint, beyond, matched, reach, same_beta, separated
from .paper import SCENARIOS, nbo
from .stats import CellRecords, pass_fail, tradeoff_point

SHIPPED = "team, w = 0.1 (shipped)"
OBJECTIVE_FRONTS = {
    "Eq. 6 (no cost-to-go)": {"planner.ectg": "none"},
    "team, w = 0.03": {"planner.ectg_weight": 0.03},
    SHIPPED: {},
    "team, w = 0.3": {"planner.ectg_weight": 0.3},
    "own, w = 0.1": {"planner.ectg": "own"},
}
FRONT_BETAS = (1, 5, 20, 50, 100, 200)
# (scene, run length as a multiple of the scenario's)
OBJECTIVE_SCENES = (
    ("two_uav", 1),
    ("two_uav", 3),
    ("three_uav", 1),
    ("three_uav", 3),
    ("two_uav_far_start", 1),
)
N_LEVELS = 7  # matched comm levels per panel, evenly spaced over the comm any front reaches
SEPARATED_SEM = 2.0  # a matched difference counts as below / above beyond this many SEM


def scene_steps(scene: str, steps: int | None) -> int:
    """A scene's run length: ``steps`` (the pass's ``--steps``) or its scenario's."""
    return steps or load_scenario(SCENARIOS / f"{scene}.yaml").steps


def objective_cell(beta: float, objective: str, factor: int, base_steps: int) -> dict:
    """A cell's overrides: nbo at ``beta`` under ``objective``, ``factor`` x the run length."""
    over = {**nbo(beta), **OBJECTIVE_FRONTS[objective]}
    if factor != 1:
        over["steps"] = factor * base_steps
    return over


def objective_cells(steps: int | None) -> list[tuple[str, dict, int]]:
    """Every (scene, overrides, run-length factor) the study needs."""
    return [
        (scene, objective_cell(b, name, factor, scene_steps(scene, steps)), factor)
        for scene, factor in OBJECTIVE_SCENES
        for name in OBJECTIVE_FRONTS
        for b in FRONT_BETAS
    ]


def comm_levels(fronts: dict[str, list[FrontPoint]], n: int = N_LEVELS) -> list[float]:
    """``n`` comm levels evenly spaced from the least comm any front reaches to the largest
    (the union of their ranges, not the overlap: a front that cannot reach a level shows as
    out of reach there instead of hiding the level from every front), or none without
    points."""
    ranges = [reach(f) for f in fronts.values()]
    ranges = [r for r in ranges if math.isfinite(r[0])]
    if not ranges:
        return []
    lo, hi = min(r[0] for r in ranges), max(r[1] for r in ranges)
    if hi <= lo:
        return [float(lo)]
    return [float(x) for x in np.linspace(lo, hi, n)]


def objective_results(cell: CellRecords, runs: int, steps: int | None) -> dict:
    """Per (scene, run length): every objective's front (mean error and comm with SEM per
    beta) and the error at matched comm levels with the paired difference to the shipped
    objective, over the first ``runs`` runs of each cell."""
    out = {"runs": runs, "betas": list(FRONT_BETAS), "panels": []}
    for scene, factor in OBJECTIVE_SCENES:
        base = scene_steps(scene, steps)
        fronts, curves = {}, {}
        for name in OBJECTIVE_FRONTS:
            pts, front = [], []
            for b in FRONT_BETAS:
                recs = cell(scene, objective_cell(b, name, factor, base), runs)
                if recs is None:
                    continue
                pts.append({"beta": b, **tradeoff_point(recs)})
                front.append(FrontPoint.from_records(b, recs))
            if front:
                curves[name], fronts[name] = pts, front
        if not fronts:
            continue
        levels = comm_levels(fronts)
        table = matched(fronts, levels, SHIPPED) if SHIPPED in fronts else {}
        ref = fronts.get(SHIPPED, [])
        out["panels"].append(
            {
                "scene": scene,
                "steps": factor * base,
                "factor": factor,
                "fronts": curves,
                "reach": {name: list(reach(f)) for name, f in fronts.items()},
                "levels": levels,
                "matched": {name: [vars(m) for m in rows] for name, rows in table.items()},
                "separated": {
                    name: dict(zip(("below", "above"), separated(rows, SEPARATED_SEM), strict=True))
                    for name, rows in table.items()
                    if name != SHIPPED
                },
                "same_beta": {
                    name: [vars(d) for d in same_beta(f, ref)]
                    for name, f in fronts.items()
                    if name != SHIPPED and ref
                },
            }
        )
    return out


def objective_target(results: dict) -> dict:
    """The target the objective decision rests on: at each scene's default beta, no other
    objective's error below the shipped one's by more than SEPARATED_SEM paired SEM, on any
    panel (the shipped objective is the lowest or tied where users start)."""
    worst, beaten = {}, []
    for panel in results["panels"]:
        beta = load_scenario(SCENARIOS / f"{panel['scene']}.yaml").beta
        key = f"{panel['scene']} {panel['steps']} steps, beta {beta:g}"
        rows = {
            name: next((d for d in diffs if d["beta"] == beta), None)
            for name, diffs in panel["same_beta"].items()
        }
        rows = {k: d for k, d in rows.items() if d is not None and _finite(d["error"])}
        if not rows:
            continue
        name, d = min(rows.items(), key=lambda kv: kv[1]["error"])
        worst[key] = {"lowest_other": name, "difference": d["error"], "sem": d["error_sem"]}
        beaten += [
            f"{key}: {n}"
            for n, d in rows.items()
            if beyond(d["error"], d["error_sem"], SEPARATED_SEM) < 0
        ]
    status = pass_fail(bool(worst) and not beaten)
    return {
        "target": "objectives: at the scene's default beta no objective's error below the "
        f"shipped one's by more than {SEPARATED_SEM:g} paired SEM, on any panel",
        "status": status,
        "by_objective": {
            "shipped": {
                "status": status,
                "numbers": {"beaten_on": beaten, "lowest_other_by_panel": worst},
            }
        },
    }


def objective_figures(results: dict, out: Path, small: Path | None) -> dict[str, Path]:
    """One figure per (scene, run length): every objective's front with SEM bars."""
    from .figures import _mean_points, _plt, save

    plt = _plt()
    figs = {}
    for panel in results["panels"]:
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        for name, pts in panel["fronts"].items():
            _mean_points(ax, pts, fmt="o-", ms=3, lw=1.0, label=name)
        for level in panel["levels"]:
            ax.axvline(level, color="0.8", lw=0.6, zorder=0)
        ax.set_xlabel("mean communication cost")
        ax.set_ylabel("mean location error [m^2]")
        ax.set_title(
            f"{panel['scene']}, {panel['steps']} steps: fronts over beta "
            f"({results['runs']} paired runs per point)",
            fontsize=9,
        )
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
        fig.tight_layout()
        key = f"fronts_{panel['scene']}_{panel['steps']}"
        figs[key] = save(fig, out / f"{key}.png", small)
    return figs


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def _levels_text(levels: list[float]) -> str:
    return ", ".join(f"{x:.2f}" for x in levels)


def objective_markdown(results: dict, fmt) -> list[str]:
    """The study's section: per panel, the error at matched comm levels per objective with
    its paired difference to the shipped objective (mean +- SEM), each front's comm reach,
    the levels where an objective is below or above the shipped one by more than
    SEPARATED_SEM paired SEM, and the paired difference at the same beta."""
    lines = [
        "## Objectives on the error-comm front",
        "",
        f"{results['runs']} paired runs per point; betas {', '.join(map(str, results['betas']))}. "
        "Error at each comm level interpolated on each objective's front run by run, at levels "
        "spread over the comm any front reaches ('-': beyond that front's reach); difference: "
        f"that objective minus the shipped one ({SHIPPED}) on the same seeds, where both reach.",
        "",
    ]
    for panel in results["panels"]:
        lines += [f"### {panel['scene']}, {panel['steps']} steps", ""]
        if not panel["levels"]:
            lines += ["No front has points.", ""]
            continue
        head = "| objective | " + " | ".join(f"comm {x:.2f}" for x in panel["levels"]) + " |"
        lines += [head, "| --- |" + " --- |" * len(panel["levels"])]
        for name, rows in panel["matched"].items():
            cells = []
            for m in rows:
                if not _finite(m["error"]):
                    cells.append("-")
                elif name == SHIPPED or not _finite(m["difference"]):
                    cells.append(f"{fmt(m['error'], 1)} +- {fmt(m['error_sem'], 1)}")
                else:
                    cells.append(
                        f"{fmt(m['error'], 1)} ({m['difference']:+.1f} +- "
                        f"{fmt(m['difference_sem'], 1)})"
                    )
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
        reach_text = "; ".join(
            f"{name} {lo:.2f}-{hi:.2f}" for name, (lo, hi) in panel["reach"].items()
        )
        lines += [f"Comm reach (least to largest mean comm over beta): {reach_text}.", ""]
        sep = []
        for name, where in panel["separated"].items():
            parts = []
            if where["below"]:
                parts.append(f"below at comm {_levels_text(where['below'])}")
            if where["above"]:
                parts.append(f"above at comm {_levels_text(where['above'])}")
            sep.append(f"{name}: {'; '.join(parts) or 'at no level'}")
        lines += [
            f"Beyond {SEPARATED_SEM:g} paired SEM of the shipped objective: "
            + "; ".join(sep)
            + ".",
            "",
        ]
        if panel["same_beta"]:
            betas = sorted({d["beta"] for rows in panel["same_beta"].values() for d in rows})
            lines += [
                "At the same beta, error difference +- SEM / comm difference to the shipped "
                "objective:",
                "",
                "| objective | " + " | ".join(f"beta {b:g}" for b in betas) + " |",
                "| --- |" + " --- |" * len(betas),
            ]
            for name, rows in panel["same_beta"].items():
                at = {d["beta"]: d for d in rows}
                cells = [
                    f"{at[b]['error']:+.1f} +- {fmt(at[b]['error_sem'], 1)} / {at[b]['comm']:+.2f}"
                    if b in at and _finite(at[b]["error"])
                    else "-"
                    for b in betas
                ]
                lines.append(f"| {name} | " + " | ".join(cells) + " |")
            lines.append("")
    return lines
