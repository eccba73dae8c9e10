"""The scaling study: the coordination modes of docs/model.md 9b as the team grows.

Cells, on the team scenes ``scenarios/team_<N>.yaml`` (N UAVs abreast, N targets ahead of
them: :mod:`nbo_casadi.teams`) for N in SCALING_SIZES, nbo at beta = 1 in each mode of
SCALING_MODES where it builds: planning every UAV jointly (``joint``, the paper's method),
jointly with the 2 nearest and the rest from their broadcast plans (``neighbours 2``, from
N = 4, where it differs from joint, up to NEIGHBOURS_MAX), its own controls against the
others' plans (``shared``); and the references: greedy everywhere, fixed comm with shared
plans (``fixed shared``) everywhere, and fixed and centralized, which optimise the joint
kinematics, up to REFERENCE_MAX UAVs; joint runs up to JOINT_MAX. All on paired seeds (run i
of every cell of a scene has the same seed).
The statistics read from them: per N and mode the mean error and comm with their SEM, the
least UAV distance and the steps closer than the separation over all runs, the decision
time (the median of the runs' median wall times per decision, and the largest of their
p95s, after the first step, whose decisions build or load the NLPs), the error relative to
centralized where it runs, and the paired differences of each mode against joint and
against greedy.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .network_study import _paired, _paired_table
from .paper import CENTRAL, ERR, FIXED, GREEDY, nbo
from .stats import CellRecords, mean, ok, ratio, tradeoff_point

SCALING_SIZES = (2, 4, 8, 16, 32, 64)
JOINT_MAX = 16  # joint runs up to this team size (docs/performance.md, "Joint plans of 16 UAVs")
# fixed and centralized, the references with the joint kinematics, up to this one (fixed
# solves the joint NLP for every agent at its fixed comm; centralized books every sensor, a
# lifted NLP past 8 x 8)
REFERENCE_MAX = 8
SCALING_BETA = 1.0
SCALING_MODES = (
    "joint",
    "neighbours 2",
    "shared",
    "greedy",
    "fixed",
    "fixed shared",
    "centralized",
)
NEIGHBOURS = 2  # K of the ``neighbours 2`` mode
NEIGHBOURS_MAX = 16  # neighbours 2 runs up to this team size (at 16 it costs 5x shared's time)


def team_scene(n: int) -> str:
    """The scene name of the N-UAV team (``scenarios/<name>.yaml``)."""
    return f"team_{n}"


def mode_cell(mode: str, n: int) -> dict | None:
    """A cell's overrides: ``mode`` on the N-UAV team; None where it does not run (joint
    above JOINT_MAX, fixed and centralized above REFERENCE_MAX; neighbours where K >= N - 1,
    which is joint, and above NEIGHBOURS_MAX)."""
    if mode == "joint" and n > JOINT_MAX:
        return None
    if mode in ("fixed", "centralized") and n > REFERENCE_MAX:
        return None
    if mode == "neighbours 2" and not NEIGHBOURS + 1 < n <= NEIGHBOURS_MAX:
        return None
    if mode == "greedy":
        return dict(GREEDY)
    if mode == "fixed":
        return dict(FIXED)
    if mode == "fixed shared":
        return {**FIXED, "planner.coordination": "shared"}
    if mode == "centralized":
        return dict(CENTRAL)
    over = {**nbo(SCALING_BETA), "planner.coordination": "joint"}
    if mode == "shared":
        over["planner.coordination"] = "shared"
    elif mode == "neighbours 2":
        over["planner.neighbours"] = NEIGHBOURS
    return over


def scaling_cells(n: int) -> list[dict]:
    """Every cell's overrides on the N-UAV team."""
    return [c for mode in SCALING_MODES if (c := mode_cell(mode, n)) is not None]


def _times(recs: list[dict]) -> dict:
    """The median of the runs' median decision times and the largest of their p95s [s],
    over the steps after the first (whose decisions build or load the NLPs)."""
    runs = ok(recs)
    med = [r["timing"]["decision_time_median_warm"] for r in runs]
    p95 = [r["timing"]["decision_time_p95_warm"] for r in runs]
    return {
        "time_median": float(np.median(med)) if med else math.nan,
        "time_p95": float(np.max(p95)) if p95 else math.nan,
    }


def _separation(recs: list[dict]) -> dict:
    """The least UAV distance over the runs, and their steps closer than the separation."""
    runs = ok(recs)
    least = [r["metrics"]["min_uav_distance"] for r in runs]
    least = [d for d in least if math.isfinite(d)]
    return {
        "least_distance": min(least) if least else math.nan,
        "violations": int(sum(r["metrics"]["separation_violations"] for r in runs)),
    }


