"""The fast comm search against the exhaustive reference, on cases where exhaustive is cheap.

Every case is a real plan: the tiny scene's UAV and target states (plus shifts), the agent's
own prior tracks, and the NLP built by the shared builder. Exhaustive enumerates all
(1 + (N-1)(L+1))^H sequences; fast must land within the stated gap (0.5 %) of its cost, and
on hand-built cases with one clearly best sequence return exactly exhaustive's plan.
"""

from __future__ import annotations

import inspect
import itertools

import numpy as np
import pytest

from nbo_casadi.comm import CommParams, encode_comm
from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
from nbo_casadi.scenario import replace
from nbo_casadi.search import (
    SEARCHES,
    AgentFrame,
    SequenceScorer,
    exhaustive_search,
    fast_search,
    true_cost,
)
from nbo_casadi.simulation import prior_covariance

GAP = 0.005  # the documented bound on fast's relative cost gap to exhaustive


@pytest.fixture(scope="module")
def scene(two_uav):
    """two_uav with H = 3, L = 1: 3^3 = 27 comm sequences per decision (after step 0)."""
    return replace(two_uav, **{"planner.horizon": 3, "planner.history": 1})


def _case(scenario, agent, beta, shift=(0.0, 0.0), step=3):
    """(problem, inputs, x_guess) of agent's plan at ``step``, UAV 1 shifted by ``shift``."""
    s = scenario
    structure = ProblemStructure(s.n_uavs, s.n_targets, s.horizon, s.history)
    problem = build_problem(s, structure)
    uavs = np.array(s.uav_states, float)
    uavs[1, 0:2] += shift
    targets = np.array(s.target_states, float)
    sense = np.zeros(s.n_uavs)
    sense[agent] = 1.0
    inputs = PlanInputs(
        uavs,
        targets,
        np.repeat(prior_covariance(s)[None], s.n_targets, 0),
        np.repeat(uavs[None, :, 0:2], s.history, 0) - [0.0, 20.0],  # came from 20 m south
        np.repeat(targets[None, :, 0:2], s.history, 0),
        sense,
        beta,
    )
    return problem, inputs, problem.initial_guess(uavs, None)


def _costs(plan):
    return sorted(cost for _, cost in plan.candidates)


def test_fast_is_registered():
    assert SEARCHES["fast"] is fast_search and SEARCHES["exhaustive"] is exhaustive_search


@pytest.mark.parametrize(
    "agent, beta, shift",
    [(0, 1.0, (0, 0)), (1, 50.0, (0, 0)), (0, 100.0, (300, 0)), (1, 100.0, (-250, 150))],
)
def test_fast_within_gap_of_exhaustive(scene, agent, beta, shift):
    problem, inputs, x0 = _case(scene, agent, beta, shift)
    exact = exhaustive_search(problem, inputs, agent, 3, x0, keep_all=True)
    fast = fast_search(problem, inputs, agent, 3, x0)
    assert exact.success and fast.success
    assert exact.n_candidates == 27 and len(exact.candidates) == 27  # a real search ...
    costs = _costs(exact)
    assert costs[-1] - costs[0] > 0.01 * costs[0]  # ... whose candidates differ
    assert fast.n_candidates < exact.n_candidates  # fast solved fewer NLPs
    assert fast.cost <= exact.cost * (1 + GAP) + 1e-9
    # the reported cost is the true cost of the returned plan (world frame)
    cost, _ = true_cost(problem, fast.x, inputs, agent, fast.sequence)
    assert cost == pytest.approx(fast.cost, rel=1e-9)


@pytest.mark.parametrize(
    "agent, beta, expected",
    [
        (0, 0.0, None),  # comm is free: send at every step (exhaustive says which lag)
        (1, 0.0, None),
        (0, 1.0e3, ((None,) * 3)),  # comm costs 10 per metre: never send
        (1, 1.0e3, ((None,) * 3)),
    ],
)
def test_fast_equals_exhaustive_when_one_sequence_is_clearly_best(scene, agent, beta, expected):
    problem, inputs, x0 = _case(scene, agent, beta)
    exact = exhaustive_search(problem, inputs, agent, 3, x0, keep_all=True)
    costs = _costs(exact)
    assert costs[1] > costs[0] * 1.001  # one clearly best sequence (hand-built case)
    if expected is not None:
        assert exact.sequence == expected
    else:
        assert all(d is not None for d in exact.sequence)
    fast = fast_search(problem, inputs, agent, 3, x0)
    assert fast.sequence == exact.sequence
    # the same NLP from another start (warm): both stop within IPOPT's tolerance (1e-5)
    assert fast.cost == pytest.approx(exact.cost, rel=1e-7)
    # the same plan, warm starts aside: the last step's controls move no UAV within the
    # horizon (Euler: they set the state after it), so the cost is flat in them here
    controls = [problem.controls(plan.x)[:, :-1] for plan in (fast, exact)]
    np.testing.assert_allclose(*controls, atol=1e-6)


