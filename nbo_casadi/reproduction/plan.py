"""The plan of a pass: which cells of which scene the selected studies need and how many
runs each (a cell several studies share runs once, with the largest count asked for), the
sensitivity variants, and the Monte Carlo studies (one per scene) that run the plan."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from ..montecarlo import Study, make_study
from ..scenario import load_scenario
from .budget_study import budget_cells
from .fig9_study import fig9_cells
from .network_study import NETWORK_SCENES, network_cells
from .objective_study import objective_cells
from .paper import (
    BETAS,
    CENTRAL,
    FIXED,
    GREEDY,
    PAPER,
    REFERENCES,
    SCENARIOS,
    SENS_BETAS,
    STUDY_NAMES,
    TRADEOFF_BETAS,
    nbo,
)
from .scaling_study import SCALING_SIZES, scaling_cells, team_scene
from .sensing_study import SENSING_SCENES, sensing_cells
from .stats import CellRecords, first


@dataclass
class Planned:
    """A cell of the plan: its overrides and run counts."""

    over: dict
    runs: int
    full_runs: int  # at runs-scale 1
    steps_factor: int = 1  # run length relative to the scene's (2: the run-length variant)


def cell_key(over: dict) -> tuple:
    """A hashable key of a cell's overrides, the same whatever their order."""
    return tuple(sorted(over.items()))


def scaled(n: int, scale: float) -> int:
    """``n x scale`` rounded, at least 2."""
    return max(2, int(round(n * scale)))


def sensitivity_variants(base_steps: int) -> list[dict]:
    """One alternative value each for what the paper does not give (on two_uav)."""
    base = load_scenario(SCENARIOS / "two_uav.yaml")
    far = load_scenario(SCENARIOS / "two_uav_far_start.yaml")
    return [
        {
            "name": "process_noise",
            "what": "target process noise q [m^2/s^3]",
            "base": base.q_tilde,
            "alt": 0.2,
            "scene": "two_uav",
            "over": {"target_motion.process_noise": 0.2},
        },
        {
            "name": "comm_range",
            "what": "comm range d_c [m]",
            "base": base.comm_range,
            "alt": 300.0,
            "scene": "two_uav",
            "over": {"network.comm_range": 300.0},
        },
        {
            "name": "speed_min",
            "what": "Vmin [m/s]",
            "base": base.v_min,
            "alt": 18.0,
            "scene": "two_uav",
            "over": {"uav.speed_min": 18.0},
        },
        {
            "name": "far_start",
            "what": "UAV start y [m], two_uav_far_start.yaml",
            "base": base.uav_states[0][1],
            "alt": far.uav_states[0][1],
            "scene": "two_uav_far_start",
            "over": {},
        },
        {
            "name": "steps",
            "what": "run length [steps]",
            "base": base_steps,
            "alt": 2 * base_steps,
            "scene": "two_uav",
            "over": {"steps": 2 * base_steps},
            "steps_factor": 2,
        },
    ]


def run_counts(scale: float, tradeoff_runs: int | None, sens_runs: int | None) -> dict[str, int]:
    """Runs per kind of cell: the paper's counts times ``scale``; the trade-off and
    sensitivity counts (ours, not the paper's) may be given outright."""
    n = {k: scaled(v, scale) for k, v in PAPER.items() if k.startswith("runs_")}
    if tradeoff_runs is not None:
        n["runs_tradeoff"] = tradeoff_runs
    if sens_runs is not None:
        n["runs_sens"] = sens_runs
    return n


