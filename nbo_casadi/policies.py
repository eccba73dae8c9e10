"""Policies: how an agent turns what it knows into a control and a message.

Decentralized means it: a planner receives an :class:`AgentView` (the agent's own tracks,
the UAV states of everyone, its own memory) and nothing else, and returns a
:class:`Decision` for its own UAV only. Policies are chosen by name from :data:`PLANNERS`.

- ``nbo``: the Dec-POMDP NBO plan (docs/model.md, 9): joint kinematic
  controls of all UAVs and the agent's own comm sequence; with ``planner.coordination:
  shared`` (docs/model.md, 9b) the agent's own controls and comm only, against the other
  UAVs' broadcast plans (the view's ``plans``) shifted one step; with
  ``planner.neighbours: K`` its own and its K nearest UAVs' controls, the others' from their
  broadcast plans.
- ``greedy``: no communication; each UAV plans only its own controls (an N = 1 problem over
  its own UAV, blind to the other UAVs' motion except, with a minimum separation, their
  committed backup disks, which it keeps clear of).
- ``fixed``: every step each UAV sends its current observation to its closest neighbour
  within direct range; only the joint kinematics are optimised, with beta = 0 and the benefit
  of that fixed scheme booked in the trace; with ``planner.coordination: shared`` its own
  kinematics against the others' broadcast plans, as ``nbo`` does.
- ``centralized``: one planner per step fuses every measurement (``fuse_all``), books every
  UAV's sensing, no communication, and optimises all UAVs jointly.

With a minimum separation every policy's control passes the backup-circle protocol
(:mod:`nbo_casadi.backup`): :func:`decide` proposes it with its side, or the backup when the
plan cannot be certified or no solve succeeded.

Every policy uses the same NLP builder (:func:`~nbo_casadi.nbo.build_problem`) and the same
solve loop (:func:`~nbo_casadi.search.solve_sequences`); they differ only in the structure,
the booked sensors ``sense`` and the comm sequence(s) they hand to it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from dataclasses import replace as dc_replace

import numpy as np

from .backup import backup_bank, propose
from .comm import CommParams, CommSequence
from .kinematics import STATE_SIZE, level_flight, uav_step_clipped
from .nbo import NBOProblem, PlanInputs, ProblemStructure, build_problem
from .scenario import POLICIES, Scenario
from .search import SEARCHES, Plan, agent_first, solve_sequences


@dataclass(frozen=True)
class AgentView:
    """Everything agent ``agent``'s planner may read at ``step``."""

    agent: int
    step: int
    uav_states: np.ndarray  # (N, 4) every UAV's current state (known to all)
    uav_history: np.ndarray  # (L, N, 2) every UAV's positions at steps t-L .. t-1
    track_means: np.ndarray  # (M, 4) this agent's own track means
    track_covs: np.ndarray  # (M, 4, 4) and covariances
    track_history: np.ndarray  # (L, M, 2) this agent's filtered positions at t-L .. t-1
    previous_plan: np.ndarray | None  # this agent's own last plan (decision vector)
    # every UAV's committed backup side (+1 left, -1 right; the free safety broadcast of
    # nbo_casadi.backup), None with no minimum separation
    backup_sides: np.ndarray | None = None
    # this agent's own beta when it keeps a comm budget (nbo_casadi.budget); None: the
    # scenario's planner.beta
    beta: float | None = None
    # every UAV's committed backup disk (centre, radius) under a gust bound or with lags
    # (the same free broadcast); None: each is the disk of its state and side
    backup_disks: list | None = None
    # every UAV's (flown bank, speed reference) with autopilot lags (the same broadcast)
    autopilot: tuple | None = None
    # with planner.coordination shared or planner.neighbours K > 0: every UAV's last
    # broadcast plan (BroadcastPlan, made at step - 1), None for a UAV that has none (the
    # start, or its solve failed)
    plans: tuple | None = None
    # under a gust bound with a bank or speed lag: every UAV's windowed-loiter program (the free
    # safety broadcast, nbo_casadi.centre_loiter.loiter_command)
    backup_programs: tuple | None = None


@dataclass(frozen=True)
class BroadcastPlan:
    """What a shared-plan agent broadcasts beside its proposal (docs/model.md, 9b): its
    planned controls and the states they lead to, in its planner's axes."""

    step: int  # the step it was made at
    controls: np.ndarray  # (H, 2) planned controls of steps step .. step + H - 1
    states: np.ndarray  # (H, 4) planned states at nodes 1..H (steps step + 1 .. step + H)


