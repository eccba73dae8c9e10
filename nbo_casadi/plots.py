"""Figures: trajectories drawn as in the paper's Figs 1-3.

Targets are sequences of small circles; UAVs are curves with arrows along the heading.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _headings(ax, x, y, theta, color, length: float, width: float) -> None:
    """Arrows along the headings ``theta`` at (x, y), ``length`` dots long."""
    ax.quiver(
        x,
        y,
        np.cos(theta),
        np.sin(theta),
        color=color,
        angles="xy",
        scale_units="dots",
        scale=1 / length,
        width=width,
        headwidth=4,
    )


def plot_target_paths(ax, targets: np.ndarray) -> None:
    """Each target's positions over a run, (K, M, >= 2), as small open circles."""
    for m in range(targets.shape[1]):
        ax.plot(
            targets[:, m, 0],
            targets[:, m, 1],
            "o",
            ms=3,
            mfc="none",
            color="k",
            label="targets" if m == 0 else None,
        )


def plot_trajectories(
    step_log: Sequence[dict], path: str | Path, title: str = "", arrow_every: int = 3, ax=None
) -> Path:
    """Draw targets (circles) and UAVs (curves + heading arrows) from a run's step log."""
    uavs = np.array([s["uavs"] for s in step_log])  # (K, N, 4)
    targets = np.array([s["targets"] for s in step_log])  # (K, M, 4)
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6.4, 6.4))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    plot_target_paths(ax, targets)
    for j in range(uavs.shape[1]):
        c = colors[j % len(colors)]
        x, y, th = uavs[:, j, 0], uavs[:, j, 1], uavs[:, j, 3]
        ax.plot(x, y, "-", color=c, lw=1.2, label=f"UAV {j + 1}")
        idx = np.arange(0, len(x), max(arrow_every, 1))
        _headings(ax, x[idx], y[idx], th[idx], c, length=12, width=0.004)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    path = Path(path)
    if own:
        fig.subplots_adjust(left=0.12, right=0.97, bottom=0.08, top=0.95)
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return path


def _per_agent(step_log: Sequence[dict]) -> dict[str, np.ndarray]:
    """(K, A) series per agent from the log: squared location error (mean over targets),
    position-covariance trace (mean over targets) and the comm cost of its messages."""
    K, A = len(step_log), len(step_log[0]["tracks"])
    error, trace, comm = np.zeros((K, A)), np.zeros((K, A)), np.zeros((K, A))
    for k, s in enumerate(step_log):
        truth = np.asarray(s["targets"])[:, 0:2]
        for a, t in enumerate(s["tracks"]):
            d = np.asarray(t["means"])[:, 0:2] - truth
            error[k, a] = np.mean(np.sum(d * d, axis=-1))
            covs = np.asarray(t.get("position_covs") or np.zeros((len(truth), 2, 2)))
            trace[k, a] = np.mean(covs[:, 0, 0] + covs[:, 1, 1])
        for m in s["messages"]:
            comm[k, m["sender"]] += m["path_cost"]
    return {"error": error, "trace": trace, "comm": comm}


def _draw_messages(ax, step_log: Sequence[dict], colors, steps=None) -> None:
    """Each message as a line from its sender to its receiver at the step it was sent
    (dashed: not delivered)."""
    for s in step_log if steps is None else [step_log[k] for k in steps]:
        uavs = np.asarray(s["uavs"])
        for m in s["messages"]:
            a, b = uavs[m["sender"], 0:2], uavs[m["receiver"], 0:2]
            ax.plot(
                [a[0], b[0]],
                [a[1], b[1]],
                "-" if m["delivered"] else "--",
                color=colors[m["sender"] % len(colors)],
                lw=0.6,
                alpha=0.45,
            )


def _range_circle(ax, centre, radius: float, color, **kw) -> None:
    t = np.linspace(0.0, 2 * np.pi, 90)
    ax.plot(centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), color=color, **kw)


def _draw_scans(ax, step_log: Sequence[dict], colors, steps=None, label: bool = True) -> None:
    """With sensing on (steps carry ``detections``): each false alarm as a small x in its
    sensor's colour, each missed target as a red + at its true position."""
    missed_label = false_label = label
    for s in step_log if steps is None else [step_log[k] for k in steps]:
        if "detections" not in s:
            continue
        targets = np.asarray(s["targets"])
        for j, scan in enumerate(s["detections"]):
            z, origin = np.reshape(scan["z"], (-1, 2)), np.asarray(scan["origin"], int)
            false = z[origin < 0]
            if len(false):
                ax.plot(false[:, 0], false[:, 1], "x", color=colors[j % len(colors)], ms=3,
                        alpha=0.5, label="false alarm" if false_label else None)  # fmt: skip
                false_label = False
            missed = np.setdiff1d(np.arange(len(targets)), origin[origin >= 0])
            if len(missed):
                ax.plot(targets[missed, 0], targets[missed, 1], "+", color="red", ms=6,
                        label="missed" if missed_label else None)  # fmt: skip
                missed_label = False


