"""nbo_casadi: decentralized NBO guidance of UAV teams tracking moving ground targets.

Data flows one way: scenario -> agents -> plan -> world step -> metrics/results.
Every concept of docs/model.md lives in one module named after it:
``scenario``, ``kinematics``, ``targets``, ``sensor``, ``tracker``, ``network``,
``nbo`` (the NBO problem), ``cost_to_go``, ``backup`` and ``separation`` (the minimum
separation: backup circles and their protocol, the NLP's rows), ``search``, ``policies``,
``simulation``, ``metrics``, ``plots``, ``cli``.

The public face for scripts (:mod:`nbo_casadi.api`)::

    import nbo_casadi as nbo

    sc = nbo.make_scenario("scenarios/two_uav.yaml", {"steps": 20})
    result = nbo.simulate(sc, policy="greedy")
    result.metrics, result.steps, result.plot_report("report.png")
    rows = nbo.study(sc, {"policy": ["nbo", "greedy"]}, runs=4, out="out/mc/demo")
"""

from __future__ import annotations

import importlib
from importlib import metadata

try:
    __version__ = metadata.version(__name__)  # pyproject.toml's, as installed
except metadata.PackageNotFoundError:  # run from a source tree that is not installed
    __version__ = "0+unknown"

# name -> module; imported on first use (PEP 562), so that ``import nbo_casadi`` and the
# command-line tools do not load CasADi before they need it
_PUBLIC = {
    "POLICIES": "scenario",
    "RunResult": "simulation",
    "Scenario": "scenario",
    "ScenarioError": "scenario",
    "SimulationError": "simulation",
    "make_scenario": "api",
    "simulate": "api",
    "study": "api",
}


def __getattr__(name: str):
    if name in _PUBLIC:
        return getattr(importlib.import_module(f".{_PUBLIC[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_PUBLIC])


__all__ = [
    "POLICIES",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "SimulationError",
    "make_scenario",
    "simulate",
    "study",
]
