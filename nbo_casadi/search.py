"""Searching an agent's comm sequence (docs/model.md, 10): the discrete half of the decision.

For each candidate comm sequence the continuous NLP is solved with the sequence as
parameters (relay paths fixed at the warm-start positions), then the true cost is
re-evaluated at the solved positions with Dijkstra path lengths. The lowest true cost wins.

``exhaustive`` enumerates all (1 + (N-1)(L+1))^H sequences: exact, exponential.
``fast`` (the default) searches them locally from the warm start and solves up to
``max_solves`` NLPs (``planner.max_solves``, 2): polynomial (docs/performance.md has its
quality table).

``fast``: an agent-frame build (:class:`AgentFrame`) books only the agent's own sensor;
:class:`SequenceScorer` evaluates the true cost J(x, sequence) of many sequences on one fixed
joint trajectory x in one vectorised call; a best-improvement local search over single-step
changes and swaps finds a cheap sequence on that trajectory. The search solves the pick on
the warm-start trajectory, searches each solved trajectory again and solves its cheaper
picks, then the incumbent's runners-up within ``explore_margin`` of it, up to
``max_solves`` NLPs. The plan is the lowest true cost found: a solved candidate, or a
sequence scored on a solved trajectory (that trajectory with its messages). The
measurements behind this design are in docs/performance.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from dataclasses import replace as _replace

import casadi as ca
import numpy as np

from .backup import backup_bank
from .comm import CommParams, CommSequence, comm_options, comm_sequences, encode_comm, plan_paths
from .compile import (
    POLL_SECONDS,
    CompileInfo,
    LazySolver,
    background_allowed,
    compiled_function,
    compiled_functions,
    load_functions,
    poll_background,
)
from .nbo import CostTerms, NBOProblem, PlanInputs, build_problem


@dataclass
class Plan:
    """The outcome of one agent's decision."""

    x: np.ndarray | None  # the chosen joint plan (None when every solve failed)
    cost: float  # true cost (Dijkstra D at the solved positions)
    sequence: CommSequence | None
    status: str
    n_candidates: int
    n_failed: int
    iterations: int
    seconds: float
    terms: CostTerms | None = None  # the chosen plan's cost terms (true D)
    candidates: list[tuple[CommSequence, float]] = field(default_factory=list)
    n_scored: int = 0  # candidates scored on a fixed trajectory (fast search), no NLP
    # least planned distance of a booked UAV to another [m], and by how much the plan misses
    # its separation rows [m] (:meth:`NBOProblem.separation_shortfall`); None: separation off
    min_distance: float | None = None
    separation_shortfall: float | None = None

    def mark_separation(self, problem: NBOProblem, p: np.ndarray) -> None:
        """Record the chosen plan's planned separation (p: any comm, same states)."""
        self.min_distance = problem.min_distance(self.x, p)
        self.separation_shortfall = problem.separation_shortfall(self.x, p)

    @staticmethod
    def all_failed(statuses) -> Plan:
        """The outcome when no NLP solve succeeded (the caller falls back)."""
        return Plan(
            None,
            float("nan"),
            None,
            "all solves failed: " + ", ".join(sorted(statuses)),
            0,
            0,
            0,
            0.0,
        )

    @property
    def success(self) -> bool:
        return self.x is not None


def true_cost(
    problem: NBOProblem, x: np.ndarray, inputs: PlanInputs, agent: int, sequence: CommSequence
) -> tuple[float, CostTerms]:
    """Cost of plan x with each message's D re-evaluated by Dijkstra at the planned positions
    (with the separation penalty, :class:`CostTerms`: a plan that breaks the separation loses
    against one that keeps it)."""
    p_guess = problem.pack_params(inputs, CommParams.none(problem.structure))
    positions = problem.positions(x, p_guess)
    comm = encode_comm(problem.structure, agent, sequence, positions, problem.scenario.comm_range)
    terms = problem.terms(x, problem.pack_params(inputs, comm))
    return terms.total, terms


SEPARATION_TOL = 1e-6  # m: a plan this far short of its separation rows counts as violating


def backup_start(problem: NBOProblem, inputs: PlanInputs) -> np.ndarray:
    """The plan in which every planned UAV flies its backup circle: f = 0, phi = sigma_j phi_b
    (sigma_j its committed side, +1 where none is committed; phi_b the backup's bank,
    :func:`nbo_casadi.backup.backup_bank`), rolled out from the current states."""
    st, sc = problem.structure, problem.scenario
    sides = np.ones(st.n_uavs) if inputs.backup_sides is None else inputs.backup_sides
    controls = np.zeros((st.n_planned, st.horizon, 2))
    controls[:, :, 1] = np.asarray(sides, float)[: st.n_planned, None] * backup_bank(sc)
    return problem.rollout(inputs.uav_states, controls)