def plot_report(
    step_log: Sequence[dict],
    path: str | Path,
    title: str = "",
    min_separation: float = 0.0,
    max_range: float = 0.0,
) -> Path:
    """``report.png``: the trajectories with every message drawn from sender to receiver at
    its step, and under them, per agent against time, the location error, the position-
    covariance trace and the comm cost; steps closer than the separation in red. With
    sensing on, the missed targets and false alarms of every scan, and each sensor's range
    ``max_range`` (> 0) as a dashed circle about its last position."""
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig = plt.figure(figsize=(9.0, 11.0))
    grid = fig.add_gridspec(
        4,
        1,
        height_ratios=[3.2, 1, 1, 1],
        left=0.09,
        right=0.98,
        bottom=0.045,
        top=0.965,
        hspace=0.3,
    )
    ax = fig.add_subplot(grid[0])
    _draw_messages(ax, step_log, colors)
    _draw_scans(ax, step_log, colors)
    if max_range > 0:
        for j, uav in enumerate(step_log[-1]["uavs"]):
            _range_circle(ax, uav, max_range, colors[j % len(colors)], ls="--", lw=0.8)
    plot_trajectories(step_log, path, title=title, ax=ax)
    violated = [s["step"] for s in step_log if s.get("separation_violated")]
    for s in step_log:
        if s.get("separation_violated"):
            uavs = np.asarray(s["uavs"])
            ax.plot(uavs[:, 0], uavs[:, 1], "x", color="red", ms=7)
    series = _per_agent(step_log)
    steps = [s["step"] for s in step_log]
    labels = {
        "error": "location error [m^2]",
        "trace": "position cov. trace [m^2]",
        "comm": "comm cost",
    }
    axes = [fig.add_subplot(grid[i + 1]) for i in range(3)]
    for axis, (key, label) in zip(axes, labels.items(), strict=True):
        for a in range(series[key].shape[1]):
            axis.plot(
                steps,
                series[key][:, a],
                color=colors[a % len(colors)],
                lw=1.0,
                label=f"agent {a + 1}",
            )
        for k in violated:
            axis.axvline(k, color="red", lw=0.8, alpha=0.6)
        axis.set_ylabel(label, fontsize=8)
        axis.grid(True, alpha=0.3)
        if key != "comm":
            axis.set_yscale("log")
    axes[0].legend(loc="upper right", fontsize=7, ncol=max(1, series["error"].shape[1] // 4))
    axes[-1].set_xlabel("step")
    if violated:
        axes[0].set_title(
            f"{len(violated)} steps closer than the {min_separation:g} m separation (red)",
            fontsize=8,
            color="red",
        )
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _ellipse(mean, cov, n_sigma: float = 2.0, points: int = 40) -> np.ndarray:
    """(points, 2) outline of the n-sigma ellipse of a 2-D Gaussian."""
    vals, vecs = np.linalg.eigh(np.asarray(cov, float))
    t = np.linspace(0.0, 2 * np.pi, points)
    circle = np.stack([np.cos(t), np.sin(t)])
    return (vecs @ (n_sigma * np.sqrt(np.maximum(vals, 0.0))[:, None] * circle)).T + mean


def animate(
    step_log: Sequence[dict],
    path: str | Path,
    title: str = "",
    progress=None,
    max_range: float = 0.0,
) -> list:
    """``trajectory.gif`` (matplotlib's Pillow writer), one frame per step: targets, UAVs
    with their heading, each agent's 2-sigma ellipse of every target, the messages sent at
    the step, each UAV's planned horizon as a faint line; with sensing on, each sensor's
    range ``max_range`` (> 0) about it, the step's false alarms and missed targets. Also an
    mp4 beside it when ffmpeg is there. ``progress(done, total)`` is called per frame.
    Returns the files written."""
    from matplotlib import animation

    step_log = list(step_log)  # random access per frame
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    uavs = np.array([s["uavs"] for s in step_log])  # (K, N, 4)
    targets = np.array([s["targets"] for s in step_log])  # (K, M, 4)
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    everything = np.concatenate([uavs[..., 0:2].reshape(-1, 2), targets[..., 0:2].reshape(-1, 2)])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    pad = 0.08 * max(hi - lo) + 30.0

    def frame(k: int):
        ax.clear()
        s = step_log[k]
        ax.plot(targets[: k + 1, :, 0], targets[: k + 1, :, 1], "-", color="0.6", lw=0.8)
        ax.plot(targets[k, :, 0], targets[k, :, 1], "o", mfc="none", color="k", ms=6)
        for a, t in enumerate(s["tracks"]):
            c = colors[a % len(colors)]
            for mean, cov in zip(t["means"], t.get("position_covs") or [], strict=False):
                e = _ellipse(np.asarray(mean)[0:2], cov)
                ax.plot(e[:, 0], e[:, 1], "-", color=c, lw=0.7, alpha=0.8)
        for j in range(uavs.shape[1]):
            c = colors[j % len(colors)]
            x, y, th = uavs[k, j, 0], uavs[k, j, 1], uavs[k, j, 3]
            ax.plot(uavs[: k + 1, j, 0], uavs[: k + 1, j, 1], "-", color=c, lw=1.0)
            _headings(ax, x, y, th, c, length=14, width=0.005)
            plan = next((d for d in s["decisions"] if d["agent"] == j), {}).get("planned_path")
            if plan:
                path_xy = np.vstack([[x, y], np.asarray(plan)])
                ax.plot(path_xy[:, 0], path_xy[:, 1], ":", color=c, lw=1.0, alpha=0.5)
        _draw_messages(ax, step_log, colors, steps=[k])
        _draw_scans(ax, step_log, colors, steps=[k], label=False)
        if max_range > 0:
            for j in range(uavs.shape[1]):
                c = colors[j % len(colors)]
                _range_circle(ax, uavs[k, j], max_range, c, ls="--", lw=0.7, alpha=0.6)
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{title}  step {s['step']}".strip(), fontsize=9)
        return []

    anim = animation.FuncAnimation(fig, frame, frames=len(step_log), blit=False)
    path = Path(path)
    written = [path]
    anim.save(path, writer=animation.PillowWriter(fps=4), progress_callback=progress)
    if animation.writers.is_available("ffmpeg"):
        mp4 = path.with_suffix(".mp4")
        anim.save(mp4, writer=animation.FFMpegWriter(fps=4))
        written.append(mp4)
    plt.close(fig)
    return written
