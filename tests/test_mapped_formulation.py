"""solver.formulation: mapped, the joint plan of an agent with one target's recursion a CasADi
function mapped over the targets (docs/model.md, 9): the same NLP as the unrolled one."""

import casadi as ca
import numpy as np
import pytest

from nbo_casadi import nbo
from nbo_casadi.comm import CommParams, encode_comm
from nbo_casadi.compile import instructions
from nbo_casadi.inspection import formulation
from nbo_casadi.nbo import ProblemStructure
from nbo_casadi.scenario import problem_size, replace
from nbo_casadi.simulation import run
from nbo_casadi.teams import team_scenario

from .conftest import assert_scorer_is_true_cost, assert_split_is_casadis_own
from .test_nbo import random_controls, random_inputs

MAPPED = {"solver.formulation": "mapped"}
NESTED = {"solver.formulation": "nested"}


def _pair(sc, own_sensor_only=True):
    """(mapped, nested) builds of ``sc``'s joint agent-frame NLP, uncached."""
    st = ProblemStructure(
        sc.n_uavs, sc.n_targets, sc.horizon, sc.history, own_sensor_only=own_sensor_only
    )
    built = [nbo._build(nbo._model_only(replace(sc, **keys)), st) for keys in (MAPPED, NESTED)]
    return (*built, st)


def _snapshot(problem, st, sc, seed):
    """A random plan x and the p of a comm sequence with a message at most steps."""
    rng = np.random.default_rng(seed)
    inputs = random_inputs(problem, rng, beta=5.0, share=sc.booked_share)
    x = problem.rollout(inputs.uav_states, random_controls(problem, rng))
    positions = problem.positions(x, problem.pack_params(inputs, CommParams.none(st)))
    options = [None, (1, 0), (2, 0)] + [(1, 1), (2, 1)] * (sc.history > 0)
    sequence = tuple(options[int(rng.integers(len(options)))] for _ in range(sc.horizon))
    comm = encode_comm(st, 0, sequence, positions, sc.comm_range)
    return inputs, x, comm


KEYS = [
    {},  # the shipped scene: team cost-to-go, separation 25 m
    {"planner.ectg": "own", "uav.min_separation": 0.0},
    {"network.delay_steps": 1, "network.loss_probability": 0.3},
    {"planner.ectg": "none", "planner.history": 0},
]
IDS = ["team", "own-no-separation", "delay-loss", "no-ectg-no-history"]


@pytest.mark.parametrize("keys", KEYS, ids=IDS)
def test_the_mapped_joint_nlp_is_the_unrolled_one(three_uav, keys):
    """The mapped joint agent-frame NLP has the nested one's cost terms, objective and
    constraints, on random plans and comm sequences, with each step's message-sender
    position lifted (a variable and its defining equality, zero at the start); its exact
    Hessian is a fraction of the nested one's size."""
    sc = replace(three_uav, **keys)
    mapped, nested, st = _pair(sc)
    assert nbo._mapped(mapped.scenario, st) and mapped.message_scoring is not None
    n_sel = sc.horizon if sc.ectg != "none" else sc.horizon - sc.booking_delay
    assert mapped.n_lifted == 2 * n_sel and nested.n_lifted == 0 and mapped.n_x == nested.n_x
    for seed in range(3):
        inputs, x, comm = _snapshot(nested, st, sc, seed)
        p, pn = mapped.pack_params(inputs, comm), nested.pack_params(inputs, comm)
        np.testing.assert_array_equal(p, pn)  # the same parameters: no mapped-only ones
        a, b = mapped.terms(x, p), nested.terms(x, pn)
        for name in ("trace", "comm", "ectg"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-9)
        assert b.trace.sum() > 0 and (sc.ectg == "none" or b.ectg.sum() > 0)
        assert mapped.objective(x, p) == pytest.approx(nested.objective(x, pn), rel=1e-12)
        fg = [
            ca.Function("fg", [q.nlp["x"], q.nlp["p"]], [q.nlp["f"], q.nlp["g"]])
            for q in (mapped, nested)
        ]
        xm, xn = mapped.nlp_x0(x, p), nested.nlp_x0(x, pn)
        (fm, gm), (fn, gn) = fg[0](xm, p), fg[1](xn, pn)
        assert float(fm) == pytest.approx(float(fn), rel=1e-12)
        gm, gn = np.asarray(gm).ravel(), np.asarray(gn).ravel()
        for group, (i, j) in nested.g_groups.items():
            k, m = mapped.g_groups[group]
            np.testing.assert_allclose(gm[k:m], gn[i:j], rtol=1e-12, atol=1e-9)
        i, j = mapped.g_groups["lifted"]
        assert j - i == 2 * n_sel and np.max(np.abs(gm[i:j])) < 1e-12
    assert formulation(mapped).startswith("mapped: ") and formulation(nested).startswith("nested")


