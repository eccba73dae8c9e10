"""``nbo-inspect``: look inside the NBO NLP an agent solves at one step of a scenario.

The problem shown is the one the policy really solves: the scenario is simulated with the
policy's own planner to step K (:mod:`nbo_casadi.simulation`'s step functions), then the
planner is run on agent I's view while every :meth:`NBOProblem.solve` call is recorded
(:func:`capture_solves`). Every policy of :data:`nbo_casadi.policies.PLANNERS` solves its
NLPs through that method, so a new policy is inspected without code here. Without
``--solve`` the recorded calls return "not solved" at once (the planner then takes its
fallback, which is discarded): that yields the NLP and every candidate's parameters without
solving. With ``--solve`` the solves run and the planner's decision is reported.

Element names: ``controls[j][k].f`` is UAV j's acceleration at plan step k; ``states[j][n].V``
UAV j's speed at node n = 1..H; ``dynamics[j][k].p`` the defect of UAV j's step k;
``link_length[k](a,b)`` the constraint d_ab^2 / d_c^2 - 1 <= 0 at plan step k for a used link;
``separation_commit[1](a,b)``, ``separation_plan[k](a,b)`` and ``separation_obstacle[k](a,o<n>)``
the backup-disk rows of :mod:`nbo_casadi.separation` at node k, each with its slack
``separation_slack:<row>``.
Bounds of +-inf are written as null in JSON.
"""

from __future__ import annotations

import json
import math
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .compile import LazySolver, instructions, library_options
from .kinematics import CONTROL_SIZE, STATE_SIZE
from .nbo import NBOProblem, SolveResult, WarmStart
from .network import pair_index, shortest_path
from .policies import Decision, make_planner
from .results import to_jsonable
from .scenario import Scenario
from .separation import SEPARATION_PENALTY, SLACK_SCALE, separation_rows
from .simulation import advance, sense_and_track, start, views

CONTROL_NAMES = ("f", "phi")
STATE_NAMES = ("p", "q", "V", "theta")
TARGET_NAMES = ("x", "y", "vx", "vy")
NOT_SOLVED = "not solved (nbo-inspect without --solve)"
# the oracle functions IPOPT evaluates (CasADi nlpsol names)
ORACLE = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


class InspectError(ValueError):
    """Bad request (agent, step, policy); the message names the option."""


@dataclass
class Capture:
    """One NLP solve a planner asked for: the problem, its parameters and start (plan x0,
    or a neighbour's primal-dual point ``warm``), the result."""

    problem: NBOProblem
    p: np.ndarray
    x0: np.ndarray
    result: SolveResult
    warm: WarmStart | None = None


@contextmanager
def capture_solves(solve: bool):
    """Record every :meth:`NBOProblem.solve` call made inside the block (a list of Capture).

    With ``solve=False`` no solver runs: each call returns a failed "not solved" result."""
    original = NBOProblem.solve
    records: list[Capture] = []

    def recording(self, p, x0, warm=None):
        if solve:
            res = original(self, p, x0, warm)
        else:
            res = SolveResult(np.asarray(x0, float), math.nan, NOT_SOLVED, False, 0, 0.0)
        records.append(Capture(self, np.array(p, float), np.array(x0, float), res, warm))
        return res

    NBOProblem.solve = recording
    try:
        yield records
    finally:
        NBOProblem.solve = original


_SYMBOLIC: dict[int, tuple[NBOProblem, ca.Function]] = {}


def symbolic_solver(problem: NBOProblem) -> ca.Function:
    """The problem's IPOPT solver over its SX functions: the solver itself, or for a
    compiled one (whose functions are a C library) the same NLP and options uncompiled,
    so that instruction counts, sparsity, ``.casadi`` export and C generation all work."""
    solver = problem.solver
    if not (isinstance(solver, LazySolver) and solver.compiled):
        return solver
    entry = _SYMBOLIC.get(id(problem))
    if entry is None or entry[0] is not problem:
        entry = (problem, ca.nlpsol("nbo", "ipopt", problem.nlp, problem.options))
        _SYMBOLIC[id(problem)] = entry
    return entry[1]


