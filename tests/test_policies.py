"""The baselines (greedy, fixed, centralized) on tiny scenes, through the shared NLP builder."""

from __future__ import annotations

from dataclasses import replace as dc_replace

import numpy as np
import pytest

from nbo_casadi.comm import CommParams
from nbo_casadi.policies import (
    PLANNERS,
    closest_in_range,
    fixed_sequence,
    make_planner,
    view_inputs,
)
from nbo_casadi.scenario import replace
from nbo_casadi.simulation import act, plan_all, run, sense_and_track, start, views
from nbo_casadi.tracker import Tracker

TINY = {"planner.horizon": 2, "planner.history": 0, "planner.search": "exhaustive"}


@pytest.fixture(scope="module")
def scene(two_uav):
    return replace(two_uav, steps=3, **TINY)


@pytest.fixture(scope="module")
def three(three_uav):
    """Three UAVs in a row, closest neighbours without ties: 0 <-> 1 (150 m), 2 -> 1 (400 m)."""
    data = three_uav.to_dict()
    data["uavs"] = [
        {"x": -150.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
        {"x": 0.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
        {"x": 400.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
    ]
    from nbo_casadi.scenario import parse_scenario

    return parse_scenario(data, "three-in-a-row", {"steps": 3, **TINY})


def test_every_policy_name_has_a_planner_and_every_search_a_function():
    """The names are declared once, as the scenario keys' choices; the registries follow."""
    from nbo_casadi import scenario
    from nbo_casadi.search import SEARCHES

    assert tuple(PLANNERS) == scenario.POLICIES == ("nbo", "greedy", "fixed", "centralized")
    assert tuple(SEARCHES) == scenario.SEARCHES
    assert scenario.KEYS["policy"].choices == scenario.POLICIES


# ----- greedy ----------------------------------------------------------------------------------
def test_greedy_sends_nothing_and_plans_its_own_uav_only(scene):
    result = run(replace(scene, policy="greedy"))
    assert result.policy == "greedy"
    assert result.metrics["messages_sent"] == 0 and result.metrics["avg_comm_cost"] == 0.0
    for step in result.steps:
        assert step["messages"] == []
        for d in step["decisions"]:
            assert d["message"] is None and d["fallback"] is None
            assert d["sequence"] == [None] * scene.horizon
            assert d["n_candidates"] == 1  # one NLP: no comm search


def _first_views(scenario, policy):
    state = start(scenario, policy=policy)
    sense_and_track(state)
    return state.planner, views(state)


def _move_other_uav(view, other):
    states = view.uav_states.copy()
    states[other] += [350.0, -120.0, 7.0, 1.2]  # elsewhere, faster, another heading
    history = view.uav_history.copy()
    history[:, other] += 500.0
    return dc_replace(view, uav_states=states, uav_history=history)


def test_greedy_plan_ignores_the_other_uavs(scene):
    planner, (view, _) = _first_views(scene, "greedy")
    a = planner.plan(view)
    b = planner.plan(_move_other_uav(view, 1))
    assert a.plan.success and b.plan.success
    assert np.asarray(a.plan.x).size == np.asarray(b.plan.x).size
    # its NLP is the N = 1 problem: controls and states of its own UAV only
    assert np.asarray(a.plan.x).size == scene.horizon * (2 + 4)
    np.testing.assert_array_equal(a.control, b.control)
    np.testing.assert_array_equal(a.plan.x, b.plan.x)
    # not vacuous: the joint nbo plan does react to where the other UAV is
    nbo, (nview, _) = _first_views(scene, "nbo")
    c, d = nbo.plan(nview), nbo.plan(_move_other_uav(nview, 1))
    assert not np.allclose(c.plan.x, d.plan.x)


# ----- fixed -----------------------------------------------------------------------------------
def _expected_receiver(positions, sender, comm_range):
    d = [np.hypot(*(np.subtract(positions[j], positions[sender]))) for j in range(len(positions))]
    inside = [(d[j], j) for j in range(len(positions)) if j != sender and d[j] < comm_range]
    return min(inside)[1] if inside else None


@pytest.mark.parametrize("comm_range", [1500.0, 350.0])
def test_fixed_sends_current_observation_to_closest_in_range_neighbour(three, comm_range):
    scenario = replace(three, policy="fixed", **{"network.comm_range": comm_range})
    result = run(scenario)
    silent = 0
    for step in result.steps:
        positions = [u[0:2] for u in step["uavs"]]
        sent = {m["sender"]: m for m in step["messages"]}
        for i in range(3):
            g = _expected_receiver(positions, i, comm_range)
            if g is None:
                silent += 1
                assert i not in sent
                continue
            assert sent[i]["receiver"] == g
            assert sent[i]["observation_step"] == step["step"]  # l = k
            assert sent[i]["delivered"]
            assert sent[i]["path"] == [i, g]  # direct link
            assert sent[i]["path_cost"] == pytest.approx(
                scenario.alpha * np.hypot(*np.subtract(positions[g], positions[i]))
            )
    if comm_range == 1500.0:  # everyone in range: 0 <-> 1 and 2 -> 1
        assert silent == 0
        assert [(m["sender"], m["receiver"]) for m in result.steps[0]["messages"]] == [
            (0, 1),
            (1, 0),
            (2, 1),
        ]
    else:  # UAV 2 is 400 m from the nearest: out of range, it sends nothing
        assert silent >= 1
    assert closest_in_range(np.array([[0, 0], [10, 0], [5, 0]]), 0, 100.0) == 2
    assert closest_in_range(np.array([[0, 0], [10, 0]]), 0, 10.0) is None  # d < d_c strictly


def test_fixed_books_the_fixed_scheme_with_beta_zero(three):
    scenario = replace(three, policy="fixed", **{"planner.beta": 100.0})
    planner, vs = _first_views(scenario, "fixed")
    view = vs[2]
    decision = planner.plan(view)
    plan = decision.plan
    assert plan.success and plan.n_candidates == 1
    assert plan.sequence[0] == (1, 0)  # UAV 1 is the closest now
    assert decision.message == (1, view.step)
    assert np.all(plan.terms.comm == 0.0)  # beta = 0 whatever the scenario's beta
    # the booked benefit: the same plan without the fixed messages has a larger trace
    from nbo_casadi.nbo import build_problem

    planner_structure = _structure(scenario)
    problem = build_problem(scenario, planner_structure)
    assert view.agent == 2
    inputs = view_inputs(view, 0.0)  # own sensor only (e_2), beta = 0
    trace_none = problem.terms(
        plan.x, problem.pack_params(inputs, CommParams.none(planner_structure))
    ).trace
    assert plan.terms.trace.sum() < trace_none.sum() - 1e-6
    # and the booked sequence is the rule applied at the warm-start positions
    x_guess = problem.initial_guess(view.uav_states, None)
    positions = problem.positions(
        x_guess, problem.pack_params(inputs, CommParams.none(planner_structure))
    )
    assert plan.sequence == fixed_sequence(positions, 2, scenario.comm_range, scenario.horizon)


def _structure(scenario):
    from nbo_casadi.nbo import ProblemStructure

    return ProblemStructure(scenario.n_uavs, scenario.n_targets, scenario.horizon, scenario.history)


# ----- centralized -----------------------------------------------------------------------------
def test_centralized_fuses_every_measurement_with_one_plan_per_step(three):
    scenario = replace(three, policy="centralized")
    state = start(scenario)
    assert state.planner.fuse_all
    s0 = state.agents[0].tracker
    reference = Tracker(s0._x0, s0._P0, state.F, state.Q, window=scenario.history + 2)
    for k in range(scenario.steps):
        observations = sense_and_track(state)
        reference.advance(k, observations)  # a tracker given every UAV's measurement
        for a in state.agents:
            np.testing.assert_allclose(a.tracker.means, reference.means, rtol=0, atol=1e-12)
            np.testing.assert_allclose(a.tracker.covariances, reference.covariances, atol=1e-12)
        decisions = plan_all(state)
        # one NLP per step for the whole team; each agent applies its own UAV's control
        assert sum(d.plan.n_candidates for d in decisions) == 1
        x = decisions[0].plan.x
        assert all(d.plan.x is x for d in decisions)
        problem_controls = _controls(scenario, x)
        for j, d in enumerate(decisions):
            assert d.message is None
            np.testing.assert_allclose(d.control, problem_controls[j, 0])
        record = act(state, decisions)
        assert record["messages"] == []
    # not vacuous: nbo agents do not hold the all-measurement tracks
    nbo = start(replace(scenario, policy="nbo"))
    obs = sense_and_track(nbo)
    ref = Tracker(s0._x0, s0._P0, nbo.F, nbo.Q, window=scenario.history + 2)
    ref.advance(0, obs)
    assert not np.allclose(nbo.agents[0].tracker.covariances, ref.covariances)


def _controls(scenario, x):
    from nbo_casadi.nbo import build_problem

    return build_problem(scenario, _structure(scenario)).controls(x)


def test_centralized_books_every_sensor(scene):
    result = run(replace(scene, policy="centralized"))
    assert result.metrics["messages_sent"] == 0 and result.metrics["avg_comm_cost"] == 0.0
    assert result.metrics["solves"] == scene.steps  # one plan per step, not one per agent
    tracks = result.steps[-1]["tracks"]
    assert tracks[0] == tracks[1]  # every agent holds the same (all-measurement) tracks


def test_unknown_policy_is_a_clear_error(scene):
    with pytest.raises(ValueError, match="not implemented"):
        make_planner(scene, "telepathy")
