"""The definition of a Monte Carlo study: a grid of cells (policy, beta, other overrides) x runs.

A *study* is a base scenario, a study seed, and a list of *cells*; each cell is a set of
dotted-key scenario overrides (``{"policy": "greedy"}``, ``{"planner.beta": 50}``) and a
number of runs. Run ``i`` of every cell uses the seed of child ``i`` of
``numpy.random.SeedSequence(study_seed).spawn(runs)``: a run's result depends only on the
study seed, its index and its cell's scenario -- never on the worker count, the engine or
the order runs finish in. (The same child for the same index in every cell: cells are
compared on common random numbers, i.e. paired.) A :class:`Task` is one run as it crosses
to a worker: the resolved scenario mapping and the seed, nothing built.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..results import to_jsonable
from ..scenario import SECTIONS, Scenario, ScenarioError, load_scenario, yaml_load


class StudyError(ValueError):
    """A study file, its flags or its results file is malformed; the message says where."""


@dataclass(frozen=True)
class Cell:
    """One point of the grid: its overrides, its resolved scenario, its number of runs."""

    name: str
    overrides: Mapping[str, Any]
    scenario: Scenario
    runs: int


@dataclass(frozen=True)
class Study:
    name: str
    seed: int
    cells: tuple[Cell, ...]
    out: Path
    source: str = "<memory>"

    @property
    def max_runs(self) -> int:
        return max(c.runs for c in self.cells)

    def seeds(self) -> list[int]:
        """Seed of run i (same in every cell): child i of SeedSequence(seed).spawn(...)."""
        children = np.random.SeedSequence(self.seed).spawn(self.max_runs)
        return [int(c.generate_state(1, dtype=np.uint64)[0]) for c in children]

    def tasks(self) -> list[Task]:
        seeds = self.seeds()
        out = []
        for index in range(self.max_runs):  # index-major: early results cover every cell
            for cell in self.cells:
                if index < cell.runs:
                    raw = to_jsonable(cell.scenario.to_dict())
                    out.append(
                        Task(
                            self.name,
                            cell.name,
                            index,
                            seeds[index],
                            raw,
                            cell.scenario.source,
                            fingerprint(raw, seeds[index]),
                            dict(cell.overrides),
                        )
                    )
        return out

    @property
    def results_path(self) -> Path:
        return self.out / "results.jsonl"


@dataclass(frozen=True)
class Task:
    """What crosses to a worker: the resolved scenario mapping and the seed, nothing built."""

    study: str
    cell: str
    index: int
    seed: int
    scenario: dict
    source: str
    fingerprint: str
    overrides: dict = field(default_factory=dict)

    @property
    def key(self) -> tuple[str, int]:
        return (self.cell, self.index)


def fingerprint(scenario: Mapping, seed: int) -> str:
    """Hash of a run's full definition (resolved scenario + seed)."""
    text = json.dumps({"scenario": scenario, "seed": seed}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _flatten(overrides: Any, where: str) -> dict[str, Any]:
    """Dotted keys from a mapping that may nest one level of scenario sections."""
    if overrides is None:
        return {}
    if not isinstance(overrides, Mapping):
        raise StudyError(f"{where} must be a mapping of scenario keys")
    flat: dict[str, Any] = {}
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise StudyError(f"{where}: key {key!r} is not a string")
        if key in SECTIONS and isinstance(value, Mapping):
            for sub, v in value.items():
                flat[f"{key}.{sub}"] = v
        else:
            flat[key] = value
    return flat


def _short(key: str) -> str:
    return key.rsplit(".", 1)[-1]


def _fmt(value: Any) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def cell_name(overrides: Mapping[str, Any], scenario: Scenario) -> str:
    """``policy=nbo,beta=50`` style name; the policy is always named."""
    parts = {"policy": scenario.policy}
    for key, value in overrides.items():
        parts[_short(key)] = _fmt(value)
    return ",".join(f"{k}={v}" for k, v in parts.items())


def expand_grid(grid: Mapping[str, Any], where: str) -> list[dict[str, Any]]:
    """Cartesian product of ``{key: [values]}`` (a scalar is a one-value axis)."""
    flat = _flatten(grid, where)
    axes = []
    for key, values in flat.items():
        vals = values if isinstance(values, list) else [values]
        if not vals:
            raise StudyError(f"{where}.{key} is an empty list")
        axes.append([(key, v) for v in vals])
    return [dict(combo) for combo in itertools.product(*axes)]


def make_study(
    base: str | Path,
    cells: Sequence[Mapping[str, Any]],
    runs: int,
    seed: int,
    name: str,
    out: str | Path,
    common: Mapping[str, Any] | None = None,
) -> Study:
    """A study over scenario file ``base``: each cell's overrides on top of ``common``.

    A cell mapping may carry ``runs`` (its own run count) besides scenario keys."""
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise StudyError(f"runs must be an integer >= 1, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise StudyError(f"the study seed must be an integer >= 0, got {seed!r}")
    common = _flatten(common, "overrides")
    built, names = [], set()
    for n, raw in enumerate(cells):
        over = dict(raw)
        cell_runs = over.pop("runs", runs)
        if isinstance(cell_runs, bool) or not isinstance(cell_runs, int) or cell_runs < 1:
            raise StudyError(f"cells[{n}].runs must be an integer >= 1, got {cell_runs!r}")
        over = _flatten(over, f"cells[{n}]")
        try:
            scenario = load_scenario(base, {**common, **over})
        except ScenarioError as exc:
            raise StudyError(f"cell {n} ({over}): {exc}") from None
        cname = cell_name(over, scenario)
        if cname in names:
            raise StudyError(f"two cells are the same: {cname}")
        names.add(cname)
        built.append(Cell(cname, over, scenario, cell_runs))
    if not built:
        raise StudyError("the study has no cells")
    return Study(name, seed, tuple(built), Path(out), str(base))


STUDY_KEYS = {"study", "scenario", "seed", "runs", "overrides", "grid", "cells", "out"}


def load_study(
    path: str | Path,
    runs: int | None = None,
    seed: int | None = None,
    grid: Mapping[str, list] | None = None,
    common: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
) -> Study:
    """A study from a study YAML (has ``scenario:``) or a scenario YAML (one cell + ``grid``).

    Study file keys: ``study`` (name), ``scenario`` (path, relative to the study file),
    ``seed``, ``runs``, ``overrides`` (every cell), ``grid`` ({key: [values]}, product),
    ``cells`` (explicit list of override mappings; crossed with ``grid`` if both), ``out``.
    Flags override: ``runs``, ``seed``, ``out``; ``grid`` axes replace the file's axes of the
    same key; ``common`` adds to ``overrides``.
    """
    path = Path(path)
    try:
        data = yaml_load(path.read_text())
    except OSError as exc:
        raise StudyError(f"{path}: cannot read the file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise StudyError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, Mapping):
        raise StudyError(f"{path}: the file must hold a YAML mapping")
    grid = dict(grid or {})
    common = dict(common or {})
    if "scenario" in data:  # a study file
        unknown = sorted(set(data) - STUDY_KEYS)
        if unknown:
            raise StudyError(
                f"{path}: '{unknown[0]}' is not a study key "
                f"(known: {', '.join(sorted(STUDY_KEYS))})"
            )
        base = path.parent / str(data["scenario"])
        name = str(data.get("study", path.stem))
        file_grid = _flatten(data.get("grid"), f"{path}: grid")
        file_grid.update(grid)
        explicit = data.get("cells") or [{}]
        if not isinstance(explicit, list):
            raise StudyError(f"{path}: 'cells' must be a list of mappings")
        combos = expand_grid(file_grid, f"{path}: grid")
        cells = []
        for c in explicit:
            if not isinstance(c, Mapping):
                raise StudyError(f"{path}: every entry of 'cells' must be a mapping")
            cells.extend({**c, **g} for g in combos)
        common = {**_flatten(data.get("overrides"), f"{path}: overrides"), **common}
        runs = data.get("runs", 10) if runs is None else runs
        seed = data.get("seed", 0) if seed is None else seed
        default_out = Path("out") / "mc" / name
        if out is None and "out" in data:
            out = path.parent / str(data["out"])
    else:  # a scenario file: the grid comes from the flags
        try:
            scenario = load_scenario(path, common)
        except ScenarioError as exc:
            raise StudyError(str(exc)) from None
        base, name = path, f"{scenario.name}_mc"
        cells = expand_grid(grid, "grid")
        runs = 10 if runs is None else runs
        seed = scenario.seed if seed is None else seed
        default_out = Path("out") / "mc" / name
    return make_study(base, cells, runs, seed, name, out or default_out, common)
