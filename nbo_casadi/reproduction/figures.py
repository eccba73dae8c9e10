"""The figures of a pass: the trajectory figures (Figs 1-3, 6, 7 and the centralized run),
the cumulative-frequency figures (Figs 4, 5, 8, 9, centralized vs nbo, the two objectives
per beta) and the trade-off figures; each PNG at ``DPI``, with an optional small copy at
``SMALL_DPI`` in a second folder."""

from __future__ import annotations

import math
from pathlib import Path

from ..montecarlo import plot_ecdf
from .paper import BETAS, CENTRAL, COMM, ERR, FIXED, GREEDY, OBJECTIVES, nbo
from .stats import CellRecords, values

DPI, SMALL_DPI = 110, 80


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


def trajectory_figure(panels: list[tuple[dict, str]], path: Path, small: Path | None) -> Path:
    """panels: list of (run, title), drawn side by side."""
    from ..plots import plot_trajectories

    plt = _plt()
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 5.2), squeeze=False)
    for ax, (run, title) in zip(axes[0], panels, strict=True):
        plot_trajectories(run["steps"], path, title=title, ax=ax)
    fig.tight_layout()
    return save(fig, path, small)


def cdf_figure(path: Path, panels: list[tuple], small: Path | None, suptitle: str = "") -> Path:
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


def objectives_figure(path: Path, cells: dict[tuple, list[dict]], small: Path | None) -> Path:
    """CDFs of error and comm cost per beta, both objectives: colour = beta, dashed = Eq. 6;
    ``cells``: the records by (beta, ectg)."""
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


def trajectory_figures(trajs: dict[str, dict], out: Path, small: Path | None) -> dict[str, Path]:
    """Figs 1-3 (each beta, beside the Eq. 6 run where there is one), 6, 7 and the
    centralized run, from the runs of :func:`~.trajectories.run_trajectories`."""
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


def paper_figures(
    cell: CellRecords, n: dict[str, int], out: Path, small: Path | None
) -> dict[str, Path]:
    """Figs 4, 5, 8, 9, the two objectives per beta and centralized vs nbo, from the cells
    of the paper study with the run counts ``n``."""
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