def scaling_results(cell: CellRecords, runs: int) -> dict:
    """The study's numbers per team size over the first ``runs`` runs of each cell: a row per
    mode (means with SEM, separation, decision times, error over centralized's), and each
    mode against joint and against greedy (paired)."""
    out = {"runs": runs, "beta": SCALING_BETA, "neighbours": NEIGHBOURS, "sizes": {}}
    for n in SCALING_SIZES:
        scene = team_scene(n)
        recs = {
            m: cell(scene, over, runs)
            for m in SCALING_MODES
            if (over := mode_cell(m, n)) is not None
        }
        recs = {m: r for m, r in recs.items() if r}  # planned and with a run (--report)
        if not recs:
            continue
        central = mean(recs["centralized"], ERR) if "centralized" in recs else None
        rows = []
        for m, r in recs.items():
            point = {"mode": m, **tradeoff_point(r), **_separation(r), **_times(r)}
            point["error_vs_centralized"] = (
                ratio(point["error"], central) if central is not None else math.nan
            )
            rows.append(point)
        versus = [
            {"mode": m, "against": ref, **_paired(recs[m], recs[ref])}
            for ref in ("joint", "greedy")
            if ref in recs
            for m in recs
            if m not in (ref, "centralized") and not (ref == "joint" and m == "greedy")
        ]
        out["sizes"][str(n)] = {"scene": scene, "rows": rows, "versus": versus}
    return out


# ----- figures ---------------------------------------------------------------------------------
_COLORS = {
    "joint": "C0",
    "neighbours 2": "C4",
    "shared": "C1",
    "greedy": "C3",
    "fixed": "C2",
    "fixed shared": "C8",
    "centralized": "k",
}
_PANELS = (
    ("time_median", "time per decision, median and largest p95 [s]", "log"),
    ("error", "mean location error [m^2]", "log"),
    ("comm", "mean communication cost (0, then log)", "symlog"),  # greedy's comm is 0
)


def scaling_figures(results: dict, out: Path, small: Path | None) -> dict[str, Path]:
    """Time per decision (log; the median, a bar up to the largest p95), error (log) and
    comm (linear below 1, log above) against the team size (log 2), a line per mode, SEM
    bars on the error and comm."""
    from .figures import _nan0, _plt, save

    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(14.0, 4.6))
    sizes = [int(n) for n in results["sizes"]]
    for mode in SCALING_MODES:
        pts = [
            (int(n), r)
            for n, res in results["sizes"].items()
            for r in res["rows"]
            if r["mode"] == mode
        ]
        if not pts:
            continue
        x = [n for n, _ in pts]
        for ax, (metric, label, scale) in zip(axes, _PANELS, strict=True):
            y = [r[metric] for _, r in pts]
            if metric == "time_median":  # a bar up to the largest p95
                err = [[0.0] * len(pts), [_nan0(r["time_p95"] - r[metric]) for _, r in pts]]
            else:
                err = [_nan0(r.get(f"{metric}_sem")) for _, r in pts]
            ax.errorbar(
                x, y, yerr=err, fmt="o-", color=_COLORS[mode], ms=4, lw=1.2, capsize=2, label=mode
            )
            ax.set_ylabel(label)
            ax.set_yscale(scale, **({"linthresh": 1.0} if scale == "symlog" else {}))
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.set_xlabel("team size N (N UAVs, N targets)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    counts = sorted({r["runs"] for res in results["sizes"].values() for r in res["rows"]})
    runs = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    fig.suptitle(
        f"Scaling the team: nbo at beta = {results['beta']:g} in each coordination mode and "
        f"the references; {runs} paired runs per point (decision times: wall,\n"
        "the median of the runs' medians after the first step, bars to the largest p95)"
    )
    fig.tight_layout()
    return {"scaling": save(fig, out / "scaling.png", small)}


# ----- summary ---------------------------------------------------------------------------------
def scaling_markdown(results: dict, fmt) -> list[str]:
    """The study's section of ``summary.md`` (``fmt``: the summary's number format)."""
    lines = [
        "## Scaling the team",
        "",
        f"The team scenes (N UAVs, N targets), nbo at beta = {results['beta']:g}: joint (up "
        f"to {JOINT_MAX} UAVs), neighbours {results['neighbours']} and shared plans; greedy, "
        f"fixed with shared plans, and fixed and centralized up to {REFERENCE_MAX}; up to "
        f"{results['runs']} paired runs per cell. "
        "Time: the wall time of one agent's decision, the median of the runs' medians and the "
        "largest of their p95s. 'vs centralized': the error over centralized's at the same N.",
        "",
        "| N | mode | runs | error (SEM) | vs centralized | comm (SEM) | least distance [m] | "
        "steps < s | time median [ms] | time p95 [ms] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]

    def versus_central(r: dict) -> str:  # blank where centralized does not run
        v = r["error_vs_centralized"]
        return fmt(v) if math.isfinite(v) else ""

    for n, res in results["sizes"].items():
        for r in res["rows"]:
            lines.append(
                f"| {n} | {r['mode']} | {r['runs']} | {fmt(r['error'])} ({fmt(r['error_sem'])}) "
                f"| {versus_central(r)} | {fmt(r['comm'], 3)} "
                f"({fmt(r['comm_sem'], 3)}) | {fmt(r['least_distance'], 1)} | "
                f"{r['violations']} | {fmt(1e3 * r['time_median'], 0)} | "
                f"{fmt(1e3 * r['time_p95'], 0)} |"
            )
    lines += _paired_table(
        "Each mode against joint and against greedy (paired):",
        ["N", "mode", "against"],
        [
            ([n, v["mode"], v["against"]], v)
            for n, res in results["sizes"].items()
            for v in res["versus"]
        ],
        fmt,
    )
    lines.append("")
    return lines
