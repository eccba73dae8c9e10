"""fmincon equivalence: the CasADi/IPOPT multiple-shooting NLP vs the CasADi-free reference of
the paper's formulation (single shooting, clip in the simulation, SLSQP with finite
differences), and the reference's independence from CasADi."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from nbo_casadi import reference
from nbo_casadi.comm import comm_sequences
from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
from nbo_casadi.network import relay_paths
from nbo_casadi.scenario import replace
from nbo_casadi.search import true_cost

from .conftest import ROOT, load_tool, skip_or_fail

fc = load_tool("fmincon_compare")


def structure_of(sc):
    return ProblemStructure(sc.n_uavs, sc.n_targets, sc.horizon, sc.history)


def ref_args(inputs: PlanInputs) -> dict:
    return fc.reference_args(inputs)


# ----- independence --------------------------------------------------------------------------
def test_reference_does_not_import_casadi():
    code = (
        "import sys, nbo_casadi.reference as r; "
        "assert 'casadi' not in sys.modules, 'casadi imported'; "
        "assert not any(m.startswith('nbo_casadi.') and m != 'nbo_casadi.reference' "
        "for m in sys.modules), sorted(m for m in sys.modules if m.startswith('nbo_casadi'))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    # and the source names no CasADi and none of the NLP builder's modules
    src = (ROOT / "nbo_casadi" / "reference.py").read_text()
    assert "casadi" not in src.replace("CasADi", "").replace("nbo_casadi", "")
    assert "from ." not in src and "import nbo_casadi" not in src


# ----- objective equality --------------------------------------------------------------------
LATE = {"network.delay_steps": 1, "network.loss_probability": 0.3}


@pytest.mark.parametrize(
    "which, history, faults", [("tiny", 0, {}), ("three", 1, {}), ("three", 1, LATE)]
)
def test_objective_equals_reference_at_random_controls(which, history, faults, tiny, three_uav):
    sc = tiny if which == "tiny" else replace(three_uav, **{"planner.horizon": 3})
    sc = replace(sc, **{"planner.history": history, "planner.beta": 3.0, **faults})
    st = structure_of(sc)
    problem = build_problem(sc, st)
    rng = np.random.default_rng(11 + history)
    N, M, H, L = st.n_uavs, st.n_targets, st.horizon, st.history
    checked = 0
    for trial in range(6):
        s0 = np.column_stack(
            [
                rng.uniform(-600, 600, N),
                rng.uniform(-600, 0, N),
                rng.uniform(16, 24, N),
                rng.uniform(-np.pi, np.pi, N),
            ]
        )
        # |f| <= 1 over H = 3 steps keeps V in [13, 27]: the clip never acts
        controls = np.stack(
            [rng.uniform(-1, 1, (N, H)), rng.uniform(-sc.phi_max, sc.phi_max, (N, H))], -1
        )
        means = np.column_stack([rng.uniform(-200, 200, (M, 2)), rng.uniform(-4, 4, (M, 2))])
        covs = np.array(
            [
                (lambda A: A @ A.T + np.diag([60, 60, 2, 2.0]))(rng.normal(size=(4, 4)))
                for _ in range(M)
            ]
        )
        inputs = PlanInputs(
            s0,
            means,
            covs,
            s0[None, :, 0:2] - rng.uniform(5, 25, (L, N, 2)),
            means[None, :, 0:2] - rng.uniform(1, 4, (L, M, 2)),
            np.eye(N)[trial % N],
            sc.beta,
            booked_share=sc.booked_share,
        )
        x = problem.rollout(s0, controls)
        speeds = problem.states(x)[:, :, 2]
        assert np.all((speeds > sc.v_min) & (speeds < sc.v_max))  # clip inactive
        agent = trial % N
        seqs = comm_sequences(agent, st, step=5)
        for n in rng.choice(len(seqs), 4, replace=False):
            seq = seqs[n]
            j_nlp, terms = true_cost(problem, x, inputs, agent, seq)
            j_ref, trace_ref, comm_ref, _ = reference.nbo_cost(
                sc, agent, controls, sequence=seq, **ref_args(inputs)
            )
            assert j_nlp == pytest.approx(j_ref, rel=1e-9)
            np.testing.assert_allclose(terms.trace, trace_ref, rtol=1e-9)
            np.testing.assert_allclose(terms.comm, comm_ref, rtol=1e-9, atol=1e-12)
            checked += 1
    assert checked == 24


def test_last_step_controls_are_inert(tiny):
    """Positions use the current V and theta, so the last plan step's controls never reach
    the objective; the first step's do."""
    st = structure_of(tiny)
    snap = fc.simulate_snapshots(tiny, 1)[0]
    inputs = fc.plan_inputs(tiny, snap.view)
    seq = ((1, 0),) * st.horizon
    u = np.full((st.n_uavs, st.horizon, 2), 0.1)

    def cost(v):
        return reference.nbo_cost(tiny, 0, v, sequence=seq, **ref_args(inputs))[0]

    mask = reference.inert_controls(cost, u, [-3, -0.7], [3, 0.7])
    assert mask[:, -1, :].all()
    assert not mask[0, 0, :].any()


