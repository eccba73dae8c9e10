"""The NBO NLP: objective vs the independent numpy reference, feasibility of IPOPT's solution,
and the exhaustive search's minimum."""

from dataclasses import astuple

import casadi as ca
import numpy as np
import pytest

from nbo_casadi.comm import CommParams, comm_sequences, encode_comm
from nbo_casadi.kinematics import uav_step
from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
from nbo_casadi.reference import nbo_cost
from nbo_casadi.scenario import replace
from nbo_casadi.search import exhaustive_search, true_cost


def random_inputs(problem, rng, agent=0, beta=2.0, sense=None, share=1.0):
    s = problem.structure
    s0 = np.column_stack(
        [
            rng.uniform(-400, 400, s.n_uavs),
            rng.uniform(-500, 0, s.n_uavs),
            rng.uniform(12, 28, s.n_uavs),
            rng.uniform(-np.pi, np.pi, s.n_uavs),
        ]
    )
    means = np.column_stack(
        [rng.uniform(-200, 200, (s.n_targets, 2)), rng.uniform(-5, 5, (s.n_targets, 2))]
    )
    covs = []
    for _ in range(s.n_targets):
        A = rng.normal(size=(4, 4))
        covs.append(A @ A.T + np.diag([80.0, 80.0, 3.0, 3.0]))
    uav_hist = s0[None, :, 0:2] - rng.uniform(5, 30, (s.history, s.n_uavs, 2))
    trk_hist = means[None, :, 0:2] - rng.uniform(1, 5, (s.history, s.n_targets, 2))
    if sense is None:
        sense = np.eye(s.n_uavs)[agent]
    return PlanInputs(  # share: Scenario.booked_share, as the planners pass it
        s0, means, np.array(covs), uav_hist, trk_hist, sense, beta, booked_share=share
    )


def random_controls(problem, rng):
    sc, s = problem.scenario, problem.structure
    return np.stack(
        [
            np.column_stack(
                [
                    rng.uniform(-sc.f_max, sc.f_max, s.horizon) * 0.5,
                    rng.uniform(-sc.phi_max, sc.phi_max, s.horizon),
                ]
            )
            for _ in range(s.n_uavs)
        ]
    )


def shooting_x(problem, s0, controls):
    """Decision vector whose states follow the unclipped law exactly (zero defects)."""
    sc = problem.scenario
    states = np.zeros((len(s0), problem.structure.horizon, 4))
    for j, s in enumerate(s0):
        for k in range(problem.structure.horizon):
            s = uav_step(s, controls[j, k], sc.T, sc.g)
            states[j, k] = s
    return problem.pack_x(controls, states)


DELAYED = {"network.delay_steps": 1, "network.loss_probability": 0.2}
CASES = [  # (N, M, H, L, which scenario, network faults)
    (2, 2, 6, 0, "two", {}),
    (2, 2, 4, 1, "two", {}),
    (3, 2, 4, 1, "three", {}),
    (3, 1, 3, 2, "three", {}),
    (2, 2, 4, 1, "two", DELAYED),  # booked a step later, 0.8 of it
    (3, 2, 5, 1, "three", {"network.delay_steps": 2, "network.loss_probability": 0.5}),
    (2, 2, 4, 1, "two", {**DELAYED, "planner.delay_aware": False}),  # booked as if perfect
    # the expected update at Pd: the range fall-off crosses the planned geometry
    (2, 2, 4, 1, "two", {"sensor.max_range": 450.0, "sensor.range_falloff": 300.0}),
    (3, 2, 4, 1, "three", {"sensor.max_range": 500.0, "sensor.detection_probability": 0.7}),
    (2, 2, 4, 1, "two", {**DELAYED, "sensor.detection_probability": 0.6}),
    # with clutter: the PDA information reduction q2
    (
        2,
        2,
        4,
        1,
        "two",
        {"sensor.max_range": 450.0, "sensor.range_falloff": 300.0, "sensor.clutter_rate": 4.0},
    ),  # fmt: skip
    (
        3,
        2,
        4,
        1,
        "three",
        {
            **DELAYED,
            "sensor.max_range": 600.0,
            "sensor.clutter_rate": 2.0,
            "sensor.detection_probability": 0.8,
        },
    ),  # fmt: skip
    # unaware: booked as if always detected
    (2, 2, 4, 1, "two", {"sensor.max_range": 300.0, "planner.sensing_aware": False}),
]


