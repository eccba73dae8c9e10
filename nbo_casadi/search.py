"""Searching an agent's comm sequence (SPEC "NBO plan"): the discrete half of the decision.

For each candidate comm sequence the continuous NLP is solved with the sequence as
parameters (relay paths fixed at the warm-start positions), then the true cost is
re-evaluated at the solved positions with Dijkstra path lengths. The lowest true cost wins.

``exhaustive`` enumerates all (1 + (N-1)(L+1))^H sequences: exact, exponential.
``fast`` (the default) searches them locally and solves up to ``max_solves`` = 3 NLPs:
polynomial (86 % same first action as exhaustive, mean cost gap 0.34 %; README.md).

Design of ``fast``, from measurements (two_uav, H = 6, 2-core machine shared with other
jobs; CPU times are the process's own, ``tools/bench.py`` prints the current table):

- Where the time goes. One IPOPT solve of the world-frame NLP took ~36 ms, 14 iterations;
  70 % of it was the exact Hessian of the covariance recursion (403 k SX instructions,
  dense in the 2 N H planned positions), evaluated by CasADi's virtual machine. Function
  values and gradients were < 5 %; IPOPT itself (MUMPS on a 125-row KKT system, inertia
  corrections) ~0.5 ms per iteration. Python around it: negligible. IPOPT options did not
  help: limited-memory Hessian 41-66 iterations (slower), adaptive mu 13 vs 14 iterations,
  warm start of x or multipliers 14-25 iterations; CasADi's SQP (qrqp, qpOASES, OSQP,
  DAQP) did not converge reliably on this nonconvex NLP.
- Agent frame (:class:`AgentFrame`): in a decentralized plan only the agent's own sensor is
  booked; building that structurally (the agent as UAV 0) drops N-1 sensor updates per step
  and target: Hessian 236 k instructions, a solve ~31 ms -> used by both searches.
- Compiled NLP (``nbo_casadi.compile``, opt-in ``NBO_COMPILE=1``): the Hessian costs 0.13 ms
  instead of ~2 ms, a solve ~9-11 ms CPU; the rest is IPOPT. Costs ~60-100 s of gcc once
  per structure (cached on disk).
- So a decision can afford 1-3 NLP solves, and the comm search must rank candidates
  without the NLP. :class:`SequenceScorer` evaluates the true cost J(x, sequence) of many
  sequences on one fixed joint trajectory x in one vectorised CasADi call (``map``; ~20 us
  per candidate). A best-improvement local search over single-step changes and swaps of two
  steps' decisions (O(H (N L + H)) candidates per move) finds a cheap sequence on that
  trajectory. Alternation: search on the warm start, solve the NLP for the pick, search
  again on the solved trajectory (from the pick and from silence), solve the cheapest
  unsolved picks there, up to ``max_solves``; the lowest true cost wins. On its own
  trajectory the incumbent is favoured (the trajectory was optimised for it), which is why
  a fixed-trajectory ranking can only shortlist, and why the NLPs decide.
- What it cannot see: a sequence whose value appears only after the kinematics adapt to it
  (at high beta the NLP moves the UAVs together to make links cheap); ranking all 729 L = 1
  sequences on a fixed trajectory put the exhaustive optimum first in 3 of 5 snapshots and
  within the top 6 in all. The quality numbers (same first action, cost gap) per beta and
  per ``max_solves`` are in the benchmark's table and README.md ("Performance").
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from dataclasses import replace as _replace

import casadi as ca
import numpy as np

from .compile import LazySolver
from .nbo import (
    CommParams,
    CommSequence,
    NBOProblem,
    PlanInputs,
    build_problem,
    comm_options,
    comm_sequences,
    encode_comm,
    plan_paths,
)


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
    trace_terms: np.ndarray | None = None  # (M, H)
    comm_terms: np.ndarray | None = None  # (H,)
    candidates: list[tuple[CommSequence, float]] = field(default_factory=list)
    n_scored: int = 0  # candidates scored on a fixed trajectory (fast search), no NLP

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
) -> tuple[float, np.ndarray, np.ndarray]:
    """Cost of plan x with each message's D re-evaluated by Dijkstra at the planned positions."""
    p_guess = problem.pack_params(inputs, CommParams.none(problem.structure))
    positions = problem.positions(x, p_guess)
    comm = encode_comm(problem.structure, agent, sequence, positions, problem.scenario.comm_range)
    trace, comm_terms = problem.terms(x, problem.pack_params(inputs, comm))
    return float(trace.sum() + comm_terms.sum()), trace, comm_terms