def retry_separation(
    problem: NBOProblem, inputs: PlanInputs, agent: int, plan: Plan, x_guess: np.ndarray
) -> int:
    """When the chosen plan misses its separation rows, solve its comm sequence again from
    the plan in which every UAV flies its backup circle (f = 0, phi = sigma_j phi_max), and
    keep the lower true cost (in place). From a certified start that plan keeps every row,
    so IPOPT starts from a separated point; the warm start may have had the UAVs passing on
    the infeasible side of each other. Returns the number of extra solves (0 when the plan
    keeps the separation or it is off)."""
    if plan.x is None or not (plan.separation_shortfall or 0.0) > SEPARATION_TOL:
        return 0
    if problem.structure.shared_plans:
        # the shortfall of a shared plan is against the others' plans, parameters that a
        # restart cannot move (16 UAVs: 12 retries of 12 kept the cost to 2e-6)
        return 0
    st, sc = problem.structure, problem.scenario
    p_none = problem.pack_params(inputs, CommParams.none(st))
    comm = encode_comm(st, agent, plan.sequence, problem.positions(x_guess, p_none), sc.comm_range)
    p = problem.pack_params(inputs, comm)
    sol = problem.solve(p, backup_start(problem, inputs))
    plan.iterations += max(sol.iterations, 0)
    plan.n_candidates += 1
    if not sol.success:
        plan.n_failed += 1
        return 1
    cost, terms = true_cost(problem, sol.x, inputs, agent, plan.sequence)
    if cost < plan.cost:
        plan.x, plan.cost, plan.status, plan.terms = sol.x, cost, sol.status, terms
        plan.mark_separation(problem, p_none)
    return 1


# the largest relative rise of the parent's objective at its solution for which a candidate
# is warm-started from it (docs/performance.md: beyond it a cold start from the guess takes
# fewer IPOPT iterations)
WARM_START_MAX_RISE = 0.08


def warm_start_applies(
    problem: NBOProblem, x_parent: np.ndarray, p_parent: np.ndarray, p: np.ndarray
) -> bool:
    """True when a candidate with parameters p is near the solved parent (x*, p_parent):
    ``J(x*, p) - J(x*, p_parent) <= WARM_START_MAX_RISE |J(x*, p_parent)|``. A candidate that
    costs less at the parent's point (its messages inform the same trajectory) is refined
    from there; one that costs much more (e.g. many messages at a high beta, whose optimum
    has the UAVs close in to make the messages cheap) has its optimum far away,
    where IPOPT's warm start (small barrier parameter) crawls and a cold start is faster.
    False without a warm-start solver (``solver.warm_start`` off): nothing to evaluate."""
    if problem.warm_solver is None:
        return False
    j = np.asarray(_objective_map(problem, 2)(x_parent, np.column_stack([p_parent, p])))
    j_parent, j_candidate = j.ravel()
    return j_candidate - j_parent <= WARM_START_MAX_RISE * abs(j_parent)


def solve_sequences(
    problem: NBOProblem,
    inputs: PlanInputs,
    agent: int,
    x_guess: np.ndarray,
    sequences: Sequence[CommSequence],
    keep_all: bool = False,
) -> Plan:
    """Solve the NLP for each sequence, the first from ``x_guess`` and each later one from
    the first solved candidate's solution when it is near (:func:`warm_start_applies`),
    else from ``x_guess``; return the best by true cost."""
    start = time.perf_counter()
    p_guess = problem.pack_params(inputs, CommParams.none(problem.structure))
    guess_positions = problem.positions(x_guess, p_guess)
    paths = plan_paths(guess_positions, problem.scenario.comm_range, agent)
    best: Plan | None = None
    failed, iterations, statuses, scored = 0, 0, set(), []
    first = None  # (solution, parameters) of the first solved candidate
    for seq in sequences:
        comm = encode_comm(
            problem.structure, agent, seq, guess_positions, problem.scenario.comm_range, paths
        )
        p = problem.pack_params(inputs, comm)
        near = first is not None and warm_start_applies(problem, first[0].x, first[1], p)
        sol = problem.solve(p, x_guess, first[0].start if near else None)
        iterations += max(sol.iterations, 0)
        statuses.add(sol.status)
        if not sol.success:
            failed += 1
            continue
        first = first or (sol, p)
        cost, terms = true_cost(problem, sol.x, inputs, agent, seq)
        if keep_all:
            scored.append((seq, cost))
        if best is None or cost < best.cost:
            best = Plan(sol.x, cost, seq, sol.status, 0, 0, 0, 0.0, terms)
    if best is None:
        best = Plan.all_failed(statuses)
    else:
        best.mark_separation(problem, p_guess)
    best.n_candidates, best.n_failed, best.iterations = len(sequences), failed, iterations
    retry_separation(problem, inputs, agent, best, x_guess)
    best.seconds = time.perf_counter() - start
    best.candidates = scored
    return best


