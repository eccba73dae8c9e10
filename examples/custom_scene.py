"""A scene built in Python: four UAVs crossing over two targets, under two policies
=================================================================================

From a checkout::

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

# %%
# The scene is a mapping with the sections and keys of a scenario file: the two-UAV file's,
# with its own UAVs and targets. :func:`nbo_casadi.make_scenario` validates it as it would
# the file, so a bad value raises :class:`nbo_casadi.ScenarioError` naming the key.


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


# %%
# Both policies fly the same seed, so the targets and the sensor noise are the same; the
# table is their metrics side by side, and each run writes its ``results.json`` and
# ``report.png`` (the paths with every message drawn, and each agent's error, covariance and
# comm cost against time).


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
    main()
