"""fmincon equivalence: our CasADi/IPOPT multiple-shooting NBO NLP vs the paper's formulation.

    python tools/fmincon_compare.py SCENARIO.yaml [--steps K] [--sequences S] [--seed N]

The scenario is simulated (policy ``nbo``) for K steps; every agent's view at every step is a
snapshot. For each snapshot and each of S comm sequences the agent's NBO problem is solved

- with IPOPT on our multiple-shooting NLP (states as variables, the speed clip as the bound
  Vmin <= V <= Vmax, exact derivatives from CasADi), and
- with the CasADi-free reference (:mod:`nbo_casadi.reference`): single shooting over the
  controls, the clip inside the simulation, forward finite-difference gradients, SLSQP
  (fmincon's ``sqp`` analogue), control bounds only;
- when GNU Octave with its ``optim`` package is on the PATH, also with Octave's ``fmincon``
  (``tools/nbo_fmincon.m``, ``Algorithm`` ``sqp`` unless ``--octave-algorithm`` says
  otherwise; optim runs its ``lm_feasible`` backend for that name) on ``tools/nbo_cost.m``,
  the same objective written in Octave. fmincon's optimum is scored with the reference
  objective too, and the Octave objective is checked against the reference at the start
  and at fmincon's optimum (``octave_objective_mismatch``).

All from the same start (the warm start the planner itself would use). Both optima are scored
with the reference objective (true Dijkstra D at the solved positions) so the numbers compare
like for like. The table lists the objectives, their relative difference, the largest control
difference, iterations, wall time of the solver call and the time ratio SLSQP / IPOPT. Solve
times never include IPOPT's one-off setup (the gcc compile of the NLP, or loading it from the
cache), which the summary lists apart as ``ipopt_setup_seconds``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from nbo_casadi import reference  # noqa: E402
from nbo_casadi.comm import CommParams, CommSequence, comm_sequences, encode_comm  # noqa: E402
from nbo_casadi.nbo import PlanInputs, ProblemStructure, booked_sensing, build_problem  # noqa: E402
from nbo_casadi.policies import view_inputs  # noqa: E402
from nbo_casadi.scenario import ScenarioError, load_scenario  # noqa: E402
from nbo_casadi.search import true_cost  # noqa: E402
from nbo_casadi.sensor import PDA_Q2_FIT  # noqa: E402
from nbo_casadi.simulation import act, sense_and_track, start, views  # noqa: E402

TOOLS = Path(__file__).resolve().parent
BOUND_TOL = 1e-7  # IPOPT may step over a bound by its bound_relax_factor (1e-8 relative)


@dataclass
class Snapshot:
    """What one agent plans from at one step of a simulated run."""

    step: int
    agent: int
    view: object  # policies.AgentView


@dataclass
class Row:
    step: int
    agent: int
    sequence: CommSequence
    ipopt_objective: float  # reference objective at IPOPT's controls
    ipopt_nlp_objective: float  # the NLP's own objective at its optimum (true D re-evaluated)
    ipopt_success: bool
    ipopt_status: str
    ipopt_iterations: int
    ipopt_seconds: float  # the solve alone: the one-off setup is ipopt_setup_seconds
    slsqp_objective: float
    slsqp_success: bool
    slsqp_status: str
    slsqp_iterations: int
    slsqp_evaluations: int
    slsqp_seconds: float
    max_control_diff: float  # over the controls that reach the objective (see inert_controls)
    n_inert: int  # controls that do not reach the objective at either optimum
    ipopt_controls: np.ndarray = field(repr=False)
    ipopt_speeds: np.ndarray = field(repr=False)  # (H, N) V at nodes 1..H
    slsqp_controls: np.ndarray = field(repr=False)
    slsqp_speeds: np.ndarray = field(repr=False)  # (H, N) clipped V at nodes 1..H
    # when IPOPT ends above SLSQP: IPOPT restarted from SLSQP's optimum (same basin test)
    ipopt_restart_objective: float | None = None
    # making the IPOPT solver before its first solve (gcc compile or cache load; 0 after)
    ipopt_setup_seconds: float = 0.0
    # Octave's fmincon (when asked for): objective = the reference objective at its controls
    octave_objective: float | None = None
    octave_success: bool | None = None  # exitflag > 0
    octave_exitflag: int | None = None
    octave_iterations: int | None = None
    octave_seconds: float | None = None  # the fmincon call inside Octave
    octave_wall_seconds: float | None = None  # the whole Octave process, startup included
    octave_restarted: bool = False  # fmincon stopped early and was restarted once
    octave_controls: np.ndarray | None = field(default=None, repr=False)
    # largest relative difference between Octave's own objective and the reference, at the
    # start and at fmincon's optimum: ~1e-15 when the two implement the same objective
    octave_objective_mismatch: float | None = None
    # when fmincon ends below IPOPT: IPOPT restarted from fmincon's optimum
    ipopt_restart_octave_objective: float | None = None
    octave_error: str | None = None  # why Octave gave no result

    @property
    def both_converged(self) -> bool:
        return self.ipopt_success and self.slsqp_success

    @property
    def rel_diff(self) -> float:
        """(J_ipopt - J_slsqp) / |J_slsqp|: negative when IPOPT found the lower cost."""
        return (self.ipopt_objective - self.slsqp_objective) / abs(self.slsqp_objective)

    @property
    def time_ratio(self) -> float:
        return self.slsqp_seconds / self.ipopt_seconds

    @property
    def octave_rel_diff(self) -> float | None:
        """(J_fmincon - J_slsqp) / |J_slsqp|, None without an Octave result."""
        if self.octave_objective is None:
            return None
        return (self.octave_objective - self.slsqp_objective) / abs(self.slsqp_objective)

    @property
    def ipopt_vs_octave(self) -> float | None:
        """(J_ipopt - J_fmincon) / |J_fmincon|: negative when IPOPT found the lower cost."""
        if self.octave_objective is None:
            return None
        return (self.ipopt_objective - self.octave_objective) / abs(self.octave_objective)


def simulate_snapshots(scenario, steps: int, seed: int | None = None) -> list[Snapshot]:
    """Every agent's view at steps 0..steps-1 of an ``nbo`` run (the run's own step code)."""
    state = start(scenario, seed, "nbo")
    out = []
    for _ in range(steps):
        sense_and_track(state)
        vs = views(state)
        out.extend(Snapshot(v.step, v.agent, v) for v in vs)
        act(state, [state.planner.plan(v) for v in vs])
    return out


def pick_sequences(agent: int, structure: ProblemStructure, step: int, count: int, seed: int = 0):
    """``count`` distinct comm sequences: silent, always send (lag 0) to the first other UAV,
    send every other step, (L >= 1) send the oldest observation allowed to the last other UAV,
    then random ones from the agent's full candidate set."""
    H, N, L = structure.horizon, structure.n_uavs, structure.history
    g = next(j for j in range(N) if j != agent)
    last = max(j for j in range(N) if j != agent)
    fixed = [
        (None,) * H,
        ((g, 0),) * H,
        tuple((g, 0) if k % 2 == 0 else None for k in range(H)),
    ]
    if L >= 1:
        fixed.append(tuple((last, min(L, step + k)) for k in range(H)))
    every = comm_sequences(agent, structure, step)
    chosen = [s for s in fixed if s in every]
    rng = np.random.default_rng(seed + 7919 * step + agent)
    for n in rng.permutation(len(every)):
        if len(chosen) >= count:
            break
        if every[n] not in chosen:
            chosen.append(every[n])
    return chosen[:count]