def test_fast_out_of_range_partner_is_never_booked(scene):
    # UAV 1 far beyond d_c: every message would have no path (no benefit, no_path_cost)
    problem, inputs, x0 = _case(scene, 0, 1.0, shift=(4000.0, 0.0))
    fast = fast_search(problem, inputs, 0, 3, x0)
    exact = exhaustive_search(problem, inputs, 0, 3, x0)
    assert exact.sequence == (None,) * 3 and fast.sequence == exact.sequence


def test_agent_frame_is_the_same_problem(scene):
    # agent 1's plan in its own frame (UAVs renumbered, own sensor only) has the same cost
    problem, inputs, x0 = _case(scene, 1, 50.0, shift=(120.0, 40.0))
    frame = AgentFrame(problem, inputs, 1)
    assert frame.problem.structure.own_sensor_only
    rng = np.random.default_rng(3)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.5, 0.5, (2, 3, 2)))
    np.testing.assert_allclose(frame.x_from_frame(frame.x_to_frame(x)), x)
    positions = problem.positions(
        x, problem.pack_params(inputs, CommParams.none(problem.structure))
    )
    for seq in [((0, 0), None, (0, 1)), (None, (0, 1), (0, 0)), (None, None, None)]:
        comm = encode_comm(problem.structure, 1, seq, positions, scene.comm_range)
        framed = tuple(None if d is None else (int(frame.inv[d[0]]), d[1]) for d in seq)
        assert frame.sequence_from_frame(framed) == seq
        fpos = positions[:, frame.perm]
        fcomm = encode_comm(frame.problem.structure, 0, framed, fpos, scene.comm_range)
        want = problem.objective(x, problem.pack_params(inputs, comm))
        got = frame.problem.objective(
            frame.x_to_frame(x), frame.problem.pack_params(frame.inputs, fcomm)
        )
        assert got == pytest.approx(want, rel=1e-12)


def test_scorer_costs_are_true_costs(scene):
    # the vectorised fixed-trajectory cost equals true_cost for every sequence
    problem, inputs, x0 = _case(scene, 0, 50.0, shift=(200.0, 0.0))
    rng = np.random.default_rng(5)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.5, 0.5, (2, 3, 2)))
    scorer = SequenceScorer(problem, inputs, 0, 3, x)
    all_indices = list(itertools.product(*[range(len(o)) for o in scorer.options]))
    assert len(all_indices) == 27
    got = scorer.costs(scorer.params(all_indices))
    for idx, cost in zip(all_indices, got, strict=True):
        want, _ = true_cost(problem, x, inputs, 0, scorer.sequence(idx))
        assert cost == pytest.approx(want, rel=1e-12)
    # coordinate descent ends at a point no single-step change improves
    best, value = scorer.descend([0, 0, 0])
    for k in range(3):
        for o in range(len(scorer.options[k])):
            trial = list(best)
            trial[k] = o
            assert scorer.cost(trial) >= value - 1e-9 * abs(value)


@pytest.mark.parametrize("step", [0, 3])
def test_scorer_params_are_the_sequences_own_encoding(three_uav, step):
    """The scorer's parameter columns (single decisions' changes, added up) are exactly
    pack_params of encode_comm of each sequence at the trajectory's relay paths: three UAVs,
    a range that leaves one unreachable at some nodes (no-path entries), and at step 0 fewer
    options at the first plan steps (no observation a step old yet)."""
    sc = replace(
        three_uav, **{"planner.horizon": 3, "planner.history": 1, "network.comm_range": 300.0}
    )
    problem, inputs, _ = _case(sc, 0, 20.0, shift=(150.0, 100.0), step=step)
    rng = np.random.default_rng(11)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.5, 0.5, (3, 3, 2)))
    scorer = SequenceScorer(problem, inputs, 0, step, x)
    assert len({len(o) for o in scorer.options}) == (2 if step == 0 else 1)
    positions = problem.positions(x, scorer.base)
    everything = list(itertools.product(*[range(len(o)) for o in scorer.options]))
    got = scorer.params(everything)
    no_path = 0
    for column, indices in zip(got.T, everything, strict=True):
        comm = encode_comm(problem.structure, 0, scorer.sequence(indices), positions, 300.0)
        np.testing.assert_array_equal(column, problem.pack_params(inputs, comm))
        no_path += int(comm.no_path.any())
    assert 0 < no_path < len(everything)