def solve_sequences(
    problem: NBOProblem,
    inputs: PlanInputs,
    agent: int,
    x_guess: np.ndarray,
    sequences: Sequence[CommSequence],
    keep_all: bool = False,
) -> Plan:
    """Solve the NLP for each sequence from ``x_guess``; return the best by true cost."""
    start = time.perf_counter()
    p_guess = problem.pack_params(inputs, CommParams.none(problem.structure))
    guess_positions = problem.positions(x_guess, p_guess)
    paths = plan_paths(guess_positions, problem.scenario.comm_range, agent)
    best: Plan | None = None
    failed, iterations, statuses, scored = 0, 0, set(), []
    for seq in sequences:
        comm = encode_comm(
            problem.structure, agent, seq, guess_positions, problem.scenario.comm_range, paths
        )
        sol = problem.solve(problem.pack_params(inputs, comm), x_guess)
        iterations += max(sol.iterations, 0)
        statuses.add(sol.status)
        if not sol.success:
            failed += 1
            continue
        cost, trace, comm_terms = true_cost(problem, sol.x, inputs, agent, seq)
        if keep_all:
            scored.append((seq, cost))
        if best is None or cost < best.cost:
            best = Plan(sol.x, cost, seq, sol.status, 0, 0, 0, 0.0, trace, comm_terms)
    if best is None:
        best = Plan.all_failed(statuses)
    best.n_candidates, best.n_failed, best.iterations = len(sequences), failed, iterations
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
    (:class:`AgentFrame`): the same NLPs with the UAVs relabelled, ~1.6x cheaper."""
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
        self.perm = np.array([agent] + [j for j in range(st.n_uavs) if j != agent])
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


_MAPS: dict[int, tuple[NBOProblem, ca.Function, dict[int, ca.Function]]] = {}


def _objective_map(problem: NBOProblem, n: int) -> ca.Function:
    """J(x, p) evaluated for n parameter columns at one x (CasADi ``map``), cached."""
    entry = _MAPS.get(id(problem))
    if entry is None or entry[0] is not problem:
        fn = problem.objective_fn
        solver = problem.solver
        if isinstance(solver, LazySolver) and not problem.n_lifted:
            # compiled nested NLP: J is its nlp_f, 2.6x faster
            _ = solver.function
            if solver.info is not None and solver.info.compiled:
                fn = ca.external("nlp_f", str(solver.info.library))
        entry = (problem, fn, {})
        _MAPS[id(problem)] = entry
    _, fn, maps = entry
    if n not in maps:
        maps[n] = fn.map(n)
    return maps[n]


class SequenceScorer:
    """The true cost (SPEC stage costs, Dijkstra D) of comm sequences on ONE fixed joint
    trajectory ``x``, many at a time.

    A sequence is a list of option indices, one per plan step, into :attr:`options`. Each
    option of step k changes only the step-k columns of ``comm_w``, ``link_use`` and
    ``no_path`` in the parameter vector, so p(sequence) = base + sum_k delta_k[option_k]
    and a batch of sequences is one vectorised call of J(x, p)."""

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
        positions = problem.positions(self.x, self.base)
        self.options = [comm_options(agent, N, L, step, k) for k in range(H)]
        paths = plan_paths(positions, sc.comm_range, agent)
        # the parameter change each single decision makes, through the one encoding
        # (encode_comm + pack_params are linear in the comm parameters, so they add up);
        # column offset[k] + o of ``delta`` is option o of step k
        self.offset = np.cumsum([0] + [len(opts) for opts in self.options[:-1]])
        self.delta = np.zeros((len(self.base), sum(len(opts) for opts in self.options)))
        for k, opts in enumerate(self.options):
            for o, d in enumerate(opts):
                if d is not None:
                    alone = tuple(d if n == k else None for n in range(H))
                    comm = encode_comm(st, agent, alone, positions, sc.comm_range, paths)
                    delta = problem.pack_params(inputs, comm) - self.base
                    self.delta[:, self.offset[k] + o] = delta
        self.n_evaluated = 0
        self.seen: dict[tuple[int, ...], float] = {}

    def params(self, batch: Sequence[Sequence[int]]) -> np.ndarray:
        """Parameter columns (n_p, len(batch)) of a batch of sequences."""
        columns = np.asarray(batch, int).T + self.offset[:, None]  # (H, n)
        return self.base[:, None] + self.delta[:, columns].sum(axis=1)

    def sequence(self, indices: Sequence[int]) -> CommSequence:
        return tuple(self.options[k][o] for k, o in enumerate(indices))

    def _valid(self, indices: Sequence[int]) -> bool:
        return all(0 <= o < len(self.options[k]) for k, o in enumerate(indices))

    def evaluate(self, batch: list[tuple[int, ...]]) -> np.ndarray:
        """Costs of a batch of sequences (index tuples); every result is remembered."""
        todo = [i for i in dict.fromkeys(batch) if i not in self.seen]
        if todo:
            params = self.params(todo)
            self.n_evaluated += len(todo)
            costs = _objective_map(self.problem, len(todo))(self.x, params)
            self.seen.update(zip(todo, np.asarray(costs).ravel().tolist(), strict=True))
        return np.array([self.seen[i] for i in batch])

    def cost(self, indices: Sequence[int]) -> float:
        return float(self.evaluate([tuple(indices)])[0])

    def costs(self, params: np.ndarray) -> np.ndarray:
        """Costs of raw parameter columns ``params`` (n_p, n) at the fixed trajectory."""
        self.n_evaluated += params.shape[1]
        return np.asarray(_objective_map(self.problem, params.shape[1])(self.x, params)).ravel()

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
    max_solves: int = 3,
) -> Plan:
    """Alternate comm and kinematics (design and numbers in the module docstring).

    1. local search over comm sequences on the warm-start trajectory (no NLP): pick s1;
    2. solve the NLP for s1; local search again on the solved trajectory, from s1 and from
       silence; the cheapest sequences found there that are not solved yet are solved next,
       until ``max_solves`` NLPs; a newly best plan's trajectory is searched again.
    The lowest true cost of the solved candidates wins. Every NLP is solved from ``x_guess``
    with the relay paths fixed at the guess positions, exactly as :func:`exhaustive_search`
    solves it, so when both pick the same sequence they return the same plan."""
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
    failed, iterations, statuses, n_scored = 0, 0, set(), 0

    def solve(seq: CommSequence):
        nonlocal failed, iterations
        comm = encode_comm(st, fagent, seq, guess_positions, sc.comm_range, guess_paths)
        sol = fp.solve(fp.pack_params(fin, comm), xg)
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

    scorer = SequenceScorer(fp, fin, fagent, step, xg)
    indices, _ = scorer.descend([0] * H)
    n_scored += scorer.n_evaluated
    queue = [scorer.sequence(indices)]
    searched: set[CommSequence] = set()
    while queue and len(tried) < max_solves:
        seq = queue.pop(0)
        if seq in tried:
            continue
        solve(seq)
        incumbent = best_solved()
        if incumbent is None or incumbent[0] in searched:
            continue
        # search again on the best trajectory so far; queue its cheapest unsolved picks
        best_seq, (sol, *_rest) = incumbent
        searched.add(best_seq)
        scorer = SequenceScorer(fp, fin, fagent, step, sol.x)
        start_idx = [scorer.options[k].index(d) for k, d in enumerate(best_seq)]
        scorer.descend(start_idx)
        scorer.descend([0] * H)
        n_scored += scorer.n_evaluated
        picks = [scorer.sequence(i) for i in scorer.ranked() if scorer.sequence(i) not in tried]
        # the first step's decision is the one applied: solve the best pick of every first
        # decision not solved yet before the runners-up of a first decision already solved
        covered = {seq[0] for seq, v in tried.items() if v is not None}
        diverse = []
        for pick in picks:
            if pick[0] not in covered:
                diverse.append(pick)
                covered.add(pick[0])
        rest = [pick for pick in picks if pick not in diverse]
        queue = (diverse + rest)[: max(max_solves - len(tried), 0)]
    silent = (None,) * H
    if best_solved() is None and silent not in tried:
        solve(silent)  # the searched picks failed: the silent plan is the safe fallback

    incumbent = best_solved()
    to_original = frame.sequence_from_frame if frame is not None else (lambda s: s)
    if incumbent is None:
        best = Plan.all_failed(statuses)
    else:
        seq, (sol, cost, trace, comm_terms) = incumbent
        x = frame.x_from_frame(sol.x) if frame is not None else sol.x
        best = Plan(x, cost, to_original(seq), sol.status, 0, 0, 0, 0.0, trace, comm_terms)
    best.n_candidates, best.n_failed, best.iterations = len(tried), failed, iterations
    best.n_scored = n_scored
    if keep_all:
        best.candidates = [(to_original(s), v[1]) for s, v in tried.items() if v is not None]
    best.seconds = time.perf_counter() - start
    return best


SearchFn = Callable[..., Plan]
SEARCHES: dict[str, SearchFn] = {"exhaustive": exhaustive_search, "fast": fast_search}