# ----- names of every element ------------------------------------------------------------------
def x_names(problem: NBOProblem) -> list[str]:
    H = problem.structure.horizon
    names = [""] * len(problem.lbx)
    for group, (a, b) in problem.x_groups.items():
        kind, size = group.split("[")[0], b - a
        if kind == "lifted":  # the lifted formulation's covariance entries, by symbol name
            labels = [problem.nlp["x"][i].name() for i in range(a, b)]
        elif kind == "controls" and size == CONTROL_SIZE * H:
            labels = [f"{group}[{k}].{c}" for k in range(H) for c in CONTROL_NAMES]
        elif kind == "states" and size == STATE_SIZE * H:
            labels = [f"{group}[{k + 1}].{c}" for k in range(H) for c in STATE_NAMES]
        elif kind == "separation_slack":
            labels = [f"{group}:{name}" for name in separation_labels(problem)]
        else:
            labels = [f"{group}[{i}]" for i in range(size)]
        names[a:b] = labels
    return names


def g_names(problem: NBOProblem) -> list[str]:
    s = problem.structure
    N, H = s.n_uavs, s.horizon
    pairs = list(pair_index(N))
    names = [""] * len(problem.lbg)
    for group, (a, b) in problem.g_groups.items():
        size = b - a
        if group == "dynamics" and size == STATE_SIZE * N * H:
            labels = [
                f"dynamics[{j}][{k}].{c}" for j in range(N) for k in range(H) for c in STATE_NAMES
            ]
        elif group == "link_length" and size == (H - 1) * len(pairs):
            labels = [f"link_length[{k}]{pair}" for k in range(1, H) for pair in pairs]
        elif group == "separation" and size == len(separation_labels(problem)):
            labels = separation_labels(problem)
        else:
            labels = [f"{group}[{i}]" for i in range(size)]
        names[a:b] = [n.replace(" ", "") for n in labels]
    return names


def separation_labels(problem: NBOProblem) -> list[str]:
    """The separation rows' names (:func:`nbo_casadi.separation.separation_rows`); each
    row's slack is named after it."""
    return [row.label for row in separation_rows(problem.structure)]


def p_names(problem: NBOProblem) -> list[str]:
    s = problem.structure
    N, M, H, L = s.n_uavs, s.n_targets, s.horizon, s.history
    pairs = list(pair_index(N))
    known = {
        "s0": [f"s0[{j}].{c}" for j in range(N) for c in STATE_NAMES],
        "xi0": [f"xi0[{m}].{c}" for m in range(M) for c in TARGET_NAMES],
        "P0": [f"P0[{m}][{r},{c}]" for m in range(M) for c in range(4) for r in range(4)],
        # column c of hist_pos is step t - L + c // N of UAV c % N
        "hist_pos": [f"hist_pos[t{c // N - L}][{c % N}].{xy}" for c in range(N * L) for xy in "xy"],
        "hist_xi": [f"hist_xi[t{c // M - L}][{c % M}].{xy}" for c in range(M * L) for xy in "xy"],
        "sense": [f"sense[{j}]" for j in range(N)],
        "comm_w": [
            f"comm_w[{k}](g={r % N},lag={r // N})" for k in range(H) for r in range(N * (L + 1))
        ],
        "link_use": [f"link_use[{k}]{pair}".replace(" ", "") for k in range(H) for pair in pairs],
        "no_path": [f"no_path[{k}]" for k in range(H)],
        "beta": ["beta"],
        "sides": [f"sides[{j}]" for j in range(N)],
        "obstacles": [f"obstacles[{n}].{c}" for n in range(s.n_obstacles) for c in STATE_NAMES],
        "obstacle_sides": [f"obstacle_sides[{n}]" for n in range(s.n_obstacles)],
    }
    names = [""] * problem.n_p
    for group, (a, b) in problem.p_groups.items():
        labels = known.get(group)
        if labels is None or len(labels) != b - a:
            labels = [f"{group}[{i}]" for i in range(b - a)]
        names[a:b] = labels
    return names


def _component(name: str) -> str:
    return name.rsplit(".", 1)[1] if "." in name else "all"