def plan_inputs(scenario, view) -> PlanInputs:
    return view_inputs(view, scenario.beta, booked_share=scenario.booked_share)


def reference_args(inputs: PlanInputs) -> dict:
    return {
        "uav_states": inputs.uav_states,
        "track_means": inputs.track_means,
        "track_covs": inputs.track_covs,
        "uav_history": inputs.uav_history,
        "track_history": inputs.track_history,
        "sense": inputs.sense,
        "beta": inputs.beta,
    }


def compare_one(
    scenario,
    snap: Snapshot,
    sequence: CommSequence,
    octave: bool = False,
    octave_algorithm: str = "sqp",
) -> Row:
    """Solve one NBO problem with IPOPT (multiple shooting) and SLSQP (single shooting), and
    with ``octave`` also with Octave's fmincon (single shooting)."""
    structure = ProblemStructure(
        scenario.n_uavs, scenario.n_targets, scenario.horizon, scenario.history
    )
    problem = build_problem(scenario, structure)
    view, agent = snap.view, snap.agent
    inputs = plan_inputs(scenario, view)
    x_guess = problem.initial_guess(view.uav_states, view.previous_plan)
    guess_positions = problem.positions(
        x_guess, problem.pack_params(inputs, CommParams.none(structure))
    )
    comm = encode_comm(structure, agent, sequence, guess_positions, scenario.comm_range)
    sol_p = problem.pack_params(inputs, comm)
    setup_seconds = prepare_solver(problem)
    sol = problem.solve(sol_p, x_guess)
    u_ipopt = problem.controls(sol.x)
    nlp_cost = true_cost(problem, sol.x, inputs, agent, sequence)[0] if sol.success else np.nan
    ref = reference_args(inputs)
    j_ipopt = reference.nbo_cost(scenario, agent, u_ipopt, sequence=sequence, **ref)[0]

    u0 = problem.controls(x_guess)
    slsqp = reference.solve_single_shooting(scenario, agent, u0, sequence=sequence, **ref)

    def cost(u):
        return reference.nbo_cost(scenario, agent, u, sequence=sequence, **ref)[0]

    lo, hi = [-scenario.f_max, -scenario.phi_max], [scenario.f_max, scenario.phi_max]
    inert_i = reference.inert_controls(cost, u_ipopt, lo, hi)
    inert_s = reference.inert_controls(cost, slsqp.controls, lo, hi)
    row = Row(
        snap.step,
        agent,
        sequence,
        j_ipopt,
        nlp_cost,
        sol.success,
        sol.status,
        sol.iterations,
        sol.seconds,
        slsqp.objective,
        slsqp.success,
        slsqp.message,
        slsqp.iterations,
        slsqp.evaluations,
        slsqp.seconds,
        max_diff(u_ipopt - slsqp.controls, ~(inert_i | inert_s)),
        int(np.sum(inert_i | inert_s)),
        u_ipopt,
        problem.states(sol.x)[:, :, 2].T,
        slsqp.controls,
        slsqp.speeds[1:],
    )
    row.ipopt_setup_seconds = setup_seconds
    if row.rel_diff > 1e-6:  # a different local minimum, or a different problem?
        restart = problem.solve(sol_p, problem.rollout(view.uav_states, slsqp.controls))
        u_restart = problem.controls(restart.x)
        row.ipopt_restart_objective = reference.nbo_cost(
            scenario, agent, u_restart, sequence=sequence, **ref
        )[0]
    if octave:
        out = octave_fmincon(scenario, agent, u0, sequence, ref, octave_algorithm)
        if "error" in out:
            row.octave_error = out["error"]
            return row
        u_fm = np.asarray(out["controls"], float).reshape(u0.shape)
        if cost(u_fm) > slsqp.objective * (1 + OCTAVE_RESTART_ABOVE):
            # Octave's "sqp" (optim's lm_feasible) can stop early on a flat stretch, with a
            # positive exit flag: restart it once from where it stopped, as a user would
            again = octave_fmincon(scenario, agent, u_fm, sequence, ref, octave_algorithm)
            if "error" not in again:
                again["seconds"] += out["seconds"]
                again["wall_seconds"] += out["wall_seconds"]
                again["iterations"] += out["iterations"]
                again["start_objective"] = out["start_objective"]
                out, row.octave_restarted = again, True
                u_fm = np.asarray(out["controls"], float).reshape(u0.shape)
        row.octave_controls = u_fm
        row.octave_objective = cost(u_fm)
        start_ref = cost(np.clip(u0, lo, hi))  # fmincon starts from the bound-clipped guess
        row.octave_objective_mismatch = max(
            abs(out["objective"] - row.octave_objective) / abs(row.octave_objective),
            abs(out["start_objective"] - start_ref) / abs(start_ref),
        )
        row.octave_exitflag = int(out["exitflag"])
        row.octave_success = row.octave_exitflag > 0
        row.octave_iterations = int(out["iterations"])
        row.octave_seconds = float(out["seconds"])
        row.octave_wall_seconds = float(out["wall_seconds"])
        if row.octave_objective < row.ipopt_objective:  # same problem, another basin?
            restart = problem.solve(sol_p, problem.rollout(view.uav_states, u_fm))
            row.ipopt_restart_octave_objective = cost(problem.controls(restart.x))
    return row


