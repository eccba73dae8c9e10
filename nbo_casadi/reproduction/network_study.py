"""The network study: the paper's open question, how delayed and lost messages affect its
decentralized guidance, answered with its method.

Cells, on two_uav and three_uav: every delay d in NETWORK_DELAYS and loss probability p in
NETWORK_LOSSES for nbo at beta = 1 that knows the network (``planner.delay_aware``, the
default), nbo that plans as if it were perfect, the fixed scheme and greedy; and nbo's
trade-off curve over TRADEOFF_BETAS at d = 2 (aware and unaware) beside the one at d = 0.
All on paired seeds (run i of every cell has the same seed). The statistics read from
them: how the error grows with d (relative to d = 0 at the same loss), the paired difference
aware - unaware, and nbo against fixed and greedy in every (d, p) cell.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .paper import COMM, ERR, FIXED, GREEDY, TRADEOFF_BETAS, nbo
from .stats import CellRecords, mean, mean_sem, paired, tradeoff_point

NETWORK_SCENES = ("two_uav", "three_uav")
NETWORK_DELAYS = (0, 1, 2, 4)
NETWORK_LOSSES = (0.0, 0.2, 0.5)
NETWORK_BETA = 1.0  # the grid's nbo cells (the paper's Figs 4-9 scene beta)
TRADEOFF_DELAY = 2  # the delay of the second trade-off curve
POLICIES = ("nbo aware", "nbo unaware", "fixed", "greedy")


def faults(d: int, p: float, aware: bool = True) -> dict:
    """The overrides of delay ``d`` and loss ``p`` (none for a perfect network, so those
    cells are the other studies' cells), and of a planner that ignores them."""
    over = {}
    if d:
        over["network.delay_steps"] = int(d)
    if p:
        over["network.loss_probability"] = float(p)
    if over and not aware:
        over["planner.delay_aware"] = False
    return over


def policy_cell(policy: str, d: int, p: float, beta: float = NETWORK_BETA) -> dict | None:
    """A grid cell's overrides; None for "nbo unaware" on a perfect network (it is nbo)."""
    if policy == "nbo unaware" and not (d or p):
        return None
    base = {"fixed": FIXED, "greedy": GREEDY}.get(policy) or nbo(beta)
    return {**base, **faults(d, p, aware=policy != "nbo unaware")}


def network_cells() -> list[dict]:
    """Every cell's overrides the study needs (on each of NETWORK_SCENES)."""
    cells = [
        over
        for d in NETWORK_DELAYS
        for p in NETWORK_LOSSES
        for policy in POLICIES
        if (over := policy_cell(policy, d, p)) is not None
    ]
    for b in TRADEOFF_BETAS:
        cells += [
            nbo(b),
            {**nbo(b), **faults(TRADEOFF_DELAY, 0.0)},
            {**nbo(b), **faults(TRADEOFF_DELAY, 0.0, aware=False)},
        ]
    return cells


def _paired_difference(a: list[dict], b: list[dict], metric: str) -> dict:
    """Mean and SEM of a - b over the shared seeds, and the share of seeds where a < b."""
    va, vb = paired(a, b, metric)
    diff = va - vb
    m, s = mean_sem(diff)
    share = float(np.mean(diff < 0)) if diff.size else float("nan")
    return {"runs": int(diff.size), "mean": m, "sem": s, "share_lower": share}


def _paired(a: list[dict], b: list[dict]) -> dict:
    """The paired differences a - b of the error and of the comm cost."""
    return {"error": _paired_difference(a, b, ERR), "comm": _paired_difference(a, b, COMM)}


def network_results(cell: CellRecords, runs: int) -> dict:
    """The study's numbers per scene over the first ``runs`` runs of each cell: the grid
    (mean error and comm with SEM per policy, d and p), the error relative to d = 0,
    awareness (aware - unaware, paired), nbo against fixed and greedy (paired), and the
    trade-off curves at d = 0 and d = TRADEOFF_DELAY."""
    out = {"runs": runs, "beta": NETWORK_BETA, "scenes": {}}
    for scene in NETWORK_SCENES:
        recs = {
            (policy, d, p): cell(scene, over, runs)
            for d in NETWORK_DELAYS
            for p in NETWORK_LOSSES
            for policy in POLICIES
            if (over := policy_cell(policy, d, p)) is not None
        }
        perfect = ("nbo aware", 0, 0.0)
        if perfect in recs:  # on a perfect network the unaware planner is nbo
            recs[("nbo unaware", 0, 0.0)] = recs[perfect]
        grid = []
        for (policy, d, p), r in recs.items():
            if r is None:
                continue
            base = recs.get((policy, 0, p))
            point = tradeoff_point(r)
            vs_d0 = point["error"] / mean(base, ERR) - 1.0 if base else float("nan")
            grid.append({"policy": policy, "delay": d, "loss": p, **point, "error_vs_d0": vs_d0})
        awareness, versus = [], []
        for d in NETWORK_DELAYS:
            for p in NETWORK_LOSSES:
                aware = recs[("nbo aware", d, p)]
                if d or p:
                    unaware = recs[("nbo unaware", d, p)]
                    awareness.append({"delay": d, "loss": p, **_paired(aware, unaware)})
                for ref in ("fixed", "greedy"):
                    row = {"delay": d, "loss": p, "against": ref}
                    versus.append({**row, **_paired(aware, recs[(ref, d, p)])})
        curves = {
            "d=0": [
                {"beta": b, **tradeoff_point(cell(scene, nbo(b), runs))} for b in TRADEOFF_BETAS
            ],
        }
        for label, aware in (("aware", True), ("unaware", False)):
            curves[f"d={TRADEOFF_DELAY} {label}"] = [
                {
                    "beta": b,
                    **tradeoff_point(
                        cell(scene, {**nbo(b), **faults(TRADEOFF_DELAY, 0.0, aware)}, runs)
                    ),
                }
                for b in TRADEOFF_BETAS
            ]
        references = {
            f"{ref}, d={d}": tradeoff_point(recs[(ref, d, 0.0)])
            for ref in ("fixed", "greedy")
            for d in (0, TRADEOFF_DELAY)
        }
        out["scenes"][scene] = {
            "grid": grid,
            "awareness": awareness,
            "versus": versus,
            "tradeoff": {"curves": curves, "references": references},
        }
    return out


# ----- figures ---------------------------------------------------------------------------------
_COLORS = {"nbo aware": "C0", "nbo unaware": "C1", "fixed": "C2", "greedy": "C3"}
_STYLES = {0.0: "-", 0.2: "--", 0.5: ":"}


def network_figures(results: dict, out: Path, small: Path | None) -> dict[str, Path]:
    """Per scene: error and comm cost against d (a line per policy and loss), and the
    trade-off curves at d = 0 and d = TRADEOFF_DELAY."""
    from .figures import _mean_points, _nan0, _plt, save

    plt = _plt()
    figs = {}
    for scene, res in results["scenes"].items():
        fig, axes = plt.subplots(1, 2, figsize=(12.0, 4.6))
        for policy in POLICIES:
            for p in NETWORK_LOSSES:
                rows = sorted(
                    (r for r in res["grid"] if r["policy"] == policy and r["loss"] == p),
                    key=lambda r: r["delay"],
                )
                for ax, key in zip(axes, ("error", "comm"), strict=True):
                    ax.errorbar(
                        [r["delay"] for r in rows],
                        [r[key] for r in rows],
                        yerr=[_nan0(r[f"{key}_sem"]) for r in rows],
                        fmt="o" + _STYLES[p],
                        color=_COLORS[policy],
                        ms=3,
                        lw=1.1,
                        capsize=2,
                        label=f"{policy}, p = {p:g}",
                    )
        axes[0].set_ylabel("mean location error [m^2]")
        axes[1].set_ylabel("mean communication cost")
        for ax in axes:
            ax.set_xlabel("delay d [steps]")
            ax.set_xticks(NETWORK_DELAYS)
            ax.grid(True, alpha=0.3)
        axes[1].legend(fontsize=7, ncol=2, loc="best")
        fig.suptitle(
            f"{scene}: delayed and lost messages (nbo at beta = {results['beta']:g}; "
            f"{results['runs']} paired runs per point, SEM bars)"
        )
        fig.tight_layout()
        figs[f"network_{scene}"] = save(fig, out / f"network_{scene}.png", small)

        fig, ax = plt.subplots(figsize=(6.6, 4.8))
        for (label, pts), fmt in zip(
            res["tradeoff"]["curves"].items(), ("o-", "s-", "^--"), strict=True
        ):
            _mean_points(ax, pts, fmt=fmt, ms=4, lw=1.1, label=f"nbo, {label}")
        for label, pt in res["tradeoff"]["references"].items():
            if math.isfinite(pt["error"]):
                marker = "x" if label.startswith("fixed") else "+"
                _mean_points(ax, [pt], fmt=marker, ms=8, label=label)
        ax.set_xlabel("mean communication cost")
        ax.set_ylabel("mean location error [m^2]")
        ax.set_title(
            f"{scene}: trade-off at d = 0 and d = {TRADEOFF_DELAY} ({results['runs']} runs per "
            "point)"
        )
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        fig.tight_layout()
        figs[f"network_tradeoff_{scene}"] = save(fig, out / f"network_tradeoff_{scene}.png", small)
    return figs


# ----- summary ---------------------------------------------------------------------------------
def network_markdown(results: dict, fmt) -> list[str]:
    """The study's section of ``summary.md`` (``fmt``: the summary's number format)."""
    lines = [
        "## Delayed and lost messages",
        "",
        f"nbo at beta = {results['beta']:g} that books the delay and the loss (aware), nbo that "
        "plans as if the network were perfect (unaware), fixed and greedy; "
        f"{results['runs']} paired runs per cell. 'vs d = 0': the error relative to the same "
        "policy and loss without delay. Paired differences are means over seeds with their "
        "SEM; 'lower' is the share of seeds where the first is lower.",
        "",
    ]
    for scene, res in results["scenes"].items():
        lines += [
            f"### {scene}",
            "",
            "| policy | d | p | runs | error (SEM) | vs d = 0 | comm (SEM) |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in sorted(
            res["grid"], key=lambda r: (POLICIES.index(r["policy"]), r["loss"], r["delay"])
        ):
            lines.append(
                f"| {r['policy']} | {r['delay']} | {r['loss']:g} | {r['runs']} | "
                f"{fmt(r['error'])} ({fmt(r['error_sem'])}) | {100 * r['error_vs_d0']:+.1f} % | "
                f"{fmt(r['comm'], 3)} ({fmt(r['comm_sem'], 3)}) |"
            )
        lines += _paired_table(
            "Awareness, aware - unaware (paired):",
            ["d", "p"],
            [([a["delay"], f"{a['loss']:g}"], a) for a in res["awareness"]],
            fmt,
        )
        lines += _paired_table(
            "nbo (aware) against the references (paired):",
            ["d", "p", "against"],
            [([v["delay"], f"{v['loss']:g}", v["against"]], v) for v in res["versus"]],
            fmt,
        )
        lines.append("")
    return lines


def _paired_table(title: str, keys: list[str], rows: list[tuple[list, dict]], fmt) -> list[str]:
    """A markdown table of paired differences: the ``keys`` columns, then the error
    difference (SEM), the share of seeds lower and the comm difference (SEM)."""
    head = [*keys, "error difference (SEM)", "lower", "comm difference (SEM)"]
    lines = ["", title, "", "| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for values, r in rows:
        e, c = r["error"], r["comm"]
        cells = [str(v) for v in values] + [
            f"{fmt(e['mean'])} ({fmt(e['sem'])})",
            fmt(e["share_lower"]),
            f"{fmt(c['mean'], 3)} ({fmt(c['sem'], 3)})",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines
