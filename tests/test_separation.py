"""Minimum separation (``uav.min_separation``): off it adds nothing to the NLP; on, the
backup circles are what the geometry says, the protocol keeps every certified pair s apart in
closed loop for every policy, and a start closer than s is reported and left."""

from __future__ import annotations

import math
from dataclasses import replace as replace_dc

import casadi as ca
import numpy as np
import pytest

from nbo_casadi import backup
from nbo_casadi.comm import CommParams, encode_comm
from nbo_casadi.inspection import g_names, inspect, x_names
from nbo_casadi.kinematics import uav_step_clipped
from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
from nbo_casadi.scenario import ScenarioError, load_scenario, parse_scenario, replace
from nbo_casadi.search import AgentFrame, SequenceScorer, exhaustive_search, true_cost
from nbo_casadi.separation import PLAN_BUFFER, separation_rows
from nbo_casadi.simulation import run

from .conftest import SCENARIOS, load_tool

S = 25.0
TOL = 1e-6
HEAD_ON = [  # closing at 50 m/s on one line, one target between them
    {"x": -150.0, "y": 0.0, "speed": 25.0, "heading_deg": 0.0},
    {"x": 150.0, "y": 0.0, "speed": 25.0, "heading_deg": 180.0},
]
TOO_CLOSE = [  # side by side, 10 m apart, each heading for its own target
    {"x": -5.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
    {"x": 5.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
]


def scene(two_uav, s, uavs, targets, policy="nbo", steps=12):
    """two_uav with H = 4, L = 0, the fast search, separation s and the given UAVs/targets."""
    data = two_uav.to_dict()
    data.update(steps=steps, policy=policy, uavs=uavs, targets=targets)
    data["planner"].update(horizon=4, history=0, search="fast")
    data["uav"]["min_separation"] = s
    del data["n_uavs"], data["n_targets"]
    return parse_scenario(data, "separation-test")


def one_target(x=0.0, y=0.0):
    return [{"x": x, "y": y, "vx": 0.0, "vy": 0.0}]


def chord_least_distances(steps, T):
    """Per logged step, (least pair distance at the step, least along the step), recomputed
    from the logged UAV states alone. Under explicit Euler a UAV at (p, q, V, theta) flies
    the straight chord to (p, q) + V T (cos theta, sin theta) whatever its control; the
    relative position of a pair is then r(t) = r0 + t d, t in [0, 1], and |r(t)|^2 =
    |r0|^2 + 2 t r0.d + t^2 |d|^2 is least at t* = -r0.d / |d|^2 if that lies inside (0, 1),
    else at an end. Each chord's end is checked against the next step's logged position."""
    out = []
    for k, step in enumerate(steps):
        uavs = step["uavs"]
        start = [(u[0], u[1]) for u in uavs]
        end = [(x + v * T * math.cos(th), y + v * T * math.sin(th)) for x, y, v, th in uavs]
        if k + 1 < len(steps):
            for e, u in zip(end, steps[k + 1]["uavs"], strict=True):
                assert math.dist(e, u[0:2]) < 1e-9, (k, e, u)
        at = along = math.inf
        for a in range(len(uavs)):
            for b in range(a + 1, len(uavs)):
                r0 = (start[a][0] - start[b][0], start[a][1] - start[b][1])
                r1 = (end[a][0] - end[b][0], end[a][1] - end[b][1])
                d = (r1[0] - r0[0], r1[1] - r0[1])
                q0 = r0[0] ** 2 + r0[1] ** 2
                q1 = r0[0] * d[0] + r0[1] * d[1]
                q2 = d[0] ** 2 + d[1] ** 2
                least = min(q0, q0 + 2 * q1 + q2)  # the ends, t = 0 and t = 1
                if q2 > 0 and 0 < -q1 / q2 < 1:
                    least = min(least, q0 - q1 * q1 / q2)  # the vertex, q(t*)
                at = min(at, math.sqrt(q0))
                along = min(along, math.sqrt(max(least, 0.0)))
        out.append((at, along))
    return out


def assert_figures_agree(result):
    """The simulator's least distances (per step and the run's) are the chords' recomputed
    ones. Returns the recomputed (at, along) per step."""
    least = chord_least_distances(result.steps, result.scenario.T)
    for step, (at, along) in zip(result.steps, least, strict=True):
        assert step["min_uav_distance"] == pytest.approx(at, abs=1e-9), step["step"]
        assert step["min_uav_distance_to_next"] == pytest.approx(along, abs=1e-9), step["step"]
        s = result.scenario.min_separation
        assert step["separation_violated"] == (s > 0 and along < s - TOL), step["step"]
    assert result.metrics["min_uav_distance"] == pytest.approx(min(a for a, _ in least), abs=1e-9)
    assert result.metrics["min_uav_distance_between_steps"] == pytest.approx(
        min(b for _, b in least), abs=1e-9
    )
    return least


def assert_kept(result, s=S):
    """Every simulated step and the straight flight between steps keep at least s (recomputed
    from the logged states, and as the simulator reports it), every pair stays certified,
    and every plan flown keeps its rows."""
    least = assert_figures_agree(result)
    for step, (at, along) in zip(result.steps, least, strict=True):
        assert at >= s - TOL and along >= s - TOL, step["step"]
        assert not step["separation_violated"] and step["uncertified_pairs"] == []
    assert result.metrics["separation_violations"] == 0


# ----- off: exactly today's NLP -----------------------------------------------------------------
STRUCTURES = [  # (scenario, structure, formulation)
    ("two", ProblemStructure(2, 2, 3, 1, own_sensor_only=True), "auto"),
    ("two", ProblemStructure(2, 2, 3, 0), "lifted"),
    ("three", ProblemStructure(3, 2, 2, 1), "auto"),
    ("two", ProblemStructure(1, 2, 3, 1, n_obstacles=1), "auto"),  # greedy's
]


@pytest.mark.parametrize("which,st,form", STRUCTURES)
def test_off_adds_nothing_and_on_adds_only_the_separation_block(
    two_uav, three_uav, which, st, form
):
    base = replace(two_uav if which == "two" else three_uav, **{"solver.formulation": form})
    off = build_problem(base, replace_dc(st, n_obstacles=0))  # greedy's without separation
    N, H = st.n_uavs, st.horizon
    # today's sizes, counted by hand: controls and states, defects, links, lifted
    assert off.n_x == N * H * 6 and len(off.lbx) == off.n_x + off.n_lifted
    assert len(off.lbg) == 4 * N * H + (H - 1) * st.n_pairs + off.n_lifted
    assert off.structure == replace_dc(st, n_obstacles=0)
    assert off.n_slack == 0 and off.separation_fn is None
    assert "separation" not in off.g_groups
    assert not any(name.startswith("separation") for name in off.x_groups)
    assert list(off.p_groups)[-1] == "beta"

    on = build_problem(replace(base, **{"uav.min_separation": S}), st)
    rows = len(separation_rows(st))
    assert on.n_x == off.n_x and on.n_lifted == off.n_lifted
    assert on.n_slack == rows
    assert len(on.lbx) == len(off.lbx) + rows  # a slack each, no other variable
    a, b = on.g_groups["separation"]
    assert (a, b) == (len(off.lbg), len(off.lbg) + rows) == (a, len(on.lbg))
    np.testing.assert_array_equal(on.lbg[:a], off.lbg)
    np.testing.assert_array_equal(on.ubg[:a], off.ubg)
    assert np.all(on.lbg[a:] == 0) and np.all(on.ubg[a:] == np.inf)
    # J is the same function; a separated plan's NLP objective is J (slacks 0)
    rng = np.random.default_rng(1)
    states = np.column_stack(
        [np.arange(N) * 400.0, np.zeros(N), np.full(N, 20.0), np.full(N, np.pi / 2)]
    )
    inputs = PlanInputs(
        states,
        np.array([[0.0, 50.0, 1.0, 0.0], [300.0, 0.0, 0.0, 1.0]]),
        np.array([np.diag([80.0, 80.0, 3.0, 3.0])] * 2),
        np.repeat(states[None, :, :2] - [0.0, 20.0], st.history, 0),
        np.zeros((st.history, 2, 2)),
        np.eye(N)[0],
        2.0,
        np.array([[400.0, 0.0, 20.0, np.pi / 2]]) if st.n_obstacles else None,
    )
    p_off = off.pack_params(inputs, CommParams.none(st))
    p_on = on.pack_params(inputs, CommParams.none(st))
    np.testing.assert_array_equal(p_on[: len(p_off)], p_off)  # + the sides, the obstacles
    x = off.rollout(states, rng.uniform(-0.05, 0.05, (N, H, 2)))  # 400 m apart: disks kept
    assert on.objective(x, p_on) == off.objective(x, p_off)
    assert on.separation_penalty(x, p_on) == 0.0
    f_on = ca.Function("f", [on.nlp["x"], on.nlp["p"]], [on.nlp["f"]])
    f_off = ca.Function("f", [off.nlp["x"], off.nlp["p"]], [off.nlp["f"]])
    on_x0 = on.nlp_x0(x, p_on)
    assert np.all(on_x0[len(off.lbx) :] == 0.0)  # the least slacks: none
    f = float(f_off(off.nlp_x0(x, p_off), p_off))
    assert float(f_on(on_x0, p_on)) == f
    if not off.n_lifted:  # the nested NLP's f is J itself
        assert f == off.objective(x, p_off)


def test_key_is_validated(two_uav):
    for name in ("two_uav", "three_uav"):  # the shipped value
        assert load_scenario(SCENARIOS / f"{name}.yaml").min_separation == S
    assert two_uav.min_separation == 0.0  # the suite's paper model
    assert replace(two_uav, **{"uav.min_separation": 40}).min_separation == 40.0
    with pytest.raises(ScenarioError, match="uav.min_separation"):
        replace(two_uav, **{"uav.min_separation": -1.0})
    # a full-bank step at Vmin turning 180 deg or more has no backup circle
    with pytest.raises(ScenarioError, match="uav.speed_min.*180 deg"):
        replace(two_uav, **{"uav.min_separation": S, "uav.speed_min": 2.0, "uavs": None})


# ----- the backup circle -----------------------------------------------------------------------
@pytest.mark.parametrize("V,side", [(10.0, 1), (20.0, -1), (30.0, 1)])
def test_the_backup_polygon_lies_on_its_circle_and_keeps_it(two_uav, V, side):
    """Flying the backup control in the simulator's own law keeps every node on the circle
    (radius rho, centre fixed) and every straight step inside the disk, at least
    rho cos(Delta / 2) from the centre; rho is near the continuous V^2 / (g tan phi)."""
    sc = two_uav
    state = np.array([12.0, -7.0, V, 0.4])
    (c, rho) = backup.backup_disk(state, side, sc)
    delta = sc.g * sc.T * math.tan(sc.phi_max) / V
    assert rho == pytest.approx(V * sc.T / (2 * math.sin(delta / 2)), rel=1e-14)
    assert rho == pytest.approx(V**2 / (sc.g * math.tan(sc.phi_max)), rel=0.05)
    u = backup.backup_control(side, sc)
    for _ in range(40):
        nxt = uav_step_clipped(state, u, sc.T, sc.g, sc.v_min, sc.v_max)
        assert np.hypot(*(nxt[:2] - c)) == pytest.approx(rho, abs=1e-9)
        mid = (state[:2] + nxt[:2]) / 2
        assert np.hypot(*(mid - c)) == pytest.approx(rho * math.cos(delta / 2), abs=1e-9)
        np.testing.assert_allclose(backup.backup_disk(nxt, side, sc)[0], c, atol=1e-9)
        state = nxt
    assert state[2] == V  # the speed is held


def test_the_step_from_a_state_is_a_chord_of_both_disks_whatever_the_control(two_uav):
    sc = two_uav
    rng = np.random.default_rng(3)
    for _ in range(20):
        state = np.array([*rng.uniform(-100, 100, 2), rng.uniform(10, 30), rng.uniform(-4, 4)])
        control = rng.uniform([-sc.f_max, -sc.phi_max], [sc.f_max, sc.phi_max])
        nxt = uav_step_clipped(state, control, sc.T, sc.g, sc.v_min, sc.v_max)
        for side in backup.SIDES:
            c, rho = backup.backup_disk(state, side, sc)
            assert np.hypot(*(nxt[:2] - c)) == pytest.approx(rho, abs=1e-9)


def test_initial_sides_turn_the_disks_apart(two_uav):
    sc = replace(two_uav, **{"uav.min_separation": S})
    # side by side 60 m apart, heading north at 20 m/s (rho = 41 m): only outward sides work
    states = np.array([[-30.0, 0.0, 20.0, np.pi / 2], [30.0, 0.0, 20.0, np.pi / 2]])
    sides = backup.initial_sides(states, sc)
    assert list(sides) == [1, -1]  # left (west) for the west one, right (east) for the east
    m = backup.margins(states, sides, sc)[0, 1]
    rho = backup.backup_radius(20.0, sc)
    delta = backup.turn_per_step(20.0, sc)
    # the centres sit rho cos(Delta/2) out of line and rho sin(Delta/2) ahead, each
    assert m == pytest.approx(60.0 + 2 * rho * math.cos(delta / 2) - 2 * rho - S, abs=1e-9)
    assert backup.recoverable(states, sc)
    assert not backup.recoverable(states * [0.1, 1, 1, 1], sc)  # 6 m apart: none works


# ----- the protocol ----------------------------------------------------------------------------
def test_a_clash_of_new_disks_is_settled_by_priority_blend_or_backup(two_uav):
    """Two proposals each fine against the other's committed disk but not against each
    other's new one: the agent first in the step's order keeps its own, the other flies a
    blend toward its backup or the backup itself, and every agent computes the same answer
    from the broadcast proposals."""
    sc = replace(two_uav, **{"uav.min_separation": S})
    # 120 m apart heading at each other, 40 m offset, disks on their outer sides
    states = np.array([[-60.0, 0.0, 20.0, 0.0], [60.0, 40.0, 20.0, np.pi]])
    sides = np.array([1, -1])
    assert backup.certified(states, sides, sc)[0, 1]
    controls = [np.array([sc.f_max, sc.phi_max]), np.array([0.0, sc.phi_max])]  # both left
    props = [backup.propose(i, controls[i], states, sides, sc) for i in range(2)]
    assert [(p.backup, p.side) for p in props] == [(False, -1), (False, 1)]  # sides switched
    nxt = [uav_step_clipped(states[i], controls[i], sc.T, sc.g, sc.v_min, sc.v_max) for i in (0, 1)]
    new = [backup.backup_disk(nxt[i], props[i].side, sc) for i in range(2)]
    assert backup.disk_margin(new[0], new[1], S) < -40.0  # the new disks clash
    answers = {
        step: {i: backup.accepted(i, props, states, sides, sc, step) for i in range(2)}
        for step in (0, 1)
    }
    for step, first in ((0, 0), (1, 1)):
        assert backup.priority(2, step)[0] == first
        control, side, t, why = answers[step][first]  # settled first: its own proposal
        np.testing.assert_array_equal(control, controls[first])
        assert (side, t, why) == (props[first].side, 1.0, None)
    # step 0: agent 1 flies three quarters of its proposal, between it and its backup
    control, side, t, why = answers[0][1]
    assert t == 0.75 and why is None
    b1 = backup.backup_control(sides[1], sc)
    np.testing.assert_allclose(control, b1 + 0.75 * (controls[1] - b1))
    # step 1: no blend of agent 0's clears agent 1's new disk: it flies its backup
    control, side, t, why = answers[1][0]
    assert t == 0.0 and side == sides[0] and "agent 1" in why
    np.testing.assert_array_equal(control, backup.backup_control(sides[0], sc))
    # and the settled disks of each step are s apart
    for step in (0, 1):
        disks = []
        for i in range(2):
            control, side, _, _ = answers[step][i]
            nxt = uav_step_clipped(states[i], control, sc.T, sc.g, sc.v_min, sc.v_max)
            disks.append(backup.backup_disk(nxt, side, sc))
        assert backup.disk_margin(disks[0], disks[1], S) >= 0.0
    # a backup proposal is always kept, and keeps the committed disk
    bk = backup.propose(1, controls[1], states, sides, sc, backup_reason="test")
    assert bk.backup and bk.side == -1 and bk.reason == "test"
    np.testing.assert_array_equal(bk.control, backup.backup_control(-1, sc))
    control, side, t, why = backup.accepted(1, [props[0], bk], states, sides, sc, 0)
    assert (side, t, why) == (-1, 0.0, "test")
    np.testing.assert_array_equal(control, bk.control)


def test_a_proposal_that_cannot_be_certified_becomes_the_backup(two_uav):
    sc = replace(two_uav, **{"uav.min_separation": S})
    # UAV 1, 100 m east at 30 m/s, heads straight for UAV 0 (heading north, disk to the west)
    states = np.array([[0.0, 0.0, 20.0, np.pi / 2], [100.0, 0.0, 30.0, np.pi]])
    sides = np.array([1, 1])
    assert backup.certified(states, sides, sc)[0, 1]
    right = np.array([0.0, -sc.phi_max])  # turning right (north): either new disk reaches over
    nxt = uav_step_clipped(states[1], right, sc.T, sc.g, sc.v_min, sc.v_max)
    other = backup.backup_disk(states[0], 1, sc)
    best = max(backup.disk_margin(backup.backup_disk(nxt, s_, sc), other, S) for s_ in (1, -1))
    # by hand: a full-bank step at V turns by D(V) = g T tan(45 deg) / V, and its circle has
    # radius r(V) = V T / (2 sin(D / 2)); a centre sits r sin(D / 2) = V T / 2 ahead of the
    # UAV and r cos(D / 2) to its side. UAV 0 (origin, north, 20 m/s, left): c0 =
    # (-r(20) cos(D(20) / 2), 10). UAV 1 after the step: (70, 0) heading pi - D(30); to the
    # right (psi = pi/2 - D(30)/2): c = (70 + 15, r(30) cos(D(30) / 2)); to the left (psi =
    # 3 pi/2 - 3 D(30)/2): c = (70 - r(30) sin(3 D(30) / 2), -r(30) cos(3 D(30) / 2)).
    assert sc.T == 1.0 and sc.phi_max == pytest.approx(math.pi / 4, rel=1e-15)
    turn = {v: sc.g / v for v in (20.0, 30.0)}
    r = {v: v / (2 * math.sin(turn[v] / 2)) for v in (20.0, 30.0)}
    c0 = (-r[20.0] * math.cos(turn[20.0] / 2), 10.0)
    to_right = (85.0, r[30.0] * math.cos(turn[30.0] / 2))
    to_left = (70 - r[30.0] * math.sin(1.5 * turn[30.0]), -r[30.0] * math.cos(1.5 * turn[30.0]))
    by_hand = max(math.dist(c, c0) - r[20.0] - r[30.0] - S for c in (to_right, to_left))
    assert by_hand == math.dist(to_right, c0) - r[20.0] - r[30.0] - S  # the right disk's
    assert by_hand == pytest.approx(-9.47, abs=0.005)
    assert best == pytest.approx(by_hand, abs=1e-9)
    prop = backup.propose(1, right, states, sides, sc)
    assert prop.backup and prop.side == 1 and f"{-by_hand:.3g} m short" in prop.reason
    np.testing.assert_array_equal(prop.control, backup.backup_control(1, sc))
    # turning left instead keeps a certified disk: proposed as it is
    assert not backup.propose(1, -right, states, sides, sc).backup


def test_the_disk_excess_widens_every_protocol_disk_and_leaves_the_backups_alone(two_uav):
    """planner.disk_excess e: the calm disk, the lagged flown disk and the gust loiter's
    committed disk are e wider about the same centre; the loiter still aims at its circle."""
    state = np.array([10.0, -5.0, 22.0, 0.3])
    e = 3.5
    for keys in (
        {},
        {"uav.bank_time_constant": 0.5, "uav.speed_time_constant": 1.0},
        {"wind.gust_bound": 1.0},
    ):
        sc = replace(two_uav, **{"uav.min_separation": S, **keys})
        wide = replace(sc, **{"planner.disk_excess": e})
        for side in (1, -1):
            c, r = backup.protocol_disk(state, side, sc, backup.start_autopilot(state[None]))
            cw, rw = backup.protocol_disk(state, side, wide, backup.start_autopilot(state[None]))
            np.testing.assert_array_equal(cw, c)
            assert rw == pytest.approx(r + e, abs=1e-12)
            if keys.get("wind.gust_bound"):  # the aim law about the same circle
                np.testing.assert_allclose(
                    backup.backup_control(side, wide, state, (cw, rw)),
                    backup.backup_control(side, sc, state, (c, r)),
                    atol=1e-12,
                )
    calm = replace(two_uav, **{"uav.min_separation": S})
    wide = replace(calm, **{"planner.disk_excess": e})  # the NLP's rows' disks too
    assert backup.backup_disk(state, 1, wide)[1] == pytest.approx(
        backup.backup_disk(state, 1, calm)[1] + e, abs=1e-12
    )


def test_a_proposal_keeps_the_centre_shift_as_margin(two_uav):
    """planner.centre_shift d: a control whose next disk clears a partner's by less than d
    is proposed as the backup (and is not settled as it is); by more, as it is."""
    sc = replace(two_uav, **{"uav.min_separation": S})
    states = np.array([[0.0, 0.0, 20.0, np.pi / 2], [100.0, 0.0, 30.0, np.pi]])
    sides = np.array([1, 1])
    left = np.array([0.0, sc.phi_max])
    nxt = uav_step_clipped(states[1], left, sc.T, sc.g, sc.v_min, sc.v_max)
    other = backup.backup_disk(states[0], 1, sc)
    best = max(backup.disk_margin(backup.backup_disk(nxt, s_, sc), other, S) for s_ in (1, -1))
    assert best > 0.5
    below = replace(sc, **{"planner.centre_shift": best - 0.25})
    above = replace(sc, **{"planner.centre_shift": best + 0.25})
    assert not backup.propose(1, left, states, sides, below).backup
    prop = backup.propose(1, left, states, sides, above)
    assert prop.backup and "0.25 m short" in prop.reason
    as_is = backup.Proposal(1, left, 1, False)
    first = backup.Proposal(0, backup.backup_control(1, sc), 1, True, "test")
    assert backup.accepted(1, [first, as_is], states, sides, below, 0)[2] == 1.0
    assert backup.accepted(1, [first, as_is], states, sides, above, 0)[2] < 1.0
    assert backup.centre_uncertainty(above) == best + 0.25


# ----- the closed loop -------------------------------------------------------------------------
STRESS_SLICE = 12  # scenes of tools/stress_separation.py: each kind three times, N = 2..4


@pytest.mark.parametrize("policy", ["nbo", "greedy", "fixed", "centralized"])
def test_the_stress_slice_keeps_the_separation_for_every_policy(policy, monkeypatch):
    """Head-on at 180 / 150 / 120 degrees, overtaking, converging and random starts, every
    beta and objective in turn: no step of a recoverable start comes closer than s."""
    tool = load_tool("stress_separation")
    scenes = tool.stress_scenes(STRESS_SLICE, seed=0, max_uavs=4)
    kinds = {name.split("_", 1)[1].rstrip("0123456789_") for name, _ in scenes}
    assert kinds == {"head_on", "overtake", "converge", "random"}
    results = []  # each scene's run, as the tool ran it

    def recorded(sc):
        results.append(run(sc))
        return results[-1]

    monkeypatch.setattr(tool, "run", recorded)
    rows = [tool.run_scene((name, spec, policy, 8, 3)) for name, spec in scenes]
    assert len(results) == len(rows)
    assert sum(r["recoverable"] for r in rows) >= 10
    for r, result in zip(rows, results, strict=True):
        assert r["error"] is None, r
        least = min(along for _, along in assert_figures_agree(result))
        assert r["min_distance"] == pytest.approx(least, abs=1e-9), r
        if r["recoverable"]:
            assert r["violations"] == 0 and r["uncertified_steps"] == 0, r
            assert least >= S - TOL, r
    assert min(r["min_distance"] for r in rows) < 3 * S  # and the scenes do bring them close


@pytest.mark.parametrize("policy", ["nbo", "fixed"])
def test_the_stress_slice_keeps_the_separation_with_shared_plans(policy):
    """The same slice with planner.coordination shared: the protocol checks controls, not
    plans, so the guarantee holds for an agent planning against the others' plans."""
    tool = load_tool("stress_separation")
    scenes = tool.stress_scenes(STRESS_SLICE, seed=0, max_uavs=4)
    shared = [
        (name, {**spec, "planner": {**spec["planner"], "coordination": "shared"}})
        for name, spec in scenes
    ]
    rows = [tool.run_scene((name, spec, policy, 8, 3)) for name, spec in shared]
    assert_slice_kept_s(rows, recoverable=10)


def assert_slice_kept_s(rows: list, recoverable: int) -> None:
    """Stress-slice rows (tools/stress_separation.py ``run_scene``): no error, at least
    ``recoverable`` recoverable starts, each with no step and no pair below s, and the
    scenes bringing the UAVs within 3 s."""
    assert sum(r["recoverable"] for r in rows) >= recoverable
    for r in rows:
        assert r["error"] is None, r
        if r["recoverable"]:
            assert r["violations"] == 0 and r["uncertified_steps"] == 0, r
            assert r["min_distance"] >= S - TOL, r
    assert min(r["min_distance"] for r in rows) < 3 * S


def test_head_on_keeps_the_separation_in_every_step(two_uav):
    off = run(scene(two_uav, 0.0, HEAD_ON, one_target()))
    least = assert_figures_agree(off)
    assert min(along for _, along in least) < 5.0  # without it they all but collide
    for policy in ("nbo", "greedy"):
        on = run(scene(two_uav, S, HEAD_ON, one_target(), policy=policy))
        assert_kept(on)
        assert on.metrics["min_uav_distance"] < 60.0  # and it binds
        assert all(d["side"] in (1, -1) for st in on.steps for d in st["decisions"])


def test_a_failed_solve_flies_the_backup_and_stays_separated(two_uav, monkeypatch):
    """Whatever the planners return (here: every solve fails), the pair stays separated:
    each UAV flies its backup circle."""
    from nbo_casadi.nbo import NBOProblem, SolveResult

    def fail(self, p, x0, warm=None):
        return SolveResult(np.asarray(x0, float), float("nan"), "injected", False, 0, 0.0)

    monkeypatch.setattr(NBOProblem, "solve", fail)
    result = run(scene(two_uav, S, HEAD_ON, one_target(), steps=10))
    assert_kept(result)
    for step in result.steps:
        for d in step["decisions"]:
            assert d["fallback"] == "backup circle" and d["backup"] == "no solve succeeded"
            assert d["control"] == pytest.approx([0.0, d["side"] * two_uav.phi_max])


def test_a_start_closer_than_the_separation_is_logged_and_left(two_uav):
    targets = [
        {"x": -150.0, "y": 0.0, "vx": -3.0, "vy": 3.0},
        {"x": 150.0, "y": 0.0, "vx": 3.0, "vy": 3.0},
    ]
    sc = scene(two_uav, S, TOO_CLOSE, targets, steps=10)
    assert not backup.recoverable(np.array(sc.uav_states), sc)
    result = run(sc)
    steps = result.steps
    assert len(steps) == 10 and result.error is None
    # node 0 and node 1 follow from the start: both steps are marked, and the pair logged
    least = assert_figures_agree(result)
    assert least[0][0] == pytest.approx(10.0, abs=1e-12)  # 10 m apart at the start
    assert steps[0]["separation_violated"] and steps[0]["uncertified_pairs"] == [[0, 1]]
    assert result.metrics["separation_violations"] >= 1
    assert result.metrics["min_uav_distance"] == pytest.approx(10.0)
    # ... within LEAVE steps the UAVs are s apart, and within CERTIFY the pair is certified
    # and stays so: from then on the guarantee holds
    LEAVE, CERTIFY = 5, 5
    for step, (at, along) in zip(steps[LEAVE:], least[LEAVE:], strict=True):
        assert at >= S - TOL and along >= S - TOL and not step["separation_violated"]
    for step in steps[CERTIFY:]:
        assert step["uncertified_pairs"] == []


def test_true_cost_makes_a_violating_plan_lose(two_uav):
    sc = replace(two_uav, **{"uav.min_separation": S, "planner.horizon": 3, "planner.history": 0})
    st = ProblemStructure(2, 2, 3, 0)
    problem = build_problem(sc, st)
    # head-on 200 m apart at 20 m/s, left backups: certified (disks on either side of the line)
    states = np.array([[-100.0, 0.0, 20.0, 0.0], [100.0, 0.0, 20.0, np.pi]])
    inputs = PlanInputs(
        states,
        np.array(sc.target_states),
        np.array([np.diag([100.0, 100.0, 4.0, 4.0])] * 2),
        np.zeros((0, 2, 2)),
        np.zeros((0, 2, 2)),
        np.array([1.0, 0.0]),
        1.0,
        backup_sides=np.array([1, 1]),
    )
    p = problem.pack_params(inputs, CommParams.none(st))
    # both bank right, toward each other's disk: the plan breaks its rows
    toward = np.zeros((2, 3, 2))
    toward[:, :, 1] = -sc.phi_max
    bad = problem.rollout(states, toward)
    seq = (None,) * 3
    cost, terms = true_cost(problem, bad, inputs, 0, seq)
    penalty = problem.separation_penalty(bad, p)
    assert penalty > 1e3 and terms.separation == penalty
    assert cost == pytest.approx(terms.trace.sum() + terms.comm.sum() + terms.ectg.sum() + penalty)
    assert problem.separation_shortfall(bad, p) > 10.0
    # the backups keep every row: no penalty
    backups = np.zeros((2, 3, 2))
    backups[:, :, 1] = sc.phi_max
    assert problem.separation_penalty(problem.rollout(states, backups), p) == 0.0
    # the plan returned keeps every row
    plan = exhaustive_search(problem, inputs, 0, 0, bad)
    assert plan.cost < cost and plan.separation_shortfall < TOL


def test_lifted_and_nested_solve_the_same_separated_plan(two_uav):
    sc = replace(two_uav, **{"uav.min_separation": S, "planner.horizon": 3, "planner.history": 0})
    st = ProblemStructure(2, 2, 3, 0)
    nested = build_problem(replace(sc, **{"solver.formulation": "nested"}), st)
    lifted = build_problem(replace(sc, **{"solver.formulation": "lifted"}), st)
    # converging on two targets between them, talking every step at beta 100: they close in
    states = np.array([[-80.0, 0.0, 20.0, 0.6], [80.0, 0.0, 20.0, np.pi - 0.6]])
    inputs = PlanInputs(
        states,
        np.array([[0.0, 40.0, 0.0, 0.0], [0.0, 60.0, 0.0, 0.0]]),
        np.array([np.diag([100.0, 100.0, 4.0, 4.0])] * 2),
        np.zeros((0, 2, 2)),
        np.zeros((0, 2, 2)),
        np.array([1.0, 0.0]),
        100.0,
        backup_sides=np.array([1, -1]),
    )
    x0 = nested.initial_guess(states, None)
    p_none = nested.pack_params(inputs, CommParams.none(st))
    comm = encode_comm(st, 0, ((1, 0),) * 3, nested.positions(x0, p_none), sc.comm_range)
    p = nested.pack_params(inputs, comm)
    a, b = nested.solve(p, x0), lifted.solve(p, x0)
    assert a.success and b.success
    assert b.objective == pytest.approx(a.objective, rel=1e-6)
    for problem, sol in ((nested, a), (lifted, b)):
        margins = problem.separation_values(sol.x, p)["margin"]
        assert np.min(margins) == pytest.approx(PLAN_BUFFER, abs=1e-4)  # it binds
        assert problem.separation_shortfall(sol.x, p) < TOL
        assert problem.separation_penalty(sol.x, p) < 1e-3  # the slacks are ~0


# ----- reported --------------------------------------------------------------------------------
def test_inspect_lists_the_separation_rows_as_their_own_group(two_uav):
    sc = scene(two_uav, S, HEAD_ON, one_target(), steps=3)
    report, problem, _ = inspect(sc, agent=1, step=2)
    rows = {row["group"]: row for row in report["constraints"]}
    st = problem.structure
    assert st.own_sensor_only  # the agent frame: the agent's own rows only
    assert rows["separation"]["size"] == len(separation_rows(st)) == 1 + 4
    gn = g_names(problem)
    a, b = problem.g_groups["separation"]
    assert gn[a:b] == ["separation_commit[1](0,1)"] + [
        f"separation_plan[{k}](0,1)" for k in range(1, 5)
    ]
    xn = x_names(problem)
    assert "separation_slack:separation_plan[4](0,1)" in xn
    groups = {row["group"] for row in report["variables"]}
    assert "separation_slack" in groups and "separation_normal" not in groups


def test_agent_frame_and_scorer_see_the_same_penalty(three_uav):
    """The fast search's agent frame (the agent renumbered as UAV 0, its own rows only) and
    its fixed-trajectory scorer give the world problem's true cost, penalty included."""
    sc = replace(three_uav, **{"uav.min_separation": S, "planner.horizon": 3})
    st = ProblemStructure(3, 2, 3, 1)
    problem = build_problem(sc, st)
    states = np.array([[0.0, 0.0, 20.0, 0.3], [60.0, 5.0, 22.0, 2.0], [-20.0, 90.0, 25.0, -1.0]])
    inputs = PlanInputs(
        states,
        np.array([[0.0, 50.0, 1.0, 1.0], [50.0, 0.0, 0.0, 0.0]]),
        np.array([np.eye(4) * 50.0] * 2),
        states[None, :, :2] - 5.0,
        np.array([[[0.0, 45.0], [50.0, 0.0]]]),
        np.array([0.0, 1.0, 0.0]),
        2.0,
        backup_sides=np.array([1, -1, 1]),
    )
    frame = AgentFrame(problem, inputs, 1)
    np.testing.assert_array_equal(frame.inputs.backup_sides, [-1, 1, 1])
    rng = np.random.default_rng(1)
    seq = ((0, 0), None, (2, 1))
    framed = tuple(None if d is None else (int(frame.inv[d[0]]), d[1]) for d in seq)
    penalties = []
    for _ in range(3):
        x = problem.rollout(states, rng.uniform(-0.6, 0.6, (3, 3, 2)))
        world, terms = true_cost(problem, x, inputs, 1, seq)
        fx = frame.x_to_frame(x)
        assert true_cost(frame.problem, fx, frame.inputs, 0, framed)[0] == pytest.approx(world)
        scorer = SequenceScorer(frame.problem, frame.inputs, 0, 3, fx)
        indices = [scorer.options[k].index(d) for k, d in enumerate(framed)]
        assert scorer.cost(indices) == pytest.approx(world, rel=1e-12)
        penalties.append(terms.separation)
    assert max(penalties) > 0  # the random plans break the separation: the penalty is there


@pytest.mark.parametrize("policy", ["nbo", "greedy", "fixed", "centralized"])
def test_two_uavs_at_one_point_part_without_solver_warnings(two_uav, policy, capfd):
    """Both UAVs start at the same point with the same heading: explicit Euler keeps them
    together for one step whatever the controls, the committed sides part them from the next
    (the same every run), and the NLP's rows are evaluated at zero distance without a NaN
    or a warning on the user's screen."""
    uav = {"x": 0.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0}
    sc = scene(two_uav, S, [dict(uav), dict(uav)], one_target(0.0, 0.0), policy, steps=4)
    first, again = run(sc).steps, run(sc).steps
    assert first[1]["min_uav_distance"] == 0.0 and first[2]["min_uav_distance"] > 10.0
    assert [s["uavs"] for s in first] == [s["uavs"] for s in again]
    out = capfd.readouterr()
    assert "NaN" not in out.err + out.out and "WARNING" not in out.err + out.out
