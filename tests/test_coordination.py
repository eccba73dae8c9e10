"""planner.coordination: the shared-plan NLP against the joint one (docs/model.md, 9b)."""

import shutil
from dataclasses import replace as dc_replace

import casadi as ca
import numpy as np
import pytest

from nbo_casadi import nbo
from nbo_casadi.comm import CommParams, encode_comm
from nbo_casadi.kinematics import uav_step_clipped
from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
from nbo_casadi.policies import AgentView, BroadcastPlan, Planner, shifted_plans
from nbo_casadi.results import without_timings
from nbo_casadi.scenario import ScenarioError, load_scenario, replace
from nbo_casadi.simulation import act, advance, plan_all, run, sense_and_track, start, views

from .conftest import SCENARIOS, assert_scorer_is_true_cost, assert_split_is_casadis_own


def _shared(sc):
    return replace(sc, **{"planner.coordination": "shared"})


def test_the_key_defaults_to_joint_and_names_itself_when_wrong(two_uav):
    assert two_uav.coordination == "joint"
    with pytest.raises(ValueError, match="planner.coordination"):
        replace(two_uav, **{"planner.coordination": "sequential"})


def test_with_one_uav_the_shared_plan_is_the_joint_plan(two_uav, monkeypatch):
    """Exactly, with the targets' recursions unrolled as in the joint NLP; to rounding with
    them mapped (the default: the same arithmetic in another order)."""
    solo = replace(two_uav, steps=4, uavs=[two_uav.to_dict()["uavs"][0]], n_uavs=1)
    joint, shared = run(solo), run(_shared(solo))
    monkeypatch.setattr(nbo, "_mapped", lambda scenario, structure: False)
    nbo._cached_build.cache_clear()
    unrolled = run(_shared(solo))
    nbo._cached_build.cache_clear()
    for a, b, c in zip(joint.steps, shared.steps, unrolled.steps, strict=True):
        (da,), (db,), (dc,) = a["decisions"], b["decisions"], c["decisions"]
        assert a["uavs"] == c["uavs"] and da["control"] == dc["control"]
        assert da["cost"] == dc["cost"] and da["planned_path"] == dc["planned_path"]
        np.testing.assert_allclose(b["uavs"], a["uavs"], rtol=1e-9)
        np.testing.assert_allclose(db["control"], da["control"], rtol=1e-9, atol=1e-12)
        assert db["cost"] == pytest.approx(da["cost"], rel=1e-9)


def test_fixed_with_one_uav_plans_alike_joint_or_shared(two_uav):
    """One UAV has no neighbour to send to: the fixed scheme is silent and its shared-plan
    NLP is the joint one (the targets' recursions mapped: equal to rounding)."""
    solo = replace(two_uav, steps=4, policy="fixed", uavs=[two_uav.to_dict()["uavs"][0]], n_uavs=1)
    joint, shared = run(solo), run(_shared(solo))
    for a, b in zip(joint.steps, shared.steps, strict=True):
        (da,), (db,) = a["decisions"], b["decisions"]
        assert da["message"] is None and db["message"] is None
        np.testing.assert_allclose(b["uavs"], a["uavs"], rtol=1e-9)
        np.testing.assert_allclose(db["control"], da["control"], rtol=1e-9, atol=1e-12)
        assert db["cost"] == pytest.approx(da["cost"], rel=1e-9)


def test_fixed_with_shared_plans_sends_by_the_rule_and_books_it_against_the_plans(three_uav):
    """Shared fixed: each agent sends its current observation to its closest in-range
    neighbour (world numbering), plans its own controls with beta = 0 booking the rule's
    sequence at its warm start's positions, the others' from their broadcast plans, and
    broadcasts its plan."""
    from nbo_casadi.policies import closest_in_range, fixed_sequence, frame_inputs

    sc = replace(_shared(three_uav), policy="fixed")
    state = start(sc)
    advance(state)
    sense_and_track(state)
    assert all(isinstance(p, BroadcastPlan) for p in state.world.plans)
    planner = state.planner
    N, M, H, L = sc.n_uavs, sc.n_targets, sc.horizon, sc.history
    problem = build_problem(
        sc, ProblemStructure(N, M, H, L, own_sensor_only=True, shared_plans=True)
    )
    for view in views(state):
        d = planner.plan(view)
        positions = view.uav_states[:, 0:2]
        assert d.message == (closest_in_range(positions, view.agent, sc.comm_range), view.step)
        assert d.broadcast is not None and d.broadcast.step == view.step
        np.testing.assert_array_equal(d.planned_path, d.broadcast.states[:, 0:2])
        # the booked sequence: the rule in the agent frame at the warm start's positions
        perm = np.array([view.agent] + [j for j in range(N) if j != view.agent])
        inputs = dc_replace(frame_inputs(view, sc, perm, 1), beta=0.0)
        x0 = problem.initial_guess(inputs.uav_states, view.previous_plan)
        frame = fixed_sequence(
            problem.positions(x0, problem.pack_params(inputs, CommParams.none(problem.structure))),
            0, sc.comm_range, H,
        )  # fmt: skip
        world = tuple(None if e is None else (int(perm[e[0]]), e[1]) for e in frame)
        assert d.plan.sequence == world
        without = planner.plan(dc_replace(view, plans=None))
        assert without.plan.cost != d.plan.cost  # the others' plans enter its NLP