@dataclass
class Decision:
    """What an agent does this step: its own control and at most one message."""

    control: np.ndarray  # (2,) = (f, phi) for the agent's own UAV
    message: tuple[int, int] | None  # (receiver g, step of the observation to send)
    plan: Plan
    memory: np.ndarray | None  # the plan to warm-start from next step
    fallback: str | None = None  # why the solver's plan was not used, if it was not
    # with a minimum separation: the committed side after the step, and why the control is
    # the backup circle's instead of the plan's (None: the plan's)
    side: int | None = None
    backup: str | None = None
    # the share t of the plan's control flown: control = backup + t (plan - backup); 1 the
    # plan's, 0 the backup's (nbo_casadi.backup.accepted)
    blend: float | None = None
    # the agent's own UAV's planned positions at nodes 1..H (H, 2), None without a plan
    planned_path: np.ndarray | None = None
    # with planner.coordination shared or planner.neighbours K > 0: the plan it broadcasts
    # (None when its solve failed)
    broadcast: BroadcastPlan | None = None


@dataclass(frozen=True)
class Planner:
    """A policy instantiated for a scenario: ``plan`` maps an AgentView to a Decision."""

    name: str
    plan: Callable[[AgentView], Decision]
    fuse_all: bool = False  # True only for a centralized reference: all measurements shared


def view_inputs(
    view: AgentView, beta: float, sense: np.ndarray | None = None, booked_share: float = 1.0
) -> PlanInputs:
    """The NLP inputs from an agent's view; ``sense`` defaults to e_agent (own sensor only);
    ``booked_share``: the scenario's :attr:`~nbo_casadi.scenario.Scenario.booked_share`."""
    if sense is None:
        sense = np.zeros(len(view.uav_states))
        sense[view.agent] = 1.0
    return PlanInputs(
        view.uav_states,
        view.track_means,
        view.track_covs,
        view.uav_history,
        view.track_history,
        sense,
        beta,
        backup_sides=view.backup_sides,
        booked_share=booked_share,
    )


def decide(
    problem: NBOProblem, view: AgentView, own_uav: int, result: Plan, x_guess: np.ndarray
) -> Decision:
    """Apply step 0 of a plan for the agent's own UAV; fall back when the solve failed.

    Fallback: the shifted previous plan's first control (level flight if there is none),
    no message; the shifted plan is kept as memory so the next warm start stays sensible.
    With a minimum separation the control is proposed to the backup-circle protocol
    (:func:`nbo_casadi.backup.propose`), and the fallback is the backup circle.
    """
    sc = problem.scenario
    guarded = sc.min_separation > 0 and view.backup_sides is not None
    if result.success:
        control = problem.controls(result.x)[own_uav, 0]
        decision = result.sequence[0]
        message = None if decision is None else (decision[0], view.step - decision[1])
        memory, fallback = result.x, None
    else:
        previous = view.previous_plan is not None
        control = problem.controls(x_guess)[own_uav, 0] if previous else level_flight()
        message, memory = None, x_guess
        fallback = "shifted previous plan" if previous else "level flight"
        if guarded:
            fallback = "backup circle"
    control = np.clip(control, [-sc.f_max, -sc.phi_max], [sc.f_max, sc.phi_max])
    out = Decision(np.asarray(control, float), message, result, memory, fallback)
    if result.success:
        out.planned_path = problem.states(result.x)[own_uav, :, 0:2]
    if guarded:
        proposal = propose(
            view.agent,
            out.control,
            view.uav_states,
            view.backup_sides,
            sc,
            None if result.success else "no solve succeeded",
            view.backup_disks,
            view.autopilot,
            view.backup_programs,
        )
        out.control, out.side, out.backup = proposal.control, proposal.side, proposal.reason
        out.blend = 0.0 if proposal.backup else 1.0
    return out