def test_the_mapped_hessian_is_one_targets_block_whatever_m_is():
    """The mapped joint NLP's Lagrangian Hessian (SX instructions of every function it calls)
    is nearly the same for 2 and 6 targets; the nested one's grows with M."""
    size = {}
    for m in (2, 6):
        for form in ("mapped", "nested"):
            sc = team_scenario(3, m, {"steps": 3, "solver.formulation": form})
            st = ProblemStructure(3, m, sc.horizon, sc.history, own_sensor_only=True)
            problem = nbo._build(nbo._model_only(sc), st)
            size[form, m] = instructions(problem.solver.get_function("nlp_hess_l"))
    assert size["mapped", 6] < 1.05 * size["mapped", 2]
    assert size["nested", 6] > 2.5 * size["nested", 2]
    assert size["mapped", 2] < size["nested", 2] / 2


@pytest.mark.parametrize("keys", KEYS, ids=IDS)
def test_the_mapped_joint_derivatives_split_at_the_block_are_casadis_own(three_uav, keys):
    """IPOPT's gradient and Lagrangian Hessian of the mapped joint NLP, split at the target
    block (its planned inputs: the agent's path, the lifted sender positions, the other
    UAVs' end positions), equal CasADi's own of the whole graph, with the same sparsity."""
    sc = replace(three_uav, **keys)
    mapped, nested, st = _pair(sc)
    rng = np.random.default_rng(12)
    for seed in range(2):
        inputs, x, comm = _snapshot(nested, st, sc, seed)
        assert_split_is_casadis_own(mapped, x, mapped.pack_params(inputs, comm), rng)


def test_a_mapped_neighbours_plan_splits_its_derivatives_alike(three_uav):
    """planner.neighbours with solver.formulation mapped: the planned neighbour's positions
    enter the block's sender and end inputs, lifted and selected like a joint plan's; the
    split derivatives are CasADi's own and the cost terms the nested frame's."""
    from dataclasses import replace as dc_replace

    sc = replace(three_uav, **{"planner.coordination": "joint", "planner.neighbours": 1})
    st = ProblemStructure(
        3, sc.n_targets, sc.horizon, sc.history, own_sensor_only=True, shared_plans=True,
        neighbours=1,
    )  # fmt: skip
    mapped, auto = (nbo._build(nbo._model_only(replace(sc, **k)), st) for k in (MAPPED, {}))
    assert mapped.n_lifted > 0 and auto.n_lifted == 0 and "hess_lag" not in auto.options
    rng = np.random.default_rng(13)
    inputs = random_inputs(mapped, rng, beta=5.0)
    plan = inputs.uav_states[2] + np.outer(np.arange(1, sc.horizon + 1), [20.0, 0.0, 0.0, 0.0])
    inputs = dc_replace(inputs, other_plans=plan[None])
    x = mapped.rollout(inputs.uav_states, random_controls(mapped, rng))
    positions = mapped.positions(x, mapped.pack_params(inputs, CommParams.none(st)))
    sequence = ((1, 0), (2, 1), None, (2, 0), (1, 1), (2, 0))[: sc.horizon]
    p = mapped.pack_params(inputs, encode_comm(st, 0, sequence, positions, sc.comm_range))
    a, b = mapped.terms(x, p), auto.terms(x, p)
    for name in ("trace", "comm", "ectg"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-9)
    assert_split_is_casadis_own(mapped, x, p, rng)


def test_the_mapped_joint_solve_is_the_nested_solve(three_uav):
    """IPOPT reaches the nested NLP's optimum on the mapped one."""
    mapped, nested, st = _pair(three_uav)
    for seed in (4, 5):
        inputs, x, comm = _snapshot(nested, st, three_uav, seed)
        p = nested.pack_params(inputs, comm)
        a, b = mapped.solve(p, x), nested.solve(p, x)
        assert a.success and b.success
        assert a.objective == pytest.approx(b.objective, rel=1e-7)
        # (the last step's controls move only V and theta at node H, which no cost term reads)
        np.testing.assert_allclose(
            mapped.controls(a.x)[:, :-1], nested.controls(b.x)[:, :-1], atol=1e-4
        )


