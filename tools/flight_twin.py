"""A run flown on JSBSim against its kinematic twin (docs/reproduction.md, "Flown on
JSBSim"): the same scene, seed and policy once with world.dynamics: jsbsim and once with
world.dynamics: kinematic; the paths overlaid, the two runs' metrics side by side, and the
share of the flown run's wall time spent in the FDM and its autopilot.

    python tools/flight_twin.py                                   # two_uav_flight.yaml, seed 1
    python tools/flight_twin.py --seed 3 --policy greedy --out twin.png --json twin.json

The FDM's time is every UAV's :class:`nbo_casadi.flight.fdm.FlownUAV` start (loading the
aircraft, trimming) and every :meth:`~nbo_casadi.flight.fdm.FlownUAV.fly` (the ticks of
the autopilot and the FDM), measured around those calls; its share is that time over the
run's wall time.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nbo_casadi.plots import plot_target_paths  # noqa: E402
from nbo_casadi.scenario import load_scenario  # noqa: E402
from nbo_casadi.simulation import run  # noqa: E402

METRICS = (
    ("avg_location_error", "average target-location error [m^2]", "{:.2f}"),
    ("avg_comm_cost", "average communication cost per step", "{:.2f}"),
    ("avg_gospa", "GOSPA [m]", "{:.2f}"),
    ("min_uav_distance", "least UAV distance, at the steps [m]", "{:.1f}"),
    ("min_uav_distance_between_steps", "least UAV distance, between steps [m]", "{:.1f}"),
    ("separation_violations", "steps closer than s", "{:d}"),
)


@contextlib.contextmanager
def fdm_clock():
    """Seconds spent in FlownUAV.__init__ and FlownUAV.fly while the block runs: a one-item
    list, filled as the calls return."""
    from nbo_casadi.flight import fdm

    spent = [0.0]
    originals = {name: getattr(fdm.FlownUAV, name) for name in ("__init__", "fly")}

    def timed(method):
        def wrapper(*a, **kw):
            t0 = time.perf_counter()
            try:
                return method(*a, **kw)
            finally:
                spent[0] += time.perf_counter() - t0

        return wrapper

    for name, method in originals.items():
        setattr(fdm.FlownUAV, name, timed(method))
    try:
        yield spent
    finally:
        for name, method in originals.items():
            setattr(fdm.FlownUAV, name, method)


def twin_runs(path: Path, seed: int, policy: str | None, steps: int | None) -> dict:
    """The flown run and its kinematic twin, and the flown run's FDM seconds."""
    over = {} if steps is None else {"steps": steps}
    flown_sc = load_scenario(path, {**over, "world.dynamics": "jsbsim"})
    twin_sc = load_scenario(path, {**over, "world.dynamics": "kinematic"})
    with fdm_clock() as spent:
        flown = run(flown_sc, seed=seed, policy=policy)
    twin = run(twin_sc, seed=seed, policy=policy)
    return {"flown": flown, "kinematic": twin, "fdm_seconds": spent[0]}


def path_gap(flown, twin) -> np.ndarray:
    """(K, N) distance [m] between each UAV's flown and kinematic positions, step by step."""
    a = np.array([s["uavs"] for s in flown.steps])[:, :, :2]
    b = np.array([s["uavs"] for s in twin.steps])[:, :, :2]
    k = min(len(a), len(b))
    return np.linalg.norm(a[:k] - b[:k], axis=2)


def plot(flown, twin, path: Path, title: str, dpi: int = 80) -> Path:
    """The UAVs' flown paths (solid) over their kinematic twins' (dashed), and the targets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    plot_target_paths(ax, np.array([s["targets"] for s in flown.steps]))
    for result, style, kind in ((flown, "-", "JSBSim"), (twin, "--", "kinematic")):
        uavs = np.array([s["uavs"] for s in result.steps])
        for j in range(uavs.shape[1]):
            ax.plot(
                uavs[:, j, 0],
                uavs[:, j, 1],
                style,
                color=colors[j % len(colors)],
                lw=1.3 if style == "-" else 1.0,
                label=f"UAV {j + 1}, {kind}",
            )
            ax.plot(uavs[0, j, 0], uavs[0, j, 1], "^", color=colors[j % len(colors)], ms=6)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.08, top=0.94)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "two_uav_flight.yaml"
    )
    p.add_argument("--seed", type=int, default=None, help="default: the scenario's")
    p.add_argument("--policy", default=None, help="default: the scenario's")
    p.add_argument("--steps", type=int, default=None, help="default: the scenario's")
    p.add_argument("--out", type=Path, default=Path("flight_twin.png"))
    p.add_argument("--dpi", type=int, default=80, help="of the figure (docs/figures: 80)")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    seed = args.seed if args.seed is not None else load_scenario(args.scenario).seed
    r = twin_runs(args.scenario, seed, args.policy, args.steps)
    flown, twin = r["flown"], r["kinematic"]
    gap = path_gap(flown, twin)
    share = r["fdm_seconds"] / flown.wall_time
    report = {
        "scenario": str(args.scenario.name),
        "seed": seed,
        "policy": flown.policy,
        "jsbsim": flown.metrics,
        "kinematic": twin.metrics,
        "wall_time_s": {"jsbsim": flown.wall_time, "kinematic": twin.wall_time},
        "fdm_seconds": r["fdm_seconds"],
        "fdm_share": share,
        "path_gap_m": {"final": gap[-1].tolist(), "max": gap.max(axis=0).tolist()},
    }
    print(f"{'':40s} {'JSBSim':>10s} {'kinematic':>10s}")
    for key, label, fmt in METRICS:
        print(
            f"{label:40s} {fmt.format(flown.metrics[key]):>10s} "
            f"{fmt.format(twin.metrics[key]):>10s}"
        )
    print(f"{'wall time [s]':40s} {flown.wall_time:10.2f} {twin.wall_time:10.2f}")
    print(f"FDM and autopilot: {r['fdm_seconds']:.2f} s, {100 * share:.1f} % of the flown run")
    print(
        "flown - kinematic position, per UAV [m]: final "
        + ", ".join(f"{g:.1f}" for g in gap[-1])
        + "; max "
        + ", ".join(f"{g:.1f}" for g in gap.max(axis=0))
    )
    title = (
        f"{args.scenario.stem}, {flown.policy}, seed {seed}\n"
        "JSBSim (solid) and its kinematic twin (dashed)"
    )
    plot(flown, twin, args.out, title, args.dpi)
    print(f"wrote {args.out}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
