"""What a study's records add up to: per-cell statistics, the summary table and files,
the cumulative-frequency plots."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..results import atomic_path, atomic_write_text, write_json
from .study import Study

if TYPE_CHECKING:
    from .runner import StudyOutcome


METRICS = {
    "avg_location_error": "average target-location error [m^2]",
    "avg_comm_cost": "average communication cost",
    "avg_target_uav_distance": "mean target-to-nearest-UAV distance [m]",
    "avg_gospa": "GOSPA [m]",
    "avg_ospa": "OSPA [m]",
    "avg_position_cov_trace": "mean position-covariance trace [m^2]",
}


def _stats(values: Sequence[float]) -> dict:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return {"mean": None, "median": None, "p90": None}
    return {
        "mean": float(v.mean()),
        "median": float(np.median(v)),
        "p90": float(np.percentile(v, 90)),
    }


def group_by_cell(records: Iterable[dict], order: Sequence[str] | None = None) -> dict:
    """Records per cell, by run index; of a retried run only its latest record counts."""
    latest = {(rec["cell"], int(rec["index"])): rec for rec in records}
    cells: dict[str, list[dict]] = {name: [] for name in (order or [])}
    for rec in latest.values():
        cells.setdefault(rec["cell"], []).append(rec)
    for recs in cells.values():
        recs.sort(key=lambda r: r["index"])
    return cells


def summarize_cells(records: Iterable[dict], order: Sequence[str] | None = None) -> list[dict]:
    """Per cell: runs, failed, mean/median/p90 of each metric, median decision time."""
    rows = []
    for name, recs in group_by_cell(records, order).items():
        ok = [r for r in recs if r["status"] == "ok"]
        row = {"cell": name, "runs": len(ok), "failed": len(recs) - len(ok)}
        for key in METRICS:
            row[key] = _stats([r["metrics"].get(key) for r in ok])
        times = [r["timing"].get("decision_time_median") for r in ok]
        row["decision_time_median"] = _stats(times)["median"]
        row["run_wall_time_mean"] = _stats([r["timing"].get("wall_time") for r in ok])["mean"]
        # safety: the closest any two UAVs came in any run (between steps too), and the steps
        # closer than the minimum separation, summed over the runs
        closest = [r["metrics"].get("min_uav_distance_between_steps") for r in ok]
        closest = [d for d in closest if d is not None and math.isfinite(d)]
        row["min_uav_distance"] = min(closest) if closest else None
        row["separation_violations"] = sum(
            int(r["metrics"].get("separation_violations") or 0) for r in ok
        )
        rows.append(row)
    return rows


def code_versions(records: Iterable[dict]) -> dict[str, int]:
    """How many runs each code version computed (more than one: a study resumed across a
    code change; its runs are not all from the same code)."""
    out: dict[str, int] = {}
    for r in records:
        out[r.get("code", "unknown")] = out.get(r.get("code", "unknown"), 0) + 1
    return out


def format_table(rows: Sequence[dict]) -> str:
    def num(x, digits=2):
        return "-" if x is None else f"{x:.{digits}f}"

    head = [
        "cell",
        "runs",
        "fail",
        "err mean",
        "err med",
        "err p90",
        "comm mean",
        "comm med",
        "comm p90",
        "dist mean",
        "gospa mean",
        "ospa mean",
        "cov tr mean",
        "min d [m]",
        "t/dec med [s]",
    ]
    body = []
    for r in rows:
        e, c = r["avg_location_error"], r["avg_comm_cost"]
        body.append(
            [
                r["cell"],
                str(r["runs"]),
                str(r["failed"]),
                num(e["mean"]),
                num(e["median"]),
                num(e["p90"]),
                num(c["mean"], 3),
                num(c["median"], 3),
                num(c["p90"], 3),
                num(r.get("avg_target_uav_distance", {}).get("mean"), 1),
                num(r.get("avg_gospa", {}).get("mean"), 2),
                num(r.get("avg_ospa", {}).get("mean"), 2),
                num(r.get("avg_position_cov_trace", {}).get("mean"), 1),
                num(r.get("min_uav_distance"), 1),
                num(r["decision_time_median"], 3),
            ]
        )
    widths = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]

    def line(cols):
        return "  ".join(
            c.ljust(w) if n == 0 else c.rjust(w)
            for n, (c, w) in enumerate(zip(cols, widths, strict=True))
        )

    return "\n".join([line(head), "  ".join("-" * w for w in widths), *(line(b) for b in body)])


def plot_ecdf(ax, cells: Mapping[str, list[dict]], metric: str, labels=None) -> None:
    """Cumulative frequency (matplotlib ``ecdf``) of a per-run metric, one curve per cell."""
    for name, recs in cells.items():
        values = [r["metrics"].get(metric) for r in recs if r["status"] == "ok"]
        values = [v for v in values if v is not None]
        if values:
            label = (labels or {}).get(name, name)
            ax.ecdf(values, label=f"{label} (n={len(values)})")
    ax.set_xlabel(METRICS.get(metric, metric))
    ax.set_ylabel("cumulative frequency")
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # a metric no run has draws no curve
        ax.legend(loc="lower right", fontsize=8)


def paired_differences(
    cells: Mapping[str, list[dict]], metric: str, baseline: str
) -> dict[str, np.ndarray]:
    """Per cell other than ``baseline``: the metric of run i minus the baseline's run i, over
    the run indices both finished (the same seed: common random numbers)."""
    if baseline not in cells:
        raise ValueError(f"baseline cell {baseline!r} is not among {', '.join(cells)}")

    def by_index(recs):
        return {
            r["index"]: r["metrics"].get(metric)
            for r in recs
            if r["status"] == "ok" and r["metrics"].get(metric) is not None
        }

    base = by_index(cells[baseline])
    out = {}
    for name, recs in cells.items():
        if name == baseline:
            continue
        mine = by_index(recs)
        common = sorted(set(mine) & set(base))
        out[name] = np.array([mine[i] - base[i] for i in common], float)
    return out


def plot_paired(ax, cells: Mapping[str, list[dict]], metric: str, baseline: str) -> None:
    """Each cell's paired differences against ``baseline`` (one dot per run, same seed), with
    their mean +- SEM as a bar."""
    diffs = paired_differences(cells, metric, baseline)
    rng = np.random.default_rng(0)  # the dots' horizontal jitter, fixed
    for n, d in enumerate(diffs.values()):
        if not d.size:
            continue
        ax.plot(n + rng.uniform(-0.15, 0.15, d.size), d, ".", alpha=0.5, ms=4)
        sem = d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else 0.0
        ax.errorbar(n + 0.3, d.mean(), yerr=sem, fmt="o", color="k", capsize=3, ms=4)
    ax.axhline(0.0, color="0.4", lw=0.8)
    ax.set_xticks(
        range(len(diffs)),
        [f"{k} (n={v.size})" for k, v in diffs.items()],
        rotation=20,
        ha="right",
        fontsize=7,
    )
    ax.set_ylabel(f"{METRICS.get(metric, metric)}\nminus {baseline}", fontsize=8)
    ax.grid(True, alpha=0.3)


def plot_results(
    records: Iterable[dict],
    out: str | Path,
    order: Sequence[str] | None = None,
    title="",
    baseline: str | None = None,
) -> list[Path]:
    """The paper's cumulative-frequency plots (Figs 4, 5): one PNG per metric, a curve per
    cell; with more than one cell also ``paired_<metric>.png``: each cell minus
    ``baseline`` (default: the first cell) run by run, same seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cells = group_by_cell(records, order)
    paths = []
    for metric in METRICS:
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        plot_ecdf(ax, cells, metric)
        if title:
            ax.set_title(title)
        paths.append(_save(fig, out / f"ecdf_{metric.removeprefix('avg_')}.png"))
    if len(cells) > 1:
        base = baseline or next(iter(cells))
        for metric in METRICS:
            fig, ax = plt.subplots(figsize=(6.4, 4.8))
            plot_paired(ax, cells, metric, base)
            ax.set_title(title or f"paired against {base}", fontsize=9)
            paths.append(_save(fig, out / f"paired_{metric.removeprefix('avg_')}.png"))
    return paths


def _save(fig, path: Path) -> Path:
    """Lay out, write atomically at 120 dpi and close a figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return path


def write_summary(study: Study, outcome: StudyOutcome) -> tuple[Path, Path, str]:
    """summary.json and summary.md next to the results; returns them and the table."""
    rows = summarize_cells(outcome.records, [c.name for c in study.cells])
    table = format_table(rows)
    data = {
        "study": study.name,
        "source": study.source,
        "seed": study.seed,
        "results": str(study.results_path),
        "cells": [
            {"cell": c.name, "overrides": dict(c.overrides), "runs": c.runs} for c in study.cells
        ],
        "summary": rows,
        "code_versions": code_versions(outcome.records),
    }
    js = write_json(data, study.out / "summary.json")
    md = study.out / "summary.md"
    atomic_write_text(
        md,
        f"# {study.name}\n\nstudy seed {study.seed}, from `{study.source}`\n\n```\n{table}\n```\n",
    )
    return js, md, table