# ----- clip active ---------------------------------------------------------------------------
def test_clip_active_matches_speed_bound(tiny):
    """Targets far ahead: the optimum flies at Vmax. IPOPT reaches it through the state bound,
    SLSQP through the clip in the simulation; the speeds that matter agree and so do the
    objectives."""
    sc = replace(
        tiny,
        uavs=[
            {"x": -100.0, "y": -2500.0, "speed": 28.0, "heading_deg": 90.0},
            {"x": 100.0, "y": -2500.0, "speed": 28.5, "heading_deg": 90.0},
        ],
    )
    snap = fc.simulate_snapshots(sc, 1)[0]
    row = fc.compare_one(sc, snap, (None,) * sc.horizon)
    assert row.ipopt_success and row.slsqp_success
    vmax = sc.v_max
    # nodes 1..H-1 (node H's speed reaches no cost term); the agent's own UAV
    ip = row.ipopt_speeds[:-1, 0]
    sq = row.slsqp_speeds[:-1, 0]
    at_bound_ip = ip >= vmax - 1e-6
    at_bound_sq = sq >= vmax - 1e-9
    assert at_bound_ip.any(), "the scene must make the speed bound active"
    np.testing.assert_array_equal(at_bound_ip, at_bound_sq)
    np.testing.assert_allclose(ip, sq, atol=1e-4)
    assert np.all(row.ipopt_speeds <= vmax + 1e-6) and np.all(row.slsqp_speeds <= vmax)
    assert abs(row.rel_diff) < 1e-6


# ----- IPOPT vs SLSQP on snapshots ---------------------------------------------------------
def _check_rows(sc, rows):
    both = [r for r in rows if r.both_converged]
    assert len(both) >= 0.9 * len(rows)
    for r in rows:
        # IPOPT no worse than SLSQP (scored with the same reference objective)
        assert r.ipopt_objective <= r.slsqp_objective * (1 + 1e-6), (r.step, r.agent, r.sequence)
        lo, hi = np.array([-sc.f_max, -sc.phi_max]), np.array([sc.f_max, sc.phi_max])
        # IPOPT relaxes every bound by bound_relax_factor = 1e-8 (relative, at least 1e-8)
        tol = 1.01e-8 * np.maximum(1.0, hi)
        assert np.all(r.ipopt_controls >= lo - tol) and np.all(r.ipopt_controls <= hi + tol)
        assert np.all(r.slsqp_controls >= lo) and np.all(r.slsqp_controls <= hi)
        assert np.all(r.ipopt_speeds >= sc.v_min - 1e-6) and np.all(
            r.ipopt_speeds <= sc.v_max + 1e-6
        )
        assert np.all(r.slsqp_speeds >= sc.v_min) and np.all(r.slsqp_speeds <= sc.v_max)
        # the NLP's own objective (true Dijkstra D) equals the reference at its optimum
        if r.ipopt_success:
            assert r.ipopt_nlp_objective == pytest.approx(r.ipopt_objective, rel=1e-7)
    for r in both:
        assert abs(r.rel_diff) < 0.01


def test_ipopt_no_worse_than_slsqp_two_uav(tiny):
    snaps = fc.simulate_snapshots(tiny, 5)  # 10 snapshots (5 steps x 2 agents)
    assert len(snaps) == 10
    st = structure_of(tiny)
    rows = [
        fc.compare_one(tiny, s, seq)
        for s in snaps
        for seq in fc.pick_sequences(s.agent, st, s.step, 3)
    ]
    assert len(rows) == 30
    assert len({r.sequence for r in rows}) >= 3
    _check_rows(tiny, rows)