def test_the_mapped_recursion_is_the_unrolled_one(three_uav, monkeypatch):
    """The shared-plan NLP with one target's recursion mapped over the targets has the cost
    terms and derivatives of the unrolled one."""
    sc = _shared(three_uav)
    st = ProblemStructure(
        sc.n_uavs, sc.n_targets, sc.horizon, sc.history, own_sensor_only=True, shared_plans=True
    )
    mapped = nbo._build(nbo._model_only(sc), st)
    monkeypatch.setattr(nbo, "_mapped", lambda scenario, structure: False)
    unrolled = nbo._build(nbo._model_only(sc), st)
    assert nbo._mapped.__name__ == "<lambda>"  # (the patch held for the second build)
    monkeypatch.undo()  # the run below builds (and caches) its own problems
    rng = np.random.default_rng(3)
    state = start(sc)
    sense_and_track(state)
    view = views(state)[2]
    inputs = PlanInputs(
        view.uav_states[[2, 0, 1]], view.track_means, view.track_covs,
        view.uav_history[:, [2, 0, 1]], view.track_history, np.eye(3)[0], 20.0,
        other_plans=rng.normal(0, 200, (2, sc.horizon, 4)) + [0, 0, 20, 0],
    )  # fmt: skip
    x = mapped.rollout(inputs.uav_states, rng.uniform(-0.5, 0.5, (1, sc.horizon, 2)))
    positions = mapped.positions(x, mapped.pack_params(inputs, CommParams.none(st)))
    comm = encode_comm(st, 0, ((1, 1), None, (2, 1)) * 2, positions, sc.comm_range)
    # the mapped NLP takes the broadcast plans' cost-to-go sum as a parameter of its own
    p, pu = mapped.pack_params(inputs, comm), unrolled.pack_params(inputs, comm)
    assert "fixed_ectg" in mapped.p_groups and "fixed_ectg" not in unrolled.p_groups
    a, b = mapped.terms(x, p), unrolled.terms(x, pu)
    for name in ("trace", "comm", "ectg"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-9)
    ga, gb = (
        ca.Function("g", [q.nlp["x"], q.nlp["p"]], [ca.gradient(q.nlp["f"], q.nlp["x"])])
        for q in (mapped, unrolled)
    )
    xn = mapped.nlp_x0(x, p)
    np.testing.assert_allclose(np.asarray(ga(xn, p)), np.asarray(gb(xn, pu)), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("ectg", ["team", "own"])
def test_a_greedy_plan_of_many_targets_maps_the_unrolled_recursion(monkeypatch, ectg):
    """A one-UAV (greedy) NLP of 12 targets or more maps one target's recursion under
    ``auto``: the cost terms and the gradient of the unrolled NLP, obstacles in its rows."""
    from nbo_casadi.teams import team_scenario

    sc = team_scenario(3, 12, {"planner.ectg": ectg})
    st = ProblemStructure(1, 12, sc.horizon, sc.history, n_obstacles=2)
    mapped = nbo._build(nbo._model_only(sc), st)
    assert nbo._mapped(sc, st) and not nbo._lifted(sc, st) and mapped.message_scoring
    monkeypatch.setattr(nbo, "_mapped", lambda scenario, structure: False)
    unrolled = nbo._build(nbo._model_only(sc), st)
    monkeypatch.undo()
    state = start(sc)
    sense_and_track(state)
    view = views(state)[1]
    inputs = PlanInputs(
        view.uav_states[[1]], view.track_means, view.track_covs, view.uav_history[:, [1]],
        view.track_history, np.ones(1), sc.beta, view.uav_states[[0, 2]],
        view.backup_sides[[1]], view.backup_sides[[0, 2]],
    )  # fmt: skip
    rng = np.random.default_rng(4)
    x = mapped.rollout(inputs.uav_states, rng.uniform(-0.5, 0.5, (1, sc.horizon, 2)))
    p = mapped.pack_params(inputs, CommParams.none(st))
    assert len(p) == len(unrolled.pack_params(inputs, CommParams.none(st)))
    a, b = mapped.terms(x, p), unrolled.terms(x, p)
    for name in ("trace", "comm", "ectg", "separation"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-9)
    ga, gb = (
        ca.Function("g", [q.nlp["x"], q.nlp["p"]], [ca.gradient(q.nlp["f"], q.nlp["x"])])
        for q in (mapped, unrolled)
    )
    xn = mapped.nlp_x0(x, p)
    np.testing.assert_allclose(np.asarray(ga(xn, p)), np.asarray(gb(xn, p)), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    "keys",
    [
        {},
        {"planner.ectg": "none", "planner.history": 0},
        {"network.delay_steps": 1, "network.loss_probability": 0.2},
    ],
)
def test_the_split_derivatives_are_casadis_own(three_uav, keys):
    """The shared-plan NLP's gradient and Lagrangian Hessian, split at the mapped target
    block (target_block.split_derivatives), equal those CasADi derives from the whole SX graph, with
    the same sparsity, at a planned state with messages booked and the separation rows on
    (with the cost-to-go or without it and without history; with a delay-aware belief); a
    joint NLP keeps CasADi's own, and IPOPT's L-BFGS gets no Hessian."""
    keys = {"planner.beta": 30.0, "uav.min_separation": 25.0, **keys}
    sc = _shared(replace(three_uav, **keys))
    problem, view, inputs = _agent0_at_step1(sc, shared=True)
    st = problem.structure
    assert sc.min_separation > 0 and {"grad_f", "hess_lag"} <= set(problem.options)
    rng = np.random.default_rng(11)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.5, 0.5, (1, sc.horizon, 2)))
    positions = problem.positions(x, problem.pack_params(inputs, CommParams.none(st)))
    lag = min(1, sc.history)
    comm = encode_comm(st, 0, ((1, lag), None, (2, 0)) * 2, positions, sc.comm_range)
    p = problem.pack_params(inputs, comm)
    for _ in range(3):
        assert_split_is_casadis_own(problem, x, p, rng)
    joint, _, _ = _agent0_at_step1(three_uav, shared=False)
    assert "hess_lag" not in joint.options
    lbfgs, _, _ = _agent0_at_step1(replace(sc, **{"solver.hessian": "limited-memory"}), True)
    assert "grad_f" in lbfgs.options and "hess_lag" not in lbfgs.options


