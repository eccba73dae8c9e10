"""The NBO problem of one agent (docs/model.md, 9), built once in CasADi SX.

Decision x: the joint kinematic controls U_j (2 x H) of every UAV j and, for multiple
shooting, their states X_j (4 x H) at nodes 1..H (node 0 is the known current state).

Parameters p (everything that changes between solves; the NLP is never rebuilt)::

    s0        (4, N)        current UAV states
    xi0, P0   (4, M), (4, 4, M)  the agent's own track means and covariances
    hist_pos  (2, N L)      UAV positions at the L steps before now (known history)
    hist_xi   (2, M L)      the agent's filtered target positions at those steps
    sense     (N,)          whose measurements the agent books each step (e_i; all for
                            the centralized reference)
    comm_w    (N (L+1), H)  one-hot (g, lag) of the booked message per plan step, 0 = none
    link_use  (N(N-1)/2, H) the relay links of the path fixed for that message
    no_path   (H,)          1 where the message has no path (cost no_path_cost, no benefit)
    beta      ()            weight of the communication cost

Nominal belief, per target m and plan step k = 0..H-1::

    xi_{k+1} = F xi_k
    P-       = F P F^T + Q
    P+       = update(P-, R(xi_{k+1}, s^j_{k+1}))  for each booked sensor j
    P+       = update(P+, R(xi_{l_k}, s^{g_k}_{l_k}))  if a message (g_k, l_k) is booked
    update(P, R) = P - w K H P,  K = P H^T (H P H^T + R)^-1

with the weight w of the booking: 1 for the agent's own sensor, (1 - p) for a message (the
delay-aware plan), times Pd at the planned geometry (target and sensing UAV) when the sensor
misses and the planner is sensing-aware, or with clutter the PDA information reduction q2
(docs/model.md, 9a): the expected update.

    c_k      = sum_m Tr P+_{m,k+1} + beta alpha D_k,   J = sum_k c_k + sum_m ECTG_m

with D_k the smooth length of the fixed relay path at the planned positions of step k, and
each used link constrained to stay shorter than d_c (k >= 1; at k = 0 positions are known).
ECTG_m is the cost-to-go after the horizon (:mod:`nbo_casadi.cost_to_go`; 0 and absent from
the graph with ``planner.ectg: none``, the truncated objective).

Formulation (``solver.formulation``). ``nested``: P+ is one expression of (x, p) through the
whole recursion, so the exact Hessian is dense in every planned position and its size grows
fast with N and M (two_uav 0.18 M SX instructions, N = M = 8 2.5 M). ``lifted``: the result
of every covariance update (its 10 independent entries) and each step's message-sender
position become variables z with the equalities z = update(previous z, ...), so the
Hessian is a sum of small blocks (N = M = 8: 0.18 M). Plans keep the (controls, states)
vector x; the solver starts z where x puts it (:meth:`NBOProblem.nlp_x0`). ``mapped``: in a
plan that books one sensor (the agent frame, the shared-plan frame, greedy), one target's
recursion is a CasADi function of its inputs (the agent's path, each step's message-sender
position and weights, the other UAVs' end positions), mapped over the M targets, its
derivatives split at it (:mod:`nbo_casadi.target_block`): the generated code holds one
target's block, whatever M is. ``auto`` from N M >= LIFTED_FROM_SENSOR_PAIRS, where the
nested Hessian is too large to compile: an agent's own joint plan and a one-UAV plan mapped,
a plan that books every sensor (the centralized reference) lifted.

Minimum separation s (``uav.min_separation``, 0 = off: nothing of it is in the graph): the
rows of :mod:`nbo_casadi.separation` keep the planned UAVs' backup disks
(:mod:`nbo_casadi.backup`) s apart, each with a slack after z and an exact penalty in the
NLP's objective. Their parameters: ``sides`` (N,) every planned UAV's committed side, and for
a greedy plan (one UAV) ``obstacles`` (4, K) and ``obstacle_sides`` (K,): the other UAVs'
current states and committed sides.
"""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from dataclasses import replace as dc_replace

import casadi as ca
import numpy as np

from .comm import CommParams
from .compile import LazySolver, SolverVariant, compile_enabled
from .cost_to_go import travel_ectg, travel_inverse_sum
from .kinematics import CONTROL_SIZE, STATE_SIZE, uav_step, uav_step_clipped
from .network import pair_index, path_links
from .scenario import KEYS, LIFTED_FROM_SENSOR_PAIRS, Scenario
from .sensor import (
    clutter_in_gate,
    detection_probability,
    information_reduction,
    measurement_covariance,
)
from .separation import (
    SEPARATION_OUTPUTS,
    SEPARATION_PENALTY,
    SLACK_SCALE,
    closest_point,
    separation_block,
)
from .target_block import MessageScoring, TargetBlock, message_scoring, split_derivatives
from .targets import cv_model
from .tracker import covariance_update, gate_threshold

LINK_EPS = 1.0  # m: below this distance the NLP's link length is a smooth quadratic
SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
# IPOPT stops with this when its step is below machine precision relative to x: converged as
# far as it can tell. Accepted only at a feasible point (constraints within FEASIBLE_TOL).
TINY_STEP_STATUS = "Search_Direction_Becomes_Too_Small"
FEASIBLE_TOL = 1e-6
# IPOPT started at a neighbour's solution: its primal-dual point kept (pushed off the bounds
# by at most 1e-6) and the barrier parameter started near the end of a cold solve's path
WARM_START_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-6,
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_bound_frac": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_frac": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
}


@dataclass(frozen=True)
class ProblemStructure:
    """What fixes the NLP's shape: counts of UAVs, targets, horizon and history.

    Attributes
    ----------
    n_uavs
        N, the planned UAVs.
    n_targets
        M, the targets.
    horizon
        H, the plan's steps.
    history
        L, how many steps back an observation may be sent.
    own_sensor_only
        The agent frame of a decentralized plan: UAV 0 is the planning agent and the only
        sensor booked, structurally (the other sensors' updates are left out of the graph).
    n_obstacles
        K, other UAVs the plan keeps clear of without planning them (greedy: N - 1), by
        their committed backup disks; only with a minimum separation.
    shared_plans
        The shared-plan frame (``planner.coordination: shared``, docs/model.md, 9b): UAV 0,
        the planning agent, is the only planned UAV (its controls and states the decision)
        and the only booked sensor; UAVs 1..N-1 fly their broadcast plans, whose states at
        nodes 1..H are the parameter ``plans``. Implies ``own_sensor_only``.
    neighbours
        K, in the shared-plan frame: UAVs 1..K are planned too (their controls and states
        decision variables, their sensors not booked), jointly with UAV 0
        (``planner.neighbours``, docs/model.md, 9b); UAVs K+1..N-1 fly their broadcast
        plans. 0: UAV 0 alone.
    """

    n_uavs: int
    n_targets: int
    horizon: int
    history: int
    # True: the "agent frame" of a decentralized plan. UAV 0 is the planning agent and the
    # only sensor whose measurements are booked, structurally: the N-1 sensor updates that
    # ``sense`` = e_0 would multiply by 0 are left out of the graph (the same function for
    # sense = e_0; its exact Hessian is 40 % smaller for N = 2 and ~4x for N = 8). Used by the
    # fast search through :class:`nbo_casadi.search.AgentFrame`; ``sense[0]`` still gates it.
    own_sensor_only: bool = False
    # other UAVs the plan keeps s away from without planning them (greedy: K = N - 1): their
    # committed backup disks; only with a min_separation > 0
    n_obstacles: int = 0
    # True: only UAV 0 is planned; the others' planned states are parameters (``plans``)
    shared_plans: bool = False
    # in the shared-plan frame: UAVs 1..neighbours are planned with UAV 0
    neighbours: int = 0

    @property
    def n_pairs(self) -> int:
        return self.n_uavs * (self.n_uavs - 1) // 2

    def __post_init__(self):
        if self.shared_plans and not self.own_sensor_only:
            raise ValueError("the shared-plan frame books the agent's own sensor only")
        if self.neighbours and not (self.shared_plans and self.neighbours < self.n_uavs - 1):
            raise ValueError(
                "neighbours K: the shared-plan frame with K < N - 1 (K = N - 1 is the joint "
                "agent frame)"
            )

    @property
    def n_planned(self) -> int:
        """The UAVs whose controls and states are decision variables: 1 + K in the
        shared-plan frame (K = :attr:`neighbours`), else all N; they come first."""
        return 1 + self.neighbours if self.shared_plans else self.n_uavs