def exhaustive_search(
    problem: NBOProblem,
    inputs: PlanInputs,
    agent: int,
    step: int,
    x_guess: np.ndarray,
    keep_all: bool = False,
) -> Plan:
    """Enumerate every comm sequence of ``agent`` and keep the cheapest (exact reference).

    A decentralized plan (only the agent's own sensor booked) is solved in the agent frame
    (:class:`AgentFrame`): the same NLPs with the UAVs relabelled, ~1.6x cheaper.

    Parameters
    ----------
    problem
        The agent's NLP in world numbering (:func:`~nbo_casadi.nbo.build_problem`).
    inputs
        What the agent plans from (its tracks, the UAV states, beta, the booked sensors).
    agent
        The planning agent's UAV index.
    step
        The simulation step: which past observations a message may carry.
    x_guess
        The warm start, a plan vector of ``problem`` (the shifted previous plan).
    keep_all
        Also keep every solved sequence with its true cost in ``Plan.candidates``.

    Returns
    -------
    Plan
        The plan with the lowest true cost, in world numbering, or
        :meth:`Plan.all_failed` when no NLP solve succeeded.
    """
    if AgentFrame.applies(problem, inputs, agent):
        frame = AgentFrame(problem, inputs, agent)
        sequences = comm_sequences(0, frame.problem.structure, step)
        plan = solve_sequences(
            frame.problem, frame.inputs, 0, frame.x_to_frame(x_guess), sequences, keep_all
        )
        return frame.plan_from_frame(plan)
    sequences = comm_sequences(agent, problem.structure, step)
    return solve_sequences(problem, inputs, agent, x_guess, sequences, keep_all)


# ----- fast search ---------------------------------------------------------------------------
def agent_first(n_uavs: int, agent: int) -> np.ndarray:
    """The agent frame's numbering: its UAV j is world UAV perm[j], the agent first, then the
    others in order."""
    return np.array([agent] + [j for j in range(n_uavs) if j != agent])


class AgentFrame:
    """Agent ``agent``'s decentralized plan with the UAVs renumbered so that it is UAV 0.

    When only the agent's own sensor is booked (``sense`` = e_agent: the Dec-POMDP plan) the
    plan is solved on the agent-frame build (``ProblemStructure.own_sensor_only``), whose
    graph leaves out the N-1 sensor updates that ``sense`` would multiply by zero. The
    renumbering changes no number the plan depends on: the frame's NLP is the original one
    with the UAVs relabelled, and :meth:`x_from_frame` / :meth:`sequence_from_frame` map the
    result back."""

    def __init__(self, problem: NBOProblem, inputs: PlanInputs, agent: int):
        st = problem.structure
        self.original = problem
        self.perm = agent_first(st.n_uavs, agent)
        self.inv = np.argsort(self.perm)
        self.problem = build_problem(problem.scenario, _replace(st, own_sensor_only=True))
        self.inputs = PlanInputs(
            np.asarray(inputs.uav_states, float)[self.perm],
            inputs.track_means,
            inputs.track_covs,
            np.asarray(inputs.uav_history, float)[:, self.perm],
            inputs.track_history,
            np.asarray(inputs.sense, float)[self.perm],
            inputs.beta,
            backup_sides=None
            if inputs.backup_sides is None
            else np.asarray(inputs.backup_sides)[self.perm],
            booked_share=inputs.booked_share,
        )

    @staticmethod
    def applies(problem: NBOProblem, inputs: PlanInputs, agent: int) -> bool:
        """True when the plan books exactly the agent's own sensor (the frame is exact)."""
        own = np.zeros(problem.structure.n_uavs)
        own[agent] = 1.0
        return not problem.structure.own_sensor_only and np.array_equal(
            np.asarray(inputs.sense, float), own
        )

    def x_to_frame(self, x: np.ndarray) -> np.ndarray:
        o = self.original
        return self.problem.pack_x(o.controls(x)[self.perm], o.states(x)[self.perm])

    def x_from_frame(self, x: np.ndarray) -> np.ndarray:
        f = self.problem
        return self.original.pack_x(f.controls(x)[self.inv], f.states(x)[self.inv])

    def sequence_from_frame(self, sequence: CommSequence) -> CommSequence:
        return tuple(None if d is None else (int(self.perm[d[0]]), d[1]) for d in sequence)

    def plan_from_frame(self, plan: Plan) -> Plan:
        """The plan in world numbering (in place): decision vector, sequence, candidates."""
        if plan.x is not None:
            plan.x = self.x_from_frame(plan.x)
        if plan.sequence is not None:
            plan.sequence = self.sequence_from_frame(plan.sequence)
        plan.candidates = [(self.sequence_from_frame(s), c) for s, c in plan.candidates]
        return plan


@dataclass
class _Objective:
    """J(x, p) of one problem as the fast search scores with it: the solver's compiled
    ``nlp_f`` (a nested NLP without slacks: its f is J), J compiled alone, or the SX
    function while either is being compiled (``pending``), with its maps per batch size."""

    problem: NBOProblem
    fn: ca.Function
    pending: CompileInfo | None = None  # J alone compiling in the background
    waits_for_solver: bool = False  # the solver's library is compiling in the background
    next_poll: float = 0.0
    maps: dict[int, ca.Function] = field(default_factory=dict)


_OBJECTIVES: dict[int, _Objective] = {}