def test_the_split_applies_whatever_the_shapes_of_the_other_inputs():
    """With 6 targets and L = 1 the targets' history input has the own path's shape (2 x 6):
    the split still finds the own path (it fell back to CasADi's derivatives by shape)."""
    from nbo_casadi.teams import team_scenario

    sc = team_scenario(6, 6, {"steps": 3, "planner.coordination": "shared"})
    st = ProblemStructure(6, 6, sc.horizon, sc.history, own_sensor_only=True, shared_plans=True)
    assert sc.history * 6 == sc.horizon == 6
    assert {"grad_f", "hess_lag"} <= set(build_problem(sc, st).options)


@pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="no C")
def test_the_split_derivatives_compile_into_one_library_and_solve_alike(three_uav, tmp_path):
    """The shared-plan NLP's C is two sources (its own functions, the given derivatives)
    compiled side by side and linked into one library, which IPOPT loads by the usual names
    and which solves as the uncompiled NLP does."""
    from nbo_casadi import compile as cc

    sc = _shared(replace(three_uav, **{"planner.horizon": 3, "uav.min_separation": 25.0}))
    problem, view, inputs = _agent0_at_step1(sc, shared=True)
    p = problem.pack_params(inputs, CommParams.none(problem.structure))
    x0 = problem.nlp_x0(problem.rollout(inputs.uav_states, np.zeros((1, sc.horizon, 2))), p)
    compiled, info = cc.compiled_nlpsol("nbo", problem.nlp, problem.options, tmp_path, ("-O0",))
    assert info.compiled, info.reason
    assert compiled.get_function("nlp_hess_l").class_name() != "MXFunction"
    bounds = dict(lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg)
    plain = ca.nlpsol("plain", "ipopt", problem.nlp, problem.options)
    a, b = plain(x0=x0, p=p, **bounds), compiled(x0=x0, p=p, **bounds)
    assert compiled.stats()["return_status"] == "Solve_Succeeded"
    assert float(b["f"]) == pytest.approx(float(a["f"]), rel=1e-9)
    np.testing.assert_allclose(np.asarray(b["x"]), np.asarray(a["x"]), rtol=1e-6, atol=1e-6)


def _rollout(sc, state, controls):
    out = []
    for u in controls:
        state = uav_step_clipped(state, u, sc.T, sc.g, sc.v_min, sc.v_max)
        out.append(state)
    return np.array(out)


@pytest.mark.parametrize("separation", [0.0, 25.0])
def test_the_shared_nlp_is_the_joint_nlp_with_the_others_controls_fixed(separation):
    """On snapshots of a three_uav run, for each agent and a comm sequence with messages:
    J of the agent-frame joint NLP at (own controls, others' controls) equals J of the
    shared-plan NLP at the own controls with the others' rolled-out states as parameters,
    term by term, separation rows included."""
    sc = load_scenario(SCENARIOS / "three_uav.yaml", {"uav.min_separation": separation})
    N, M, H, L = sc.n_uavs, sc.n_targets, sc.horizon, sc.history
    joint = build_problem(sc, ProblemStructure(N, M, H, L, own_sensor_only=True))
    shared = build_problem(
        _shared(sc), ProblemStructure(N, M, H, L, own_sensor_only=True, shared_plans=True)
    )
    assert joint.n_x == N * shared.n_x  # the shared NLP plans one UAV
    rng = np.random.default_rng(7)
    state = start(sc)
    compared = 0
    for _ in range(3):
        sense_and_track(state)
        for view in views(state):
            perm = np.array([view.agent] + [j for j in range(N) if j != view.agent])
            s0 = view.uav_states[perm]
            controls = rng.uniform([-sc.f_max, -sc.phi_max], [sc.f_max, sc.phi_max], (N, H, 2))
            states = np.array([_rollout(sc, s0[j], controls[j]) for j in range(N)])
            sense = np.eye(N)[0]
            sides = None if view.backup_sides is None else view.backup_sides[perm]
            base = PlanInputs(
                s0,
                view.track_means,
                view.track_covs,
                view.uav_history[:, perm],
                view.track_history,
                sense,
                50.0,
                backup_sides=sides,
            )
            x_joint = joint.pack_x(controls, states)
            x_shared = shared.pack_x(controls[:1], states[:1])
            inputs = dc_replace(base, other_plans=states[1:])
            p_none = shared.pack_params(inputs, CommParams.none(shared.structure))
            positions = joint.positions(
                x_joint, joint.pack_params(base, CommParams.none(joint.structure))
            )
            np.testing.assert_array_equal(shared.positions(x_shared, p_none), positions)
            sequence = ((1, 0), None, (2, 1), (1, 1), None, (2, 0))
            comm = encode_comm(joint.structure, 0, sequence, positions, sc.comm_range)
            a = joint.terms(x_joint, joint.pack_params(base, comm))
            b = shared.terms(x_shared, shared.pack_params(inputs, comm))
            assert a.comm.sum() > 0  # the sequence's messages are booked
            for name in ("trace", "comm", "ectg"):
                np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=1e-9)
            # every relay link used, those between the two other UAVs (summed outside the
            # shared NLP's graph) included
            relays = CommParams(comm.weights, np.ones_like(comm.link_use), comm.no_path)
            a = joint.terms(x_joint, joint.pack_params(base, relays))
            b = shared.terms(x_shared, shared.pack_params(inputs, relays))
            np.testing.assert_allclose(b.comm, a.comm, rtol=1e-12, atol=1e-9)
            assert b.separation == pytest.approx(a.separation, abs=1e-9)
            assert b.total == pytest.approx(a.total, abs=1e-9)
            if separation:
                va = joint.separation_values(x_joint, joint.pack_params(base, comm))
                vb = shared.separation_values(x_shared, shared.pack_params(inputs, comm))
                for name in ("margin", "weight", "least_slack"):  # its rows are mapped
                    np.testing.assert_allclose(vb[name], va[name], rtol=0, atol=1e-9)
            compared += 1
        act(state, plan_all(state))  # on to the next snapshot
    assert compared == 3 * N