def plan_cells(
    selected: Iterable[str], n: dict[str, int], base_steps: int, steps: int | None = None
) -> dict[str, dict[tuple, Planned]]:
    """Per scene, the cells the ``selected`` studies need (by :func:`cell_key`), with the run
    counts ``n`` (from :func:`run_counts`); ``base_steps``: two_uav's run length, ``steps``
    the pass's ``--steps`` (None: each scenario's)."""
    plan: dict[str, dict[tuple, Planned]] = {}

    def add(scene, over, runs_key, steps_factor=1):
        cells = plan.setdefault(scene, {})
        runs, full = n[runs_key], PAPER[runs_key]
        cell = cells.get(cell_key(over))
        if cell is None:
            cells[cell_key(over)] = Planned(dict(over), runs, full, steps_factor)
        else:
            cell.runs, cell.full_runs = max(cell.runs, runs), max(cell.full_runs, full)

    if "paper" in selected:
        add("two_uav", nbo(1), "runs_greedy")  # Figs 4, 5 (first 50) and Fig 8 (200)
        for b in BETAS:
            add("two_uav", nbo(b), "runs_beta")
            add("two_uav", nbo(b, "none"), "runs_beta")
        add("two_uav", GREEDY, "runs_greedy")
        add("two_uav", FIXED, "runs_beta")
        add("two_uav", CENTRAL, "runs_central")
        add("three_uav", FIXED, "runs_fixed")
        add("three_uav", nbo(1), "runs_fixed")
        add("three_uav", nbo(50), "runs_fixed")  # beyond: how beta moves Fig 9
    if "tradeoff" in selected:
        for scene in ("two_uav", "three_uav"):
            for b in TRADEOFF_BETAS:
                add(scene, nbo(b), "runs_tradeoff")
            for ref in REFERENCES.values():
                add(scene, ref, "runs_tradeoff")
    if "network" in selected:
        for scene in NETWORK_SCENES:
            for over in network_cells():
                add(scene, over, "runs_network")
    if "objectives" in selected:
        for scene, over, factor in objective_cells(steps):
            add(scene, over, "runs_objectives", factor)
    if "budget" in selected:
        for scene, over, factor in budget_cells(steps):
            add(scene, over, "runs_budget", factor)
    if "sensing" in selected:
        for scene in SENSING_SCENES:
            for over in sensing_cells():
                add(scene, over, "runs_sensing")
    if "scaling" in selected:
        for size in SCALING_SIZES:
            for over in scaling_cells(size):
                add(team_scene(size), over, "runs_scaling")
    if "fig9" in selected:
        for over in fig9_cells():
            add("three_uav", over, "runs_fig9")
    if "sensitivity" in selected:
        for v in [None, *sensitivity_variants(base_steps)]:
            scene = "two_uav" if v is None else v["scene"]
            extra = {} if v is None else v["over"]
            factor = 1 if v is None else v.get("steps_factor", 1)
            for over in (*(nbo(b) for b in SENS_BETAS), GREEDY):
                add(scene, {**over, **extra}, "runs_sens", factor)
    return plan


def make_studies(
    plan: dict[str, dict[tuple, Planned]], seed: int, out: Path, common: dict
) -> tuple[dict[str, Study], dict[tuple, str]]:
    """One Monte Carlo study per scene of ``plan`` (results in ``out/<scene>``, every run
    with the overrides ``common``), and the name of each planned cell by (scene, key)."""
    studies, names = {}, {}
    for scene, cells in plan.items():
        planned = list(cells.values())
        study = make_study(
            SCENARIOS / f"{scene}.yaml",
            [{**p.over, "runs": p.runs} for p in planned],
            max(p.runs for p in planned),
            seed,
            STUDY_NAMES.get(scene, f"scaling_{scene}"),  # the team scenes: the scaling study
            out / scene,
            common,
        )
        studies[scene] = study
        for p, cell in zip(planned, study.cells, strict=True):
            names[(scene, cell_key(p.over))] = cell.name
    return studies, names


def cell_records(names: dict[tuple, str], grouped: dict[str, dict[str, list[dict]]]) -> CellRecords:
    """The records of a planned cell, from ``names`` (of :func:`make_studies`) and the
    records ``grouped`` per scene and cell: ``cell(scene, over, runs=None)`` gives the
    records of its first ``runs`` run indices (all with None), or None if not planned."""

    def cell(scene: str, over: dict, runs: int | None = None) -> list[dict] | None:
        name = names.get((scene, cell_key(over)))
        if name is None:
            return None
        recs = grouped[scene].get(name, [])
        return recs if runs is None else first(recs, runs)

    return cell
