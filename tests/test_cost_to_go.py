"""The travel ECTG: hand-computed values, its gradient, the Eq. 6 setting, and what it does."""

import casadi as ca
import numpy as np
import pytest

from nbo_casadi.comm import CommParams
from nbo_casadi.cost_to_go import (
    DISTANCE_EPS,
    SOFTMIN_POWER,
    predicted_trace_sum,
    travel_ectg,
    travel_inverse_sum,
    travel_steps,
)
from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
from nbo_casadi.scenario import replace
from nbo_casadi.search import exhaustive_search
from nbo_casadi.targets import cv_model


def test_predicted_trace_sum_by_hand():
    # P = diag(10, 10, 1, 1), T = 1, q = 0.5, n = 2:
    # j = 1: Tr(F P F^T) = (10 + 1) 2 + 1 2 = 24, Tr Q(1) = 2 q (1/3 + 1) = 4/3
    # j = 2: Tr(F^2 P F^2T) = (10 + 4) 2 + 2 = 30, Tr Q(2) = 2 q (8/3 + 2) = 14/3
    # sum = 24 + 4/3 + 30 + 14/3 = 60
    P = np.diag([10.0, 10.0, 1.0, 1.0])
    assert predicted_trace_sum(P, 2.0, 1.0, 0.5) == pytest.approx(60.0, rel=1e-14)
    assert predicted_trace_sum(P, 0.0, 1.0, 0.5) == 0.0


@pytest.mark.parametrize("n", [1, 3, 7])
def test_predicted_trace_sum_equals_explicit_matrix_sum(n):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(4, 4))
    P = A @ A.T + np.eye(4)
    T, q = 0.7, 0.3
    F, Q = cv_model(T, q)
    total, Pj, Qj = 0.0, P, np.zeros((4, 4))
    for _ in range(n):
        Pj, Qj = F @ Pj @ F.T, F @ Qj @ F.T + Q
        total += np.trace(Pj + Qj)
    assert predicted_trace_sum(P, float(n), T, q) == pytest.approx(total, rel=1e-12)


def test_travel_steps_soft_minimum():
    target = np.array([0.0, 0.0])
    near, far = np.array([300.0, 0.0]), np.array([0.0, 900.0])
    n = travel_steps(target, [near, far], 30.0, 1.0)
    n_near = np.sqrt(300.0**2 + DISTANCE_EPS**2) / 30.0
    n_far = np.sqrt(900.0**2 + DISTANCE_EPS**2) / 30.0
    assert n == pytest.approx((n_near**-8 + n_far**-8) ** (-1 / 8), rel=1e-14)
    assert 0.99 * n_near < n <= n_near  # a far UAV barely matters
    assert travel_steps(target, [near], 30.0, 1.0) == pytest.approx(n_near, rel=1e-14)


def test_travel_inverse_sum_splits_the_soft_minimum():
    # the inner sum of some UAVs given as a number (the shared-plan frame's parameter,
    # vectorised over targets) leaves the soft minimum over all of them unchanged
    rng = np.random.default_rng(7)
    targets = rng.uniform(-500, 500, (2, 5))  # five targets, one call
    uavs = [rng.uniform(-800, 800, 2) for _ in range(4)]
    fixed = travel_inverse_sum(targets, uavs[1:], 25.0, 1.0)
    assert fixed.shape == (5,)
    for m in range(5):
        whole = travel_steps(targets[:, m], uavs, 25.0, 1.0)
        split = travel_steps(targets[:, m], uavs[:1], 25.0, 1.0, fixed_inverse=fixed[m])
        assert split == pytest.approx(whole, rel=1e-14)
        n_j = [np.sqrt(np.sum((targets[:, m] - u) ** 2) + DISTANCE_EPS**2) / 25.0 for u in uavs[1:]]
        assert fixed[m] == pytest.approx(sum(n**-SOFTMIN_POWER for n in n_j), rel=1e-13)


def test_travel_ectg_gradient_matches_finite_differences():
    # symbolic gradient w.r.t. the UAV positions and the covariance vs central differences
    uav = ca.SX.sym("u", 2, 2)
    Pv = ca.SX.sym("P", 4, 4)
    target = np.array([40.0, -25.0])
    e = travel_ectg(Pv, target, [uav[:, 0], uav[:, 1]], 30.0, 1.0, 0.05, 1.0)
    f = ca.Function("f", [ca.vec(uav), ca.vec(Pv)], [e])
    grad = ca.Function("g", [ca.vec(uav), ca.vec(Pv)], [ca.gradient(e, ca.vertcat(ca.vec(uav)))])
    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4))
    P = (A @ A.T + np.eye(4)).ravel(order="F") * 20
    u = np.array([-200.0, 130.0, 260.0, -90.0])
    g = np.asarray(grad(u, P)).ravel()
    h = 1e-4
    fd = [
        (float(f(u + h * np.eye(4)[i], P)) - float(f(u - h * np.eye(4)[i], P))) / (2 * h)
        for i in range(4)
    ]
    np.testing.assert_allclose(g, fd, rtol=1e-6)
    assert float(f(u, P)) == pytest.approx(
        travel_ectg(P.reshape(4, 4, order="F"), target, [u[0:2], u[2:4]], 30.0, 1.0, 0.05, 1.0),
        rel=1e-13,
    )


