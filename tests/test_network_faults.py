"""Delayed and lost messages: when a message reaches the receiver's track, that the late
fusion is exact, what loss does, what the delay-aware planner books, and that a perfect
network (d = 0, p = 0) gives the results it always did."""

from __future__ import annotations

import numpy as np
import pytest

from nbo_casadi.comm import CommParams
from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
from nbo_casadi.scenario import load_scenario, parse_scenario, replace
from nbo_casadi.sensor import measurement_covariance
from nbo_casadi.simulation import act, plan_all, prior_covariance, run, sense_and_track, start
from nbo_casadi.targets import cv_model
from nbo_casadi.tracker import Tracker, kalman_predict, kalman_update

from .conftest import PAPER_MODEL, SCENARIOS


def fixed_scene(steps=7, **faults):
    """two_uav under the fixed scheme (a message every step to the other UAV), H = 2."""
    over = {"steps": steps, "policy": "fixed", "planner.horizon": 2, "planner.history": 0}
    return load_scenario(SCENARIOS / "two_uav.yaml", {**PAPER_MODEL, **over, **faults})


def drive(sc):
    """Run ``sc`` step by step: (state, each step's observations, each step's record)."""
    state = start(sc)
    observations, records = [], []
    for _ in range(sc.steps):
        observations.append(sense_and_track(state))
        records.append(act(state, plan_all(state)))
    return state, observations, records


def in_order(sc, own, received, upto):
    """Filter agent's own observations of steps 0..upto and the received ones, each at the
    step it was generated, in order (no late fusion): the (means, covariances) at ``upto``."""
    F, Q = cv_model(sc.T, sc.q_tilde)
    state = start(sc)  # the same prior mean draw as the run
    x0 = state.agents[0].tracker._x0
    tracker = Tracker(x0, np.repeat(prior_covariance(sc)[None], sc.n_targets, 0), F, Q, window=1)
    for k in range(upto + 1):
        tracker.advance(k, [own[k]] + [o for o in received if o.step == k])
    return tracker.means, tracker.covariances


def test_a_message_reaches_the_track_at_k_plus_1_plus_d_and_fuses_exactly():
    d = 2
    sc = fixed_scene(**{"network.delay_steps": d})
    state, observations, records = drive(sc)
    sent = [m for r in records for m in r["messages"] if m["receiver"] == 1]
    assert sent and all(m["arrival_step"] == m["observation_step"] + 1 + d for m in sent)
    own = [obs[1] for obs in observations]
    means = [r["tracks"][1]["means"] for r in records]  # agent 1's posterior at each step
    first = min(m["arrival_step"] for m in sent)
    assert first == 1 + d
    for k in range(sc.steps):
        arrived = [observations[m["observation_step"]][0] for m in sent if m["arrival_step"] <= k]
        expected, _ = in_order(sc, own, arrived, k)
        np.testing.assert_allclose(means[k], expected, rtol=1e-10, atol=1e-9)
        if k < first:  # nothing has arrived: agent 1 knows only its own observations
            np.testing.assert_allclose(means[k], in_order(sc, own, [], k)[0], rtol=1e-12)
    # the first arrival changes the track at that step, not before
    assert not np.allclose(means[first], in_order(sc, own, [], first)[0])


def test_loss_one_delivers_nothing_and_each_agent_knows_only_its_own_observations():
    sc = fixed_scene(**{"network.loss_probability": 1.0})
    state, observations, records = drive(sc)
    messages = [m for r in records for m in r["messages"]]
    assert messages and all(m["lost"] and not m["delivered"] for m in messages)
    assert all(m["path_cost"] > 0 for m in messages)  # sent, and paid for
    for a in range(sc.n_uavs):
        own = [obs[a] for obs in observations]
        expected, _ = in_order(sc, own, [], sc.steps - 1)
        np.testing.assert_allclose(state.agents[a].tracker.means, expected, rtol=1e-12)
    result = run(sc)
    assert result.metrics["messages_lost"] == result.metrics["messages_sent"] == len(messages)


def test_loss_draws_from_the_run_generator_so_a_run_repeats():
    sc = fixed_scene(steps=5, **{"network.loss_probability": 0.5})
    a, b = run(sc), run(sc)
    assert [m["lost"] for s in a.steps for m in s["messages"]] == [
        m["lost"] for s in b.steps for m in s["messages"]
    ]
    assert 0 < a.metrics["messages_lost"] < a.metrics["messages_sent"]