def held_joint_solve(sc, frame: ProblemStructure, sequence):
    """Agent 1 at step 0 of ``sc``, planning in the broadcasting ``frame`` (its first
    ``frame.n_planned`` UAVs planned, the rest from fixed plans), and the joint agent-frame
    NLP with those UAVs' controls and states held by their bounds, both on the comm
    ``sequence``: (frame problem, its solve, its p, joint problem, the joint optimum, its
    p)."""
    N, M, H, L = sc.n_uavs, sc.n_targets, sc.horizon, sc.history
    joint = build_problem(sc, ProblemStructure(N, M, H, L, own_sensor_only=True))
    near = build_problem(sc, frame)
    n = frame.n_planned
    state = start(sc)
    sense_and_track(state)
    view = views(state)[1]
    perm = np.array([1, 0, 2])
    s0 = view.uav_states[perm]
    controls = np.zeros((N, H, 2))
    controls[1, :, 1], controls[2, :, 0] = 0.2, 1.0
    states = np.array([_rollout(sc, s0[j], controls[j]) for j in range(N)])
    base = PlanInputs(
        s0, view.track_means, view.track_covs, view.uav_history[:, perm],
        view.track_history, np.eye(N)[0], 1.0,
    )  # fmt: skip
    inputs = dc_replace(base, other_plans=states[n:])
    x0 = joint.pack_x(controls, states)
    positions = joint.positions(x0, joint.pack_params(base, CommParams.none(joint.structure)))
    comm = encode_comm(joint.structure, 0, sequence, positions, 1e9)
    p_joint, p_near = joint.pack_params(base, comm), near.pack_params(inputs, comm)
    lbx, ubx = joint.lbx.copy(), joint.ubx.copy()
    for j in range(n, N):
        for group in (f"controls[{j}]", f"states[{j}]"):
            a, b = joint.x_groups[group]
            lbx[a:b] = ubx[a:b] = x0[a:b]
    sol = joint.solver(
        x0=joint.nlp_x0(x0, p_joint), p=p_joint, lbx=lbx, ubx=ubx, lbg=joint.lbg, ubg=joint.ubg
    )
    x_joint = np.asarray(sol["x"]).ravel()[: joint.n_x]
    got = near.solve(p_near, near.pack_x(controls[:n], states[:n]))
    return near, got, p_near, joint, x_joint, p_joint


def test_the_shared_solve_is_the_joint_solve_with_the_others_fixed(three_uav):
    """The optimum of the shared NLP is the joint NLP's optimum over the agent's controls
    with the other UAVs' controls and states held fixed by their bounds."""
    sc = three_uav
    N, M, H, L = sc.n_uavs, sc.n_targets, sc.horizon, sc.history
    frame = ProblemStructure(N, M, H, L, own_sensor_only=True, shared_plans=True)
    shared, got, p_shared, joint, x_joint, p_joint = held_joint_solve(
        _shared(sc), frame, ((1, 0),) + (None,) * (H - 1)
    )
    assert got.success
    # the last control moves no planned position (Euler: node H's position is set by node
    # H - 1's speed and heading), so the cost does not fix it: compared up to it
    own, fixed = shared.controls(got.x)[0], joint.controls(x_joint)[0]
    np.testing.assert_allclose(own[:-1], fixed[:-1], atol=1e-4)
    np.testing.assert_allclose(
        shared.states(got.x)[0, :, 0:2], joint.states(x_joint)[0, :, 0:2], atol=1e-3
    )
    assert shared.objective(got.x, p_shared) == pytest.approx(
        joint.objective(x_joint, p_joint), rel=1e-7
    )


def test_the_shift_flies_the_broadcast_plan_on_and_the_planless_fly_their_backup(two_uav):
    sc = two_uav
    H = sc.horizon
    controls = np.column_stack([np.linspace(-1, 1, H), np.linspace(0.3, -0.3, H)])
    s0 = np.array([0.0, 0.0, 20.0, 0.5])
    planned = _rollout(sc, s0, controls)
    view = AgentView(
        0, 5, np.array([planned[0], [300.0, 0.0, 25.0, 0.0]]), np.zeros((1, 2, 2)),
        np.zeros((2, 4)), np.zeros((2, 4, 4)), np.zeros((1, 2, 2)), None,
        backup_sides=np.array([1, -1]),
        plans=(BroadcastPlan(4, controls, planned), None),
    )  # fmt: skip
    out = shifted_plans(view, sc)
    # flown on from where the plan's first control led: its own states, one step on ...
    np.testing.assert_allclose(out[0, : H - 1], planned[1:], rtol=0, atol=1e-12)
    # ... and its last control once more
    np.testing.assert_array_equal(
        out[0, -1], uav_step_clipped(planned[-1], controls[-1], sc.T, sc.g, sc.v_min, sc.v_max)
    )
    # a UAV without a plan: its backup circle on its committed side (right: -phi_max)
    backup = _rollout(sc, view.uav_states[1], np.tile([0.0, -sc.phi_max], (H, 1)))
    np.testing.assert_array_equal(out[1], backup)