def _objective(problem: NBOProblem) -> _Objective:
    fn, solver = problem.objective_fn, problem.solver
    if not (isinstance(solver, LazySolver) and solver.compiled):  # compiling off
        return _Objective(problem, fn)
    _ = solver.function
    if problem.n_x == len(problem.lbx):  # no lifted variables, no slacks: J is nlp_f
        info = solver.info
        if info is not None and info.compiled:
            return _Objective(problem, ca.external("nlp_f", str(info.library)))
        return _Objective(problem, fn, waits_for_solver=info is not None and info.pending)
    # a lifted or separated NLP's f is not J: J compiled alone (seconds of gcc)
    compiled, info = compiled_function(fn, background=background_allowed())
    return _Objective(problem, compiled, pending=info if info.pending else None)


def _message_scoring(problem: NBOProblem) -> _Objective:
    """The shared-plan frame's message scoring functions (:class:`~nbo_casadi.target_block.
    MessageScoring`: belief, prefix, suffixes), compiled together in one library."""
    functions = problem.message_scoring.functions
    if not (isinstance(problem.solver, LazySolver) and problem.solver.compiled):
        return _Objective(problem, functions)  # compiling off
    compiled, info = compiled_functions(functions, background=background_allowed())
    return _Objective(problem, compiled, pending=info if info.pending else None)


_MESSAGE_SCORING: dict[int, _Objective] = {}


def _polled(table: dict[int, _Objective], problem: NBOProblem, make) -> _Objective:
    """``table``'s entry for ``problem`` (made by ``make`` on first use); while its compiled
    code is being built, the SX function, looked at again every POLL_SECONDS."""
    entry = table.get(id(problem))
    if entry is None or entry.problem is not problem:
        entry = table[id(problem)] = make(problem)
        entry.next_poll = time.monotonic() + POLL_SECONDS
    elif (entry.pending or entry.waits_for_solver) and time.monotonic() >= entry.next_poll:
        entry.next_poll = time.monotonic() + POLL_SECONDS
        if entry.waits_for_solver:
            info = problem.solver.info
            if info.compiled:
                entry.fn, entry.maps = ca.external("nlp_f", str(info.library)), {}
            entry.waits_for_solver = info.pending
        else:
            several = isinstance(entry.fn, tuple)
            functions = entry.fn if several else (entry.fn,)
            loaded, entry.pending = poll_background(
                entry.pending, lambda path: load_functions(functions, path)
            )
            if loaded is not None:
                entry.fn, entry.maps = (loaded if several else loaded[0]), {}
            if not entry.pending.pending:
                entry.pending = None
    return entry


def _objective_map(problem: NBOProblem, n: int) -> ca.Function:
    """J(x, p) evaluated for n parameter columns at one x (CasADi ``map``), cached; while
    J's compiled code is being built, the SX function."""
    entry = _polled(_OBJECTIVES, problem, _objective)
    if n not in entry.maps:
        entry.maps[n] = entry.fn.map(n)
    return entry.maps[n]


def _message_functions(problem: NBOProblem) -> tuple[ca.Function, ...]:
    """(belief, prefix, suffix_1, ..., suffix_{H-1}) of the message scoring, compiled once
    they are there."""
    return _polled(_MESSAGE_SCORING, problem, _message_scoring).fn


def _message_map(problem: NBOProblem, k: int, n: int) -> ca.Function:
    """The message scoring for n message columns at once, everything else passed once:
    k = 0, (x, p, m (n_m, n)) -> each column's belief B; k >= 1, (x, p, P_k, m) -> each
    column's S_k (:class:`~nbo_casadi.target_block.MessageScoring`; the shared-plan scorer)."""
    entry = _polled(_MESSAGE_SCORING, problem, _message_scoring)
    if (k, n) not in entry.maps:
        fn = entry.fn[0] if k == 0 else entry.fn[1 + k]
        shared = [0, 1] if k == 0 else [0, 1, 2]
        entry.maps[k, n] = fn.map(f"{fn.name()}_map", "serial", n, shared, [])
    return entry.maps[k, n]


# candidates evaluated per call of J's map: batches are cut into chunks of at most this many
# columns, each padded to a power of two, so a problem needs at most log2(SCORE_CHUNK) + 1
# maps (each is slow to create for a large J and holds its batch's work memory)
SCORE_CHUNK = 64


def _in_chunks(mapped: Callable[[int], ca.Function], fixed: tuple, columns: np.ndarray):
    """``mapped(n)(*fixed, columns)`` for any number of columns, through maps of at most
    SCORE_CHUNK columns whose sizes are powers of two (the last columns repeated to fill a
    map: each column is evaluated alone, so the results are those of one map of them all)."""
    out = []
    for a in range(0, columns.shape[1], SCORE_CHUNK):
        chunk = columns[:, a : a + SCORE_CHUNK]
        n = chunk.shape[1]
        size = 1 << (n - 1).bit_length()
        if size > n:
            chunk = np.hstack([chunk, np.repeat(chunk[:, -1:], size - n, axis=1)])
        out.append(np.asarray(mapped(size)(*fixed, chunk)).ravel()[:n])
    return np.concatenate(out) if out else np.zeros(0)