def nbo_planner(scenario: Scenario) -> Planner:
    """Dec-POMDP NBO: each agent plans all UAVs' kinematics and its own communication (with
    ``planner.coordination: shared``, :func:`shared_planner`; with ``planner.neighbours``,
    :func:`neighbours_planner`)."""
    if scenario.coordination == "shared":
        return shared_planner(scenario)
    if scenario.neighbours > 0:
        return neighbours_planner(scenario)
    problem = build_problem(scenario, _structure(scenario))
    search = _search(scenario)

    def plan(view: AgentView) -> Decision:
        # own measurements only ...
        beta = scenario.beta if view.beta is None else view.beta
        inputs = view_inputs(view, beta, booked_share=scenario.booked_share)
        x_guess = problem.initial_guess(view.uav_states, view.previous_plan)
        result = search(problem, inputs, view.agent, view.step, x_guess)  # ... and messages
        return decide(problem, view, view.agent, result, x_guess)

    return Planner("nbo", plan)


def shifted_controls(view: AgentView, scenario: Scenario) -> np.ndarray:
    """(N, H, 2) every UAV's controls as a shared-plan agent assumes them at ``view.step``
    (docs/model.md, 9b): its broadcast controls shifted one step, the last one repeated for
    the new last step; a UAV without a plan flies its backup circle, (0, sigma_j phi_b)
    (sigma_j its committed side, +1 where none is committed)."""
    sc = scenario
    N, H = len(view.uav_states), sc.horizon
    plans = view.plans if view.plans is not None else (None,) * N
    sides = np.ones(N) if view.backup_sides is None else np.asarray(view.backup_sides, float)
    out = np.zeros((N, H, 2))
    for j, plan in enumerate(plans):
        if plan is None:
            out[j] = np.tile([0.0, sides[j] * backup_bank(sc)], (H, 1))
        else:
            shift = view.step - plan.step  # 1 when it was made at the step before
            old = np.asarray(plan.controls, float)
            out[j] = np.concatenate([old[shift:], np.repeat(old[-1:], min(shift, H), 0)])
    return out


def shifted_plans(view: AgentView, scenario: Scenario) -> np.ndarray:
    """(N, H, 4) every UAV's plan as a shared-plan agent assumes it at ``view.step``
    (docs/model.md, 9b): :func:`shifted_controls` flown (clipped law) from its current
    state."""
    sc = scenario
    N, H = len(view.uav_states), sc.horizon
    out = np.zeros((N, H, STATE_SIZE))
    for j, controls in enumerate(shifted_controls(view, scenario)):
        s = np.asarray(view.uav_states[j], float)
        for k in range(H):
            s = uav_step_clipped(s, controls[k], sc.T, sc.g, sc.v_min, sc.v_max)
            out[j, k] = s
    return out


def neighbour_set(uav_states: np.ndarray, agent: int, k: int) -> tuple[int, ...]:
    """The ``k`` UAVs nearest ``agent`` by current distance |p_j - p_agent|, ties broken by
    the lower index (``planner.neighbours``, docs/model.md, 9b), in index order. Every agent
    computes its own set from the UAV states it sees."""
    xy = np.asarray(uav_states, float)[:, 0:2]
    d = np.hypot(*(xy - xy[agent]).T)
    others = np.array([j for j in range(len(xy)) if j != agent], int)
    order = others[np.lexsort((others, d[others]))]  # by distance, then by index
    return tuple(sorted(int(j) for j in order[:k]))


