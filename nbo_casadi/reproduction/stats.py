"""Statistics on a cell's run records: the finished runs, means and standard errors of a
metric, ratios, paired comparisons on the run indices two cells share (the same seeds), and
the rows the summary tabulates (the two objectives per beta, the trade-off curves)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .paper import BETAS, COMM, DIST, ERR, OBJECTIVES, REFERENCES, TRADEOFF_BETAS, nbo

# (scene, overrides[, runs]) -> the records of that cell (its first ``runs`` run indices)
CellRecords = Callable[..., "list[dict] | None"]


def ok(recs: list[dict]) -> list[dict]:
    """The runs that finished."""
    return [r for r in recs if r["status"] == "ok"]


def first(recs: list[dict], n: int) -> list[dict]:
    """The records of run indices below ``n``."""
    return [r for r in recs if r["index"] < n]


def values(recs: list[dict], metric: str) -> list[float]:
    """``metric`` of each finished run."""
    return [r["metrics"][metric] for r in ok(recs)]


def pass_fail(passed: bool) -> str:
    """'PASS' or 'FAIL'."""
    return "PASS" if passed else "FAIL"


def mean_sem(sample) -> tuple[float, float]:
    """Mean of a sample (nan if empty) and its standard error (nan with fewer than two)."""
    v = np.asarray(sample, float)
    m = float(v.mean()) if v.size else float("nan")
    return m, float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else float("nan")


def mean(recs: list[dict], metric: str) -> float:
    """Mean of ``metric`` over the finished runs (nan if none)."""
    return mean_sem(values(recs, metric))[0]


def sem(recs: list[dict], metric: str) -> float:
    """Standard error of that mean (nan with fewer than two runs)."""
    return mean_sem(values(recs, metric))[1]


def ratio(a: float, b: float) -> float:
    """``a / b``, nan unless ``b > 0``."""
    return a / b if b > 0 else float("nan")


def paired(a: list[dict], b: list[dict], metric: str) -> tuple[np.ndarray, np.ndarray]:
    """``metric`` of ``a`` and of ``b`` on the run indices both finished, in index order."""
    ia = {r["index"]: r["metrics"][metric] for r in ok(a)}
    ib = {r["index"]: r["metrics"][metric] for r in ok(b)}
    common = sorted(set(ia) & set(ib))
    return np.array([ia[i] for i in common], float), np.array([ib[i] for i in common], float)


def paired_fraction_lower(a: list[dict], b: list[dict], metric: str) -> float:
    """Fraction of the shared run indices where ``a`` has the smaller metric (nan if none)."""
    va, vb = paired(a, b, metric)
    return float(np.mean(va < vb)) if va.size else float("nan")


def stats_row(label: str, recs: list[dict]) -> dict:
    """A cell's finished runs and its mean error, comm cost and target-to-UAV distance."""
    return {
        "cell": label,
        "runs": len(ok(recs)),
        "error": mean(recs, ERR),
        "comm": mean(recs, COMM),
        "distance": mean(recs, DIST),
    }


def objective_rows(cell: CellRecords, n: dict[str, int]) -> dict:
    """Per beta, the shipped objective beside Eq. 6 (paired seeds), and the references."""
    n50 = n["runs_beta"]
    rows = []
    for b in BETAS:
        shipped, none = cell("two_uav", nbo(b), n50), cell("two_uav", nbo(b, "none"), n50)
        for ectg, recs in (("shipped", shipped), ("none", none)):
            row = stats_row(f"nbo, beta = {b}, {OBJECTIVES[ectg]}", recs)
            row["beta"], row["ectg"] = b, ectg
            rows.append(row)
        rows[-2]["paired_fraction_lower_error_than_other"] = paired_fraction_lower(
            shipped, none, ERR
        )
        rows[-1]["paired_fraction_lower_error_than_other"] = paired_fraction_lower(
            none, shipped, ERR
        )
    refs = [stats_row(name, cell("two_uav", over, n50)) for name, over in REFERENCES.items()]
    return {"scene": "two_uav", "runs": n50, "nbo": rows, "references": refs}


def tradeoff_point(recs: list[dict]) -> dict:
    """Mean error and comm cost with their standard errors, and the mean distance."""
    return {
        "runs": len(ok(recs)),
        "error": mean(recs, ERR),
        "error_sem": sem(recs, ERR),
        "comm": mean(recs, COMM),
        "comm_sem": sem(recs, COMM),
        "distance": mean(recs, DIST),
    }


def tradeoff_curve(cell: CellRecords, scene: str, runs: int) -> dict:
    """nbo's trade-off point at each beta of ``TRADEOFF_BETAS`` on ``scene``, and the
    references' points, over the first ``runs`` runs of each cell."""
    pts = [{"beta": b, **tradeoff_point(cell(scene, nbo(b), runs))} for b in TRADEOFF_BETAS]
    refs = {name: tradeoff_point(cell(scene, over, runs)) for name, over in REFERENCES.items()}
    return {"scene": scene, "runs": runs, "nbo": pts, "references": refs}