def bounds_summary(names, lb, ub) -> dict[str, list]:
    """Per element component (f, phi, V, ...): the distinct [lb, ub] pairs and their counts."""
    out: dict[str, dict] = {}
    for n, lo, hi in zip(names, lb, ub, strict=True):
        slot = out.setdefault(_component(n), {})
        slot[(float(lo), float(hi))] = slot.get((float(lo), float(hi)), 0) + 1
    return {c: [[lo, hi, count] for (lo, hi), count in d.items()] for c, d in out.items()}


def groups_table(groups, names, lb=None, ub=None, values=None) -> list[dict]:
    rows = []
    for group, (a, b) in groups.items():
        row = {"group": group, "start": a, "stop": b, "size": b - a}
        if lb is not None:
            row["bounds"] = bounds_summary(names[a:b], lb[a:b], ub[a:b])
        if values is not None and b > a:
            row["min"], row["max"] = float(np.min(values[a:b])), float(np.max(values[a:b]))
        rows.append(row)
    return rows


def elements(groups, names, lb=None, ub=None, values=None) -> list[dict]:
    out = []
    for group, (a, b) in groups.items():
        for i in range(a, b):
            e = {"index": i, "name": names[i], "group": group}
            if lb is not None:
                e["lb"], e["ub"] = float(lb[i]), float(ub[i])
            if values is not None:
                e["value"] = float(values[i])
            out.append(e)
    return out


# ----- derivative structure ----------------------------------------------------------------
def derivative_structure(problem: NBOProblem) -> dict:
    """Nonzeros of the constraint Jacobian and Lagrangian Hessian IPOPT gets, and the SX
    instruction counts of the functions it evaluates."""
    s = symbolic_solver(problem)
    jac = s.get_function("nlp_jac_g").sparsity_out(1)
    hess_triu = s.get_function("nlp_hess_l").sparsity_out(0)
    n_diag = sum(1 for r, c in zip(*hess_triu.get_triplet(), strict=True) if r == c)
    nx, ng = len(problem.lbx), len(problem.lbg)
    return {
        "n_x": nx,
        "n_g": ng,
        "n_p": problem.n_p,
        "jacobian_g": {
            "shape": [ng, nx],
            "nnz": jac.nnz(),
            "density": jac.nnz() / max(ng * nx, 1),
        },
        "hessian_lagrangian": {
            "shape": [nx, nx],
            "nnz_upper_triangle": hess_triu.nnz(),  # what IPOPT receives
            "nnz_full": 2 * hess_triu.nnz() - n_diag,
            "density": (2 * hess_triu.nnz() - n_diag) / max(nx * nx, 1),
        },
        "instructions": {name: instructions(s.get_function(name)) for name in ORACLE},
        "function_class": {name: s.get_function(name).class_name() for name in ORACLE},
    }


def formulation(problem: NBOProblem) -> str:
    """How the covariance recursion enters the NLP (``solver.formulation``)."""
    if problem.message_scoring is not None:
        text = (
            f"mapped: one target's covariance recursion is one function, mapped over the "
            f"{problem.structure.n_targets} targets"
        )
        if problem.n_lifted:
            text += (
                f", each step's message-sender position lifted ({problem.n_lifted} variables "
                "in group 'lifted', each defined by an equality)"
            )
        if {"grad_f", "hess_lag"} <= set(problem.options):
            text += "; gradient and Hessian split at the block"
    elif not problem.n_lifted:
        text = "nested: the covariance recursion is one expression of x and p"
    else:
        text = (
            f"lifted: {problem.n_lifted} variables (every covariance update's 10 entries and "
            "each message's sender position), each defined by an equality in group 'lifted'"
        )
    if problem.n_slack:
        text += (
            f"; separation (s = {problem.scenario.min_separation:g} m): {problem.n_slack} "
            "slacks >= 0 (group 'separation_slack', one per backup-disk row of group "
            f"'separation': margin + {SLACK_SCALE:g} slack >= 0, {SEPARATION_PENALTY:g} in f "
            "per unit of margin short)"
        )
    return text