def neighbours_planner(scenario: Scenario) -> Planner:
    """NBO with ``planner.neighbours: K`` (docs/model.md, 9b): agent i plans jointly its own
    UAV and its K nearest (:func:`neighbour_set`, recomputed every step) and its own comm
    sequence, against the other UAVs' broadcast plans shifted one step (:func:`shifted_plans`,
    as ``shared`` does), and broadcasts its own plan.

    One NLP serves every step: the frame's slots are UAV 0 the agent, 1..K its neighbours in
    index order, K+1..N-1 the others in index order (their states at nodes 1..H the
    parameter ``plans``, :attr:`~nbo_casadi.nbo.ProblemStructure.neighbours`); the UAVs are
    permuted into the slots per step. With K = N - 1 no UAV is left to a broadcast plan and
    the NLP is the joint agent frame's (:class:`~nbo_casadi.search.AgentFrame`), in the same
    order: the joint plan. The warm start of a slot's controls: the agent's own previous plan
    of that UAV shifted one step when it planned it, else its broadcast plan's
    (:func:`shifted_controls`), else level flight. The memory is world-numbered: (N, H, 2)
    planned controls, NaN for the UAVs it did not plan."""
    K, N = scenario.neighbours, scenario.n_uavs
    base = dc_replace(_structure(scenario), own_sensor_only=True)
    structure = base if K >= N - 1 else dc_replace(base, shared_plans=True, neighbours=K)
    problem = build_problem(scenario, structure)
    n_planned = structure.n_planned
    search = _search(scenario)

    def plan(view: AgentView) -> Decision:
        near = neighbour_set(view.uav_states, view.agent, K)
        rest = [j for j in range(N) if j != view.agent and j not in near]
        perm = np.array([view.agent, *near, *rest], int)
        inputs = frame_inputs(view, scenario, perm, n_planned)
        # the warm start, slot by slot (docstring)
        guess = np.zeros((N, scenario.horizon, 2))
        if view.plans is not None:
            guess = np.where(
                [[[p is not None]] for p in view.plans], shifted_controls(view, scenario), 0.0
            )
        if view.previous_plan is not None:
            old = np.asarray(view.previous_plan, float)
            mine = np.concatenate([old[:, 1:], old[:, -1:]], axis=1)
            guess = np.where(np.isnan(mine), guess, mine)
        x_guess = problem.rollout(inputs.uav_states, guess[perm[:n_planned]])
        result = search(problem, inputs, 0, view.step, x_guess)
        decision = frame_decision(problem, view, perm, result, x_guess)
        memory = np.full((N, scenario.horizon, 2), np.nan)
        memory[perm[:n_planned]] = problem.controls(decision.memory)
        decision.memory = memory
        return decision

    return Planner("nbo", plan)


def shared_planner(scenario: Scenario) -> Planner:
    """Shared-plan NBO (docs/model.md, 9b): each agent plans its own H controls and its own
    comm sequence against the other UAVs' broadcast plans, shifted one step
    (:func:`shifted_plans`), which enter its NLP as parameters: the NLP has one UAV's
    controls whatever N is (:attr:`~nbo_casadi.nbo.ProblemStructure.shared_plans`). The plan
    is made in the agent frame (the agent is UAV 0, the others follow in order), and
    broadcast with the decision (:attr:`Decision.broadcast`)."""
    structure = dc_replace(_structure(scenario), own_sensor_only=True, shared_plans=True)
    problem = build_problem(scenario, structure)
    search = _search(scenario)

    def plan(view: AgentView) -> Decision:
        perm = agent_first(len(view.uav_states), view.agent)
        inputs = frame_inputs(view, scenario, perm, 1)
        x_guess = problem.initial_guess(inputs.uav_states, view.previous_plan)
        result = search(problem, inputs, 0, view.step, x_guess)
        return frame_decision(problem, view, perm, result, x_guess)

    return Planner("nbo", plan)


def frame_inputs(view: AgentView, scenario: Scenario, perm: np.ndarray, n_planned: int):
    """The :class:`PlanInputs` of a plan made in a broadcasting agent frame, whose UAV j is
    world UAV ``perm[j]`` (the agent first, then its ``n_planned - 1`` jointly planned
    UAVs): only the agent's own sensing booked, and the UAVs after the planned ones taken
    from their broadcast plans shifted a step (:func:`shifted_plans`; None when every UAV
    is planned)."""
    rest = perm[n_planned:]
    return PlanInputs(
        view.uav_states[perm],
        view.track_means,
        view.track_covs,
        view.uav_history[:, perm],
        view.track_history,
        np.eye(len(perm))[0],
        scenario.beta if view.beta is None else view.beta,
        backup_sides=None if view.backup_sides is None else view.backup_sides[perm],
        booked_share=scenario.booked_share,
        other_plans=shifted_plans(view, scenario)[rest] if len(rest) else None,
    )


def frame_decision(problem, view: AgentView, perm: np.ndarray, result, x_guess) -> Decision:
    """:func:`decide` for a plan made in a broadcasting agent frame, whose UAV j is world UAV
    ``perm[j]`` (the agent first): the comm sequences back in world numbering, and with a
    successful solve the agent's own planned controls and states broadcast
    (:attr:`Decision.broadcast`)."""

    def world(sequence: CommSequence) -> CommSequence:
        return tuple(None if d is None else (int(perm[d[0]]), d[1]) for d in sequence)

    if result.sequence is not None:
        result.sequence = world(result.sequence)
    result.candidates = [(world(seq), cost) for seq, cost in result.candidates]
    decision = decide(problem, view, 0, result, x_guess)
    if result.success:
        decision.broadcast = BroadcastPlan(
            view.step, problem.controls(result.x)[0], problem.states(result.x)[0]
        )
    return decision