OCTAVE_RESTART_ABOVE = 1e-3  # fmincon restarted once when it ends this far above SLSQP


def prepare_solver(problem) -> float:
    """Make the problem's IPOPT solver now (a lazily made one is compiled with gcc or loaded
    from the cache on its first call) so solve times never include that one-off cost;
    return the seconds it took (0 when the solver already exists)."""
    start_t = time.perf_counter()
    getattr(problem.solver, "function", None)  # LazySolver: make it; a casadi.Function: no-op
    return time.perf_counter() - start_t


# ----- Octave fmincon --------------------------------------------------------------------------
def octave_available() -> bool:
    """True when ``octave`` is on the PATH and its optim package provides ``fmincon``."""
    exe = shutil.which("octave")
    if exe is None:
        return False
    probe = "pkg load optim; disp(exist('fmincon'))"
    try:
        out = subprocess.run(
            [exe, "--no-gui", "--quiet", "--eval", probe],
            capture_output=True,
            text=True,
            timeout=120,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.returncode == 0 and out.stdout.strip().splitlines()[-1:] in (["2"], ["3"])


def octave_fmincon(scenario, agent, controls0, sequence, ref: dict, algorithm: str = "sqp") -> dict:
    """Solve with Octave's fmincon on tools/nbo_cost.m: the JSON nbo_fmincon.m writes plus
    ``wall_seconds``, or ``{"error": why}`` if Octave gives no result."""
    sc = scenario
    data = {
        "T": sc.T,
        "g": sc.g,
        "v_min": sc.v_min,
        "v_max": sc.v_max,
        "f_max": sc.f_max,
        "phi_max": sc.phi_max,
        "altitude": sc.altitude,
        "range_std_frac": sc.range_std_frac,
        "bearing_std": sc.bearing_std,
        "q_tilde": sc.q_tilde,
        "comm_range": sc.comm_range,
        "alpha": sc.alpha,
        "no_path_cost": sc.no_path_cost,
        "ectg_weight": 0.0 if sc.ectg == "none" else sc.ectg_weight,  # 0: Eq. 6 alone
        "ectg_team": float(sc.ectg == "team"),  # 1: every UAV counts, 0: the booked sensors
        # a message of plan step k is booked at node k + 1 + delay, keep = 1 - p of it
        "delay": sc.booking_delay,
        "keep": sc.booked_share,
        # the expected update at Pd (docs/model.md, 9a): booked only when the sensor misses
        "pd_booked": float(booked_sensing(sc)),
        "pd0": sc.detection_probability,
        "max_range": sc.max_range,
        "range_falloff": sc.range_falloff,
        "clutter_rate": sc.clutter_rate,
        "gate_probability": sc.gate_probability,
        "q2_a": PDA_Q2_FIT[0],
        "q2_b": PDA_Q2_FIT[1],
        "agent": agent + 1,  # Octave is 1-based
        "beta": float(ref["beta"]),
        "controls0": np.asarray(controls0, float).tolist(),  # (N, H, 2)
        "uav_states": np.asarray(ref["uav_states"], float).tolist(),
        "track_means": np.asarray(ref["track_means"], float).tolist(),
        "track_covs": np.asarray(ref["track_covs"], float).tolist(),
        "uav_history": np.asarray(ref["uav_history"], float).tolist(),
        "track_history": np.asarray(ref["track_history"], float).tolist(),
        "sense": np.asarray(ref["sense"], float).tolist(),
        # per plan step: [g (1-based), lag], g = 0 for "send nothing"
        "sequence": [[0, 0] if d is None else [d[0] + 1, d[1]] for d in sequence],
        "algorithm": algorithm,
    }
    with tempfile.TemporaryDirectory() as tmp:
        inp, outp = Path(tmp) / "in.json", Path(tmp) / "out.json"
        inp.write_text(json.dumps(data))
        cmd = f"pkg load optim; addpath('{TOOLS}'); nbo_fmincon('{inp}', '{outp}');"
        start_t = time.perf_counter()
        try:
            res = subprocess.run(
                ["octave", "--no-gui", "--quiet", "--eval", cmd],
                capture_output=True,
                text=True,
                timeout=600,
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            return {"error": f"octave did not run: {exc}"}
        wall = time.perf_counter() - start_t
        if res.returncode != 0 or not outp.exists():
            why = f"octave fmincon failed (exit {res.returncode}): {res.stderr.strip()[-500:]}"
            print(why, file=sys.stderr)
            return {"error": why}
        out = json.loads(outp.read_text())
    out["wall_seconds"] = wall
    return out


# ----- report ----------------------------------------------------------------------------------
def max_diff(diff: np.ndarray, mask: np.ndarray) -> float:
    return float(np.max(np.abs(diff[mask]))) if np.any(mask) else 0.0


def seq_label(sequence: CommSequence) -> str:
    return " ".join("-" if d is None else f"{d[0]}/{d[1]}" for d in sequence)


def table(rows: list[Row]) -> str:
    has_octave = any(r.octave_objective is not None for r in rows)
    head = (
        f"{'step':>4} {'ag':>2}  {'sequence (g/lag)':<24} {'J ipopt':>11} {'J slsqp':>11} "
        f"{'rel diff':>9} {'max|du|':>8} {'inert':>5} {'it ip':>5} {'it sq':>5} {'nfev':>5} "
        f"{'t ip [s]':>8} {'t sq [s]':>8} {'ratio':>6}"
    )
    if has_octave:
        head += f" {'J fmincon':>11} {'fm-sq rel':>9} {'t fm [s]':>8}"
    lines = [head, "-" * len(head)]
    for r in rows:
        flag = ("" if r.ipopt_success else "i") + ("" if r.slsqp_success else "s")
        line = (
            f"{r.step:>4} {r.agent:>2}  {seq_label(r.sequence):<24} {r.ipopt_objective:>11.4f} "
            f"{r.slsqp_objective:>11.4f} {r.rel_diff:>9.2e} {r.max_control_diff:>8.2e} "
            f"{r.n_inert:>5} {r.ipopt_iterations:>5} {r.slsqp_iterations:>5} "
            f"{r.slsqp_evaluations:>5} "
            f"{r.ipopt_seconds:>8.3f} {r.slsqp_seconds:>8.3f} {r.time_ratio:>6.1f}"
        )
        if has_octave:
            if r.octave_objective is None:
                line += f" {'failed':>11} {'':>9} {'':>8}"
            else:
                line += (
                    f" {r.octave_objective:>11.4f} {r.octave_rel_diff:>9.2e}"
                    f" {r.octave_seconds:>8.3f}"
                )
                if not r.octave_success:
                    line += f"  fmincon exitflag {r.octave_exitflag}"
        if flag:
            line += f"  not converged: {flag}"
        if r.ipopt_restart_objective is not None:
            line += f"  IPOPT restarted at SLSQP's optimum: {r.ipopt_restart_objective:.4f}"
        if r.ipopt_restart_octave_objective is not None and r.ipopt_vs_octave > 1e-6:
            line += (
                f"  IPOPT restarted at fmincon's optimum: {r.ipopt_restart_octave_objective:.4f}"
            )
        lines.append(line)
    return "\n".join(lines)


def summary(rows: list[Row]) -> dict:
    both = [r for r in rows if r.both_converged]
    rel = np.array([r.rel_diff for r in both]) if both else np.array([np.nan])
    t_ip = sum(r.ipopt_seconds for r in rows)
    t_sq = sum(r.slsqp_seconds for r in rows)
    return {
        "problems": len(rows),
        "both_converged": len(both),
        "ipopt_failed": sum(not r.ipopt_success for r in rows),
        "slsqp_failed": sum(not r.slsqp_success for r in rows),
        "max_abs_rel_diff": float(np.max(np.abs(rel))),
        "median_abs_rel_diff": float(np.median(np.abs(rel))),
        "ipopt_worse_than_slsqp_by_1e-6": int(np.sum(rel > 1e-6)),
        "slsqp_worse_than_ipopt_by_1e-6": int(np.sum(rel < -1e-6)),
        "beyond_1_percent": int(np.sum(np.abs(rel) > 0.01)),
        # of the cases IPOPT ended above SLSQP: IPOPT restarted at SLSQP's optimum stays
        # there or lower (so SLSQP found another local minimum of the same problem)
        "ipopt_restart_no_worse_than_slsqp": sum(
            r.ipopt_restart_objective <= r.slsqp_objective * (1 + 1e-6)
            for r in rows
            if r.ipopt_restart_objective is not None
        ),
        "max_control_diff": float(max(r.max_control_diff for r in both)) if both else np.nan,
        "max_control_diff_same_optimum": float(
            max((r.max_control_diff for r in both if abs(r.rel_diff) <= 1e-6), default=np.nan)
        ),
        # solve times only: the one-off solver setup (compile or cache load) is listed apart
        "ipopt_setup_seconds": sum(r.ipopt_setup_seconds for r in rows),
        "ipopt_seconds_total": t_ip,
        "ipopt_seconds_median": float(np.median([r.ipopt_seconds for r in rows])),
        "slsqp_seconds_total": t_sq,
        "slsqp_seconds_median": float(np.median([r.slsqp_seconds for r in rows])),
        "time_ratio_total": t_sq / t_ip,
        "time_ratio_median": float(np.median([r.time_ratio for r in rows])),
        "ipopt_iterations_median": float(np.median([r.ipopt_iterations for r in rows])),
        "slsqp_iterations_median": float(np.median([r.slsqp_iterations for r in rows])),
    } | octave_summary(rows)


def octave_summary(rows: list[Row]) -> dict:
    """The fmincon part of :func:`summary` (empty when no row asked for Octave)."""
    ran = [r for r in rows if r.octave_objective is not None]
    if not ran and not any(r.octave_error for r in rows):
        return {}
    fm = np.array([r.octave_rel_diff for r in ran]) if ran else np.array([np.nan])
    vs = np.array([r.ipopt_vs_octave for r in ran]) if ran else np.array([np.nan])
    t_ip = sum(r.ipopt_seconds for r in ran)
    t_fm = sum(r.octave_seconds for r in ran)
    return {
        "octave_problems": len(ran),
        "octave_no_result": sum(r.octave_error is not None for r in rows),
        "octave_converged": sum(bool(r.octave_success) for r in ran),
        "octave_max_abs_rel_diff_vs_slsqp": float(np.max(np.abs(fm))),
        "octave_beyond_1_percent_of_slsqp": int(np.sum(np.abs(fm) > 0.01)),
        "ipopt_worse_than_octave_by_1e-6": int(np.sum(vs > 1e-6)),
        "octave_worse_than_ipopt_by_1e-6": int(np.sum(vs < -1e-6)),
        "octave_objective_mismatch_max": float(
            max((r.octave_objective_mismatch for r in ran), default=np.nan)
        ),
        "octave_seconds_total": t_fm,
        "octave_seconds_median": float(np.median([r.octave_seconds for r in ran]))
        if ran
        else np.nan,
        "octave_wall_seconds_total": sum(r.octave_wall_seconds for r in ran),
        "octave_time_ratio_total": t_fm / t_ip if t_ip > 0 else np.nan,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fmincon_compare", description=__doc__.split("\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--steps", type=int, default=5, help="simulated steps (snapshots = steps N)")
    ap.add_argument("--sequences", type=int, default=4, help="comm sequences per snapshot")
    ap.add_argument("--seed", type=int, help="seed of the simulated run (default: scenario's)")
    ap.add_argument("--json", metavar="FILE", help="also write rows and summary to FILE")
    ap.add_argument(
        "--octave-algorithm",
        default="sqp",
        help="fmincon Algorithm for Octave (default sqp; optim maps it to lm_feasible, "
        "active-set to Octave's sqp)",
    )
    args = ap.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"fmincon_compare: error: {exc}", file=sys.stderr)
        return 2
    if args.steps < 1 or args.sequences < 1:
        print("fmincon_compare: error: --steps and --sequences must be >= 1", file=sys.stderr)
        return 2
    octave = octave_available()
    print(
        "octave fmincon: "
        + ("available, included" if octave else "skipped (no octave with optim on PATH)")
    )
    t0 = time.perf_counter()
    snaps = simulate_snapshots(scenario, args.steps, args.seed)
    print(
        f"simulated {args.steps} steps ({len(snaps)} snapshots) in {time.perf_counter() - t0:.1f}s"
    )
    structure = ProblemStructure(
        scenario.n_uavs, scenario.n_targets, scenario.horizon, scenario.history
    )
    rows = []
    for snap in snaps:
        for seq in pick_sequences(snap.agent, structure, snap.step, args.sequences):
            rows.append(compare_one(scenario, snap, seq, octave, args.octave_algorithm))
            print(table(rows[-1:]).splitlines()[-1], flush=True)
    print()
    print(table(rows))
    s = summary(rows)
    print()
    for key, value in s.items():
        print(f"{key:<34} {value:.6g}" if isinstance(value, float) else f"{key:<34} {value}")
    if args.json:
        from nbo_casadi.results import write_json

        write_json(
            {
                "scenario": str(args.scenario),
                "summary": s,
                "rows": [
                    {
                        k: v
                        for k, v in vars(r).items()
                        if not isinstance(v, np.ndarray) or k.endswith("controls")
                    }
                    | {
                        "rel_diff": r.rel_diff,
                        "time_ratio": r.time_ratio,
                        "octave_rel_diff": r.octave_rel_diff,
                        "ipopt_vs_octave": r.ipopt_vs_octave,
                    }
                    for r in rows
                ],
            },
            args.json,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
