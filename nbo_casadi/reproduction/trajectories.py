"""The single runs the trajectory figures draw: one full run per figure on two_uav, with
the scenario's own seed, cached in ``OUT/trajectories`` by the fingerprint of its scenario."""

from __future__ import annotations

import json
from pathlib import Path

from ..montecarlo import Engine, Task, fingerprint, run_trajectory
from ..results import to_jsonable, write_json
from ..scenario import load_scenario
from .paper import BETAS, CENTRAL, GREEDY, SCENARIOS, nbo


def trajectory_specs() -> dict[str, dict]:
    """Each trajectory run by name, with its overrides."""
    specs = {f"nbo_beta{b}": nbo(b) for b in BETAS}
    specs.update({f"nbo_beta{b}_ectg_none": nbo(b, "none") for b in BETAS[1:]})
    specs["greedy"], specs["centralized"] = GREEDY, CENTRAL
    return specs


def run_trajectories(
    engine: Engine, base_overrides: dict, out: Path, quiet: bool
) -> dict[str, dict]:
    """One full run per figure (the scenario's own seed), cached in OUT/trajectories."""
    folder = out / "trajectories"
    folder.mkdir(parents=True, exist_ok=True)
    done, tasks = {}, []
    for name, over in trajectory_specs().items():
        sc = load_scenario(SCENARIOS / "two_uav.yaml", {**base_overrides, **over})
        raw = to_jsonable(sc.to_dict())
        fp = fingerprint(raw, sc.seed)
        path = folder / f"{name}.json"
        if path.exists():
            data = json.loads(path.read_text())
            if data.get("fingerprint") == fp:
                done[name] = data
                continue
        tasks.append(Task("trajectories", name, 0, sc.seed, raw, sc.source, fp, over))
    if not quiet:
        print(f"trajectories: {len(done)} cached, {len(tasks)} to run on {engine.describe()}")
    for result in engine.map_unordered(_named_trajectory, tasks):
        write_json(result, folder / f"{result['name']}.json")
        done[result["name"]] = result
    return done


def _named_trajectory(task: Task) -> dict:
    result = run_trajectory(task)
    result["name"], result["fingerprint"] = task.cell, task.fingerprint
    return result