@pytest.mark.parametrize("N,M,H,L,base,faults", CASES)
def test_objective_equals_numpy_reference(N, M, H, L, base, faults, two_uav, three_uav):
    sc = two_uav if base == "two" else three_uav
    sc = replace(sc, **{"planner.history": L, "network.comm_range": 700.0, **faults})
    problem = build_problem(sc, ProblemStructure(N, M, H, L))
    rng = np.random.default_rng(N * 100 + H * 10 + L)
    checked = 0
    for trial in range(6):
        agent = trial % N
        inputs = random_inputs(problem, rng, agent=agent, beta=float(trial), share=sc.booked_share)
        controls = random_controls(problem, rng)
        x = shooting_x(problem, inputs.uav_states, controls)
        traj_ok = np.all(
            (problem.states(x)[:, :, 2] > sc.v_min) & (problem.states(x)[:, :, 2] < sc.v_max)
        )
        if not traj_ok:
            continue  # the clip would be active: the two formulations differ there by design
        seqs = comm_sequences(agent, problem.structure, step=L + 1)
        for seq in [seqs[0], seqs[-1], *(seqs[i] for i in rng.integers(0, len(seqs), 4))]:
            ours, _ = true_cost(problem, x, inputs, agent, seq)
            ref, ref_trace, ref_comm, _ = nbo_cost(
                sc,
                agent,
                controls,
                inputs.uav_states,
                inputs.track_means,
                inputs.track_covs,
                inputs.uav_history,
                inputs.track_history,
                inputs.sense,
                inputs.beta,
                seq,
            )
            assert ours == pytest.approx(ref, rel=1e-9)
            checked += 1
    assert checked >= 12


def test_node_positions_read_off_the_layout_match_the_nlp_expressions(three_uav):
    """positions(x, p), read from s0 in p and the shooting states in x, is the NLP's own
    position expression at every node (the CasADi function ``node_positions``)."""
    problem = build_problem(three_uav, ProblemStructure(3, 2, 4, 1))
    rng = np.random.default_rng(7)
    s = problem.structure
    for _ in range(3):
        inputs = random_inputs(problem, rng)
        x = rng.normal(size=problem.n_x) * 100
        p = problem.pack_params(inputs, CommParams.none(s))
        symbolic = np.asarray(problem.node_positions(x, p)).T.reshape(s.horizon + 1, s.n_uavs, 2)
        np.testing.assert_array_equal(problem.positions(x, p), symbolic)


def test_message_benefit_and_comm_cost_are_booked(two_uav):
    """A booked message lowers the trace term and adds beta alpha D; D is the UAV distance."""
    problem = build_problem(two_uav, ProblemStructure(2, 2, 3, 0))
    rng = np.random.default_rng(5)
    inputs = random_inputs(problem, rng, beta=3.0)
    x = problem.initial_guess(inputs.uav_states, None)
    p_none = problem.pack_params(inputs, CommParams.none(problem.structure))
    pos = problem.positions(x, p_none)
    seq = ((1, 0), None, None)
    p_msg = problem.pack_params(
        inputs, encode_comm(problem.structure, 0, seq, pos, two_uav.comm_range)
    )
    (tr0, c0, *_), (tr1, c1, *_) = (
        astuple(problem.terms(x, p_none)),
        astuple(problem.terms(x, p_msg)),
    )
    assert np.all(tr1 < tr0)  # every later trace benefits from the extra observation
    d = np.linalg.norm(inputs.uav_states[0, :2] - inputs.uav_states[1, :2])
    assert d < two_uav.comm_range
    np.testing.assert_allclose(c1, [3.0 * two_uav.alpha * d, 0.0, 0.0], rtol=1e-12)
    assert np.all(c0 == 0)


def test_ipopt_solution_is_feasible(tiny):
    problem = build_problem(tiny, ProblemStructure(2, 2, 3, 0))
    rng = np.random.default_rng(11)
    for _ in range(3):
        inputs = random_inputs(problem, rng)
        x0 = problem.initial_guess(inputs.uav_states, None)
        comm = encode_comm(
            problem.structure,
            0,
            ((1, 0),) * 3,
            problem.positions(x0, problem.pack_params(inputs, CommParams.none(problem.structure))),
            tiny.comm_range,
        )
        sol = problem.solve(problem.pack_params(inputs, comm), x0)
        assert sol.success, sol.status
        U, S = problem.controls(sol.x), problem.states(sol.x)
        tol = 1e-7
        assert np.all(np.abs(U[..., 0]) <= tiny.f_max + tol)
        assert np.all(np.abs(U[..., 1]) <= tiny.phi_max + tol)
        # IPOPT relaxes bounds by bound_relax_factor (1e-8) x max(1, |bound|): 3e-7 at 30 m/s
        vtol = 1e-8 * tiny.v_max + tol
        assert np.all((S[..., 2] >= tiny.v_min - vtol) & (S[..., 2] <= tiny.v_max + vtol))
        for j in range(2):  # dynamics hold on every shooting node
            s = inputs.uav_states[j]
            for k in range(3):
                s_next = uav_step(s, U[j, k], tiny.T, tiny.g)
                np.testing.assert_allclose(S[j, k], s_next, atol=1e-6)
                s = S[j, k]
        # the optimum is no worse than the initial guess
        p = problem.pack_params(inputs, comm)
        assert sol.objective <= problem.objective(x0, p) + 1e-9


