"""The Python face of the package: build a scenario, run it, look at the result, run a study::

    import nbo_casadi as nbo

    sc = nbo.make_scenario("scenarios/two_uav.yaml", {"planner.beta": 50, "steps": 20})
    result = nbo.simulate(sc)                  # or nbo.simulate(sc, policy="greedy")
    result.metrics["avg_gospa"]; result.steps[0]["decisions"]
    result.plot_report("report.png"); result.save("out/two_uav")
    table = nbo.study(sc, {"policy": ["nbo", "greedy"]}, runs=4, out="out/mc/demo")

A scenario comes from a YAML file or from a mapping with the same sections and keys; both
go through :func:`nbo_casadi.scenario.parse_scenario`, so a bad mapping raises
:class:`~nbo_casadi.scenario.ScenarioError` with the message ``nbo-solve`` prints for the
same file, the key path included (``uavs[1].speed``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from .scenario import Scenario, ScenarioError, load_scenario, parse_scenario
from .simulation import RunResult, run


def make_scenario(
    source: str | Path | Mapping[str, Any] | Scenario,
    overrides: Mapping[str, Any] | None = None,
    name: str = "<dict>",
) -> Scenario:
    """A validated scenario from a YAML file, a mapping of its sections (``name`` labels it
    in error messages) or another scenario, with dotted-key ``overrides`` on top (as
    ``--set`` takes them: ``{"uav.min_separation": 0}``).

    Parameters
    ----------
    source
        A scenario YAML file, a mapping with the file's sections and keys, or a
        :class:`Scenario` (its resolved keys are the starting point).
    overrides
        Dotted key -> value, applied on top of ``source`` (``{"planner.beta": 50}``).
        Replacing ``uavs`` or ``targets`` drops the counts ``n_uavs`` / ``n_targets`` of a
        mapping, so that they follow the new lists.
    name
        The label of a mapping in error messages (a file is named by its path, a scenario by
        its own source).

    Returns
    -------
    Scenario
        Resolved and validated: every key, defaults filled in, SI units.

    Raises
    ------
    ScenarioError
        The file cannot be read or parsed, or a key is unknown, of the wrong type or out of
        its bounds; the message names the file (or ``name``) and the key path
        (``uavs[1].speed``).
    """
    if isinstance(source, Scenario):
        source, name = source.to_dict(), source.source
    if isinstance(source, Mapping):
        data = dict(source)
        given = dict(overrides or {})
        for key in ("n_uavs", "n_targets"):  # counts follow the lists when those are replaced
            if key in data and any(k in given for k in ("uavs", "targets")):
                del data[key]
        return parse_scenario(data, name, given)
    return load_scenario(source, overrides)


def simulate(
    scene: Scenario | str | Path | Mapping[str, Any],
    seed: int | None = None,
    policy: str | None = None,
    progress: bool = False,
) -> RunResult:
    """Run ``scene`` (anything :func:`make_scenario` takes) once: the scenario's seed and policy
    unless given. ``progress``: a tqdm bar over the steps. A run that stops early raises
    :class:`~nbo_casadi.simulation.SimulationError`, whose ``partial`` holds the steps done.

    Parameters
    ----------
    scene
        A :class:`Scenario`, or anything :func:`make_scenario` takes (without overrides).
    seed
        Seed of the run's numpy Generator (default: the scenario's ``seed``).
    policy
        A name of :data:`~nbo_casadi.scenario.POLICIES` (default: the scenario's
        ``policy``).
    progress
        Show a tqdm bar over the steps.

    Returns
    -------
    RunResult
        The run's metrics, its per-step log and its plots.

    Raises
    ------
    ScenarioError
        ``scene`` is not a valid scenario.
    SimulationError
        The run stopped early; its ``partial`` holds the steps done.
    """
    sc = scene if isinstance(scene, Scenario) else make_scenario(scene)
    bar = None
    if progress:
        from tqdm import tqdm

        def bar(steps):
            return tqdm(steps, desc=f"{sc.name} ({policy or sc.policy})", unit="step")

    return run(sc, seed=seed, policy=policy, progress=bar)


def study(
    scene: Scenario | str | Path | Mapping[str, Any],
    grid: Mapping[str, Any],
    runs: int = 10,
    seed: int = 0,
    out: str | Path = "out/mc/study",
    workers: int = 1,
    common: Mapping[str, Any] | None = None,
    plots: bool = True,
) -> list[dict]:
    """A Monte Carlo study of ``scene`` over ``grid`` (dotted key -> list of values, every
    combination a cell), ``runs`` paired runs per cell (run i of every cell has child i of
    ``SeedSequence(seed)``), in ``workers`` processes, written to ``out`` as ``nbo-mc`` writes
    it (and resumed the same way). Returns the per-cell summary rows
    (:func:`nbo_casadi.montecarlo.summarize_cells`); ``plots`` also draws the ECDFs and the
    paired differences against the first cell.

    Parameters
    ----------
    scene
        The study's base scenario: a YAML file, or a scenario or mapping, which is written
        resolved to ``out/scenario.yaml`` and run from there.
    grid
        Dotted key -> list of values (``{"policy": ["greedy", "nbo"]}``; a scalar is one
        value); every combination is a cell, the last key varying fastest.
    runs
        Paired runs per cell.
    seed
        The study seed: run i of every cell has child i of ``SeedSequence(seed)``.
    out
        The study's folder (``results.jsonl``, the summary, the plots); a study run again in
        the same folder skips its finished runs.
    workers
        Worker processes.
    common
        Dotted key -> value applied to every cell.
    plots
        Draw the ECDFs and the paired differences against the first cell into ``out``.

    Returns
    -------
    list of dict
        One row per cell, in grid order: ``cell`` (its name), ``runs`` (completed),
        ``failed``, each metric as ``{"mean", "median", "p90"}`` over the runs
        (``row["avg_location_error"]["mean"]``), and the cell's timing and separation
        figures (:func:`nbo_casadi.montecarlo.summarize_cells`).
    """
    from .montecarlo import (
        Engine,
        expand_grid,
        make_study,
        plot_results,
        run_study,
        summarize_cells,
        write_summary,
    )

    out = Path(out)
    if isinstance(scene, (str, Path)):
        base = Path(scene)
    else:  # a scenario built in Python: the study runs from its resolved file
        sc = scene if isinstance(scene, Scenario) else make_scenario(scene)
        out.mkdir(parents=True, exist_ok=True)
        base = out / "scenario.yaml"
        base.write_text(yaml.safe_dump(sc.to_dict(), sort_keys=False))
    cells = expand_grid(dict(grid), "grid")
    built = make_study(base, cells, runs, seed, out.name, out, common)
    with Engine(workers) as engine:
        outcome = run_study(built, engine, progress=False, log=None)
    write_summary(built, outcome)
    if plots:
        plot_results(outcome.records, built.out, [c.name for c in built.cells])
    return summarize_cells(outcome.records, [c.name for c in built.cells])


__all__ = ["RunResult", "Scenario", "ScenarioError", "make_scenario", "simulate", "study"]