def test_fast_in_a_run_is_deterministic(scene):
    from nbo_casadi.simulation import run

    fast = replace(scene, steps=3, **{"planner.search": "fast", "planner.beta": 50.0})
    a, b = run(fast), run(fast)

    def key(result):
        return [
            [(d["control"], d["sequence"], d["message"]) for d in step["decisions"]]
            for step in result.steps
        ]

    assert key(a) == key(b)
    assert all(d["n_candidates"] >= 1 for s in a.steps for d in s["decisions"])


def test_explore_margin_only_cuts_runner_up_solves(scene):
    """explore_margin bounds the runner-up stage: a zero margin solves no more NLPs than
    the default, an unbounded one spends the whole budget, and every variant stays within
    the stated gap of exhaustive."""
    problem, inputs, x0 = _case(scene, 1, 50.0)
    exact = exhaustive_search(problem, inputs, 1, 3, x0)
    plans = {
        m: fast_search(problem, inputs, 1, 3, x0, explore_margin=m) for m in (0.0, 0.02, np.inf)
    }
    assert plans[0.0].n_candidates <= plans[0.02].n_candidates <= plans[np.inf].n_candidates
    default_budget = inspect.signature(fast_search).parameters["max_solves"].default
    assert plans[np.inf].n_candidates == default_budget == 2
    for plan in plans.values():
        assert plan.cost <= exact.cost * (1 + GAP) + 1e-9


@pytest.mark.parametrize(
    "beta, n_messages, near",
    [(1.0, 3, True), (100.0, 1, True), (100.0, 3, False)],
)
def test_warm_start_rule_is_the_relative_rise_of_the_objective(scene, beta, n_messages, near):
    """warm_start_applies compares J at the parent's solution under the candidate's and the
    parent's parameters: checked against J evaluated directly, for messages after the
    silent plan. At this start the tracks are uncertain: three messages at beta 1 cut J by a
    quarter (near); one at beta 100 costs about what it gains (+1 %, near); three at beta
    100 raise J by 12 % (far: cold start)."""
    from nbo_casadi import search

    problem, inputs, x0 = _case(scene, 0, beta)
    st = problem.structure
    positions = problem.positions(x0, problem.pack_params(inputs, CommParams.none(st)))
    p_silent = problem.pack_params(inputs, CommParams.none(st))
    talk = tuple((1, 0) if k < n_messages else None for k in range(st.horizon))
    p_talk = problem.pack_params(
        inputs, encode_comm(st, 0, talk, positions, problem.scenario.comm_range)
    )
    parent = problem.solve(p_silent, x0)
    assert parent.success
    j_parent, j_talk = (problem.objective(parent.x, p) for p in (p_silent, p_talk))
    rise = (j_talk - j_parent) / abs(j_parent)
    assert abs(rise - search.WARM_START_MAX_RISE) > 1e-3  # not a borderline case
    want = rise <= search.WARM_START_MAX_RISE
    assert search.warm_start_applies(problem, parent.x, p_silent, p_talk) == want
    assert search.warm_start_applies(problem, parent.x, p_silent, p_silent)
    assert want == near