def test_none_gives_exactly_the_truncated_objective(two_uav):
    """planner.ectg: none builds the Eq. 6 NLP: the same objective as the travel build minus
    its ECTG terms, and no cost-to-go anywhere in its graph."""
    st = ProblemStructure(2, 2, 3, 0)
    plain = build_problem(replace(two_uav, **{"planner.ectg": "none"}), st)
    ectg = build_problem(replace(two_uav, **{"planner.ectg": "team"}), st)
    rng = np.random.default_rng(2)
    for _ in range(3):
        inputs = PlanInputs(
            np.column_stack([rng.uniform(-300, 300, 2), rng.uniform(-400, 0, 2), [20, 22], [1, 2]]),
            np.array([[-60.0, 0, -3, 3], [60.0, 0, 3, 3]]),
            np.stack([np.diag([100.0, 100, 4, 4])] * 2),
            np.zeros((0, 2, 2)),
            np.zeros((0, 2, 2)),
            np.array([1.0, 0.0]),
            1.0,
        )
        x = plain.initial_guess(inputs.uav_states, None)
        p = plain.pack_params(inputs, CommParams.none(st))
        t_plain, t_ectg = plain.terms(x, p), ectg.terms(x, p)
        assert np.all(t_plain.ectg == 0.0) and np.all(t_ectg.ectg > 0.0)
        np.testing.assert_array_equal(t_plain.trace, t_ectg.trace)
        assert plain.objective(x, p) == t_plain.trace.sum() + t_plain.comm.sum()
        assert float(plain.objective_fn(x, p)) == pytest.approx(plain.objective(x, p), rel=1e-14)
    # the ECTG adds work to the objective's graph; none adds nothing
    f_plain = ca.Function("f", [plain.nlp["x"], plain.nlp["p"]], [plain.nlp["f"]])
    f_ectg = ca.Function("f", [ectg.nlp["x"], ectg.nlp["p"]], [ectg.nlp["f"]])
    assert f_plain.n_instructions() < f_ectg.n_instructions()
    # the soft minimum's outer power -1/k and the weight w are constants of the ECTG's
    # objective graph only: the NLP that IPOPT solves carries the cost-to-go, Eq. 6's does not
    ectg_constants = {-1.0 / SOFTMIN_POWER, two_uav.ectg_weight}
    assert ectg_constants <= _constants(f_ectg)
    assert not ectg_constants & _constants(f_plain)


def _constants(f: ca.Function) -> set[float]:
    """The numeric constants of an SX function's instruction list."""
    return {
        f.instruction_constant(k)
        for k in range(f.n_instructions())
        if f.instruction_id(k) == ca.OP_CONST
    }


def test_ectg_turns_a_far_uav_towards_a_poorly_tracked_target(two_uav):
    """Two UAVs side by side near target A, heading north; target B, poorly tracked, 1200 m
    east: far beyond one horizon's reach (H = 3 steps at <= 30 m/s). At beta = 50 the
    truncated objective keeps the team together (messages stay cheap, and B's trace cannot
    be helped within the horizon): the second UAV banks left, away from B. With the travel
    ECTG counting the whole team the joint plan sends that UAV towards B: right bank, ending
    headed east of north."""
    sc = replace(
        two_uav,
        **{"planner.horizon": 3, "planner.history": 0, "planner.search": "exhaustive"},
    )
    st = ProblemStructure(2, 2, 3, 0)
    inputs = PlanInputs(
        np.array([[0.0, 0.0, 20.0, np.pi / 2], [40.0, 0.0, 20.0, np.pi / 2]]),
        np.array([[0.0, 100.0, 0.0, 0.0], [1200.0, 100.0, 0.0, 0.0]]),
        np.array([np.diag([400.0, 400.0, 4.0, 4.0]), np.diag([2500.0, 2500.0, 25.0, 25.0])]),
        np.zeros((0, 2, 2)),
        np.zeros((0, 2, 2)),
        np.array([1.0, 0.0]),
        50.0,
    )
    bank, heading = {}, {}
    for mode in ("none", "team"):
        problem = build_problem(replace(sc, **{"planner.ectg": mode}), st)
        x0 = problem.initial_guess(inputs.uav_states, None)
        plan = exhaustive_search(problem, inputs, 0, 5, x0)
        assert plan.success, plan.status
        bank[mode] = problem.controls(plan.x)[1, 0, 1]  # UAV 1, first step
        heading[mode] = np.degrees(problem.states(plan.x)[1, -1, 3])
    assert bank["none"] > np.radians(20) and heading["none"] > 100.0  # turns away from B
    assert bank["team"] < -np.radians(20) and heading["team"] < 60.0  # turns towards B
