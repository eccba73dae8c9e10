"""planner.neighbours: K nearest UAVs planned jointly, the others from their broadcast plans
(docs/model.md, 9b), against the joint NLP."""

from dataclasses import replace as dc_replace

import numpy as np
import pytest

from nbo_casadi.cli import solve_main
from nbo_casadi.comm import CommParams, encode_comm
from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
from nbo_casadi.policies import (
    BroadcastPlan,
    neighbour_set,
    shifted_controls,
    shifted_plans,
)
from nbo_casadi.results import without_timings
from nbo_casadi.scenario import load_scenario, replace
from nbo_casadi.simulation import act, advance, plan_all, run, sense_and_track, start, views

from .conftest import SCENARIOS, assert_scorer_is_true_cost, load_tool
from .test_cli import tiny_file
from .test_coordination import _rollout, held_joint_solve
from .test_separation import assert_slice_kept_s
from .test_simulation import plan_signature


def _k(sc, k):
    return replace(sc, **{"planner.neighbours": k})


def _four_uav(sc):
    """three_uav with a fourth UAV to the right: two UAVs left to their plans at K = 1."""
    data = sc.to_dict()
    fourth = {"x": 450.0, "y": -250.0, "speed": 20.0, "heading_deg": 100.0}
    return replace(sc, uavs=[*data["uavs"], fourth], n_uavs=4)


# ----- the key -------------------------------------------------------------------------------
def test_the_key_is_off_by_default_and_refuses_k_of_n_or_more(three_uav):
    assert three_uav.neighbours == 0 and not three_uav.broadcasts_plans
    assert _k(three_uav, 2).neighbours == 2 and _k(three_uav, 2).broadcasts_plans
    for bad in (3, 7, -1):
        with pytest.raises(ValueError, match="planner.neighbours"):
            _k(three_uav, bad)
    with pytest.raises(ValueError, match="planner.neighbours.*coordination joint"):
        replace(three_uav, **{"planner.neighbours": 1, "planner.coordination": "shared"})