def test_an_arrival_older_than_the_trackers_window_is_dropped_and_logged():
    sc = fixed_scene(steps=4)
    state = start(sc)
    first = sense_and_track(state)
    act(state, plan_all(state))
    window = state.agents[1].tracker.window
    state.in_flight.append((window + 1, 1, first[0]))  # step 0's observation, far too late
    for _ in range(window + 1):
        sense_and_track(state)
        record = act(state, plan_all(state))
        if record.get("dropped_messages"):
            break
    dropped = record["dropped_messages"]
    assert dropped == [
        {
            "sender": 0,
            "receiver": 1,
            "observation_step": 0,
            "why": f"older than the tracker's {window}-step window",
        }
    ]


# two_uav as shipped (25 m separation), 5 steps, H = 3, L = 1, beta 20, exhaustive search from
# the plan (solver.warm_start false), uncompiled, seed 1: computed before delays and losses
# existed in the model
GOLDEN = {"steps": 5, "planner.horizon": 3, "planner.history": 1, "planner.beta": 20.0}
GOLDEN |= {"planner.search": "exhaustive", "solver.warm_start": False}
GOLDEN_MESSAGES = [(k, a, 1 - a, k) for k in range(5) for a in (0, 1)]  # (step, from, to, obs)
GOLDEN_METRICS = {"avg_location_error": 63.30180160077258, "avg_comm_cost": 3.9167257609020183}


def test_a_perfect_network_gives_the_results_of_the_model_without_one():
    """d = 0, p = 0 (the defaults) against the numbers of the model before it had them."""
    sc = load_scenario(SCENARIOS / "two_uav.yaml", GOLDEN)
    explicit = replace(sc, **{"network.delay_steps": 0, "network.loss_probability": 0.0})
    assert explicit == sc
    result = run(sc)
    entries = [m for s in result.steps for m in s["messages"]]
    assert all("lost" not in m and "arrival_step" not in m for m in entries)
    messages = [
        (s["step"], m["sender"], m["receiver"], m["observation_step"])
        for s in result.steps
        for m in s["messages"]
    ]
    assert messages == GOLDEN_MESSAGES
    for key, value in GOLDEN_METRICS.items():
        assert result.metrics[key] == pytest.approx(value, rel=1e-6)
    assert "messages_lost" not in result.metrics and "messages_dropped" not in result.metrics


def _one_message_case(faults, horizon=2, ectg="none"):
    """The world-frame NLP of two_uav (agent 0) and inputs with one target."""
    sc = load_scenario(
        SCENARIOS / "two_uav.yaml",
        {**PAPER_MODEL, "planner.horizon": horizon, "planner.history": 0, **faults},
    )
    data = sc.to_dict()
    data["targets"], data["n_targets"] = data["targets"][:1], 1
    sc = parse_scenario({**data, "planner": {**data["planner"], "ectg": ectg}}, "one")
    problem = build_problem(sc, ProblemStructure(2, 1, horizon, 0))
    uavs = np.array([[-100.0, -300.0, 20.0, np.pi / 2], [100.0, -300.0, 20.0, np.pi / 2]])
    inputs = PlanInputs(
        uavs,
        np.array([[60.0, 0.0, 3.0, 3.0]]),
        prior_covariance(sc)[None],
        np.zeros((0, 2, 2)),
        np.zeros((0, 1, 2)),
        np.array([1.0, 0.0]),
        1.0,
        booked_share=sc.booked_share,
    )
    return sc, problem, inputs


def _traces(problem, inputs, sequence):
    comm = CommParams.none(problem.structure)
    for k, decision in enumerate(sequence):
        if decision is not None:
            g, lag = decision
            comm.weights[k, g, lag] = 1.0
            comm.link_use[k, 0] = 1.0
    x = problem.initial_guess(inputs.uav_states, None)
    return np.asarray(problem.terms(x, problem.pack_params(inputs, comm)).trace), x