@dataclass(frozen=True)
class PlanInputs:
    """The numbers an agent plans from: its own tracks, the UAV states, and history."""

    uav_states: np.ndarray  # (N, 4)
    track_means: np.ndarray  # (M, 4)
    track_covs: np.ndarray  # (M, 4, 4)
    uav_history: np.ndarray  # (L, N, 2) positions at steps t-L .. t-1
    track_history: np.ndarray  # (L, M, 2) the agent's filtered positions at t-L .. t-1
    sense: np.ndarray  # (N,) 0/1: whose measurements are booked
    beta: float
    obstacle_states: np.ndarray | None = None  # (K, 4) structure.n_obstacles other UAVs
    # committed backup sides (+1 left, -1 right; nbo_casadi.backup) of the planned UAVs (N,)
    # and of the obstacles (K,); None: all left
    backup_sides: np.ndarray | None = None
    obstacle_sides: np.ndarray | None = None
    # the share of a message's update the plan books (Scenario.booked_share: 1 - p when the
    # planner knows the loss probability p); a parameter of NLPs built for a lossy network
    booked_share: float = 1.0
    # the shared-plan frame (ProblemStructure.shared_plans): the unplanned UAVs' planned
    # states at nodes 1..H, (N - n_planned, H, 4), in the frame's order (UAV n_planned first)
    other_plans: np.ndarray | None = None


@dataclass(frozen=True)
class CostTerms:
    """J = sum_{m,k} trace[m, k] + sum_k comm[k] + sum_m ectg[m] (ectg 0 with ``ectg: none``);
    ``total`` adds the separation penalty."""

    trace: np.ndarray  # (M, H) Tr P+_{m,k+1}
    comm: np.ndarray  # (H,) beta alpha D_k
    ectg: np.ndarray  # (M,) cost-to-go after the horizon (nbo_casadi.cost_to_go)
    # rho sum sigma: the separation penalty of the plan (NBOProblem.separation_penalty), what
    # the NLP's objective adds to J; 0 when the plan keeps the separation or it is off
    separation: float = 0.0

    @property
    def total(self) -> float:
        return float(self.trace.sum() + self.comm.sum() + self.ectg.sum() + self.separation)


@dataclass(frozen=True)
class WarmStart:
    """A solved NLP's primal-dual point (IPOPT's x with the lifted variables and slacks,
    lam_x, lam_g), from which a neighbouring NLP (other comm parameters) is started."""

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray


@dataclass(frozen=True)
class SolveResult:
    x: np.ndarray
    objective: float
    status: str
    success: bool
    iterations: int
    seconds: float
    start: WarmStart | None = None  # this solution as a start for a neighbour (on success)