def test_ipopt_no_worse_than_slsqp_three_uav_with_history(three_uav):
    """Relay paths among 3 UAVs and lagged observations (L = 1)."""
    sc = replace(three_uav, **{"planner.horizon": 2, "planner.history": 1})
    snaps = fc.simulate_snapshots(sc, 2)
    st = structure_of(sc)
    rows = [
        fc.compare_one(sc, s, seq)
        for s in snaps
        for seq in fc.pick_sequences(s.agent, st, s.step, 4)
    ]
    assert any(d is not None and d[1] == 1 for r in rows for d in r.sequence)
    _check_rows(sc, rows)


# ----- Octave's fmincon ---------------------------------------------------------------------
# IPOPT, SLSQP and GNU Octave's fmincon (optim package) on snapshots of simulated runs at the
# shipped horizon and history, one problem per test. Without Octave these tests skip; with
# NBO_REQUIRE_OCTAVE=1 (.ci/run sets it once Octave is installed) they fail instead, so a
# CI log can only say "passed" when fmincon ran.

# Objective variants, as scenario overrides on top of each scene: the paper's truncated
# objective (Eq. 6) and the shipped one with the travel cost-to-go. Every Octave case runs
# once per entry; tools/nbo_cost.m computes both, and the tests check Octave's objective
# against the reference's at the start and at fmincon's optimum.
OBJECTIVES = [
    pytest.param({"planner.ectg": "none"}, id="eq6"),
    pytest.param({"planner.ectg": "team"}, id="ectg-team"),
    # delayed and lost messages: booked a step later, 0.7 of each
    pytest.param(
        {"planner.ectg": "team", "network.delay_steps": 1, "network.loss_probability": 0.3},
        id="ectg-team-late",
    ),
    # a sensor that misses: the expected update at Pd, the range fall-off within reach
    pytest.param(
        {
            "planner.ectg": "team",
            "sensor.max_range": 450.0,
            "sensor.range_falloff": 250.0,
            "sensor.detection_probability": 0.8,
        },
        id="ectg-team-pd",
    ),
    # with clutter: the PDA information reduction q2 instead of Pd
    pytest.param(
        {
            "planner.ectg": "team",
            "sensor.max_range": 450.0,
            "sensor.range_falloff": 250.0,
            "sensor.detection_probability": 0.8,
            "sensor.clutter_rate": 3.0,
        },
        id="ectg-team-clutter",
    ),
]