def test_a_shared_plan_reads_the_broadcast_plans_and_broadcasts_its_own(three_uav):
    sc = _shared(three_uav)
    state = start(sc)
    assert state.world.plans == [None] * sc.n_uavs
    advance(state)
    plans = state.world.plans
    assert all(isinstance(p, BroadcastPlan) and p.step == 0 for p in plans)
    sense_and_track(state)
    view = views(state)[0]
    assert view.plans == tuple(plans)
    with_plans = state.planner.plan(view)
    without = state.planner.plan(dc_replace(view, plans=None, previous_plan=view.previous_plan))
    assert with_plans.plan.cost != without.plan.cost  # the others' plans enter the NLP
    # the broadcast is the agent's own plan: its planned path is the broadcast states'
    np.testing.assert_array_equal(with_plans.planned_path, with_plans.broadcast.states[:, 0:2])


def test_a_joint_run_has_no_broadcast_plans(tiny):
    state = start(tiny)
    advance(state)
    assert state.world.plans is None and views(state)[0].plans is None


def _agent0_at_step1(sc, shared: bool):
    """(problem, view, inputs) of agent 0 planning at step 1 of ``sc``: its own frame's NLP
    (the shared-plan one with the others' shifted broadcast plans, or the joint one)."""
    N, M, H, L = sc.n_uavs, sc.n_targets, sc.horizon, sc.history
    st = ProblemStructure(N, M, H, L, own_sensor_only=True, shared_plans=shared)
    problem = build_problem(sc, st)
    state = start(sc)
    advance(state)
    sense_and_track(state)
    view = views(state)[0]
    inputs = PlanInputs(
        view.uav_states, view.track_means, view.track_covs, view.uav_history,
        view.track_history, np.eye(N)[0], sc.beta, backup_sides=view.backup_sides,
        other_plans=shifted_plans(view, sc)[1:] if shared else None,
    )  # fmt: skip
    return problem, view, inputs


def test_the_shared_scorer_splits_off_the_comm_cost_exactly(three_uav):
    """The shared-plan scorer's belief (the messages' arguments varied alone, each
    decision's comm cost added) is the true cost of each sequence at the fixed trajectory."""
    sc = _shared(replace(three_uav, **{"planner.beta": 30.0}))
    problem, view, inputs = _agent0_at_step1(sc, shared=True)
    rng = np.random.default_rng(5)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.3, 0.3, (1, sc.horizon, 2)))
    assert_scorer_is_true_cost(problem, inputs, view.step, x, rng)