def solver_code(problem: NBOProblem) -> str:
    """Whether IPOPT calls compiled C or CasADi's SX virtual machine."""
    solver = problem.solver
    if isinstance(solver, LazySolver) and solver.compiled:
        _ = solver.function  # load (or compile) it now, to report what is used
        if solver.info is not None and solver.info.compiled:
            return f"compiled C ({solver.info.library})"
        reason = solver.info.reason if solver.info is not None else ""
        return f"CasADi SX virtual machine (not compiled: {reason})"
    return "CasADi SX virtual machine (NBO_COMPILE=0)"


def ipopt_options(problem: NBOProblem) -> dict:
    kept = library_options(problem.options)  # the given derivative functions left out
    given = [k for k in problem.options if k not in kept]
    derivatives = "derivatives from CasADi's SX expression graphs"
    if given:  # the shared-plan frame's split derivatives (target_block.split_derivatives)
        derivatives += ", the " + " and ".join(given) + " split at the mapped target block"
    return {
        "set": {k: (str(v) if k in given else v) for k, v in problem.options.items()},
        "note": f"every other IPOPT option at its default (exact Hessian, {derivatives})",
    }


# ----- comm candidates ---------------------------------------------------------------------
def decode_comm(problem: NBOProblem, p: np.ndarray) -> list[dict]:
    """Per plan step: the booked message (g, lag), the links of its fixed relay path, and
    whether it was flagged as having no path, read back from the parameter vector."""
    s = problem.structure
    N, H, L = s.n_uavs, s.horizon, s.history
    a, b = problem.p_groups["comm_w"]
    w = np.asarray(p[a:b]).reshape(H, N * (L + 1))  # column-major (N(L+1), H) -> rows = k
    a, b = problem.p_groups["link_use"]
    links = np.asarray(p[a:b]).reshape(H, s.n_pairs)
    a, b = problem.p_groups["no_path"]
    no_path = np.asarray(p[a:b])
    pairs = list(pair_index(N))
    out = []
    for k in range(H):
        rows = np.flatnonzero(w[k])
        out.append(
            {
                "step": k,
                "message": None if len(rows) == 0 else [int(rows[0] % N), int(rows[0] // N)],
                "links": [list(pairs[n]) for n in np.flatnonzero(links[k])],
                "no_path": bool(no_path[k]),
            }
        )
    return out


def label(decoded: list[dict]) -> str:
    parts = []
    for d in decoded:
        if d["no_path"]:
            parts.append("X")
        elif d["message"] is None:
            parts.append("-")
        else:
            parts.append(f"{d['message'][0]}/{d['message'][1]}")
    return " ".join(parts)


def uav_order(problem: NBOProblem, p: np.ndarray, world_states: np.ndarray) -> list[int] | None:
    """World index of each of the problem's UAVs, read from its ``s0`` parameter: a policy
    may solve over a subset (greedy: its own UAV) or a relabelling (the agent frame, the
    planner as UAV 0). None when a state matches no world UAV or several."""
    a, b = problem.p_groups["s0"]
    s0 = np.asarray(p[a:b]).reshape(problem.structure.n_uavs, STATE_SIZE)
    order = []
    for state in s0:
        match = [w for w, ws in enumerate(world_states) if np.array_equal(ws, state)]
        if len(match) != 1:
            return None
        order.append(match[0])
    return order


def to_world(decoded: list[dict], order: list[int] | None) -> list[dict]:
    """:func:`decode_comm` output with UAV indices mapped to world numbering (if known)."""
    if order is None:
        return decoded
    out = []
    for d in decoded:
        msg = d["message"]
        out.append(
            {
                **d,
                "message": None if msg is None else [order[msg[0]], msg[1]],
                "links": [sorted([order[a], order[b]]) for a, b in d["links"]],
            }
        )
    return out


def comm_encoding(problem: NBOProblem) -> dict:
    s = problem.structure
    return {
        "comm_w": f"({s.n_uavs * (s.history + 1)} x {s.horizon}): column k is one-hot at row "
        f"g + N*lag for the message (g, lag) booked at plan step k (all zero: none)",
        "link_use": f"({s.n_pairs} x {s.horizon}): 1 for every link (a, b), a < b, of the relay "
        "path fixed by Dijkstra at the warm-start positions",
        "no_path": f"({s.horizon},): 1 where the chosen message has no path at the warm-start "
        "positions: it books no benefit and costs beta alpha no_path_cost",
        "label": "per plan step: '-' none, 'g/lag' a booked message, 'X' message without a path "
        "(UAV indices in world numbering: problem UAV j is world UAV uav_order[j])",
    }


# ----- the report ------------------------------------------------------------------------------
def snapshot(scenario: Scenario, agent: int, policy: str | None, step: int):
    """(planner, agent's AgentView at ``step``): the run's own step code up to there."""
    if not 0 <= agent < scenario.n_uavs:
        raise InspectError(
            f"--agent {agent} is out of range (the scenario has UAVs 0..{scenario.n_uavs - 1})"
        )
    if step < 0:
        raise InspectError(f"--step {step} must be >= 0")
    try:
        planner = make_planner(scenario, policy)
    except ValueError as exc:
        raise InspectError(f"--policy: {exc}") from None
    state = start(scenario, planner=planner)
    for _ in range(step):
        advance(state)
    sense_and_track(state)
    return planner, views(state)[agent]


def inspect(
    scenario: Scenario,
    agent: int = 0,
    policy: str | None = None,
    step: int = 0,
    solve: bool = False,
) -> tuple[dict, NBOProblem, list[Capture]]:
    """Everything ``nbo-inspect`` reports, as a JSON-able dict (plus the problem and solves)."""
    planner, view = snapshot(scenario, agent, policy, step)
    with capture_solves(solve) as records:
        decision = planner.plan(view)
    if not records:
        raise InspectError(
            f"--policy {planner.name}: agent {agent} solved no NBO NLP at step {step}"
        )
    problem = records[0].problem
    problems = {id(r.problem) for r in records}
    orders = [uav_order(r.problem, r.p, view.uav_states) for r in records]
    xn, gn, pn = x_names(problem), g_names(problem), p_names(problem)
    s = problem.structure
    report = {
        "scenario": scenario.source,
        "policy": planner.name,
        "agent": agent,
        "step": step,
        "structure": {
            "n_uavs": s.n_uavs,
            "n_targets": s.n_targets,
            "horizon": s.horizon,
            "history": s.history,
        },
        "distinct_nlps": len(problems),
        # problem UAV j is world UAV uav_order[j] (the agent frame renumbers the planner to 0)
        "uav_order": orders[0],
        "variables": groups_table(problem.x_groups, xn, problem.lbx, problem.ubx),
        "formulation": formulation(problem),
        "solver_code": solver_code(problem),
        "constraints": groups_table(problem.g_groups, gn, problem.lbg, problem.ubg),
        "parameters": groups_table(problem.p_groups, pn, values=records[0].p),
        "derivatives": derivative_structure(problem),
        "ipopt_options": ipopt_options(problem),
        "comm": {
            "n_candidates": len(records),
            "encoding": comm_encoding(problem),
            "candidates": [
                label(to_world(decode_comm(r.problem, r.p), o))
                for r, o in zip(records, orders, strict=True)
            ],
        },
    }
    if solve:
        report["solve"] = solve_report(scenario, view.agent, decision, records, orders)
    return report, problem, records


def solve_report(scenario: Scenario, agent: int, decision: Decision, records, orders) -> dict:
    plan = decision.plan
    out = {
        "status": plan.status,
        "n_candidates": plan.n_candidates,
        "n_failed": plan.n_failed,
        # candidates a search scored on a fixed trajectory without an NLP (fast search)
        "n_scored_without_nlp": int(getattr(plan, "n_scored", 0)),
        "iterations_total": plan.iterations,
        "seconds_total": plan.seconds,
        "candidates": [
            {
                "label": label(to_world(decode_comm(r.problem, r.p), o)),
                "status": r.result.status,
                "iterations": r.result.iterations,
                "seconds": r.result.seconds,
                # started from a neighbour's solution (solver.warm_start), not the plan x0
                "warm_start": r.warm is not None and r.problem.warm_solver is not None,
                "nlp_objective": r.result.objective,
            }
            for r, o in zip(records, orders, strict=True)
        ],
        "fallback": decision.fallback,
        "control": decision.control.tolist(),
        "message": None if decision.message is None else list(decision.message),
    }
    if not plan.success:
        return out
    best, order = _matching_solve(plan, records, orders)
    steps = []
    for k in range(len(plan.sequence)):
        d = plan.sequence[k]
        steps.append(
            {
                "step": k,
                "trace": [float(v) for v in plan.terms.trace[:, k]],
                "comm": float(plan.terms.comm[k]),
                "message": None if d is None else list(d),
                "fixed_links": None,
                "path": None,
            }
        )
    out["best"] = {
        "sequence": [None if d is None else list(d) for d in plan.sequence],
        "true_cost": plan.cost,
        "ectg": [float(v) for v in plan.terms.ectg],
        "nlp_objective": None,
        "ipopt_status": None,
        "ipopt_iterations": None,
        "ipopt_seconds": None,
    }
    out["cost_by_step"] = steps
    if best is None:
        out["best"]["note"] = "the plan matches none of the captured solves"
        return out
    problem = best.problem
    out["best"].update(
        {
            "nlp_objective": best.result.objective,
            "ipopt_status": best.result.status,
            "ipopt_iterations": best.result.iterations,
            "ipopt_seconds": best.result.seconds,
        }
    )
    # Dijkstra paths at the solved positions, in world numbering (needs every UAV)
    positions = problem.positions(best.result.x, best.p)
    fixed = to_world(decode_comm(problem, best.p), order)
    full = order is not None and sorted(order) == list(range(scenario.n_uavs))
    if full:
        world = np.empty_like(positions)
        world[:, order] = positions
    for k, row in enumerate(steps):
        row["fixed_links"] = fixed[k]["links"]
        d = plan.sequence[k]
        if d is not None and full:
            path, length = shortest_path(world[k], scenario.comm_range, agent, d[0])
            row["path"] = path
            row["path_length"] = length if path is not None else None
    return out


def _matching_solve(plan, records, orders):
    """The captured solve the plan came from: same comm sequence (world numbering) and the
    same controls once mapped to world numbering. (None, None) if there is none."""
    for r, o in zip(records, orders, strict=True):
        if not r.result.success or o is None:
            continue
        decoded = to_world(decode_comm(r.problem, r.p), o)
        seq = tuple(None if d["message"] is None else tuple(d["message"]) for d in decoded)
        if seq != tuple(plan.sequence):
            continue
        controls = r.problem.controls(r.result.x)
        every_uav = len(controls) == len(o)  # not the shared-plan frame's one UAV
        if every_uav and sorted(o) == list(range(len(o))) and r.problem.n_x == len(plan.x):
            world = np.empty_like(controls)
            world[o] = controls
            if not np.array_equal(world, r.problem.controls(plan.x)):
                continue
        elif not np.array_equal(r.result.x, plan.x):
            continue
        return r, o
    return None, None


# ----- text --------------------------------------------------------------------------------
def _fmt_bounds(bounds: dict) -> str:
    def one(lo, hi):
        if lo == -math.inf and hi == math.inf:
            return "free"
        if lo == hi:
            return f"= {lo:g}"
        return f"[{lo:g}, {hi:g}]"

    parts = []
    for comp, pairs in bounds.items():
        text = ", ".join(one(lo, hi) + (f" x{n}" if len(pairs) > 1 else "") for lo, hi, n in pairs)
        parts.append(f"{comp} {text}" if comp != "all" else text)
    return "; ".join(parts)


def format_report(r: dict) -> str:
    st = r["structure"]
    out = [
        f"NBO NLP of agent {r['agent']} at step {r['step']} ({r['policy']}, {r['scenario']})",
        f"  N = {st['n_uavs']} UAVs, M = {st['n_targets']} targets, H = {st['horizon']}, "
        f"L = {st['history']}",
    ]
    order = r["uav_order"]
    if order is not None and order != list(range(len(order))):
        out.append(f"  problem UAV j is world UAV {order}[j] (the policy renumbers the UAVs)")
    if r["distinct_nlps"] > 1:
        out.append(f"  (the policy solves {r['distinct_nlps']} distinct NLPs; the first is shown)")

    def section(title, rows, with_bounds=True, note=""):
        out.append("")
        out.append(f"{title} ({sum(row['size'] for row in rows)}){note}")
        width = max(len(row["group"]) for row in rows)
        for row in rows:
            rng = f"[{row['start']}, {row['stop']})"
            extra = (
                _fmt_bounds(row["bounds"])
                if with_bounds
                else (f"values in [{row['min']:.4g}, {row['max']:.4g}]" if "min" in row else "")
            )
            out.append(f"  {row['group']:<{width}}  {rng:>12} {row['size']:>5}  {extra}")

    section("decision variables", r["variables"])
    out.append(f"  formulation: {r['formulation']}")
    out.append(f"  solver code: {r['solver_code']}")
    section("constraints", r["constraints"])
    section("parameters", r["parameters"], with_bounds=False, note=", values of candidate #0")
    d = r["derivatives"]
    jac, hess = d["jacobian_g"], d["hessian_lagrangian"]
    out += [
        "",
        "derivative structure",
        f"  constraint Jacobian  {jac['shape'][0]} x {jac['shape'][1]}: nnz {jac['nnz']} "
        f"({100 * jac['density']:.1f} %)",
        f"  Lagrangian Hessian   {hess['shape'][0]} x {hess['shape'][1]}: nnz "
        f"{hess['nnz_full']} full, {hess['nnz_upper_triangle']} in the upper triangle IPOPT "
        f"gets ({100 * hess['density']:.1f} %)",
        "  SX instructions (an MX function: those of the SX functions it calls): "
        + ", ".join(f"{k} {v}" for k, v in d["instructions"].items()),
        "  IPOPT options: " + ", ".join(f"{k}={v}" for k, v in r["ipopt_options"]["set"].items()),
        f"    ({r['ipopt_options']['note']})",
    ]
    c = r["comm"]
    out += ["", f"comm candidates: {c['n_candidates']} (NLP solves the policy asks for)"]
    out += [f"  {k}: {v}" for k, v in c["encoding"].items()]
    shown = c["candidates"][:8]
    out += [f"  #{n}: {lab}" for n, lab in enumerate(shown)]
    if len(c["candidates"]) > len(shown):
        out.append(f"  ... {len(c['candidates']) - len(shown)} more (all in --json)")
    if "solve" in r:
        s = r["solve"]
        out += [
            "",
            f"solve: {s['status']}; {s['n_candidates']} candidates, {s['n_failed']} failed, "
            f"{s['n_scored_without_nlp']} scored without an NLP, "
            f"{s['iterations_total']} IPOPT iterations, {s['seconds_total']:.3f} s",
        ]
        if "best" in s:
            b = s["best"]
            seq = " ".join("-" if x is None else f"{x[0]}/{x[1]}" for x in b["sequence"])
            out.append(f"  best comm sequence (g/lag per step): {seq}")
            if b["nlp_objective"] is None:
                out.append(f"  true cost {b['true_cost']:.6f} ({b.get('note', '')})")
            else:
                out.append(
                    f"  true cost {b['true_cost']:.6f} (NLP objective {b['nlp_objective']:.6f}); "
                    f"its solve: {b['ipopt_status']}, {b['ipopt_iterations']} iterations, "
                    f"{b['ipopt_seconds']:.3f} s"
                )
            out.append("  cost by plan step:")
            m = len(s["cost_by_step"][0]["trace"])
            head = "    k " + "".join(f"{'Tr P t' + str(i):>12}" for i in range(m))
            out.append(head + f"{'comm':>10}  message  path")
            for row in s["cost_by_step"]:
                msg = "-" if row["message"] is None else f"{row['message'][0]}/{row['message'][1]}"
                path = "" if row["path"] is None else "-".join(map(str, row["path"]))
                if row["message"] is not None and row["path"] is None and row["fixed_links"]:
                    links = " ".join(f"{a}-{b}" for a, b in row["fixed_links"])
                    path = f"fixed links {links}" if "path_length" not in row else "no path"
                out.append(
                    f"    {row['step']} "
                    + "".join(f"{v:>12.4f}" for v in row["trace"])
                    + f"{row['comm']:>10.4f}  {msg:<7}  {path}"
                )
            ectg = b.get("ectg", [])
            if any(ectg):
                out.append(
                    "  cost-to-go after the horizon, per target: "
                    + ", ".join(f"{v:.4f}" for v in ectg)
                )
        out.append(
            f"  decision: control {np.round(s['control'], 6).tolist()}, message {s['message']}"
            + (f", fallback: {s['fallback']}" if s["fallback"] else "")
        )
    return "\n".join(out)


# ----- pictures and export -----------------------------------------------------------------
def spy(problem: NBOProblem, path: str | Path) -> Path:
    """Sparsity of the constraint Jacobian and the (full, symmetric) Lagrangian Hessian."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    jac = symbolic_solver(problem).get_function("nlp_jac_g").sparsity_out(1)
    triu = symbolic_solver(problem).get_function("nlp_hess_l").sparsity_out(0)
    hess = triu + triu.T
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    for ax, sp, title, row_groups in (
        (axes[0], jac, "constraint Jacobian", problem.g_groups),
        (axes[1], hess, "Lagrangian Hessian", problem.x_groups),
    ):
        rows, cols = sp.get_triplet()
        ax.scatter(cols, rows, s=4, marker="s", color="k")
        ax.set_xlim(-0.5, sp.size2() - 0.5)
        ax.set_ylim(sp.size1() - 0.5, -0.5)
        ax.set_title(f"{title}: {sp.size1()} x {sp.size2()}, nnz {sp.nnz()}")
        for _, (a, _b) in list(problem.x_groups.items())[1:]:
            ax.axvline(a - 0.5, color="tab:blue", lw=0.5)
        for _, (a, _b) in list(row_groups.items())[1:]:
            ax.axhline(a - 0.5, color="tab:red", lw=0.5)
        ax.set_xlabel("decision variable (blue lines: group boundaries)")
        ax.set_ylabel("constraint" if row_groups is problem.g_groups else "decision variable")
        ax.set_aspect("auto")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def export(problem: NBOProblem, report: dict, capture: Capture, folder: str | Path) -> dict:
    """Write the solver (``nbo_solver.casadi``), C code of the NLP functions (``nbo_nlp.c``,
    ``nbo_nlp.h``) and ``nbo_problem.json`` (every variable, constraint, parameter)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    solver_path = folder / "nbo_solver.casadi"
    solver = symbolic_solver(problem)
    solver.save(str(solver_path))
    gen = ca.CodeGenerator("nbo_nlp.c", {"with_header": True})
    for name in ORACLE:
        gen.add(solver.get_function(name))
    gen.add(problem.cost_terms)
    gen.generate(str(folder) + "/")
    xn, gn, pn = x_names(problem), g_names(problem), p_names(problem)
    x0 = problem.nlp_x0(capture.x0, capture.p)  # with the lifted variables, if any
    description = {
        "report": report,
        "files": {
            "solver": solver_path.name,
            "c_code": ["nbo_nlp.c", "nbo_nlp.h"],
            "c_functions": [*ORACLE, problem.cost_terms.name()],
        },
        "solver_call": "casadi.Function.load('nbo_solver.casadi')(x0=x0, p=p, lbx=lbx, "
        "ubx=ubx, lbg=lbg, ubg=ubg) with the vectors below",
        "variables": elements(problem.x_groups, xn, problem.lbx, problem.ubx, x0),
        "constraints": elements(problem.g_groups, gn, problem.lbg, problem.ubg),
        "parameters": elements(problem.p_groups, pn, values=capture.p),
        "x0": x0,
        "p": capture.p,
        "lbx": problem.lbx,
        "ubx": problem.ubx,
        "lbg": problem.lbg,
        "ubg": problem.ubg,
    }
    json_path = folder / "nbo_problem.json"
    json_path.write_text(json.dumps(to_jsonable(description), indent=1, allow_nan=False) + "\n")
    return {
        "solver": str(solver_path),
        "c_code": [str(folder / "nbo_nlp.c"), str(folder / "nbo_nlp.h")],
        "description": str(json_path),
    }