@pytest.mark.parametrize("value,says", [(2, "must be < N = 2"), (-1, "must be"), (1.5, "")])
def test_a_bad_k_exits_2_naming_the_key(tmp_path, capsys, value, says):
    scene = tiny_file(tmp_path, **{"planner.neighbours": value})
    assert solve_main([str(scene), "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "'planner.neighbours'" in err and says in err and "Traceback" not in err
    assert not (tmp_path / "o" / "results.json").exists()


def test_the_structure_takes_k_below_n_minus_1_in_the_shared_frame_only():
    ProblemStructure(4, 2, 6, 1, own_sensor_only=True, shared_plans=True, neighbours=2)
    for bad in (
        {"neighbours": 1},  # not the shared-plan frame
        {"neighbours": 3, "shared_plans": True},  # K = N - 1 is the joint agent frame
    ):
        with pytest.raises(ValueError, match="neighbours"):
            ProblemStructure(4, 2, 6, 1, own_sensor_only=True, **bad)
    st = ProblemStructure(5, 2, 6, 1, own_sensor_only=True, shared_plans=True, neighbours=2)
    assert st.n_planned == 3


def test_the_size_cap_counts_k_plus_one_planned_uavs(two_uav):
    uavs = [{"x": 150.0 * j, "y": -300.0, "speed": 20.0, "heading_deg": 90.0} for j in range(32)]
    targets = [{"x": 120.0 * m, "y": 0.0, "vx": 0.0, "vy": 3.0} for m in range(32)]
    big = {"uavs": uavs, "targets": targets, "n_uavs": 32, "n_targets": 32}
    with pytest.raises(ValueError, match="GiB to build"):  # 32 planned UAVs: refused
        replace(two_uav, **big)
    assert replace(two_uav, **big, **{"planner.neighbours": 2}).neighbours == 2


# ----- the neighbour set ---------------------------------------------------------------------
def test_the_neighbour_set_is_the_k_nearest_with_ties_to_the_lower_index():
    # UAV 2 at the origin; UAVs 0 and 4 both 100 m away (a tie), 3 at 50 m, 1 at 300 m, 5 at
    # 100.5 m; headings and speeds do not count
    xy = [(0.0, 100.0), (300.0, 0.0), (0.0, 0.0), (-30.0, 40.0), (100.0, 0.0), (0.0, -100.5)]
    states = np.array([[x, y, 20.0, 0.3 * j] for j, (x, y) in enumerate(xy)])
    assert neighbour_set(states, 2, 0) == ()
    assert neighbour_set(states, 2, 1) == (3,)
    assert neighbour_set(states, 2, 2) == (0, 3)  # the tie 0 / 4 goes to 0
    assert neighbour_set(states, 2, 3) == (0, 3, 4)
    assert neighbour_set(states, 2, 4) == (0, 3, 4, 5)
    assert neighbour_set(states, 2, 5) == (0, 1, 3, 4, 5)
    # from UAV 4: 2 at 100 m, 3 at hypot(130, 40) = 136 m, 0 at hypot(100, 100) = 141 m
    assert neighbour_set(states, 4, 2) == (2, 3)
    assert neighbour_set(states, 4, 3) == (0, 2, 3)


# ----- K = N - 1 is joint --------------------------------------------------------------------
def test_k_of_n_minus_1_is_the_joint_plan(three_uav):
    """Three UAVs, K = 2: every decision of a snapshot is joint's to 1e-9, and four steps'
    logs are the same record for record (timings aside)."""
    sc = replace(three_uav, steps=4)
    states = [start(sc), start(_k(sc, 2))]
    for state in states:
        advance(state)
        sense_and_track(state)
    for va, vb in zip(views(states[0]), views(states[1]), strict=True):
        np.testing.assert_array_equal(va.uav_states, vb.uav_states)
        a, b = states[0].planner.plan(va), states[1].planner.plan(vb)
        np.testing.assert_allclose(b.control, a.control, rtol=0, atol=1e-9)
        assert b.message == a.message and b.plan.cost == pytest.approx(a.plan.cost, abs=1e-9)
        np.testing.assert_allclose(b.planned_path, a.planned_path, rtol=0, atol=1e-9)
        assert b.broadcast is not None and a.broadcast is None
    a, b = run(sc), run(_k(sc, 2))
    assert without_timings(a.steps) == without_timings(b.steps)


# ----- the NLP is joint's with the others' controls fixed -------------------------------------
@pytest.mark.parametrize("four", [False, True], ids=["three_uav", "four_uav"])
@pytest.mark.parametrize("separation", [0.0, 25.0])
def test_the_neighbours_nlp_is_the_joint_nlp_with_the_others_fixed_to_their_plans(four, separation):
    """On snapshots of a K = 1 run (plans broadcast), for each agent: J of the agent-frame
    joint NLP at (own and neighbour controls, the others' shifted broadcast controls) equals
    J of the neighbours NLP at the own and neighbour controls with the others' shifted
    plans as parameters, term by term, with messages to a neighbour and to a fixed UAV and
    every relay link used."""
    sc = load_scenario(SCENARIOS / "three_uav.yaml", {"uav.min_separation": separation})
    sc = _k(_four_uav(sc) if four else sc, 1)
    N, M, H, L = sc.n_uavs, sc.n_targets, sc.horizon, sc.history
    joint = build_problem(sc, ProblemStructure(N, M, H, L, own_sensor_only=True))
    st = ProblemStructure(N, M, H, L, own_sensor_only=True, shared_plans=True, neighbours=1)
    near = build_problem(sc, st)
    assert near.n_x * N == joint.n_x * 2  # two planned UAVs of N
    assert ("fixed_links" in near.p_groups) == four  # links between two fixed UAVs
    rng = np.random.default_rng(11)
    state = start(sc)
    advance(state)  # plans broadcast
    compared = 0
    for _ in range(2):
        sense_and_track(state)
        for view in views(state):
            assert all(isinstance(p, BroadcastPlan) for p in view.plans)
            nbr = neighbour_set(view.uav_states, view.agent, 1)
            rest = [j for j in range(N) if j != view.agent and j not in nbr]
            perm = np.array([view.agent, *nbr, *rest])
            s0 = view.uav_states[perm]
            controls = shifted_controls(view, sc)[perm]
            controls[:2] = rng.uniform([-sc.f_max, -sc.phi_max], [sc.f_max, sc.phi_max], (2, H, 2))
            states = np.array([_rollout(sc, s0[j], controls[j]) for j in range(N)])
            # the fixed UAVs' rolled-out shifted controls are their shifted plans
            np.testing.assert_array_equal(states[2:], shifted_plans(view, sc)[rest])
            base = PlanInputs(
                s0, view.track_means, view.track_covs, view.uav_history[:, perm],
                view.track_history, np.eye(N)[0], 50.0,
                backup_sides=None if view.backup_sides is None else view.backup_sides[perm],
            )  # fmt: skip
            inputs = dc_replace(base, other_plans=shifted_plans(view, sc)[rest])
            x_joint = joint.pack_x(controls, states)
            x_near = near.pack_x(controls[:2], states[:2])
            positions = joint.positions(x_joint, joint.pack_params(base, CommParams.none(st)))
            p_none = near.pack_params(inputs, CommParams.none(st))
            np.testing.assert_array_equal(near.positions(x_near, p_none), positions)
            sequence = ((1, 0), None, (2, 1), (1, 1), (N - 1, 0), (2, 0))
            comm = encode_comm(st, 0, sequence, positions, sc.comm_range)
            relays = CommParams(comm.weights, np.ones_like(comm.link_use), comm.no_path)
            for c in (comm, relays):
                a = joint.terms(x_joint, joint.pack_params(base, c))
                b = near.terms(x_near, near.pack_params(inputs, c))
                assert a.comm.sum() > 0  # the messages are booked
                for name in ("trace", "comm", "ectg"):
                    np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=1e-9)
                assert b.separation == pytest.approx(a.separation, abs=1e-9)
                assert b.total == pytest.approx(a.total, abs=1e-9)
            if separation:
                va = joint.separation_values(x_joint, joint.pack_params(base, comm))
                vb = near.separation_values(x_near, near.pack_params(inputs, comm))
                np.testing.assert_allclose(vb["margin"], va["margin"], rtol=0, atol=1e-9)
            compared += 1
        act(state, plan_all(state))
    assert compared == 2 * N


def test_the_neighbours_solve_is_the_joint_solve_with_the_others_held(three_uav):
    """The optimum of the K = 1 NLP is the joint NLP's optimum over the agent's and its
    neighbour's controls with the third UAV's controls and states held by their bounds."""
    sc = _k(three_uav, 1)
    N, M, H, L = sc.n_uavs, sc.n_targets, sc.horizon, sc.history
    state = start(sc)
    sense_and_track(state)
    view = views(state)[1]
    assert neighbour_set(view.uav_states, 1, 1) == (0,)  # UAV 1 between 0 and 2: a tie
    frame = ProblemStructure(N, M, H, L, own_sensor_only=True, shared_plans=True, neighbours=1)
    near, got, p_near, joint, x_joint, p_joint = held_joint_solve(
        sc, frame, ((1, 0), None, (2, 0)) + (None,) * (H - 3)
    )
    assert got.success
    # the last control moves no planned position: compared up to it
    np.testing.assert_allclose(
        near.controls(got.x)[:, :-1], joint.controls(x_joint)[:2, :-1], atol=1e-4
    )
    np.testing.assert_allclose(
        near.states(got.x)[:, :, 0:2], joint.states(x_joint)[:2, :, 0:2], atol=1e-3
    )
    assert near.objective(got.x, p_near) == pytest.approx(
        joint.objective(x_joint, p_joint), rel=1e-7
    )


# ----- the run -------------------------------------------------------------------------------
def test_a_neighbours_run_broadcasts_and_permutes_the_slots_per_step(three_uav):
    """K = 1: each agent broadcasts its own plan, remembers its plan world-numbered (its
    neighbour's row filled, the fixed UAV's NaN), and its decision changes when the fixed
    UAV's broadcast plan does (it enters the NLP), but not when a UAV it does not plan
    changes only its memory."""
    sc = _k(three_uav, 1)
    state = start(sc)
    assert state.world.plans == [None] * 3
    advance(state)
    assert all(isinstance(p, BroadcastPlan) and p.step == 0 for p in state.world.plans)
    for a in state.agents:
        nbr = neighbour_set(state.world.uav_positions[-1], a.index, 1)
        memory = a.previous_plan
        assert memory.shape == (3, sc.horizon, 2)
        planned = {a.index, *nbr}
        for j in range(3):
            assert np.isnan(memory[j]).all() != (j in planned)
    sense_and_track(state)
    view = views(state)[0]  # UAV 0 plans with 1; UAV 2 flies its plan
    assert neighbour_set(view.uav_states, 0, 1) == (1,)
    ref = state.planner.plan(view)
    np.testing.assert_array_equal(ref.planned_path, ref.broadcast.states[:, 0:2])
    plans = list(view.plans)
    other = BroadcastPlan(plans[2].step, plans[2].controls * 0.0, plans[2].states)
    moved = state.planner.plan(dc_replace(view, plans=(plans[0], plans[1], other)))
    assert moved.plan.cost != ref.plan.cost  # the fixed UAV's plan is in the NLP
    # the neighbour's broadcast plan is not (its controls are the agent's decision; its
    # warm start comes from the agent's own memory of it)
    nbr = BroadcastPlan(plans[1].step, plans[1].controls * 0.0, plans[1].states)
    same = state.planner.plan(dc_replace(view, plans=(plans[0], nbr, plans[2])))
    assert plan_signature(same) == plan_signature(ref)


def test_a_neighbours_plan_is_unchanged_when_other_agents_tracks_are_garbage(three_uav):
    """Decentralized: agent 1's plan reads its own tracks, the UAV states and the broadcast
    plans, nothing of agent 0's tracker or memory."""
    sc = replace(_k(three_uav, 1), steps=3)
    state = start(sc)
    for _ in range(2):
        advance(state)
    sense_and_track(state)
    ref = plan_signature(state.planner.plan(views(state)[1]))
    for victim in (0, 2):
        for rec in state.agents[victim].tracker._records:
            for arr in (rec.x_prior, rec.P_prior, rec.x_post, rec.P_post):
                arr[...] = np.nan
        state.agents[victim].previous_plan = None
    assert plan_signature(state.planner.plan(views(state)[1])) == ref


def test_the_stress_slice_keeps_the_separation_with_neighbours():
    """The stress set's converging and random scenes of three and four UAVs (the first 24
    scenes' eight) with K = 1, one or two UAVs flying their broadcast plans in each agent's
    NLP: the protocol checks controls, not plans."""
    tool = load_tool("stress_separation")
    scenes = tool.stress_scenes(24, seed=0, max_uavs=4)
    near = [
        (name, {**spec, "planner": {**spec["planner"], "neighbours": 1}})
        for name, spec in scenes
        if len(spec["uavs"]) >= 3
    ]
    assert len(near) == 8
    rows = [tool.run_scene((name, spec, "nbo", 8, 3)) for name, spec in near]
    assert_slice_kept_s(rows, recoverable=6)


def test_the_neighbours_scorer_splits_off_the_comm_cost_exactly(three_uav):
    """Four UAVs, K = 1 (two fixed UAVs, whose links are summed outside the graph): the
    numpy comm costs are the NLP's comm term to the bit with every relay link used, and the
    scorer's split J is the true cost of each sequence at a fixed trajectory."""
    sc = _k(_four_uav(replace(three_uav, **{"planner.beta": 30.0})), 1)
    N, M, H, L = sc.n_uavs, sc.n_targets, sc.horizon, sc.history
    st = ProblemStructure(N, M, H, L, own_sensor_only=True, shared_plans=True, neighbours=1)
    problem = build_problem(sc, st)
    state = start(sc)
    advance(state)
    sense_and_track(state)
    view = views(state)[3]  # UAV 3 plans with 2; 0 and 1 fly their plans
    assert neighbour_set(view.uav_states, 3, 1) == (2,)
    perm = np.array([3, 2, 0, 1])
    inputs = PlanInputs(
        view.uav_states[perm], view.track_means, view.track_covs, view.uav_history[:, perm],
        view.track_history, np.eye(N)[0], sc.beta, other_plans=shifted_plans(view, sc)[[0, 1]],
    )  # fmt: skip
    rng = np.random.default_rng(5)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.3, 0.3, (2, H, 2)))
    positions = problem.positions(x, problem.pack_params(inputs, CommParams.none(st)))
    comm = encode_comm(st, 0, ((1, 0), (2, 1), (3, 0), None, (3, 1), (2, 0)), positions, 1e9)
    relays = CommParams(comm.weights, np.ones_like(comm.link_use), comm.no_path)
    p = problem.pack_params(inputs, relays)
    want = np.asarray(problem.cost_terms(x, p)[1]).ravel()
    assert np.array_equal(problem.comm_costs(x, p), want) and want.min() > 0
    assert_scorer_is_true_cost(problem, inputs, view.step, x, rng)