@pytest.mark.parametrize("delay", [0, 1])
def test_the_shared_scorer_from_an_anchor_is_the_whole_recursion(three_uav, delay):
    """Sequences that leave the anchor at plan step k >= 1, scored from the anchor's
    covariances after stage k - 1, cost what the whole recursion and true_cost say."""
    from nbo_casadi.search import SequenceScorer, true_cost

    keys = {"planner.beta": 30.0, "network.delay_steps": delay}
    sc = _shared(replace(three_uav, **keys))
    problem, view, inputs = _agent0_at_step1(sc, shared=True)
    rng = np.random.default_rng(8)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.3, 0.3, (1, sc.horizon, 2)))
    anchor = tuple(int(rng.integers(len(o))) for o in SequenceScorer(
        problem, inputs, 0, view.step, x).options)  # fmt: skip
    whole, scored = (SequenceScorer(problem, inputs, 0, view.step, x) for _ in range(2))
    scored.set_anchor(anchor)
    batch = scored.neighbours(anchor)
    steps = set(scored._first_changes(batch))
    assert steps == set(range(sc.horizon))  # every step's suffix is exercised
    got, want = scored.evaluate(batch), whole.evaluate(batch)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    picks = rng.choice(len(batch), 8, replace=False)
    true = [true_cost(problem, x, inputs, 0, scored.sequence(batch[n]))[0] for n in picks]
    np.testing.assert_allclose(got[picks], true, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("shared", [False, True])
def test_the_numpy_comm_costs_are_the_nlps_comm_term(three_uav, shared):
    """NBOProblem.comm_costs (the scorer's comm cost per decision) is cost_terms' comm
    output to the bit, relays through other UAVs and messages without a path included."""
    from nbo_casadi.comm import comm_sequences, plan_paths

    uavs = [  # 0 reaches 2 only through 1 (comm range 1500 m)
        {"x": -1000.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
        {"x": 0.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
        {"x": 1000.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
    ]
    sc = replace(three_uav, uavs=uavs, **{"planner.beta": 30.0})
    sc = _shared(sc) if shared else sc
    problem, view, inputs = _agent0_at_step1(sc, shared)
    st = problem.structure
    rng = np.random.default_rng(11)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.3, 0.3, (st.n_planned, st.horizon, 2)))
    positions = problem.positions(x, problem.pack_params(inputs, CommParams.none(st)))
    paths = plan_paths(positions, sc.comm_range, 0)
    sequences = comm_sequences(0, st, view.step)
    relayed = 0
    for n in rng.choice(len(sequences), 40, replace=False):
        comm = encode_comm(st, 0, sequences[n], positions, sc.comm_range, paths)
        relayed += int(np.sum(comm.link_use) > np.sum(comm.weights > 0))
        p = problem.pack_params(inputs, comm)
        want = np.asarray(problem.cost_terms(x, p)[1]).ravel()
        assert np.array_equal(problem.comm_costs(x, p), want)
    assert relayed > 0  # some message goes over two links


@pytest.mark.parametrize("far", [1000.0, 3000.0])  # UAV 2 through UAV 1; out of range
def test_the_shared_scorer_encodes_each_decision_as_packing_it_does(three_uav, far):
    """The shared-plan scorer's single decisions (a column of dm/dcomm_w on the step's
    entries of m, NBOProblem.message_comm_costs) are, to the bit, what encoding each
    decision alone, packing p and reading m and the comm term from p give."""
    from nbo_casadi.comm import plan_paths
    from nbo_casadi.search import SequenceScorer

    uavs = [  # comm range 1500 m
        {"x": -1000.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
        {"x": 0.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
        {"x": far, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
    ]
    sc = _shared(replace(three_uav, uavs=uavs, **{"planner.beta": 30.0}))
    problem, view, inputs = _agent0_at_step1(sc, shared=True)
    st = problem.structure
    rng = np.random.default_rng(12)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.3, 0.3, (1, st.horizon, 2)))
    scorer = SequenceScorer(problem, inputs, 0, view.step, x)
    positions = problem.positions(x, scorer.base)
    paths = plan_paths(positions, sc.comm_range, 0)
    step_of = problem.message_scoring.steps
    relayed = lost = sent = 0
    for k, opts in enumerate(scorer.options):
        for o, decision in enumerate(opts):
            alone = tuple(decision if j == k else None for j in range(st.horizon))
            comm = encode_comm(st, 0, alone, positions, sc.comm_range, paths)
            p = problem.pack_params(inputs, comm)
            m = scorer.message_jacobian @ p[slice(*problem.p_groups["comm_w"])]
            column = scorer.offset[k] + o
            assert np.array_equal(scorer.delta[:, column], np.where(step_of == k, m, 0.0))
            assert scorer.comm_cost[column] == problem.comm_costs(x, p, positions)[k]
            relayed += int(np.sum(comm.link_use) > 1)
            lost += int(comm.no_path[k])
            sent += int(np.any(scorer.delta[:, column] != 0.0))
    assert sent > 0 and (relayed > 0) == (far < 1500) and (lost > 0) == (far > 1500)


def test_the_size_cap_counts_one_planned_uav_for_shared_plans(two_uav):
    data = two_uav.to_dict()
    uavs = [{"x": 150.0 * j, "y": -300.0, "speed": 20.0, "heading_deg": 90.0} for j in range(32)]
    targets = [{"x": 120.0 * m, "y": 0.0, "vx": 0.0, "vy": 3.0} for m in range(32)]
    big = {"uavs": uavs, "targets": targets, "n_uavs": 32, "n_targets": 32}
    with pytest.raises(ValueError, match="GiB to build"):  # 32 planned UAVs: refused
        replace(two_uav, **big)
    sc = replace(two_uav, **big, **{"planner.coordination": "shared"})
    assert sc.n_uavs == 32 and data["planner"]["horizon"] == sc.horizon
    assert replace(sc, policy="fixed").n_uavs == 32  # fixed plans its own UAV there too


# ----- rounds (planner.plan_rounds) ----------------------------------------------------------
def test_rounds_need_broadcast_plans_and_say_so(three_uav):
    assert three_uav.plan_rounds == "one"
    for over in (
        {"planner.plan_rounds": "two"},  # joint: no plans broadcast
        {"planner.plan_rounds": "sequential", "planner.coordination": "shared", "policy": "greedy"},
    ):
        with pytest.raises(ScenarioError, match="'planner.plan_rounds'.*broadcast plans"):
            replace(three_uav, **over)
    with pytest.raises(ScenarioError, match="'planner.plan_rounds'"):
        replace(three_uav, **{"planner.plan_rounds": "three", "planner.coordination": "shared"})
    ok = {"planner.plan_rounds": "two", "planner.neighbours": 1}
    assert replace(three_uav, **ok).plan_rounds == "two"


def _recording(planner, seen):
    """The planner, recording each view it is asked to plan from."""

    def plan(view):
        seen.append(view)
        return planner.plan(view)

    return Planner(planner.name, plan)


def _two_steps(sc):
    """A run of ``sc`` at step 1 (the first plans broadcast), its planner recording views."""
    state = start(sc)
    advance(state)
    seen = []
    state.planner = _recording(state.planner, seen)
    before = list(state.world.plans)
    sense_and_track(state)
    return state, seen, before


def test_sequential_rounds_read_the_plans_made_before_them_this_step(three_uav):
    sc = replace(
        three_uav, **{"planner.coordination": "shared", "planner.plan_rounds": "sequential"}
    )
    state, seen, before = _two_steps(sc)
    decisions = plan_all(state)
    order = [v.agent for v in seen]
    assert order == [1, 2, 0]  # the priority order of step 1: agent 1 mod 3 first
    for turn, view in enumerate(seen):
        for j, plan in enumerate(view.plans):
            if j in order[:turn]:  # planned before it: this step's broadcast, unshifted
                assert plan is decisions[j].broadcast and plan.step == 1
            else:  # itself and those after it: the step before's
                assert plan is before[j] and plan.step == 0
    # the first to plan saw what a one-round agent sees: the same decision
    first = state.planner.plan(views(state)[1])
    assert first.plan.cost == decisions[1].plan.cost
    np.testing.assert_array_equal(first.control, decisions[1].control)


def test_two_rounds_replan_against_the_first_rounds_plans(three_uav, monkeypatch):
    sc = replace(three_uav, **{"planner.coordination": "shared", "planner.plan_rounds": "two"})
    state, seen, before = _two_steps(sc)
    inner = state.planner.plan
    failed = []

    def plan(view):  # agent 2's first-round solve "fails": it broadcasts nothing new
        d = inner(view)
        if view.agent == 2 and not failed:
            failed.append(d)
            d = dc_replace(d, broadcast=None)
        return d

    state.planner = Planner("nbo", plan)
    decisions = plan_all(state)
    first, second = seen[:3], seen[3:]
    assert [v.agent for v in first] == [v.agent for v in second] == [0, 1, 2]
    assert all(v.plans == tuple(before) for v in first)
    for view in second:
        assert view.plans[0].step == view.plans[1].step == 1  # the first round's
        assert view.plans[2] is before[2]  # a failed first solve keeps its plan of step 0
    # the second round's decision is flown, and it took both rounds' time
    assert all(d.plan.seconds > 0 for d in decisions)
    again = inner(second[0])
    np.testing.assert_array_equal(again.control, decisions[0].control)


def test_rounds_keep_the_separation_on_the_stress_slice_and_a_run_is_deterministic(three_uav):
    for rounds in ("two", "sequential"):
        sc = replace(
            three_uav,
            **{"planner.coordination": "shared", "planner.plan_rounds": rounds, "steps": 6},
        )
        a, b = run(sc, seed=4), run(sc, seed=4)
        assert without_timings(a.metrics) == without_timings(b.metrics)
        assert a.metrics["separation_violations"] == 0
        assert a.metrics["min_uav_distance_between_steps"] >= sc.min_separation - 1e-6