def test_the_aware_planner_books_1_minus_p_of_a_message_at_its_arrival():
    p = 0.25
    sc, problem, inputs = _one_message_case({"network.loss_probability": p})
    silent, x = _traces(problem, inputs, (None, None))
    booked, _ = _traces(problem, inputs, ((1, 0), None))  # UAV 1's observation of now
    # by hand: predict, own update at node 1, then (1 - p) of the message's update
    F, Q = cv_model(sc.T, sc.q_tilde)
    xi0, P0 = np.array([60.0, 0.0, 3.0, 3.0]), prior_covariance(sc)
    xi1, P = kalman_predict(xi0, P0, F, Q)
    own_xy = problem.positions(x, problem.pack_params(inputs, CommParams.none(problem.structure)))
    R_own = measurement_covariance(
        xi1[0:2], own_xy[1, 0], sc.altitude, sc.range_std_frac, sc.bearing_std
    )
    _, P_own = kalman_update(xi1, P, xi1[0:2], R_own)
    R_msg = measurement_covariance(
        xi0[0:2], inputs.uav_states[1, 0:2], sc.altitude, sc.range_std_frac, sc.bearing_std
    )
    _, P_msg = kalman_update(xi1, P_own, xi1[0:2], R_msg)
    expected = np.trace(P_own - (1 - p) * (P_own - P_msg))
    assert silent[0, 0] == pytest.approx(np.trace(P_own), rel=1e-9)
    assert booked[0, 0] == pytest.approx(expected, rel=1e-9)
    assert booked[0, 0] < silent[0, 0]


def test_the_aware_planner_books_nothing_for_a_message_arriving_after_the_horizon():
    sc, problem, inputs = _one_message_case({"network.delay_steps": 1})
    silent, _ = _traces(problem, inputs, (None, None))
    early, _ = _traces(problem, inputs, ((1, 0), None))  # arrives at node 2 = H: booked
    late, _ = _traces(problem, inputs, (None, (1, 0)))  # would arrive at node 3 > H
    np.testing.assert_allclose(late, silent, rtol=1e-12)
    assert early[0, 0] == pytest.approx(silent[0, 0], rel=1e-12)  # not yet at node 1
    assert early[0, 1] < silent[0, 1]  # at node 2
    # the cost-to-go counts the late message: its update lowers the covariance it starts from
    _, problem_e, inputs_e = _one_message_case({"network.delay_steps": 1}, ectg="team")
    ectg = {}
    for name, seq in (("silent", (None, None)), ("late", (None, (1, 0)))):
        comm = CommParams.none(problem_e.structure)
        if seq[1] is not None:
            comm.weights[1, 1, 0], comm.link_use[1, 0] = 1.0, 1.0
        x = problem_e.initial_guess(inputs_e.uav_states, None)
        terms = problem_e.terms(x, problem_e.pack_params(inputs_e, comm))
        ectg[name] = (np.asarray(terms.trace), float(np.sum(terms.ectg)))
    np.testing.assert_allclose(ectg["late"][0], ectg["silent"][0], rtol=1e-12)
    assert ectg["late"][1] < ectg["silent"][1]
    # the unaware planner books the same message at the next step, in full
    sc_u, problem_u, inputs_u = _one_message_case(
        {"network.delay_steps": 1, "planner.delay_aware": False}
    )
    unaware, _ = _traces(problem_u, inputs_u, (None, (1, 0)))
    assert unaware[0, 1] < silent[0, 1]


def test_loss_is_a_parameter_and_an_unaware_planner_uses_the_perfect_networks_nlp():
    """One NLP per booking delay: the loss probability enters as a parameter (every p > 0
    shares a build), and the unaware planner books as on a perfect network (its build)."""
    base = fixed_scene()
    st = ProblemStructure(2, 2, 2, 0)
    lossy = [
        build_problem(replace(base, **{"network.loss_probability": p}), st) for p in (0.2, 0.5)
    ]
    assert lossy[0] is lossy[1] and "keep" in lossy[0].p_groups
    perfect = build_problem(base, st)
    assert "keep" not in perfect.p_groups
    unaware = {"network.delay_steps": 2, "network.loss_probability": 0.5}
    unaware["planner.delay_aware"] = False
    assert build_problem(replace(base, **unaware), st) is perfect


def test_a_one_uav_plan_is_built_once_whatever_the_network():
    """Greedy plans (one UAV) book no message: every delay and loss shares their NLP."""
    base = fixed_scene()
    st = ProblemStructure(1, 2, 2, 0)
    late = {"network.delay_steps": 4, "network.loss_probability": 0.5}
    assert build_problem(replace(base, **late), st) is build_problem(base, st)