class SequenceScorer:
    """The true cost (docs/model.md, 9: stage costs, Dijkstra D, ECTG) of comm sequences on
    ONE fixed joint trajectory ``x``, many at a time.

    A sequence is a list of option indices, one per plan step, into :attr:`options`. Each
    option of step k changes only the step-k columns of ``comm_w``, ``link_use`` and
    ``no_path`` in the parameter vector, so p(sequence) = base + sum_k delta_k[option_k]
    and a batch of sequences is one vectorised call of J(x, p). The trajectory's separation
    penalty (:func:`true_cost`) is the same for every sequence and is added once.

    In the shared-plan frame (``ProblemStructure.shared_plans``, where N and with it the
    relay links ``link_use`` grow large) a sequence's J is split as J = B(x, p, m) + sum_k
    c_k(option_k): B the belief cost of the targets' mapped block given the booked
    messages' arguments m (each step's sender position and lag weights,
    :class:`~nbo_casadi.target_block.MessageScoring`: J's traces and cost-to-go), and c_k the comm
    cost of each single decision at the fixed trajectory (J's comm term is a sum over steps,
    each set by that step's decision alone), summed from each sender's relay path once per
    step. Option (g, lag) of step k sets only step k's entries of m, by the column of
    dm/dcomm_w at w_k[g, lag], so m(sequence) = m0 + sum_k delta_k[option_k] too; a
    batch varies only m, x and p passed once. A sequence that first differs from the
    anchor (:meth:`~nbo_casadi.search.SequenceScorer.set_anchor`: the local search's
    incumbent) at plan step k >= 1 shares every target's recursion before stage k with it:
    its belief is B(anchor) - S_k(anchor) + S_k(sequence), S_k the cost from stage k on,
    from the anchor's covariances after stage k - 1 (the same as B to rounding, with the
    stages before k not run again)."""

    def __init__(
        self,
        problem: NBOProblem,
        inputs: PlanInputs,
        agent: int,
        step: int,
        x: np.ndarray,
    ):
        st, sc = problem.structure, problem.scenario
        N, H, L = st.n_uavs, st.horizon, st.history
        self.problem, self.x = problem, np.asarray(x, float)
        self.base = problem.pack_params(inputs, CommParams.none(st))
        self.penalty = problem.separation_penalty(self.x, self.base)
        positions = problem.positions(self.x, self.base)
        #: the comm decisions a sequence may take at each plan step, None (silent) first,
        #: then (g, lag) for every other UAV g and lag whose observation exists
        self.options = [comm_options(agent, N, L, step, k) for k in range(H)]
        paths = plan_paths(positions, sc.comm_range, agent)
        self.offset = np.cumsum([0] + [len(opts) for opts in self.options[:-1]])
        #: the shared-plan split (class docstring): delta over the message arguments m,
        #: comm costs apart
        scoring = problem.message_scoring
        self.split = scoring is not None
        if self.split:
            self.message_jacobian = np.asarray(scoring.jacobian(self.x, self.base))
            # x and p as CasADi matrices once: converting p (16 k numbers at 64 x 64) takes
            # longer than scoring a chunk of candidates with it
            self.fixed = (ca.DM(self.x), ca.DM(self.base))
            self.base_messages = self._messages(self.base)
            self._encode_messages(inputs, positions, paths)
        else:
            self._encode_params(inputs, agent, positions, paths)
        self.n_evaluated = 0
        self.seen: dict[tuple[int, ...], float] = {}
        #: the shared-plan frame's anchor (class docstring): its indices, its belief, its
        #: covariances (10 x M) after stages 0..H-2 and its S_k for k = 1..H-1
        self.anchor: tuple | None = None

    def _encode_params(self, inputs: PlanInputs, agent: int, positions, paths) -> None:
        """``delta``: the parameter change each single decision makes, through the one
        encoding (encode_comm + pack_params are linear in the comm parameters, so they add
        up); column offset[k] + o is option o of step k. Step k's decision sets only step
        k's entries of p (``step_of``: the plan step of each comm entry, -1 elsewhere), so
        option o of every step is encoded at once and split by step."""
        problem, st, sc = self.problem, self.problem.structure, self.problem.scenario
        H, N, L = st.horizon, st.n_uavs, st.history
        steps = np.arange(1.0, H + 1.0)
        marker = CommParams(
            np.broadcast_to(steps[:, None, None], (H, N, L + 1)),
            np.broadcast_to(steps[:, None], (H, st.n_pairs)),
            steps,
        )
        step_of = problem.pack_params(inputs, marker) - self.base - 1.0
        self.delta = np.zeros((len(step_of), sum(len(opts) for opts in self.options)))
        for o in range(1, max(len(opts) for opts in self.options)):
            at_o = tuple(opts[o] if o < len(opts) else None for opts in self.options)
            comm = encode_comm(st, agent, at_o, positions, sc.comm_range, paths)
            delta = problem.pack_params(inputs, comm) - self.base
            for k, opts in enumerate(self.options):
                if o < len(opts):
                    self.delta[:, self.offset[k] + o] = np.where(step_of == k, delta, 0.0)

    def _encode_messages(self, inputs: PlanInputs, positions, paths) -> None:
        """The shared-plan split's ``delta`` (the change of m, a column of dm/dcomm_w on
        step k's entries of m; none without a path) and ``comm_cost`` of each single
        decision (column offset[k] + o: option o of step k), at the fixed trajectory's
        relay paths: the numbers encoding each option and packing p give."""
        problem = self.problem
        step_of = problem.message_scoring.steps  # the plan step of each entry of m
        n_options = sum(len(opts) for opts in self.options)
        self.delta = np.zeros((len(step_of), n_options))
        self.comm_cost = np.zeros(n_options)
        for k, opts in enumerate(self.options):
            senders = list(dict.fromkeys(g for g, _ in opts[1:]))  # opts[0] is silence
            path = {g: paths[k].get(g) for g in senders}
            cost = problem.message_comm_costs(inputs, positions, k, [path[g] for g in senders])
            cost_of = dict(zip(senders, cost, strict=True))
            rows = step_of == k
            for o, (g, lag) in enumerate(opts[1:], start=1):
                self.comm_cost[self.offset[k] + o] = cost_of[g]
                if path[g] is not None:
                    column = self.message_jacobian[:, problem.comm_weight_index(k, g, lag)]
                    self.delta[rows, self.offset[k] + o] = column[rows]

    def _messages(self, p: np.ndarray) -> np.ndarray:
        """The message arguments m of parameters p at the fixed trajectory (linear in
        p's comm weights)."""
        return self.message_jacobian @ p[slice(*self.problem.p_groups["comm_w"])]

    def params(self, batch: Sequence[Sequence[int]]) -> np.ndarray:
        """Parameter columns (n_p, len(batch)) of a batch of sequences."""
        columns = np.asarray(batch, int).T + self.offset[:, None]  # (H, n)
        return self.base[:, None] + self.delta[:, columns].sum(axis=1)

    def sequence(self, indices: Sequence[int]) -> CommSequence:
        return tuple(self.options[k][o] for k, o in enumerate(indices))

    def evaluate(self, batch: list[tuple[int, ...]]) -> np.ndarray:
        """Costs of a batch of sequences (index tuples); every result is remembered."""
        todo = [i for i in dict.fromkeys(batch) if i not in self.seen]
        if todo and self.split:
            self.n_evaluated += len(todo)
            by_step: dict[int, list] = {}  # by the first plan step where each leaves the anchor
            for i, k in zip(todo, self._first_changes(todo), strict=True):
                by_step.setdefault(k, []).append(i)
            for k, group in by_step.items():
                columns = np.asarray(group, int).T + self.offset[:, None]  # (H, n)
                belief = self._beliefs(k, self._message_columns(columns))
                costs = belief + self.comm_cost[columns].sum(axis=0)
                costs += self.penalty
                self.seen.update(zip(group, costs.tolist(), strict=True))
        elif todo:
            params = self.params(todo)
            self.n_evaluated += len(todo)
            costs = _in_chunks(lambda n: _objective_map(self.problem, n), (self.x,), params)
            costs += self.penalty
            self.seen.update(zip(todo, costs.tolist(), strict=True))
        return np.array([self.seen[i] for i in batch])

    def _message_columns(self, columns: np.ndarray) -> np.ndarray:
        """The message arguments (n_m, n) of sequences given as option columns (H, n)."""
        return self.base_messages[:, None] + self.delta[:, columns].sum(axis=1)

    def _beliefs(self, k: int, messages: np.ndarray) -> np.ndarray:
        """B of message columns that share the anchor's messages before plan step k (all of
        them from stage 0 when k is 0)."""
        if k == 0:
            return _in_chunks(lambda n: _message_map(self.problem, 0, n), self.fixed, messages)
        _, belief, starts, suffix = self.anchor
        tail = _in_chunks(
            lambda n: _message_map(self.problem, k, n), (*self.fixed, starts[k - 1]), messages
        )
        return belief - suffix[k - 1] + tail

    def _first_changes(self, batch: list[tuple[int, ...]]) -> list[int]:
        """The first plan step where each sequence differs from the anchor (0 where it does
        not, and without an anchor)."""
        if self.anchor is None:
            return [0] * len(batch)
        differs = np.asarray(batch, int) != np.asarray(self.anchor[0], int)
        return np.where(differs.any(axis=1), differs.argmax(axis=1), 0).tolist()

    def set_anchor(self, indices: Sequence[int]) -> None:
        """Score the sequences that follow from ``indices``' recursion where they share it
        (class docstring): its belief by the whole recursion, its covariances after each
        stage and its costs from each stage on, once."""
        H = len(indices)
        if not self.split or H < 2:
            return
        functions = _message_functions(self.problem)
        m = self._message_columns(np.asarray([indices], int).T + self.offset[:, None])
        belief = float(functions[0](*self.fixed, m))
        M = self.problem.structure.n_targets
        # target-major columns: target m's covariance after stage s is column m (H - 1) + s
        states = np.asarray(functions[1](*self.fixed, m)).reshape(10, H - 1, M, order="F")
        starts = [ca.DM(np.ascontiguousarray(states[:, k, :])) for k in range(H - 1)]
        suffix = [float(fn(*self.fixed, starts[k], m)) for k, fn in enumerate(functions[2:])]
        self.anchor = (tuple(indices), belief, starts, suffix)

    def cost(self, indices: Sequence[int]) -> float:
        return float(self.evaluate([tuple(indices)])[0])

    def costs(self, params: np.ndarray) -> np.ndarray:
        """Costs of raw parameter columns ``params`` (n_p, n) at the fixed trajectory."""
        self.n_evaluated += params.shape[1]
        costs = _in_chunks(lambda n: _objective_map(self.problem, n), (self.x,), params)
        return costs + self.penalty

    def neighbours(self, indices: tuple[int, ...]) -> list[tuple[int, ...]]:
        """Every sequence one change away: one step's option replaced (sum_k (1 + (N-1)(L+1))
        of them), or two steps' decisions swapped (H (H-1) / 2; this moves a message to
        another step, which single changes cannot do without passing a worse point)."""
        out = []
        for k, opts in enumerate(self.options):
            for o in range(len(opts)):
                if o != indices[k]:
                    out.append(indices[:k] + (o,) + indices[k + 1 :])
        H = len(indices)
        for k in range(H):
            for j in range(k + 1, H):
                if indices[k] == indices[j]:
                    continue
                trial = list(indices)
                dk, dj = self.options[k][indices[k]], self.options[j][indices[j]]
                if dj not in self.options[k] or dk not in self.options[j]:
                    continue
                trial[k], trial[j] = self.options[k].index(dj), self.options[j].index(dk)
                out.append(tuple(trial))
        return out

    def descend(self, start: Sequence[int], max_moves: int = 50) -> tuple[list[int], float]:
        """Best-improvement local search over :meth:`neighbours` (one vectorised call per
        move) until no neighbour is cheaper. Each move costs O(H (N L + H)) evaluations."""
        indices = tuple(start)
        best = self.cost(indices)
        for _ in range(max_moves):
            batch = self.neighbours(indices)
            if not batch:
                break
            self.set_anchor(indices)
            costs = self.evaluate(batch)
            n = int(np.argmin(costs))
            if not costs[n] < best - 1e-12 * abs(best):
                break
            indices, best = batch[n], float(costs[n])
        return list(indices), best

    def ranked(self) -> list[tuple[int, ...]]:
        """Every sequence evaluated so far, cheapest first."""
        return sorted(self.seen, key=self.seen.get)