def _search(scenario: Scenario):
    """The scenario's comm search (``planner.search``), the fast one with its budget of
    ``planner.max_solves`` NLP solves."""
    search = SEARCHES[scenario.search]
    if scenario.search == "fast":
        search = functools.partial(search, max_solves=scenario.max_solves)
    return search


def _structure(scenario: Scenario, n_uavs: int | None = None) -> ProblemStructure:
    return ProblemStructure(
        scenario.n_uavs if n_uavs is None else n_uavs,
        scenario.n_targets,
        scenario.horizon,
        scenario.history,
    )


def _silent(structure: ProblemStructure) -> CommSequence:
    return (None,) * structure.horizon


def greedy_planner(scenario: Scenario) -> Planner:
    """Greedy: no communication, and each UAV optimises only its own controls.

    The agent's NLP is the N = 1 problem over its own UAV (same builder as ``nbo``): the
    other UAVs are not in it, so their motion cannot change its plan. With a minimum
    separation s > 0 they enter as obstacles: all along its plan its UAV's backup disk keeps
    s from each other UAV's committed one (:mod:`nbo_casadi.separation`).
    """
    n_obstacles = scenario.n_uavs - 1 if scenario.min_separation > 0 else 0
    sided = scenario.min_separation > 0
    structure = dc_replace(_structure(scenario, n_uavs=1), n_obstacles=n_obstacles)
    problem = build_problem(scenario, structure)

    def plan(view: AgentView) -> Decision:
        own = [view.agent]
        others = [j for j in range(len(view.uav_states)) if j != view.agent]
        inputs = PlanInputs(
            view.uav_states[own],
            view.track_means,
            view.track_covs,
            view.uav_history[:, own],
            view.track_history,
            np.ones(1),
            scenario.beta,
            view.uav_states[others] if n_obstacles else None,
            view.backup_sides[own] if sided else None,
            view.backup_sides[others] if n_obstacles else None,
            scenario.booked_share,
        )
        x_guess = problem.initial_guess(view.uav_states[own], view.previous_plan)
        result = solve_sequences(problem, inputs, 0, x_guess, [_silent(structure)])
        return decide(problem, view, 0, result, x_guess)

    return Planner("greedy", plan)


def closest_in_range(positions: np.ndarray, agent: int, comm_range: float) -> int | None:
    """The UAV closest to ``agent`` among those within direct range (d < d_c), or None."""
    d = np.hypot(*(np.asarray(positions, float) - positions[agent]).T)
    d[agent] = np.inf
    g = int(np.argmin(d))
    return g if d[g] < comm_range else None


def fixed_sequence(
    positions: np.ndarray, agent: int, comm_range: float, horizon: int
) -> CommSequence:
    """The fixed scheme over a plan: at plan step k send the current observation (lag 0) to
    the closest in-range neighbour at ``positions[k]`` ((H+1, N, 2)), nothing if none."""
    out = []
    for k in range(horizon):
        g = closest_in_range(positions[k], agent, comm_range)
        out.append(None if g is None else (g, 0))
    return tuple(out)


def fixed_planner(scenario: Scenario) -> Planner:
    """Fixed communication: send the current observation to the closest in-range neighbour.

    Kinematics (joint, as in ``nbo``) are optimised with beta = 0; the trace books the
    benefit of the fixed scheme through one comm sequence built from the rule at the
    warm-start positions (with the ``nbo`` encoding, i.e. the paper's approximation). The
    message actually sent is the rule at the current positions, also when the solve fails.
    """
    if scenario.coordination == "shared":
        return shared_fixed_planner(scenario)
    structure = _structure(scenario)
    problem = build_problem(scenario, structure)

    def plan(view: AgentView) -> Decision:
        inputs = view_inputs(view, 0.0, booked_share=scenario.booked_share)
        x_guess = problem.initial_guess(view.uav_states, view.previous_plan)
        p_none = problem.pack_params(inputs, CommParams.none(structure))
        positions = problem.positions(x_guess, p_none)
        sequence = fixed_sequence(positions, view.agent, scenario.comm_range, structure.horizon)
        result = solve_sequences(problem, inputs, view.agent, x_guess, [sequence])
        decision = decide(problem, view, view.agent, result, x_guess)
        if sequence[0] is not None:  # the scheme is fixed: it sends even if the solve failed
            decision.message = (sequence[0][0], view.step)
        return decision

    return Planner("fixed", plan)


