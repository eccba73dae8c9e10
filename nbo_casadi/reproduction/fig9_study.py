"""Fig 9, settled: is there a beta where three UAVs that optimise their communication use at
most half of the fixed scheme's comm for at most 1.1 x its error?

Cells on three_uav: nbo at each beta of FIG9_BETAS and fixed, FIG9 runs each, paired seeds.
For each beta the two conditions are read run by run as paired differences,

    d_comm_i  = c_nbo_i - 0.5 c_fixed_i,    d_error_i = e_nbo_i - 1.1 e_fixed_i,

whose means are <= 0 exactly when the claim holds on the means. A condition is met with
confidence when the one-sided 95 % upper bound mean + 1.645 SEM is <= 0, missed with
confidence when the lower bound mean - 1.645 SEM is > 0, and undecided otherwise. A window
exists (with confidence) when some beta meets both; none exists when every beta misses one.
"""

from __future__ import annotations

import math

import numpy as np

from .paper import COMM, ERR, FIXED, nbo
from .stats import CellRecords, mean_sem, paired

FIG9_BETAS = (60, 70, 80, 90)
COMM_SHARE, ERROR_FACTOR = 0.5, 1.1
Z95 = 1.645  # one-sided 95 % normal quantile


def fig9_cells() -> list[dict]:
    """The cells the study needs (on three_uav)."""
    return [FIXED, *(nbo(b) for b in FIG9_BETAS)]


def _condition(a: np.ndarray, b: np.ndarray, factor: float) -> dict:
    """Mean and SEM of a - factor b over paired runs, and its verdict (met / missed /
    undecided at one-sided 95 %)."""
    d = a - factor * b
    mean, sem = mean_sem(d)
    if not (math.isfinite(mean) and math.isfinite(sem)):
        verdict = "undecided"
    elif mean + Z95 * sem <= 0:
        verdict = "met"
    elif mean - Z95 * sem > 0:
        verdict = "missed"
    else:
        verdict = "undecided"
    return {"runs": int(d.size), "mean": mean, "sem": sem, "verdict": verdict}


def fig9_results(cell: CellRecords, runs: int) -> dict:
    """Per beta the two paired conditions, and whether a window exists."""
    fixed = cell("three_uav", FIXED, runs)
    rows = []
    for b in FIG9_BETAS:
        recs = cell("three_uav", nbo(b), runs)
        if recs is None or fixed is None:
            continue
        cc, cf = paired(recs, fixed, COMM)
        ec, ef = paired(recs, fixed, ERR)
        rows.append(
            {
                "beta": b,
                "comm": _condition(cc, cf, COMM_SHARE),
                "error": _condition(ec, ef, ERROR_FACTOR),
                "comm_ratio": float(cc.mean() / cf.mean()) if cf.size else float("nan"),
                "error_ratio": float(ec.mean() / ef.mean()) if ef.size else float("nan"),
            }
        )
    met = [r["beta"] for r in rows if r["comm"]["verdict"] == r["error"]["verdict"] == "met"]
    missed = all("missed" in (r["comm"]["verdict"], r["error"]["verdict"]) for r in rows)
    window = "yes" if met else ("no" if rows and missed else "undecided")
    return {"runs": runs, "rows": rows, "window": window, "window_betas": met}


def fig9_markdown(results: dict, fmt) -> list[str]:
    """The study's section of ``summary.md``."""
    lines = [
        "## Fig 9, settled: a window at beta 60-90?",
        "",
        f"three_uav, {results['runs']} paired runs per cell. Per beta: nbo's mean comm and "
        "error over fixed's, and the paired differences comm - 0.5 x fixed's and error - 1.1 x "
        "fixed's (mean +- SEM; met: the one-sided 95 % upper bound is <= 0, missed: the "
        "lower bound is > 0).",
        "",
        "| beta | comm / fixed | error / fixed | comm - 0.5 fixed | error - 1.1 fixed |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in results["rows"]:
        c, e = r["comm"], r["error"]
        lines.append(
            f"| {r['beta']:g} | {fmt(r['comm_ratio'])} | {fmt(r['error_ratio'])} | "
            f"{c['mean']:+.2f} +- {fmt(c['sem'])} ({c['verdict']}) | "
            f"{e['mean']:+.1f} +- {fmt(e['sem'], 1)} ({e['verdict']}) |"
        )
    found = ", ".join(map(str, results["window_betas"])) or "none"
    lines += ["", f"**A window: {results['window']}** (betas meeting both: {found}).", ""]
    return lines