def fast_search(
    problem: NBOProblem,
    inputs: PlanInputs,
    agent: int,
    step: int,
    x_guess: np.ndarray,
    keep_all: bool = False,
    max_solves: int = 2,
    explore_margin: float = 0.02,
) -> Plan:
    """Alternate comm and kinematics from the warm start (design and numbers in the module
    docstring).

    1. The seed: the local-search pick on the warm-start trajectory, solved as an NLP.
    2. Each solved incumbent's own trajectory is searched again from its sequence; the
       picks that are cheaper there than the incumbent are solved next, cheapest first,
       and searched in turn, until no pick is new or ``max_solves`` NLPs are spent.
    3. Budget left goes to the best incumbent's runners-up on its own trajectory, those
       within ``explore_margin`` (2 %) of its cost there.
    4. When every solve failed: the silent plan from ``x_guess`` (if not solved yet), then
       from the backup-circle plan (:func:`backup_start`).

    The lowest true cost found wins: a solved candidate, or a sequence scored on a solved
    trajectory, flown on that trajectory (a pick the budget left unsolved still counts at
    its parent's kinematics). Every NLP has the relay paths fixed at the guess positions, as
    in :func:`exhaustive_search`. The seed is solved from ``x_guess``; every later candidate
    from the primal-dual solution of the candidate whose trajectory proposed it when that is
    near (:func:`warm_start_applies`), else from ``x_guess`` (``solver.warm_start`` off: all
    from ``x_guess``).

    Parameters
    ----------
    problem
        The agent's NLP in world numbering (:func:`~nbo_casadi.nbo.build_problem`); a
        decentralized plan is searched in the agent frame (:class:`AgentFrame`).
    inputs
        What the agent plans from (its tracks, the UAV states, beta, the booked sensors).
    agent
        The planning agent's UAV index.
    step
        The simulation step: which past observations a message may carry.
    x_guess
        The warm start, a plan vector of ``problem`` (the shifted previous plan).
    keep_all
        Also keep every solved sequence with its true cost in ``Plan.candidates``.
    max_solves
        NLPs solved at most (``planner.max_solves``), before the fallbacks of step 4.
    explore_margin
        How close to the incumbent's cost, relatively, a runner-up must be to be solved
        with the budget left.

    Returns
    -------
    Plan
        The plan with the lowest true cost found, in world numbering, with the numbers of
        NLP solves, failures, IPOPT iterations and sequences scored without an NLP; or
        :meth:`Plan.all_failed` when no solve succeeded.
    """
    start = time.perf_counter()
    frame = (
        AgentFrame(problem, inputs, agent) if AgentFrame.applies(problem, inputs, agent) else None
    )
    if frame is not None:
        fp, fin, fagent, xg = frame.problem, frame.inputs, 0, frame.x_to_frame(x_guess)
    else:
        fp, fin, fagent, xg = problem, inputs, agent, np.asarray(x_guess, float)
    st, sc = fp.structure, fp.scenario
    H = st.horizon
    guess_positions = fp.positions(xg, fp.pack_params(fin, CommParams.none(st)))
    guess_paths = plan_paths(guess_positions, sc.comm_range, fagent)

    tried: dict[CommSequence, tuple | None] = {}
    params: dict[CommSequence, np.ndarray] = {}
    solves, failed, iterations, statuses, n_scored = 0, 0, 0, set(), 0

    def solve(seq: CommSequence, parent: CommSequence | None = None, start=None):
        """Solve ``seq``'s NLP from ``start`` (default x_guess), or from the solution of
        ``parent`` (the solved candidate whose trajectory proposed it) when there is one and
        it is near (:func:`warm_start_applies`)."""
        nonlocal solves, failed, iterations
        comm = encode_comm(st, fagent, seq, guess_positions, sc.comm_range, guess_paths)
        p = params[seq] = fp.pack_params(fin, comm)
        warm = None
        if tried.get(parent) is not None:
            near = warm_start_applies(fp, tried[parent][0].x, params[parent], p)
            warm = tried[parent][0].start if near else None
        sol = fp.solve(p, xg if start is None else start, warm)
        solves += 1
        iterations += max(sol.iterations, 0)
        statuses.add(sol.status)
        if not sol.success:
            failed += 1
            tried[seq] = None
            return None
        tried[seq] = (sol, *true_cost(fp, sol.x, fin, fagent, seq))
        return tried[seq]

    def best_solved():
        done = [(seq, v) for seq, v in tried.items() if v is not None]
        return min(done, key=lambda item: item[1][1]) if done else None

    # the seed: the local-search pick on the warm-start trajectory
    scorer = SequenceScorer(fp, fin, fagent, step, xg)
    quiet, _ = scorer.descend([0] * H)
    n_scored += scorer.n_evaluated
    queue: list[tuple[CommSequence, CommSequence | None]] = [(scorer.sequence(quiet), None)]
    searched: dict[CommSequence, SequenceScorer] = {}
    while queue and len(tried) < max_solves:
        for seq, parent in queue:
            if seq not in tried and len(tried) < max_solves:
                solve(seq, parent)
        # search each solved incumbent's own trajectory; its cheaper picks are solved next
        picks: list[tuple[float, CommSequence, CommSequence]] = []
        for seq, result in list(tried.items()):
            if result is None or seq in searched:
                continue
            scorer = searched[seq] = SequenceScorer(fp, fin, fagent, step, result[0].x)
            indices, cost = scorer.descend([scorer.options[k].index(d) for k, d in enumerate(seq)])
            n_scored += scorer.n_evaluated
            pick = scorer.sequence(indices)
            if pick not in tried:
                picks.append((cost, pick, seq))
        queue = [(pick, seq) for _, pick, seq in sorted(picks, key=lambda item: item[0])]
    # budget left: the incumbent's runners-up on its own trajectory, which may pay once
    # the kinematics adapt (e.g. a message moved by a step)
    incumbent = best_solved()
    if incumbent is not None and incumbent[0] in searched:
        scorer = searched[incumbent[0]]
        ranked = scorer.ranked()
        limit = scorer.seen[ranked[0]] * (1.0 + explore_margin)
        for indices in ranked:
            if len(tried) >= max_solves or scorer.seen[indices] > limit:
                break
            if scorer.sequence(indices) not in tried:
                solve(scorer.sequence(indices), incumbent[0])
    silent = (None,) * H
    if best_solved() is None and silent not in tried:
        solve(silent)  # the searched picks failed: the silent plan is the safe fallback
    if best_solved() is None:  # that failed too: the silent plan from another start
        solve(silent, start=backup_start(fp, fin))

    incumbent = best_solved()
    if incumbent is None:
        best = Plan.all_failed(statuses)
    else:
        seq, (sol, cost, terms) = incumbent
        x = sol.x
        # a sequence scored on a solved trajectory is a plan too (that trajectory, those
        # messages, its true cost known): the cheapest wins where it undercuts the solves
        for parent, scorer in searched.items():
            indices, value = min(scorer.seen.items(), key=lambda item: item[1])
            if value < cost - 1e-12 * abs(cost):
                seq, x, sol = scorer.sequence(indices), scorer.x, tried[parent][0]
                cost, terms = true_cost(fp, x, fin, fagent, seq)
        best = Plan(x, cost, seq, sol.status, 0, 0, 0, 0.0, terms)
        best.mark_separation(fp, fp.pack_params(fin, CommParams.none(st)))
    best.n_candidates, best.n_failed, best.iterations = solves, failed, iterations
    best.n_scored = n_scored
    retry_separation(fp, fin, fagent, best, xg)
    if keep_all:
        best.candidates = [(s, v[1]) for s, v in tried.items() if v is not None]
    if frame is not None:
        best = frame.plan_from_frame(best)
    best.seconds = time.perf_counter() - start
    return best


SearchFn = Callable[..., Plan]
SEARCHES: dict[str, SearchFn] = {"exhaustive": exhaustive_search, "fast": fast_search}