def test_exhaustive_returns_the_minimum_over_candidates(three_uav):
    sc = replace(three_uav, **{"planner.horizon": 2, "planner.history": 1})
    problem = build_problem(sc, ProblemStructure(3, 2, 2, 1))
    rng = np.random.default_rng(2)
    inputs = random_inputs(problem, rng, agent=1, beta=1.0)
    x0 = problem.initial_guess(inputs.uav_states, None)
    plan = exhaustive_search(problem, inputs, agent=1, step=5, x_guess=x0, keep_all=True)
    assert plan.n_candidates == (1 + 2 * 2) ** 2 == len(plan.candidates) + plan.n_failed
    best = min(plan.candidates, key=lambda c: c[1])
    assert plan.cost == best[1] and plan.sequence == best[0]
    # the reported cost is the true (Dijkstra) cost of the returned plan
    assert plan.cost == pytest.approx(true_cost(problem, plan.x, inputs, 1, plan.sequence)[0])


def test_comm_options_count_and_history_start():
    s = ProblemStructure(3, 2, 2, 1)
    assert len(comm_sequences(0, s, step=10)) == (1 + 2 * 2) ** 2
    # at step 0 the plan's first decision cannot reach back before the run started
    seqs = comm_sequences(0, s, step=0)
    assert len(seqs) == (1 + 2) * (1 + 4)
    assert all(seq[0] is None or seq[0][1] == 0 for seq in seqs)


def test_limited_memory_hessian_reaches_the_exact_hessians_optimum(tiny):
    """solver.hessian: limited-memory (L-BFGS) is a speed option, not another problem."""
    exact = build_problem(tiny, ProblemStructure(2, 2, 3, 0))
    lbfgs = build_problem(
        replace(tiny, **{"solver.hessian": "limited-memory"}), ProblemStructure(2, 2, 3, 0)
    )
    assert lbfgs.options["ipopt.hessian_approximation"] == "limited-memory"
    assert exact.options["ipopt.hessian_approximation"] == "exact"
    rng = np.random.default_rng(21)
    for _ in range(3):
        inputs = random_inputs(exact, rng)
        x0 = exact.initial_guess(inputs.uav_states, None)
        p = exact.pack_params(inputs, CommParams.none(exact.structure))
        a, b = exact.solve(p, x0), lbfgs.solve(p, x0)
        assert a.success and b.success
        assert b.objective == pytest.approx(a.objective, rel=1e-6)


@pytest.mark.parametrize("own_sensor_only", [False, True])
def test_lifted_formulation_solves_the_same_problem(three_uav, own_sensor_only):
    """solver.formulation: lifted makes every covariance update's result (and each message's
    sender position) a variable with its defining equality. At the start its NLP has the
    nested objective, zero lifted defects, and IPOPT reaches the nested optimum; the exact
    Hessian is several times smaller."""
    # the team cost-to-go reads every UAV's end position, so only the last step's controls
    # are free (with ``own`` the other UAVs' late accelerations would be too)
    sc = replace(three_uav, **{"planner.horizon": 3, "planner.history": 1, "planner.ectg": "team"})
    st = ProblemStructure(3, 2, 3, 1, own_sensor_only=own_sensor_only)
    nested = build_problem(replace(sc, **{"solver.formulation": "nested"}), st)
    lifted = build_problem(replace(sc, **{"solver.formulation": "lifted"}), st)
    assert nested.n_lifted == 0 and lifted.n_lifted > 0 and lifted.n_x == nested.n_x
    # per step: one block of 10 entries per booked sensor update and message per target,
    # plus the message's 2-D sender position
    updates = 1 if own_sensor_only else 3
    assert lifted.n_lifted == 3 * (2 * (updates + 1) * 10 + 2)
    rng = np.random.default_rng(5)
    for seq in [((1, 0), None, (2, 1)), ((2, 0), (1, 1), (1, 0))]:
        inputs = random_inputs(nested, rng, agent=0, beta=0.5)
        x0 = nested.initial_guess(inputs.uav_states, None)
        p0 = nested.pack_params(inputs, CommParams.none(st))
        comm = encode_comm(st, 0, seq, nested.positions(x0, p0), sc.comm_range)
        p = nested.pack_params(inputs, comm)
        z0 = lifted.nlp_x0(x0, p)
        nlp = lifted.nlp
        f, g = ca.Function("fg", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])(z0, p)
        assert float(f) == pytest.approx(nested.objective(x0, p), rel=1e-12)
        a, b = lifted.g_groups["lifted"]
        assert np.max(np.abs(np.asarray(g).ravel()[a:b])) < 1e-9 * float(f)
        sol_n, sol_l = nested.solve(p, x0), lifted.solve(p, x0)
        assert sol_n.success and sol_l.success
        assert sol_l.objective == pytest.approx(sol_n.objective, rel=1e-7)
        assert lifted.objective(sol_l.x, p) == pytest.approx(sol_l.objective, rel=1e-7)
        # the last step's controls move only V and theta at node H, which no cost term reads
        np.testing.assert_allclose(
            lifted.controls(sol_l.x)[:, :-1], nested.controls(sol_n.x)[:, :-1], atol=1e-4
        )
    size = {
        name: pr.solver.get_function("nlp_hess_l").n_instructions()
        for name, pr in (("nested", nested), ("lifted", lifted))
    }
    assert size["lifted"] < size["nested"] / 2