@dataclass
class NBOProblem:
    """A built NBO NLP: the IPOPT solver and the functions to inspect and re-evaluate it.

    Made by :func:`build_problem`; one serves every step and comm candidate of its
    structure, everything that changes being a parameter.

    Attributes
    ----------
    structure
        The shape it was built for.
    scenario
        The model it was built from (the keys that shape the NLP).
    solver
        The IPOPT solver, ``solver(x0=..., p=..., lbx=..., ubx=..., lbg=..., ubg=...)``.
    cost_terms
        (x, p) -> (trace (M, H), comm (1, H), cost-to-go (M,)).
    node_positions
        (x, p) -> (2, N (H+1)) UAV positions at the plan nodes, column n N + j.
    x_groups
        Group name -> slice ``(start, stop)`` of the decision variables (``controls[0]``,
        ``states[0]``, ...).
    p_groups
        The same for the parameters (``s0``, ``P0``, ``comm_w``, ...).
    g_groups
        The same for the constraints (``dynamics``, ``link_length``, ...).
    lbx, ubx
        The bounds of the decision variables.
    lbg, ubg
        The bounds of the constraints.
    nlp
        The NLP's symbolic ``x``, ``p``, ``f``, ``g``.
    options
        The options the solver was built with.
    objective_fn
        (x, p) -> J, the nested cost (the lifted NLP's ``f`` is not J).
    lifted_value
        (x, p) -> z, the lifted variables implied by plan x.
    separation_fn
        (x, p) -> the separation rows' values at plan x (None with ``min_separation`` 0).
    warm_solver
        The same NLP under ``WARM_START_OPTIONS`` (None with ``solver.warm_start`` false).
    """

    structure: ProblemStructure
    scenario: Scenario
    solver: ca.Function
    cost_terms: ca.Function  # (x, p) -> (trace (M, H), comm (1, H))
    node_positions: ca.Function  # (x, p) -> (2, N (H+1)), column n N + j
    x_groups: dict[str, tuple[int, int]]
    p_groups: dict[str, tuple[int, int]]
    g_groups: dict[str, tuple[int, int]]
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    nlp: dict
    options: dict
    objective_fn: ca.Function  # (x, p) -> J, the nested cost (the lifted NLP's f is not J)
    lifted_value: ca.Function  # (x, p) -> z, the lifted variables implied by plan x
    # (x, p) -> SEPARATION_OUTPUTS at plan x (None with min_separation = 0)
    separation_fn: ca.Function | None = None
    # the same NLP under WARM_START_OPTIONS (None with solver.warm_start false)
    warm_solver: ca.Function | None = None
    # the shared-plan frame's belief cost of the booked messages' arguments (None without
    # the mapped target block)
    message_scoring: MessageScoring | None = None
    # (inputs, p of those inputs without comm): pack_params' cache of its last inputs
    _inputs_packed: tuple | None = field(default=None, repr=False, compare=False)

    @property
    def n_slack(self) -> int:
        """Separation slacks the NLP adds after x and z (0 with min_separation = 0)."""
        a, b = self.x_groups.get("separation_slack", (0, 0))
        return b - a

    @property
    def n_x(self) -> int:
        """Length of a plan's decision vector x, the controls and states of every UAV (the
        NLP's lifted variables and separation slacks come after it)."""
        plan = ("controls[", "states[")
        return max(b for name, (_, b) in self.x_groups.items() if name.startswith(plan))

    @property
    def n_lifted(self) -> int:
        """Lifted variables the NLP adds to x (0 in the nested formulation)."""
        a, b = self.x_groups.get("lifted", (0, 0))
        return b - a

    # ----- decision-vector helpers -------------------------------------------------------
    def controls(self, x: np.ndarray) -> np.ndarray:
        """(N, H, 2) controls of the planned UAVs from a decision vector (N = 1 in the
        shared-plan frame)."""
        s = self.structure
        return np.stack(
            [
                np.asarray(x[slice(*self.x_groups[f"controls[{j}]"])]).reshape(
                    s.horizon, CONTROL_SIZE
                )
                for j in range(s.n_planned)
            ]
        )

    def states(self, x: np.ndarray) -> np.ndarray:
        """(N, H, 4) shooting states (nodes 1..H) of the planned UAVs from a decision vector
        (N = 1 in the shared-plan frame)."""
        s = self.structure
        return np.stack(
            [
                np.asarray(x[slice(*self.x_groups[f"states[{j}]"])]).reshape(s.horizon, STATE_SIZE)
                for j in range(s.n_planned)
            ]
        )

    def pack_x(self, controls: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`controls` / :meth:`states`."""
        x = np.zeros(self.n_x)
        for j in range(self.structure.n_planned):
            x[slice(*self.x_groups[f"controls[{j}]"])] = np.ravel(controls[j])
            x[slice(*self.x_groups[f"states[{j}]"])] = np.ravel(states[j])
        return x

    def positions(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """(H+1, N, 2) UAV positions at plan nodes 0..H: node 0 from s0 in p, nodes 1..H
        from the shooting states in x, and the other UAVs' from ``plans`` in p in the
        shared-plan frame (read off the layout; :attr:`node_positions` is the same as a
        CasADi function of (x, p))."""
        s = self.structure
        a, b = self.p_groups["s0"]
        s0 = np.asarray(p[a:b], float).reshape(s.n_uavs, STATE_SIZE)
        planned = self.states(x)[:, :, :2]
        if "plans" in self.p_groups:
            a, b = self.p_groups["plans"]
            n_fixed = s.n_uavs - s.n_planned
            others = np.asarray(p[a:b], float).reshape(n_fixed, s.horizon, STATE_SIZE)
            planned = np.concatenate([planned, others[:, :, :2]])
        return np.concatenate([s0[None, :, :2], planned.transpose(1, 0, 2)])

    # ----- parameters --------------------------------------------------------------------
    def pack_params(self, inputs: PlanInputs, comm: CommParams) -> np.ndarray:
        """The parameter vector p for one solve (layout in :attr:`p_groups`): the inputs'
        part (packed once per inputs object, the searches pack many comms on one) and the
        comm part."""
        packed, fixed = self._packed_inputs(inputs)
        p = packed.copy()
        s = self.structure
        values = {
            # w_k[g, lag] at k N (L + 1) + lag N + g (comm_weight_index)
            "comm_w": comm.weights.transpose(0, 2, 1).reshape(s.horizon, -1).T,
            "link_use": comm.link_use.T,
            "no_path": comm.no_path,
        }
        if "fixed_links" in self.p_groups:
            n = _fixed_pairs(s.n_uavs, s.n_planned)[2]
            values["fixed_links"] = np.sum(comm.link_use[:, n] * fixed, axis=1)
        for name, value in values.items():
            a, b = self.p_groups[name]
            p[a:b] = np.ravel(value, order="F")
        return p

    def _packed_inputs(self, inputs: PlanInputs) -> tuple[np.ndarray, np.ndarray | None]:
        """p's inputs part and the fixed links' lengths of ``inputs`` (packed once per inputs
        object)."""
        if self._inputs_packed is None or self._inputs_packed[0] is not inputs:
            packed = self._pack_inputs(inputs)
            fixed = self._fixed_lengths(packed) if "fixed_links" in self.p_groups else None
            self._inputs_packed = (inputs, packed, fixed)
        return self._inputs_packed[1], self._inputs_packed[2]

    def comm_weight_index(self, k: int, g: int, lag: int) -> int:
        """Where w_k[g, lag] (a message from UAV g's observation ``lag`` steps old at plan step
        k) sits in p's ``comm_w`` group, as :meth:`pack_params` writes it."""
        s = self.structure
        return (k * (s.history + 1) + lag) * s.n_uavs + g

    def message_comm_costs(
        self,
        inputs: PlanInputs,
        positions: np.ndarray,
        k: int,
        paths: Sequence[list[int] | None],
    ) -> np.ndarray:
        """(len(paths),) :meth:`comm_costs`' term of plan step k when that step's one
        decision is a message over each relay path (a node path from the agent; None: no
        path), at the planned ``positions`` (:meth:`positions`): beta alpha (D_k + no_path_k
        no_path_cost), D_k summed in :meth:`comm_costs`' order, so the numbers are those of
        encoding each message and packing p (:func:`encode_comm`, :meth:`pack_params`)."""
        s, sc = self.structure, self.scenario
        packed, fixed = self._packed_inputs(inputs)
        beta = packed[slice(*self.p_groups["beta"])][0]
        index = pair_index(s.n_uavs)
        links = [
            [] if path is None else sorted((index[link], link) for link in path_links(path))
            for path in paths
        ]
        lengths = np.zeros(len(paths))
        if fixed is not None:  # the links between two other UAVs, as pack_params sums them
            n = _fixed_pairs(s.n_uavs, s.n_planned)[2]
            use = np.zeros((len(paths), len(n)))
            for row, used in enumerate(links):
                use[row, np.searchsorted(n, [i for i, (a, _) in used if a >= s.n_planned])] = 1.0
            lengths = np.sum(use * fixed[k], axis=1)
        summed = self._summed_links(positions, k)
        length_of = {}
        if summed is not None:
            length_of = dict(zip(summed[0].tolist(), summed[1].tolist(), strict=True))
        out = np.zeros(len(paths))
        for row, used in enumerate(links):
            length = lengths[row]
            for i, _ in used:  # the used links in pair order, as comm_costs adds them
                if i in length_of:
                    length += length_of[i]
            no_path = 1.0 if paths[row] is None else 0.0
            out[row] = beta * sc.alpha * (length + no_path * sc.no_path_cost)
        return out

    def _fixed_lengths(self, p: np.ndarray) -> np.ndarray:
        """(H, pairs) the shared-plan frame's :func:`link_length` of every link between two
        other UAVs at nodes 0..H-1, at their planned positions (in p): what each step's used
        relay links of theirs add to the message's length (``fixed_links``)."""
        s = self.structure
        positions = self.positions(np.zeros(self.n_x), p)  # the others' nodes from p
        a, b, _ = _fixed_pairs(s.n_uavs, s.n_planned)
        return _pair_lengths(positions, slice(0, s.horizon), a, b)

    def _summed_links(self, positions: np.ndarray, nodes) -> tuple[np.ndarray, np.ndarray] | None:
        """(pair indices, :func:`link_length` at ``nodes`` of ``positions``) of the links whose
        lengths the NLP's comm term sums itself: those with a planned UAV (every pair where
        no ``fixed_links`` are summed outside the graph), in pair order; None when none."""
        s = self.structure
        outside = "fixed_links" in self.p_groups
        pairs = _comm_pairs(s.n_uavs, s.n_planned if outside else s.n_uavs)
        if pairs is None:
            return None
        n, a, b = pairs
        return n, _pair_lengths(positions, nodes, a, b)

    def comm_costs(
        self, x: np.ndarray, p: np.ndarray, positions: np.ndarray | None = None
    ) -> np.ndarray:
        """(H,) the comm term of each stage cost at plan x, in numpy: beta alpha (D_k +
        no_path_k no_path_cost), D_k the fixed links plus the sum of :func:`link_length`
        over the used links with a planned UAV at node k, in the NLP's order (the
        ``cost_terms`` comm output without the belief). ``positions``: :meth:`positions` of
        (x, p) when the caller has them (they do not depend on p's comm part)."""
        s, sc = self.structure, self.scenario
        pos = self.positions(x, p) if positions is None else positions
        group = {name: p[slice(*self.p_groups[name])] for name in ("link_use", "no_path", "beta")}
        use = group["link_use"].reshape((s.n_pairs, s.horizon), order="F")
        fixed = p[slice(*self.p_groups["fixed_links"])] if "fixed_links" in self.p_groups else None
        summed = self._summed_links(pos, slice(0, s.horizon))
        terms = [[]] * s.horizon
        if summed is not None:
            n, lengths = summed  # (pairs,), (H, pairs)
            terms = (use[n].T * lengths).tolist()
        out = np.zeros(s.horizon)
        for k, row in enumerate(terms):
            length = fixed[k] if fixed is not None else 0.0
            for term in row:  # added one by one, as the NLP's expression is
                length += term
            out[k] = group["beta"][0] * sc.alpha * (length + group["no_path"][k] * sc.no_path_cost)
        return out

    def _pack_inputs(self, inputs: PlanInputs) -> np.ndarray:
        """p with every group but the comm ones filled from ``inputs`` (those left 0)."""
        s = self.structure
        values = {
            "s0": np.asarray(inputs.uav_states, float).T,
            "xi0": np.asarray(inputs.track_means, float).T,
            "P0": np.stack([np.asarray(P, float) for P in inputs.track_covs], axis=-1),
            "hist_pos": np.asarray(inputs.uav_history, float).reshape(s.history * s.n_uavs, 2).T,
            "hist_xi": np.asarray(inputs.track_history, float)
            .reshape(s.history * s.n_targets, 2)
            .T,
            "sense": np.asarray(inputs.sense, float),
            "beta": np.array([inputs.beta]),
            "sides": np.ones(s.n_uavs)
            if inputs.backup_sides is None
            else np.asarray(inputs.backup_sides, float),
            "obstacles": np.asarray(
                inputs.obstacle_states if s.n_obstacles else np.zeros((0, 4)), float
            ).T,
            "obstacle_sides": np.ones(s.n_obstacles)
            if inputs.obstacle_sides is None
            else np.asarray(inputs.obstacle_sides, float),
            "keep": np.array([inputs.booked_share]),
            "plans": None
            if inputs.other_plans is None
            else np.asarray(inputs.other_plans, float).reshape(-1, STATE_SIZE).T,
        }
        p = np.zeros(self.n_p)
        for name, (a, b) in self.p_groups.items():
            if name == "plans" and values[name] is None:
                raise ValueError("a shared-plan problem needs PlanInputs.other_plans")
            if name in values:
                p[a:b] = np.ravel(values[name], order="F")
        if "fixed_ectg" in self.p_groups:
            a, b = self.p_groups["fixed_ectg"]
            p[a:b] = self._fixed_ectg(p)
        return p

    def _fixed_ectg(self, p: np.ndarray) -> np.ndarray:
        """(M,) the shared-plan frame's :func:`travel_inverse_sum` per target over the UAVs
        flying broadcast plans, at node H: their planned positions (in p) against the target's
        nominal position F^H xi0 (``fixed_ectg``, the cost-to-go's soft minimum of them)."""
        s, sc = self.structure, self.scenario
        a, b = self.p_groups["xi0"]
        xi = np.asarray(p[a:b], float).reshape(s.n_targets, 4).T
        F, _ = cv_model(sc.T, sc.q_tilde)
        for _ in range(s.horizon):
            xi = F @ xi
        ends = self.positions(np.zeros(self.n_x), p)[s.horizon, s.n_planned :]
        return travel_inverse_sum(xi[0:2], list(ends), sc.v_max, sc.T)

    @property
    def n_p(self) -> int:
        return max(b for _, b in self.p_groups.values())

    # ----- solving -----------------------------------------------------------------------
    def solve(self, p: np.ndarray, x0: np.ndarray, warm: WarmStart | None = None) -> SolveResult:
        """Solve with IPOPT from plan ``x0``, or, given ``warm`` (a neighbour's solution)
        and ``solver.warm_start`` on, from that primal-dual point with a small barrier
        parameter (WARM_START_OPTIONS); never raises on solver failure."""
        start = time.perf_counter()
        bounds = {"lbx": self.lbx, "ubx": self.ubx, "lbg": self.lbg, "ubg": self.ubg}
        if warm is not None and self.warm_solver is not None:
            solver = self.warm_solver
            args = {"x0": warm.x, "lam_x0": warm.lam_x, "lam_g0": warm.lam_g}
        else:
            solver, args = self.solver, {"x0": self.nlp_x0(x0, p)}
        try:
            sol = solver(p=p, **args, **bounds)
            stats = solver.stats()
            x_nlp = np.asarray(sol["x"]).ravel()
            x, f = x_nlp[: self.n_x], float(sol["f"])
            status = str(stats.get("return_status", "unknown"))
            iters = int(stats.get("iter_count", -1))
            converged = status in SUCCESS_STATUSES or (
                status == TINY_STEP_STATUS and self.violation(sol) <= FEASIBLE_TOL
            )
        except RuntimeError as exc:  # evaluation errors (NaN/Inf) surface as RuntimeError
            x, f, status, iters = np.asarray(x0, float), float("nan"), f"error: {exc}", -1
            converged = False
        ok = bool(converged and np.all(np.isfinite(x)) and np.isfinite(f))
        point = None
        if ok:
            lam = (np.asarray(sol[k]).ravel() for k in ("lam_x", "lam_g"))
            point = WarmStart(x_nlp, *lam)
        return SolveResult(x, f, status, ok, iters, time.perf_counter() - start, point)

    def violation(self, sol: dict) -> float:
        """Largest bound or constraint violation of an IPOPT solution (``sol`` its output)."""
        x, g = np.asarray(sol["x"]).ravel(), np.asarray(sol["g"]).ravel()
        over = [self.lbx - x, x - self.ubx, self.lbg - g, g - self.ubg]
        return float(max(0.0, *(np.max(v, initial=0.0) for v in over)))

    def nlp_x0(self, x0: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The NLP's start for plan x0: x0 itself, or with the lifted variables where x0 puts
        them and the least separation slacks that x0 needs (so the start is exactly as
        feasible as x0)."""
        x0 = np.asarray(x0, float)
        if not self.n_lifted and not self.n_slack:
            return x0
        z = np.asarray(self.lifted_value(x0, p)).ravel() if self.n_lifted else np.zeros(0)
        return np.concatenate([x0, z, self.separation_slack(x0, p) / SLACK_SCALE])

    # ----- minimum separation ------------------------------------------------------------
    def separation_values(self, x: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
        """SEPARATION_OUTPUTS at plan x, one entry per row of
        :func:`~nbo_casadi.separation.separation_rows`: the disks' margin [m], the row's
        weight w, its least slack sigma (0: kept)."""
        out = self.separation_fn(x, p)
        return {k: np.asarray(v).ravel() for k, v in zip(SEPARATION_OUTPUTS, out, strict=True)}

    def separation_slack(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The least slack sigma of every separation row at plan x (all 0 when it keeps
        them)."""
        if not self.n_slack:
            return np.zeros(0)
        return self.separation_values(x, p)["least_slack"]

    def separation_penalty(self, x: np.ndarray, p: np.ndarray) -> float:
        """rho sum sigma at plan x: what the NLP objective adds for its separation shortfall."""
        return SEPARATION_PENALTY * float(np.sum(self.separation_slack(x, p)))

    def min_distance(self, x: np.ndarray, p: np.ndarray) -> float | None:
        """The least planned distance [m] between a booked UAV (``sense``) and any other
        planned UAV, from now to the end of the plan (between the nodes too: straight
        flight); None if the separation is off or the plan has one UAV."""
        N = self.structure.n_uavs
        if not self.n_slack or N < 2:
            return None
        a, b = self.p_groups["sense"]
        sense = np.asarray(p[a:b]) > 0
        pos = self.positions(x, p)  # (H+1, N, 2)
        pairs = [(i, j) for i in range(N) for j in range(i + 1, N) if sense[i] or sense[j]]
        if not pairs:
            return None
        i, j = np.array(pairs).T
        r = pos[:, i] - pos[:, j]  # (H+1, pairs, 2)
        return float(np.min(np.linalg.norm(closest_point(r[:-1], r[1:]), axis=-1)))

    def separation_shortfall(self, x: np.ndarray, p: np.ndarray) -> float | None:
        """By how much plan x misses its separation rows [m]: the largest -margin of a
        weighted row (0 when all are kept); None if off."""
        if not self.n_slack:
            return None
        v = self.separation_values(x, p)
        return float(max(0.0, np.max(-v["margin"] * (v["weight"] > 0), initial=0.0)))

    def terms(self, x: np.ndarray, p: np.ndarray) -> CostTerms:
        """The cost terms at decision x and parameters p."""
        trace, comm, ectg = self.cost_terms(x, p)
        return CostTerms(
            np.asarray(trace),
            np.asarray(comm).ravel(),
            np.asarray(ectg).ravel(),
            self.separation_penalty(x, p),
        )

    def objective(self, x: np.ndarray, p: np.ndarray) -> float:
        return self.terms(x, p).total

    # ----- initial guesses ---------------------------------------------------------------
    def rollout(self, uav_states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Decision vector whose states follow ``controls`` from ``uav_states`` (clipped law);
        the planned UAVs' (the first of ``uav_states`` in the shared-plan frame)."""
        sc = self.scenario
        n = self.structure.n_planned
        controls = np.clip(controls, [-sc.f_max, -sc.phi_max], [sc.f_max, sc.phi_max])
        states = np.zeros((n, self.structure.horizon, STATE_SIZE))
        for j, s in enumerate(np.asarray(uav_states, float)[:n]):
            for k in range(self.structure.horizon):
                s = uav_step_clipped(s, controls[j, k], sc.T, sc.g, sc.v_min, sc.v_max)
                states[j, k] = s
        return self.pack_x(controls, states)

    def initial_guess(self, uav_states: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        """Warm start: the previous plan shifted by one step (last control repeated), or level
        flight when there is none."""
        s = self.structure
        if previous is None:
            controls = np.zeros((s.n_planned, s.horizon, CONTROL_SIZE))
        else:
            old = self.controls(previous)
            controls = np.concatenate([old[:, 1:], old[:, -1:]], axis=1)
        return self.rollout(uav_states, controls)


@functools.lru_cache(maxsize=8)
def _comm_pairs(n_uavs: int, n_planned: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(pair index, a, b) of the UAV pairs a < b with a planned UAV (all pairs when every UAV
    is planned), in pair order; None when there is none."""
    rows = [(n, a, b) for n, (a, b) in enumerate(pair_index(n_uavs)) if min(a, b) < n_planned]
    return tuple(np.array(v, int) for v in zip(*rows, strict=True)) if rows else None


@functools.lru_cache(maxsize=8)
def _fixed_pairs(n_uavs: int, n_planned: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, pair index) of the UAV pairs a < b of which neither is planned."""
    rows = [(a, b, n) for (a, b), n in pair_index(n_uavs).items() if a >= n_planned]
    return tuple(np.array(v, int) for v in zip(*rows, strict=True))


def _pair_lengths(positions: np.ndarray, nodes, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`link_length` of the links between UAVs a[i] and b[i] at ``nodes`` (an index or
    a slice) of ``positions`` (H+1, N, 2): (pairs,) or (nodes, pairs)."""
    d = positions[nodes, a] - positions[nodes, b]
    return link_length(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])


def link_length(d2):
    """The NLP's link length from d^2: exactly d for d >= eps, (d^2 + eps^2) / (2 eps) below.

    The plain sqrt has no derivative at d = 0, and with a high beta the optimum brings two
    UAVs together: IPOPT then oscillated to max_iter (55 of 64 candidates on two_uav, beta 50,
    step 12). The quadratic matches value and slope at d = eps (C1), so the cost is exact
    wherever UAVs are at least eps = 1 m apart.
    """
    eps2 = LINK_EPS**2
    if isinstance(d2, np.ndarray):  # numbers: the same law
        return np.where(d2 >= eps2, np.sqrt(np.maximum(d2, eps2)), (d2 + eps2) / (2 * LINK_EPS))
    return ca.if_else(d2 >= eps2, ca.sqrt(ca.fmax(d2, eps2)), (d2 + eps2) / (2 * LINK_EPS))


def one_solver_thread() -> None:
    """Run IPOPT's linear algebra (MUMPS under OpenMP) on one thread, unless the user set
    ``OMP_NUM_THREADS``: on the NLPs here extra threads cost CPU without saving wall time
    (docs/performance.md), and Monte Carlo workers already fill the cores. Takes effect for
    the solvers created after it, so every build calls it first."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _build(scenario: Scenario, structure: ProblemStructure) -> NBOProblem:
    one_solver_thread()
    sc, st = scenario, structure
    N, M, H, L = st.n_uavs, st.n_targets, st.horizon, st.history
    n_planned = st.n_planned
    F, Q = cv_model(sc.T, sc.q_tilde)

    def R(target_xy, uav_xy):
        return measurement_covariance(
            target_xy, uav_xy, sc.altitude, sc.range_std_frac, sc.bearing_std
        )

    gamma = gate_threshold(sc.gate_probability)

    def booked_share_of(Pm, Rm, target_xy, uav_xy):
        """The share of an update the plan books: Pd at the planned geometry, or with clutter
        the PDA information reduction q2 (1: the sensing-unaware plan, or a sensor that
        always detects: the same graph as without the sensing keys)."""
        if not booked_sensing(sc):
            return 1.0
        pd = detection_probability(
            target_xy, uav_xy, sc.detection_probability, sc.max_range, sc.range_falloff
        )
        if sc.clutter_rate == 0:
            return pd
        n = clutter_in_gate(Pm[0:2, 0:2] + Rm, sc.clutter_rate, sc.max_range, gamma)
        return information_reduction(pd, sc.gate_probability, n)

    # decision variables, grouped per UAV
    U = [ca.SX.sym(f"u{j}", CONTROL_SIZE, H) for j in range(n_planned)]
    X = [ca.SX.sym(f"s{j}", STATE_SIZE, H) for j in range(n_planned)]
    x_parts = [(f"controls[{j}]", U[j]) for j in range(n_planned)] + [
        (f"states[{j}]", X[j]) for j in range(n_planned)
    ]
    x = ca.vertcat(*[ca.vec(v) for _, v in x_parts])
    # parameters
    P = {
        "s0": ca.SX.sym("s0", STATE_SIZE, N),
        "xi0": ca.SX.sym("xi0", 4, M),
        "P0": ca.SX.sym("P0", 16, M),
        "hist_pos": ca.SX.sym("hist_pos", 2, N * L),
        "hist_xi": ca.SX.sym("hist_xi", 2, M * L),
        "sense": ca.SX.sym("sense", N),
        "comm_w": ca.SX.sym("comm_w", N * (L + 1), H),
        "link_use": ca.SX.sym("link_use", st.n_pairs, H),
        "no_path": ca.SX.sym("no_path", H),
        "beta": ca.SX.sym("beta"),
    }
    n_fixed = N - n_planned  # UAVs flying their broadcast plans (the shared-plan frame)
    if st.shared_plans and n_fixed > 0:  # their broadcast plans: states at nodes 1..H
        P["plans"] = ca.SX.sym("plans", STATE_SIZE, n_fixed * H)
    if st.shared_plans and n_fixed > 1:  # each step's length of the relay links between them
        P["fixed_links"] = ca.SX.sym("fixed_links", H)
    if sc.min_separation > 0:
        P["sides"] = ca.SX.sym("sides", N)
        if st.n_obstacles:
            P["obstacles"] = ca.SX.sym("obstacles", STATE_SIZE, st.n_obstacles)
            P["obstacle_sides"] = ca.SX.sym("obstacle_sides", st.n_obstacles)

    def state(j, n):  # UAV j at plan node n >= 0
        if n == 0:
            return P["s0"][:, j]
        if j >= n_planned:  # shared-plan frame: another UAV's broadcast plan
            return P["plans"][:, (j - n_planned) * H + n - 1]
        return X[j][:, n - 1]

    def pos(j, n):  # UAV j position at node n; n < 0 is known history
        return P["hist_pos"][:, (L + n) * N + j] if n < 0 else state(j, n)[0:2]

    # multiple-shooting defects: X_j[:, k] = f(state(j, k), U_j[:, k])
    defects = [
        X[j][:, k] - uav_step(state(j, k), U[j][:, k], sc.T, sc.g)
        for j in range(n_planned)
        for k in range(H)
    ]

    # nominal belief and trace terms; ``lift`` marks the points where the lifted formulation
    # (module docstring) makes the intermediate a decision variable
    weights = [ca.reshape(P["comm_w"][:, k], N, L + 1) for k in range(H)]  # w[g, lag]

    # a message sent at plan step k arrives at node k + 1 + d; the delay-aware belief books
    # (1 - p) of it there (the parameter "keep"), or, arriving after the horizon, in the
    # covariance the cost-to-go starts from; the unaware one books all of it at k + 1
    delay = sc.booking_delay
    if sc.booked_share < 1.0:
        P["keep"] = ca.SX.sym("keep")
    booked_in_stages = max(H - delay, 0)  # messages of plan steps 0 .. this - 1
    # the shared-plan frame's cost-to-go: the soft minimum's inner sum over the UAVs flying
    # broadcast plans is a parameter per target (PlanInputs -> "fixed_ectg", M N of them)
    if _mapped(sc, st) and n_fixed > 0 and sc.ectg == "team":
        P["fixed_ectg"] = ca.SX.sym("fixed_ectg", M)

    sensors = [0] if st.own_sensor_only else list(range(N))  # the booked sensors

    def target_terms(
        xi0, P0, hist_xy, sensor_xy, sense, sel_pos, weights, keep, ends, counted, lift, m,
        fixed_inverse=0, first=0, P_first=None, states=None,
    ):  # fmt: skip
        """One target's stage traces Tr P+_{m,k+1} (k = first..H-1) and cost-to-go:
        ``hist_xy(n)`` its filtered position at history step n < 0, ``sensor_xy(j, n)``
        booked sensor j's position at node n, ``sel_pos`` each step's message-sender
        position, ``ends`` the UAVs counted by the cost-to-go at node H (and
        ``fixed_inverse`` the soft minimum's inner sum of those counted as parameters,
        :func:`travel_steps`). From stage ``first`` > 0 the recursion starts at
        ``P_first``, the covariance after stage first - 1; ``states``, when given, receives
        the covariance after each stage."""
        xi = [xi0]
        for _ in range(H):
            xi.append(ca.mtimes(F, xi[-1]))

        def target_xy(n):
            return hist_xy(n) if n < 0 else xi[n][0:2]

        def message(Pm, sent, name):
            """(1 - p) of the update by the message of plan step ``sent``."""
            w = weights[sent]
            booked = ca.sum1(ca.sum2(w))
            if keep is not None:
                booked = keep * booked
            sel_tgt = sum(ca.sum1(w[:, lag]) * target_xy(sent - lag) for lag in range(L + 1))
            Rm = R(sel_tgt, sel_pos[sent])
            booked = booked * booked_share_of(Pm, Rm, sel_tgt, sel_pos[sent])
            return lift(covariance_update(Pm, Rm, booked), name)

        # every covariance is rebuilt from its upper triangle: the lower entries would
        # repeat the upper ones' arithmetic in the graph and in its derivatives
        Pm = _symmetric(ca.reshape(P0, 4, 4)) if P_first is None else P_first
        traces = []
        for k in range(first, H):
            Pm = _symmetric(ca.mtimes([F, Pm, F.T]) + Q)
            for j in sensors:
                at = (target_xy(k + 1), sensor_xy(j, k + 1))
                Rm = R(*at)
                Pm = covariance_update(Pm, Rm, sense[j] * booked_share_of(Pm, Rm, *at))
                Pm = lift(Pm, f"P[{m}].sensor{j}[{k}]")
            sent = k - delay  # the plan step whose message arrives at node k + 1
            if sent >= 0:
                Pm = message(Pm, sent, f"P[{m}].message[{sent}]")
            traces.append(ca.trace(Pm))
            if states is not None:
                states.append(Pm)
        ectg = 0
        if sc.ectg != "none":  # what the end of the horizon leaves behind
            for sent in range(booked_in_stages, H):  # arriving after the horizon
                Pm = message(Pm, sent, f"P[{m}].late_message[{sent}]")
            ectg = travel_ectg(
                Pm, xi[H][0:2], ends, sc.v_max, sc.T, sc.q_tilde, sc.ectg_weight, counted,
                fixed_inverse,
            )  # fmt: skip
        return traces, ectg

    n_sel = H if sc.ectg != "none" else booked_in_stages  # plan steps whose message is booked
    keep = P.get("keep")
    ends = [pos(j, H) for j in range(N)]
    counted = P["sense"] if sc.ectg == "own" else None
    if sc.ectg == "own" and st.own_sensor_only:
        ends, counted = ends[:1], None  # the agent frame books UAV 0 alone

    def message_positions(lift, senders=range(N)):
        sel_pos = []
        for k, w in enumerate(weights[:n_sel]):
            pos_k = sum(w[g, lag] * pos(g, k - lag) for g in senders for lag in range(L + 1))
            if not len(senders):  # one UAV: no message to book
                pos_k = ca.SX.zeros(2, 1)
            sel_pos.append(lift(pos_k, f"msg_pos[{k}]"))
        return sel_pos

    def belief(lift):
        traces = ca.SX.zeros(M, H)
        ectg = ca.SX.zeros(M, 1)
        sel_pos = message_positions(lift)
        for m in range(M):

            def hist_xy(n, m=m):
                return P["hist_xi"][:, (L + n) * M + m]

            t, e = target_terms(
                P["xi0"][:, m], P["P0"][:, m], hist_xy, pos, P["sense"], sel_pos, weights,
                keep, ends, counted, lift, m,
            )  # fmt: skip
            for k in range(H):
                traces[m, k] = t[k]
            if sc.ectg != "none":
                ectg[m] = e
        return traces, ectg

    def mapped_belief():
        """:func:`belief` with one target's recursion a CasADi function, mapped over the M
        targets and called once: its code and its derivatives' are generated once, not M
        times (the shared-plan frame; booked sensor: UAV 0 alone)."""

        def symmetric(value, name):
            return _unvech(_vech(value), value.shape)

        # the cost-to-go's other UAVs: the planned ones (planner.neighbours) at node H are
        # inputs of the block; those flying broadcast plans enter as one parameter sum
        fixed_inverse = "fixed_ectg" in P
        others = [] if sc.ectg == "none" else ends[1:n_planned] if fixed_inverse else ends[1:]
        b = {
            "xi0": ca.SX.sym("xi0", 4),
            "P0": ca.SX.sym("P0", 16),
            "hist": ca.SX.sym("hist", 2, L),
            "own": ca.SX.sym("own", 2, H),
            "sense": ca.SX.sym("sense", 1),
            "sel": ca.SX.sym("sel", 2, n_sel),
            "w": ca.SX.sym("w", L + 1, H),  # each step's booked weight per lag
            "keep": ca.SX.sym("keep", 1 if keep is not None else 0),
            "ends": ca.SX.sym("ends", 2, len(others)),  # the other UAVs' at node H
            "fixed": ca.SX.sym("fixed", 1 if fixed_inverse else 0),
        }

        def terms(**start):
            return target_terms(
                b["xi0"], b["P0"], lambda n: b["hist"][:, L + n],
                lambda j, n: b["own"][:, n - 1], b["sense"], [b["sel"][:, k] for k in range(n_sel)],
                [ca.reshape(b["w"][:, k], 1, L + 1) for k in range(H)],
                b["keep"] if keep is not None else None,
                [b["own"][:, H - 1]] + [b["ends"][:, j] for j in range(len(others))],
                None if counted is None else [b["sense"]],
                symmetric, 0, b["fixed"] if fixed_inverse else 0, **start,
            )  # fmt: skip

        def with_ectg(traces, e):
            return ca.sum1(ca.vertcat(*traces)) + (e if sc.ectg != "none" else 0)

        states: list[ca.SX] = []
        t, e = terms(states=states)
        # the comm search's suffixes (target_block.message_scoring): the covariance after
        # each stage but the last, and for k = 1..H-1 the cost from stage k on, from the one
        # after stage k - 1
        start = ca.SX.sym("P_start", 10)
        # (kept as calls like the block: a loop over one target's code runs faster than
        # M inlined copies of it)
        prefix = ca.Function(
            "nbo_target_prefix",
            list(b.values()),
            [ca.horzcat(*map(_vech, states[:-1]))],
            {"never_inline": True},
        )
        suffixes = [
            ca.Function(
                f"nbo_target_suffix_{k}",
                [*b.values(), start],
                [with_ectg(*terms(first=k, P_first=_unvech(start, (4, 4))))],
                {"never_inline": True},
            )
            for k in range(1, H)
        ]
        block = ca.Function(
            "nbo_target", list(b.values()), [ca.vertcat(*t), e], list(b), ["trace", "ectg"],
            {"never_inline": True},
        )  # fmt: skip
        mapped = block.map("nbo_targets", "serial", M, [], [], {"never_inline": True})
        # the agent (UAV 0) sends, never receives, its own messages: the senders' positions
        # are the other UAVs' (parameters, or with planner.neighbours the planned
        # neighbours' nodes), inputs of the block like its own path
        sel_pos = message_positions(symmetric, senders=range(1, N))
        hist = ca.horzcat(*[P["hist_xi"][:, c * M + m] for m in range(M) for c in range(L)])
        args = [
            P["xi0"], P["P0"], hist if L else ca.SX(2, 0),
            ca.horzcat(*[pos(0, n) for n in range(1, H + 1)]), P["sense"][0],
            ca.horzcat(*sel_pos) if sel_pos else ca.SX(2, 0),
            ca.horzcat(*[ca.sum1(w).T for w in weights]),
            keep if keep is not None else ca.SX(0, 1),
            ca.horzcat(*others) if others else ca.SX(2, 0),
            P["fixed_ectg"].T if fixed_inverse else ca.SX(0, 1),
        ]  # fmt: skip
        messages = (list(b).index("sel"), list(b).index("w"))
        targets.append(
            TargetBlock(
                list(b.values()), b["own"], with_ectg(t, e), args, M, mapped, messages, prefix,
                tuple(suffixes),
            )
        )  # fmt: skip
        trace, ectg = mapped(*args)
        return trace.T, ectg.T

    nested_at: list[ca.SX] = []  # each lift point's value as a function of (x, p)

    def at(value, name):  # the nested formulation: the value itself, symmetric
        nested_at.append(_vech(value))
        return _unvech(nested_at[-1], value.shape)

    mapped = _mapped(sc, st)
    targets: list[TargetBlock] = []  # the mapped block, for its split derivatives
    # nested: the cost as a function of (x, p)
    traces, ectg = mapped_belief() if mapped else belief(at)
    lifted_vars: list[ca.SX] = []  # z, one block per lift point
    lifted_at: list[ca.SX] = []  # its defining value in terms of x, p and earlier blocks

    def lift(value, name):
        lifted_at.append(_vech(value))
        lifted_vars.append(ca.SX.sym(name, lifted_at[-1].numel()))
        return _unvech(lifted_vars[-1], value.shape)

    lifted = _lifted(sc, st)
    nlp_traces, nlp_ectg = belief(lift) if lifted else (traces, ectg)
    # solver.formulation mapped (and auto's joint plan), with senders among the planned
    # UAVs: each step's message-sender position, a weighted sum of planned positions, is
    # lifted, so that every input of the block the NLP calls is a selection of its variables
    # (the split derivatives' condition) and its Hessian stays the block's size
    nlp_block = targets[0] if targets else None
    if nlp_block is not None and (sc.solver_formulation == "mapped" or _joint_mapped(st)):
        at_sel = nlp_block.messages[0]
        sel = nlp_block.args[at_sel]
        if sel.numel() and ca.depends_on(sel, x):
            args = list(nlp_block.args)
            args[at_sel] = ca.horzcat(
                *[lift(sel[:, k], f"msg_pos[{k}]") for k in range(sel.shape[1])]
            )
            nlp_block = dc_replace(nlp_block, args=args)
            trace_t, ectg_t = nlp_block.mapped(*args)
            nlp_traces, nlp_ectg = trace_t.T, ectg_t.T

    # communication cost along the fixed relay path, and link-length constraints
    pairs = list(pair_index(N))
    comm = ca.SX.zeros(1, H)
    links = []
    # the shared-plan frame: the relay links between two other UAVs have lengths fixed by
    # their plans, summed outside the graph (PlanInputs -> "fixed_links"; N^2 of them)
    fixed_links = "fixed_links" in P
    for k in range(H):
        length = P["fixed_links"][k] if fixed_links else 0
        for n, (a, b) in enumerate(pairs):
            if fixed_links and min(a, b) >= n_planned:
                continue
            d2 = ca.sumsqr(pos(a, k) - pos(b, k))
            length += P["link_use"][n, k] * link_length(d2)
            if k >= 1 and min(a, b) < n_planned:  # a link of two fixed plans is no row
                links.append(P["link_use"][n, k] * (d2 / sc.comm_range**2 - 1.0))
        comm[0, k] = P["beta"] * sc.alpha * (length + P["no_path"][k] * sc.no_path_cost)

    sep = separation_block(sc, st, state, P)

    p = ca.vertcat(*[ca.vec(v) for v in P.values()])
    f = ca.sum2(ca.sum1(traces)) + ca.sum2(comm)
    if sc.ectg != "none":
        f += ca.sum1(ectg)
    # the NLP: nested, or with the lifted variables z and their defining equalities
    z, z_value = ca.SX(0, 1), ca.SX(0, 1)  # unless lifted (or the mapped plan's senders)
    if lifted_vars:
        z, z_value = ca.vertcat(*lifted_vars), ca.vertcat(*(nested_at if lifted else lifted_at))
    lifted_defects = [v - value for v, value in zip(lifted_vars, lifted_at, strict=True)]
    f_nlp = ca.sum2(ca.sum1(nlp_traces)) + ca.sum2(comm) + sep.penalty
    if sc.ectg != "none":
        f_nlp += ca.sum1(nlp_ectg)
    g = ca.vertcat(*defects, *links, *lifted_defects, sep.rows)

    def groups(parts):
        out, start = {}, 0
        for name, v in parts:
            out[name] = (start, start + v.numel())
            start += v.numel()
        return out

    x_groups = groups(
        x_parts
        + ([("lifted", z)] if z.numel() else [])
        + ([("separation_slack", sep.slack)] if sep.slack.numel() else [])
    )
    p_groups = groups(P.items())
    n_dyn, n_links = STATE_SIZE * n_planned * H, len(links)
    g_groups = {"dynamics": (0, n_dyn), "link_length": (n_dyn, n_dyn + n_links)}
    if z.numel():
        g_groups["lifted"] = (n_dyn + n_links, g.numel() - sep.rows.numel())
    if sep.rows.numel():
        g_groups["separation"] = (g.numel() - sep.rows.numel(), g.numel())

    n_all = x.numel() + z.numel() + sep.slack.numel()
    lbx, ubx = np.full(n_all, -np.inf), np.full(n_all, np.inf)
    for j in range(n_planned):
        a, b = x_groups[f"controls[{j}]"]
        lbx[a:b] = np.tile([-sc.f_max, -sc.phi_max], H)
        ubx[a:b] = np.tile([sc.f_max, sc.phi_max], H)
        a, b = x_groups[f"states[{j}]"]
        lbx[a + 2 : b : STATE_SIZE], ubx[a + 2 : b : STATE_SIZE] = sc.v_min, sc.v_max
    lbg = np.concatenate([np.zeros(n_dyn), np.full(n_links, -np.inf), np.zeros(z.numel())])
    ubg = np.zeros(g.numel())
    if sep.rows.numel():  # separation: rows >= 0, slacks >= 0
        a, b = g_groups["separation"]
        lbg, ubg[a:b] = np.concatenate([lbg, np.zeros(b - a)]), np.inf
        a, b = x_groups["separation_slack"]
        lbx[a:b], ubx[a:b] = 0.0, np.inf

    solver_opts = dict(sc.solver)
    options = {
        "ipopt.print_level": solver_opts["print_level"],
        "ipopt.max_iter": solver_opts["max_iter"],
        "ipopt.tol": solver_opts["tol"],
        "ipopt.acceptable_tol": solver_opts["acceptable_tol"],
        "ipopt.acceptable_iter": solver_opts["acceptable_iter"],
        "ipopt.hessian_approximation": solver_opts["hessian"],
        "ipopt.sb": "yes",
        "print_time": False,
        "error_on_fail": False,
        # the parameters' multipliers are never read; their gradient is not smooth where
        # two UAVs coincide (the separation rows' scale), so it is not computed, nor the
        # function that would (its code is a fifth of a large NLP's)
        "calc_lam_p": False,
        "no_nlp_grad": True,
    }
    # common subexpressions merged (e.g. R's off-diagonal entry, built twice): fewer
    # instructions in f, g and the derivatives IPOPT's oracle builds from them
    nlp = {"x": ca.vertcat(x, z, sep.slack), "p": p, "f": ca.cse(f_nlp), "g": ca.cse(g)}
    if targets:  # the shared-plan frame: the targets' derivatives from the block, mapped
        split = split_derivatives(nlp, ca.sum2(comm) + sep.penalty, nlp_block)
        if solver_opts["hessian"] != "exact":  # IPOPT's L-BFGS asks for no Hessian
            split.pop("hess_lag", None)
        options.update(split)
    if compile_enabled():  # the default: C code, compiled on first solve, cached on disk
        solver = LazySolver("nbo", nlp, options, compiled=True)
    else:
        solver = ca.nlpsol("nbo", "ipopt", nlp, options)
    warm_solver = None
    if solver_opts["warm_start"]:
        warm_solver = SolverVariant(solver, nlp, {**options, **WARM_START_OPTIONS})
    cost_terms = ca.Function(
        "nbo_cost_terms", [x, p], [traces, comm, ectg], ["x", "p"], ["trace", "comm", "ectg"]
    )
    objective = ca.Function("nbo_J", [x, p], [f], ["x", "p"], ["J"])
    lifted_value = ca.Function("nbo_lifted_value", [x, p], [z_value], ["x", "p"], ["z"])
    # the comm search's scoring of messages on a fixed trajectory
    scoring = message_scoring(x, p, P["comm_w"], targets[0]) if targets else None
    node_pos = ca.Function(
        "nbo_node_positions",
        [x, p],
        [ca.horzcat(*[pos(j, n) for n in range(H + 1) for j in range(N)])],
        ["x", "p"],
        ["positions"],
    )
    return NBOProblem(
        st,
        sc,
        solver,
        cost_terms,
        node_pos,
        x_groups,
        p_groups,
        g_groups,
        lbx,
        ubx,
        lbg,
        ubg,
        nlp,
        options,
        objective,
        lifted_value,
        ca.Function(
            "nbo_separation",
            [x, p],
            [sep.report[name] for name in SEPARATION_OUTPUTS],
            ["x", "p"],
            list(SEPARATION_OUTPUTS),
        )
        if sep.rows.numel()
        else None,
        warm_solver,
        scoring,
    )


def _lifted(scenario: Scenario, structure: ProblemStructure) -> bool:
    """Whether the NLP uses the lifted formulation (``solver.formulation``; ``auto``: lifted
    from LIFTED_FROM_SENSOR_PAIRS (UAV, target) pairs on: there the nested Hessian is above
    the 500 k instructions we compile (3 x 4, 6 x 2), while 2 x 4 and 4 x 2 still compile
    and solve faster nested). A plan of one UAV (the shared-plan frame, and a greedy plan of
    as many targets as would be lifted) and an agent's own joint plan of as many pairs are
    not lifted under ``auto``: their targets' recursions are one mapped block
    (:func:`_mapped`)."""
    choice = scenario.solver_formulation
    if choice == "mapped" and not structure.own_sensor_only:
        choice = "auto"  # a plan that books every sensor (the centralized reference)
    if choice == "auto":
        if structure.shared_plans or _one_uav_mapped(structure) or _joint_mapped(structure):
            return False
        return structure.n_uavs * structure.n_targets >= LIFTED_FROM_SENSOR_PAIRS
    return choice == "lifted"


def _joint_mapped(structure: ProblemStructure) -> bool:
    """An agent's own joint plan (the agent frame: every UAV planned, its sensor alone
    booked) of LIFTED_FROM_SENSOR_PAIRS (UAV, target) pairs or more, which ``auto`` maps as
    ``mapped`` does instead of lifting: the same NLP, cheaper to compile and to solve
    (docs/performance.md, "Joint plans of 16 UAVs")."""
    return (
        structure.own_sensor_only
        and not structure.shared_plans
        and structure.n_uavs * structure.n_targets >= LIFTED_FROM_SENSOR_PAIRS
    )


def _one_uav_mapped(structure: ProblemStructure) -> bool:
    """A plan of one UAV alone (greedy) with LIFTED_FROM_SENSOR_PAIRS targets or more, which
    ``auto`` would otherwise lift: above about 30 targets the lifted Hessian is past what we
    compile, where the mapped block's stays one target's size."""
    return structure.n_uavs == 1 and structure.n_targets >= LIFTED_FROM_SENSOR_PAIRS


def _mapped(scenario: Scenario, structure: ProblemStructure) -> bool:
    """Whether one target's belief recursion is a CasADi function mapped over the targets
    (the nested shared-plan frame, a nested one-UAV plan of many targets, and with
    ``solver.formulation: mapped`` every plan that books the agent's own sensor alone): the
    generated code then holds one block and its derivatives once, whatever M is, instead of
    M unrolled copies."""
    if scenario.solver_formulation == "mapped" and structure.own_sensor_only:
        return True
    if scenario.solver_formulation == "auto" and _joint_mapped(structure):
        return True
    one_uav = structure.shared_plans or _one_uav_mapped(structure)
    return one_uav and not _lifted(scenario, structure)


_VECH = [(i, j) for j in range(4) for i in range(j + 1)]  # upper triangle, column-major


def _vech(value: ca.SX) -> ca.SX:
    """The independent entries of a symmetric 4x4 matrix (or a vector, as it is)."""
    if value.shape == (4, 4):
        return ca.vertcat(*[value[i, j] for i, j in _VECH])
    return ca.vec(value)


def _symmetric(value: ca.SX) -> ca.SX:
    """A symmetric 4x4 matrix built from the upper triangle of ``value`` alone."""
    return _unvech(_vech(value), value.shape)


def _unvech(v: ca.SX, shape: tuple[int, int]) -> ca.SX:
    """Inverse of :func:`_vech`: the symmetric matrix (or vector) of lifted entries ``v``."""
    if shape != (4, 4):
        return ca.reshape(v, *shape)
    out = ca.SX(4, 4)
    for n, (i, j) in enumerate(_VECH):
        out[i, j] = v[n]
        out[j, i] = v[n]
    return out


@functools.lru_cache(maxsize=32)
def _cached_build(model_key: tuple, scenario: Scenario, structure: ProblemStructure):
    return _build(scenario, structure)


def build_problem(scenario: Scenario, structure: ProblemStructure) -> NBOProblem:
    """The NBO NLP for this model and structure, built once per process and reused.

    Parameters
    ----------
    scenario
        The model. Run-specific values (name, seed, steps, beta, the start states, the
        policy and search, ...) are stripped before the build, so that scenarios with the
        same model share one build.
    structure
        N, M, H, L, the frame and the obstacles.

    Returns
    -------
    NBOProblem
        The built problem: the same object for the same model and structure within a
        process (a cache of the last 32 builds).
    """
    model = _model_only(scenario, messages=structure.n_uavs > 1)
    return _cached_build(model.model_key(), model, structure)


def booked_sensing(scenario: Scenario) -> bool:
    """Whether the plan books updates at the expected detection probability: a sensor that
    misses (:attr:`Scenario.sensing`) and a sensing-aware planner."""
    return scenario.sensing and scenario.sensing_aware


def _model_only(scenario: Scenario, messages: bool = True) -> Scenario:
    """The scenario with only what the build depends on: run-specific fields stripped, so
    that every scenario with the same model (any seed, beta, states, wind and gusts) shares
    one build, and the network's delay and loss only where the plan can book a message
    (``messages``: a one-UAV plan cannot). The lags stay: the protocol's proposal reads them
    from the problem's scenario."""
    from dataclasses import fields, replace

    # the world's air, which neither the NLP nor the protocol's proposal reads (a wind-aware
    # plan is made in the air mass), at its declared defaults
    air = ("wind", "gust_std", "gust_time", "gust_model", "wind_aware")
    air = {f.name: f.default for f in fields(Scenario) if f.name in air}
    # the sensing keys where the plan does not book them (docs/model.md, 9a), at their defaults
    if not booked_sensing(scenario):
        sensing = ("max_range", "range_falloff", "detection_probability", "sensing_aware")
        sensing = (*sensing, "clutter_rate", "gate_probability")
        air.update({f.name: f.default for f in fields(Scenario) if f.name in sensing})
    elif scenario.clutter_rate == 0:  # the gate is booked only with clutter
        air["gate_probability"] = KEYS["tracker.gate_probability"].default
    return replace(
        scenario,
        name="",
        description="",
        seed=0,
        steps=1,
        declared_n_uavs=0,
        declared_n_targets=0,
        beta=0.0,
        uav_states=(),
        target_states=(),
        policy="nbo",
        search="exhaustive",
        ospa_order=2.0,
        ospa_cutoff=100.0,
        # the booking delay is structure, the booked share a parameter (PlanInputs)
        delay_steps=scenario.booking_delay if messages else 0,
        delay_aware=True,
        loss_probability=0.5 if messages and scenario.booked_share < 1.0 else 0.0,
        **air,
    )