def test_the_joint_scorer_on_a_mapped_nlp_splits_off_the_comm_cost_exactly(three_uav):
    """The comm search's split scorer (belief of the messages' arguments plus each decision's
    comm cost) serves the mapped joint plan: each sequence's true cost at the fixed plan."""
    sc = replace(three_uav, **{"planner.beta": 30.0})
    mapped, _nested, st = _pair(sc)
    inputs, x, _ = _snapshot(mapped, st, sc, 6)
    assert_scorer_is_true_cost(mapped, inputs, 3, x, np.random.default_rng(6))


def test_a_plan_that_books_every_sensor_is_built_as_auto_builds_it(three_uav):
    """The centralized reference books every UAV's sensor: mapped leaves it to auto (nested
    at 3 x 2, lifted from N M >= 12), and the size cap sizes that NLP."""
    sc = replace(three_uav, **MAPPED)
    st = ProblemStructure(sc.n_uavs, sc.n_targets, sc.horizon, sc.history)
    assert not nbo._mapped(sc, st) and not nbo._lifted(sc, st)
    big = ProblemStructure(4, 4, sc.horizon, sc.history)
    assert not nbo._mapped(sc, big) and nbo._lifted(sc, big)
    for n in (2, 8):
        size, auto = problem_size(n, n, 6, 1, "mapped"), problem_size(n, n, 6, 1)
        assert size["formulation"] == "mapped" and size["memory_bytes"] == auto["memory_bytes"]
        assert size["variables"] == 6 * n * 6  # controls and states, nothing lifted


def test_a_mapped_run_flies_the_nested_run(three_uav):
    """Eight steps of three_uav (nested under auto) with the mapped plan: the same messages
    over the same paths, and the same UAV states to IPOPT's tolerance (the two NLPs reach the
    same optimum by other iterates)."""
    sc = replace(three_uav, steps=8)
    a, b = run(sc).steps, run(replace(sc, **MAPPED)).steps

    def sent(steps):
        keys = ("sender", "receiver", "observation_step", "path", "delivered")
        return [[tuple(m[k] for k in keys) for m in s["messages"]] for s in steps]

    assert sent(a) == sent(b) and sum(map(len, sent(a))) > 0
    np.testing.assert_allclose([s["uavs"] for s in a], [s["uavs"] for s in b], atol=1e-4)


def test_auto_maps_an_agents_joint_plan_from_twelve_pairs_and_lifts_the_centralized_one():
    """solver.formulation auto: an agent's own joint plan of N M >= 12 is the mapped NLP (the
    same graph as mapped builds: lifted senders, split derivatives), below 12 nested; the
    plan that books every sensor is lifted from 12 pairs; the shared-plan frame with
    neighbours keeps its mapped block without lifting its senders."""
    sc = team_scenario(3, 4, {"steps": 3})
    H, L = sc.horizon, sc.history
    agent = ProblemStructure(3, 4, H, L, own_sensor_only=True)
    auto = nbo._build(nbo._model_only(sc), agent)
    mapped = nbo._build(nbo._model_only(replace(sc, **MAPPED)), agent)
    assert nbo._mapped(sc, agent) and not nbo._lifted(sc, agent)
    assert auto.n_lifted == mapped.n_lifted == 2 * H and "hess_lag" in auto.options
    assert instructions(auto.solver.get_function("nlp_hess_l")) == instructions(
        mapped.solver.get_function("nlp_hess_l")
    )
    small = ProblemStructure(3, 2, H, L, own_sensor_only=True)
    assert not nbo._mapped(sc, small) and not nbo._lifted(sc, small)
    central = ProblemStructure(3, 4, H, L)
    assert nbo._lifted(sc, central) and not nbo._mapped(sc, central)
    team = team_scenario(4, 4, {"steps": 3})
    frame = ProblemStructure(4, 4, H, L, own_sensor_only=True, shared_plans=True, neighbours=1)
    neighbours = nbo._build(nbo._model_only(team), frame)
    assert neighbours.message_scoring is not None and neighbours.n_lifted == 0