@pytest.mark.parametrize(
    "search_kind, beta, steps, refusals",
    [("fast", 50.0, 4, False), ("exhaustive", 100.0, 2, True)],
)
def test_warm_start_rule_leaves_the_decisions_unchanged(
    scene, monkeypatch, search_kind, beta, steps, refusals
):
    """The rule only picks where IPOPT starts: a short run makes the same decisions
    (sequences, controls to 1e-6) as one that warm-starts every candidate and one that
    warm-starts none. Every candidate the rule refuses is solved cold (no warm start handed
    to the solve), every one it admits warm. The fast search's candidates are neighbours of
    its seed: at beta 50 the rule admits each. Exhaustive at beta 100 enumerates every
    sequence after the first solved (silent) one, and the rule refuses those whose many
    messages raise J by more than 8 %."""
    from nbo_casadi import search
    from nbo_casadi.nbo import NBOProblem
    from nbo_casadi.simulation import run

    sc = replace(scene, steps=steps, **{"planner.search": search_kind, "planner.beta": beta})
    rule, solve = search.warm_start_applies, NBOProblem.solve
    pending, solves = [], []  # the rule's verdict on the next solve; (verdict, cold) per solve

    def recorded_rule(*args):
        pending.append(bool(rule(*args)))
        return pending[-1]

    def recorded_solve(self, p, x0, warm=None):
        solves.append((pending.pop() if pending else None, warm is None))
        return solve(self, p, x0, warm)

    monkeypatch.setattr(search, "warm_start_applies", recorded_rule)
    monkeypatch.setattr(NBOProblem, "solve", recorded_solve)

    def decisions(max_rise):
        """The run's (sequence, control) per decision, and its judged solves."""
        monkeypatch.setattr(search, "WARM_START_MAX_RISE", max_rise)
        solves.clear()
        result = run(sc)
        judged = [(verdict, cold) for verdict, cold in solves if verdict is not None]
        assert judged and all(cold == (not verdict) for verdict, cold in judged)
        keys = [[(d["sequence"], d["control"]) for d in s["decisions"]] for s in result.steps]
        return keys, judged

    ruled, judged = decisions(search.WARM_START_MAX_RISE)
    n_refused = sum(not verdict for verdict, _ in judged)
    assert (n_refused > 0) == refusals, n_refused  # and the refused ones started cold
    for max_rise, warm in ((np.inf, True), (-np.inf, False)):
        other, other_judged = decisions(max_rise)
        assert len(other_judged) == len(judged)  # the same candidates, judged alike
        assert all(verdict == warm for verdict, _ in other_judged)
        assert [[s for s, _ in step] for step in ruled] == [[s for s, _ in step] for step in other]
        for a, b in zip(ruled, other, strict=True):
            for (_, ca_), (_, cb) in zip(a, b, strict=True):
                assert np.allclose(ca_, cb, atol=1e-6)


@pytest.mark.parametrize("budget", [1, 2, 3])
def test_plan_is_the_cheapest_found_at_its_true_cost(scene, budget):
    """The chosen plan is a solved candidate or a sequence scored on a solved trajectory:
    either way its cost is the true cost of its (x, sequence), and no solved candidate is
    cheaper."""
    problem, inputs, x0 = _case(scene, 1, 50.0)
    plan = fast_search(problem, inputs, 1, 3, x0, max_solves=budget, keep_all=True)
    want, _ = true_cost(problem, plan.x, inputs, 1, plan.sequence)
    assert plan.cost == pytest.approx(want, rel=1e-12)
    assert plan.n_candidates <= budget
    assert plan.cost <= min(cost for _, cost in plan.candidates) * (1 + 1e-12)


@pytest.mark.parametrize("beta", [1.0, 200.0])
def test_a_decision_whose_every_solve_fails_retries_the_silent_plan_from_the_backup_start(
    scene, beta, monkeypatch
):
    """IPOPT fails wherever it starts from the warm start (a stand-in for a hard snapshot):
    the searched picks and the silent plan from the warm start fail, and the silent plan is
    solved once more from the backup-circle plan, so the decision still has a plan, the
    silent one, at its true cost."""
    from nbo_casadi import nbo as nbo_mod
    from nbo_casadi.search import backup_start

    problem, inputs, x0 = _case(scene, 1, beta)
    frame = AgentFrame(problem, inputs, 1)
    backup = backup_start(frame.problem, frame.inputs)
    solve = nbo_mod.NBOProblem.solve
    starts = []

    def failing_unless_backup(self, p, x, warm=None):
        starts.append(np.allclose(x, backup))
        if starts[-1]:
            return solve(self, p, x, warm)
        return nbo_mod.SolveResult(np.asarray(x, float), float("nan"), "failed", False, 3, 0.0)

    monkeypatch.setattr(nbo_mod.NBOProblem, "solve", failing_unless_backup)
    plan = fast_search(problem, inputs, 1, 3, x0)
    assert plan.success and plan.sequence == (None,) * scene.horizon
    assert starts[-1] and not any(starts[:-1])  # the backup start only after the others
    assert plan.n_failed == len(starts) - 1 and plan.n_candidates == len(starts)
    want, _ = true_cost(problem, plan.x, inputs, 1, plan.sequence)
    assert plan.cost == pytest.approx(want, rel=1e-12)