# three_uav with the outer UAVs 2000 m apart (comm range 1500 m, at most ~340 m closer within
# the horizon): 0 reaches 2 only through 1
RELAY_UAVS = [
    {"x": -1000.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
    {"x": 0.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
    {"x": 1000.0, "y": -300.0, "speed": 20.0, "heading_deg": 90.0},
]

# (scene, step, agent, comm-sequence kind); steps >= 1 so a lag can reach before the plan
OCTAVE_CASES = [
    (scene, step, agent, kind)
    for scene, step, agent in [("two_uav", 1, 0), ("two_uav", 2, 1)]
    for kind in ("silent", "one_message", "every_step", "lagged")
] + [("three_uav_relay", 1, 0, kind) for kind in ("relay_every_step", "relay_lagged")]


def _sequence(kind: str, agent: int, st: ProblemStructure, step: int):
    H, L = st.horizon, st.history
    g = next(j for j in range(st.n_uavs) if j != agent)  # two_uav: the other UAV
    far = st.n_uavs - 1 if agent == 0 else 0  # three_uav_relay: the UAV beyond the relay
    return {
        "silent": (None,) * H,
        "one_message": ((g, 0),) + (None,) * (H - 1),
        "every_step": ((g, 0),) * H,
        # the oldest observation allowed at every step; at k = 0 it predates the plan
        "lagged": tuple((g, min(L, step + k)) for k in range(H)),
        "relay_every_step": ((far, 0),) * H,
        "relay_lagged": ((far, min(L, step)),) + (None,) * (H - 1),
    }[kind]


_octave_snapshots: dict = {}


def _octave_snapshot(request, scene: str, objective: dict, step: int, agent: int):
    """The scenario and one agent's snapshot of its simulated run (each run simulated once)."""
    key = (scene, tuple(sorted(objective.items())))
    if key not in _octave_snapshots:
        if scene == "three_uav_relay":
            sc = replace(request.getfixturevalue("three_uav"), uavs=RELAY_UAVS, **objective)
        else:
            sc = replace(request.getfixturevalue(scene), **objective)
        steps = 1 + max(c[1] for c in OCTAVE_CASES if c[0] == scene)
        _octave_snapshots[key] = sc, fc.simulate_snapshots(sc, steps)
    sc, snaps = _octave_snapshots[key]
    return sc, next(s for s in snaps if s.step == step and s.agent == agent)


@pytest.fixture(scope="session")
def octave():
    """Skip (or, with NBO_REQUIRE_OCTAVE=1, fail) unless Octave's fmincon can be called."""
    skip_or_fail(
        None if fc.octave_available() else "GNU Octave with its optim package (fmincon) not found",
        "NBO_REQUIRE_OCTAVE",
        " (Debian/Ubuntu: apt-get install octave octave-optim)",
    )


# the cases of each objective: the shipped one (the ECTG) on every kind of comm sequence
# with a message (every step, the oldest allowed observations, a relay every step and a
# lagged one; the silent plan is every message's plan without its booking), the paper's
# Eq. 6 and the objectives that extend it (late messages, a sensor that misses, clutter) on
# the cases that exercise them most
OTHER_CASES = {
    "eq6": [("three_uav_relay", 1, 0, "relay_every_step")],
    "ectg-team": [
        *[("two_uav", 2, 1, k) for k in ("every_step", "lagged")],
        ("three_uav_relay", 1, 0, "relay_every_step"),
        ("three_uav_relay", 1, 0, "relay_lagged"),
    ],
    "ectg-team-late": [("two_uav", 2, 1, "every_step"), ("three_uav_relay", 1, 0, "relay_lagged")],
    "ectg-team-pd": [("two_uav", 2, 1, "lagged")],
    "ectg-team-clutter": [("two_uav", 2, 1, "every_step")],
}
OCTAVE_GRID = [
    pytest.param(
        objective.values[0],
        *case,
        id=f"{objective.id}:{case[0]}-s{case[1]}a{case[2]}-{case[3]}",
    )
    for objective in OBJECTIVES
    for case in OTHER_CASES.get(objective.id, OCTAVE_CASES)
]


@pytest.mark.parametrize("objective, scene, step, agent, kind", OCTAVE_GRID)
def test_octave_fmincon_agrees(octave, request, objective, scene, step, agent, kind):
    sc, snap = _octave_snapshot(request, scene, objective, step, agent)
    st = structure_of(sc)
    assert (st.horizon, st.history) == (6, 1), "the shipped H and L"
    seq = _sequence(kind, agent, st, step)
    row = fc.compare_one(sc, snap, seq, octave=True)
    assert row.octave_error is None, row.octave_error
    assert row.octave_success, f"fmincon did not converge: exitflag {row.octave_exitflag}"
    # Octave's objective is the reference's (so fmincon solved the same problem)
    assert row.octave_objective_mismatch < 1e-9
    assert row.ipopt_success and row.slsqp_success
    assert abs(row.octave_rel_diff) < 0.01, (row.octave_objective, row.slsqp_objective)
    assert row.ipopt_vs_octave <= 1e-6, (
        f"IPOPT {row.ipopt_objective} above fmincon {row.octave_objective}; restarted from "
        f"fmincon's optimum IPOPT reaches {row.ipopt_restart_octave_objective}"
    )
    if row.ipopt_restart_octave_objective is not None:  # fmincon ended (slightly) lower
        assert row.ipopt_restart_octave_objective <= row.octave_objective * (1 + 1e-6)
    # the case exercises what its name says, at both optima
    booked = [(k, d) for k, d in enumerate(seq) if d is not None]
    if "lagged" in kind:
        assert any(k - lag < 0 for k, (_, lag) in booked), "an observation from before the plan"
    if kind.startswith("relay"):
        for u in (row.ipopt_controls, row.octave_controls):
            traj = reference.simulate_uavs(snap.view.uav_states, u, sc.T, sc.g, sc.v_min, sc.v_max)
            for k, (g, _) in booked:
                xy = traj[k, :, 0:2]
                assert np.linalg.norm(xy[agent] - xy[g]) >= sc.comm_range  # no direct link
                assert len(relay_paths(xy, sc.comm_range, agent)[g]) == 3  # one relay
