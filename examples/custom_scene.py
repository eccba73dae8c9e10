"""A scene built in Python: four UAVs crossing over two targets, under two policies.

    python examples/custom_scene.py [--steps 20] [--out out/examples/custom]

It starts from the shipped two-UAV scenario as a template (its model, sensor and network),
replaces the UAVs and targets, runs the Dec-POMDP planner and the greedy baseline on the
same seed, prints their metrics side by side and writes each run's report.png.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

import nbo_casadi as nbo

ROOT = Path(__file__).resolve().parents[1]


def crossing_scene(steps: int) -> dict:
    """Four UAVs on a 500 m square, each heading across it, and two slow targets inside."""
    data = yaml.safe_load((ROOT / "scenarios" / "two_uav.yaml").read_text())
    data.update(name="crossing", steps=steps)
    del data["n_uavs"], data["n_targets"]  # the counts follow the lists below
    data["uavs"] = [
        {"x": -250.0, "y": -250.0, "speed": 20.0, "heading_deg": 45.0},
        {"x": 250.0, "y": -250.0, "speed": 20.0, "heading_deg": 135.0},
        {"x": 250.0, "y": 250.0, "speed": 20.0, "heading_deg": 225.0},
        {"x": -250.0, "y": 250.0, "speed": 20.0, "heading_deg": 315.0},
    ]
    data["targets"] = [
        {"x": -60.0, "y": 0.0, "vx": -2.0, "vy": 2.0},
        {"x": 60.0, "y": 0.0, "vx": 2.0, "vy": -2.0},
    ]
    return data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--out", type=Path, default=Path("out/examples/custom"))
    args = ap.parse_args(argv)

    scene = nbo.make_scenario(crossing_scene(args.steps), name="crossing scene")
    keys = ["avg_location_error", "avg_gospa", "avg_comm_cost", "min_uav_distance_between_steps"]
    print(f"{'policy':8}" + "".join(f"{k:>32}" for k in keys))
    for policy in ("nbo", "greedy"):
        result = nbo.simulate(scene, policy=policy)
        print(f"{policy:8}" + "".join(f"{result.metrics[k]:32.3f}" for k in keys))
        folder = args.out / policy
        folder.mkdir(parents=True, exist_ok=True)
        result.save(folder)
        result.plot_report(folder / "report.png")
    print(f"wrote {args.out}/nbo and {args.out}/greedy")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