def shared_fixed_planner(scenario: Scenario) -> Planner:
    """Fixed communication with shared plans (``planner.coordination: shared``): the fixed
    scheme of :func:`fixed_planner` on the shared-plan NLP of :func:`shared_planner`. The
    agent plans its own H controls with beta = 0 against the others' broadcast plans
    shifted a step, booking the rule's sequence at the warm start's positions (its own
    nodes and the others' plans), and broadcasts its plan; the message sent is the rule
    at the current positions, also when the solve fails."""
    structure = dc_replace(_structure(scenario), own_sensor_only=True, shared_plans=True)
    problem = build_problem(scenario, structure)

    def plan(view: AgentView) -> Decision:
        perm = agent_first(len(view.uav_states), view.agent)
        inputs = dc_replace(frame_inputs(view, scenario, perm, 1), beta=0.0)
        x_guess = problem.initial_guess(inputs.uav_states, view.previous_plan)
        p_none = problem.pack_params(inputs, CommParams.none(structure))
        positions = problem.positions(x_guess, p_none)
        sequence = fixed_sequence(positions, 0, scenario.comm_range, structure.horizon)
        result = solve_sequences(problem, inputs, 0, x_guess, [sequence])
        decision = frame_decision(problem, view, perm, result, x_guess)
        if sequence[0] is not None:  # the scheme is fixed: it sends even if the solve failed
            decision.message = (int(perm[sequence[0][0]]), view.step)
        return decision

    return Planner("fixed", plan)


def _view_key(view: AgentView) -> tuple:
    """Everything a centralized plan depends on (not the agent index)."""
    arrays = (
        view.uav_states,
        view.uav_history,
        view.track_means,
        view.track_covs,
        view.track_history,
    )
    prev = None if view.previous_plan is None else np.asarray(view.previous_plan).tobytes()
    return (view.step, prev, *(np.asarray(a, float).tobytes() for a in arrays))


def centralized_planner(scenario: Scenario) -> Planner:
    """Centralized NBO (upper reference): ONE plan per step for the whole team.

    ``fuse_all`` makes every agent's tracker fuse every UAV's measurement, so all agents
    hold the same tracks; the plan books every UAV's sensing (``sense`` all ones), has no
    communication (free) and optimises all UAVs jointly. The NLP is solved once per step,
    by the first agent asking; the other agents asking with the same information get their
    own UAV's control from that same plan (their records show 0 candidates: no solve).
    """
    structure = _structure(scenario)
    problem = build_problem(scenario, structure)
    last: dict = {}

    def plan(view: AgentView) -> Decision:
        inputs = view_inputs(
            view, 0.0, sense=np.ones(scenario.n_uavs), booked_share=scenario.booked_share
        )
        x_guess = problem.initial_guess(view.uav_states, view.previous_plan)
        key = _view_key(view)
        if last.get("key") == key:
            result = dc_replace(last["plan"], n_candidates=0, n_failed=0, iterations=0)
        else:
            result = solve_sequences(problem, inputs, 0, x_guess, [_silent(structure)])
            last.clear()
            last.update(key=key, plan=result)
        return decide(problem, view, view.agent, result, x_guess)

    return Planner("centralized", plan, fuse_all=True)


#: name (scenario.POLICIES, the policy key's choices) -> the planner's factory
PLANNERS: dict[str, Callable[[Scenario], Planner]] = {
    "nbo": nbo_planner,
    "greedy": greedy_planner,
    "fixed": fixed_planner,
    "centralized": centralized_planner,
}


def make_planner(scenario: Scenario, name: str | None = None) -> Planner:
    """The planner of policy ``name`` (default: the scenario's) for this scenario.

    Parameters
    ----------
    scenario
        The scenario the planner plans for (its NLPs are built here).
    name
        A key of :data:`PLANNERS` (default: the scenario's ``policy``).

    Returns
    -------
    Planner
        The policy instantiated: ``planner.plan(view)`` maps an :class:`AgentView` to a
        :class:`Decision`.

    Raises
    ------
    ValueError
        ``name`` is not a policy of :data:`PLANNERS`.
    """
    name = name or scenario.policy
    if name not in PLANNERS:
        raise ValueError(f"policy '{name}' is not implemented (available: {', '.join(POLICIES)})")
    return PLANNERS[name](scenario)
