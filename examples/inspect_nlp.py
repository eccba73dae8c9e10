"""Looking inside the NLP: its variable and constraint groups, and one solve
==========================================================================

From a checkout::

    python examples/inspect_nlp.py [--out out/examples/inspect]

It builds the NBO problem of the shipped two-UAV scenario
(:func:`nbo_casadi.nbo.build_problem`), lists its decision variables and constraints by
group with their sizes and bounds, and its derivative structure, with the element names of
:mod:`nbo_casadi.inspection` (as ``nbo-inspect`` prints them), draws the sparsity of the
constraint Jacobian and the Lagrangian Hessian, and solves it once: agent 0's problem at
step 0 with the silent comm sequence, from level flight. ``nbo-inspect
scenarios/two_uav.yaml --solve`` reports the NLPs the planner's own search solves.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import nbo_casadi as nbo
from nbo_casadi import inspection
from nbo_casadi.comm import CommParams
from nbo_casadi.nbo import ProblemStructure, build_problem
from nbo_casadi.policies import view_inputs

ROOT = Path(__file__).resolve().parents[1]

ap = argparse.ArgumentParser(description="the two-UAV NBO NLP: its groups, and one solve")
ap.add_argument("--out", type=Path, default=Path("out/examples/inspect"))
args = ap.parse_args()
args.out.mkdir(parents=True, exist_ok=True)

# %%
# The problem
# -----------
# Its shape is fixed by a :class:`~nbo_casadi.nbo.ProblemStructure`: N UAVs, M targets, the
# horizon H and the history L. The model's values (time step, limits, noise, the
# separation) come from the scenario; everything an agent knows at a step (states, tracks,
# beta, the comm sequence) is a parameter, so one build serves every step and candidate.

scene = nbo.make_scenario(ROOT / "scenarios" / "two_uav.yaml")
structure = ProblemStructure(scene.n_uavs, scene.n_targets, scene.horizon, scene.history)
problem = build_problem(scene, structure)
print(structure)
print(f"x: {len(problem.lbx)} variables, g: {len(problem.lbg)} constraints, p: {problem.n_p}")
print(f"formulation: {inspection.formulation(problem)}")

# %%
# Variables and constraints by group
# ----------------------------------
# Each group is a slice ``[start, stop)`` of the NLP's vector; the bounds are summarised per
# element component (``f`` and ``phi`` of a control, ``p``, ``q``, ``V``, ``theta`` of a
# state), with how many elements share them.


def show(title: str, groups: dict, names: list[str], lb: np.ndarray, ub: np.ndarray) -> None:
    rows = inspection.groups_table(groups, names, lb, ub)
    print(f"{title} ({sum(row['size'] for row in rows)})")
    for row in rows:
        bounds = ", ".join(
            f"{part} [{lo:.4g}, {hi:.4g}] x{count}"
            for part, pairs in row["bounds"].items()
            for lo, hi, count in pairs
        )
        span = f"[{row['start']}, {row['stop']})"
        print(f"  {row['group']:<18} {span:>11} {row['size']:>4}  {bounds}")


show("decision variables", problem.x_groups, inspection.x_names(problem), problem.lbx, problem.ubx)
print()
show("constraints", problem.g_groups, inspection.g_names(problem), problem.lbg, problem.ubg)
print()
print("parameters:", ", ".join(f"{g} {b - a}" for g, (a, b) in problem.p_groups.items()))
print("first names:", ", ".join(inspection.x_names(problem)[:4]), "...")

# %%
# Derivative structure
# --------------------
# IPOPT gets the exact constraint Jacobian and Lagrangian Hessian from CasADi's expression
# graphs; their nonzeros and the instruction counts of the functions it evaluates say what
# one iteration costs.

d = inspection.derivative_structure(problem)
jac, hess = d["jacobian_g"], d["hessian_lagrangian"]
print(f"constraint Jacobian {jac['shape'][0]} x {jac['shape'][1]}: nnz {jac['nnz']}")
print(f"Lagrangian Hessian  {hess['shape'][0]} x {hess['shape'][1]}: nnz {hess['nnz_full']}")
print("SX instructions:", ", ".join(f"{k} {v}" for k, v in d["instructions"].items()))
inspection.spy(problem, args.out / "sparsity.png")

# %%
# One solve
# ---------
# Agent 0's view at step 0 (the run's own step code up to there), its own sensor booked,
# no message at any plan step, from level flight.

_, view = inspection.snapshot(scene, agent=0, policy="nbo", step=0)
inputs = view_inputs(view, scene.beta, booked_share=scene.booked_share)
p = problem.pack_params(inputs, CommParams.none(structure))
result = problem.solve(p, problem.initial_guess(view.uav_states, None))
print(f"IPOPT: {result.status}, {result.iterations} iterations, {result.seconds:.3f} s")
terms = problem.terms(result.x, p)
print(f"objective {result.objective:.4f} = covariance traces {terms.trace.sum():.4f}")
print(f"  + comm {terms.comm.sum():.4f} + cost-to-go {terms.ectg.sum():.4f}")
print(f"  + separation penalty {terms.separation:.4f}")
for j, controls in enumerate(problem.controls(result.x)):
    print(f"UAV {j}: f [m/s^2] {np.round(controls[:, 0], 3).tolist()}")
    print(f"       phi [rad] {np.round(controls[:, 1], 3).tolist()}")
