"""The separation under bounded gusts (``wind.gust_bound``; docs/model.md, 11): the loiter's
aim law keeps its disk against the worst gusts, the bound is refused where the limits cannot
reject it, and in closed loop no policy comes closer than s under the adversary."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from nbo_casadi import backup, loiter
from nbo_casadi.cli import EXIT_BAD_INPUT, solve_main
from nbo_casadi.scenario import ScenarioError, load_scenario, parse_scenario, replace
from nbo_casadi.simulation import run

from .conftest import SCENARIOS, load_tool

S = 25.0
HEAD_ON = [
    {"x": -150.0, "y": 0.0, "speed": 25.0, "heading_deg": 0.0},
    {"x": 150.0, "y": 0.0, "speed": 25.0, "heading_deg": 180.0},
]


def _gusts(kind: str, p, c, k: int, rng) -> np.ndarray:
    radial = (p - c) / np.linalg.norm(p - c)
    if kind == "random":
        d = rng.normal(size=2)
        return d / np.linalg.norm(d)
    return {
        "out": radial,
        "in": -radial,
        "along": np.array([-radial[1], radial[0]]),
        "against": np.array([radial[1], -radial[0]]),
        "switching": radial if (k // 3) % 2 else -radial,
    }[kind]


@pytest.mark.parametrize("b", [0.5, 2.0, 4.0])
def test_the_aim_law_keeps_the_loiter_inside_its_disk_under_gusts_at_the_bound(two_uav, b):
    """Every step pushed at exactly b (outward, inward, along, against, switching, random):
    the position never leaves R + 2 b T of the centre, and no bank beyond phi_max is asked
    for (the law's own clip never acts)."""
    sc = replace(two_uav, **{"wind.gust_bound": b, "uav.min_separation": S})
    phi_b = loiter.loiter_bank(sc)
    assert phi_b < sc.phi_max
    rng = np.random.default_rng(5)
    for V in (sc.v_min, 17.0, sc.v_max):
        for side in (1, -1):
            for kind in ("out", "in", "along", "against", "switching", "random"):
                state = np.array([0.0, 0.0, V, 0.4])
                centre, radius = backup.backup_disk(state, side, sc)
                centre, circle = np.ravel(centre), radius - 2 * b * sc.T
                assert circle == pytest.approx(backup.backup_radius(V, sc))
                p, theta = state[0:2].copy(), state[3]
                for k in range(400):
                    phi = loiter.aim_bank([*p, V, theta], centre, circle, side, sc)
                    turn = sc.g * sc.T * math.tan(phi) / V
                    assert abs(phi) < sc.phi_max  # the clip never binds
                    u = b * _gusts(kind, p, centre, k, rng)
                    p = p + V * sc.T * np.array([math.cos(theta), math.sin(theta)]) + u * sc.T
                    theta += turn
                    assert np.linalg.norm(p - centre) <= radius + 1e-9, (V, side, kind, k)


def test_without_gusts_the_aim_law_is_the_calm_polygon(two_uav):
    """At b -> 0 the loiter bank is phi_max, and from a vertex the aim law asks phi_b."""
    sc = replace(two_uav, **{"wind.gust_bound": 1e-9, "uav.min_separation": S})
    assert loiter.loiter_bank(sc) == pytest.approx(sc.phi_max, abs=1e-5)
    sc = replace(two_uav, **{"wind.gust_bound": 1.0, "uav.min_separation": S})
    state = np.array([10.0, -5.0, 20.0, 1.1])
    centre, radius = backup.backup_disk(state, -1, sc)
    phi = backup.backup_control(-1, sc, state, (centre, radius))[1]
    assert phi == pytest.approx(-loiter.loiter_bank(sc), abs=1e-9)


def test_a_bound_the_limits_cannot_reject_is_refused_naming_the_key_and_the_limit(
    two_uav, tmp_path, capsys
):
    largest = loiter.largest_bound(replace(two_uav, **{"uav.min_separation": S}))
    assert 1.0 < largest < two_uav.v_min
    with pytest.raises(ScenarioError, match="'wind.gust_bound'.*the largest these limits reject"):
        replace(two_uav, **{"wind.gust_bound": largest + 0.01, "uav.min_separation": S})
    replace(two_uav, **{"wind.gust_bound": largest - 0.01, "uav.min_separation": S})
    args = [str(SCENARIOS / "two_uav.yaml"), "--quiet", "--out", str(tmp_path), "--set"]
    assert solve_main([*args, "wind.gust_bound=6"]) == EXIT_BAD_INPUT
    assert f"{largest:.3g} m/s" in capsys.readouterr().err


def _head_on(two_uav, robust: bool, b: float = 3.0):
    data = two_uav.to_dict()
    data.update(steps=16, uavs=HEAD_ON, targets=[{"x": 0.0, "y": 0.0, "vx": 0.0, "vy": 0.0}])
    data["planner"].update(horizon=4, history=0, search="fast", robust_separation=robust)
    data["uav"]["min_separation"] = S
    data["wind"].update(gust_model="toward-nearest", gust_bound=b)
    del data["n_uavs"], data["n_targets"]
    return parse_scenario(data, "head-on under the adversary")


def _least_distance(steps) -> float:
    """The least UAV pair distance over the run from the logged states alone: between two
    logged steps each UAV flies a straight chord (its drift is constant over the step), so a
    pair's relative position is r0 + t d, t in [0, 1], least at t* = -r0.d / |d|^2 clipped
    to [0, 1]."""
    least = math.inf
    for a, b in zip(steps, steps[1:], strict=False):
        p0, p1 = np.array(a["uavs"])[:, 0:2], np.array(b["uavs"])[:, 0:2]
        for i in range(len(p0)):
            for j in range(i + 1, len(p0)):
                r0, r1 = p0[i] - p0[j], p1[i] - p1[j]
                d = r1 - r0
                t = 0.0 if d @ d == 0 else min(1.0, max(0.0, -(r0 @ d) / (d @ d)))
                least = min(least, float(np.linalg.norm(r0 + t * d)))
    return least


@pytest.mark.parametrize("policy", ["nbo", "greedy", "fixed", "centralized"])
def test_under_the_adversary_the_robust_margins_keep_s_and_the_calm_ones_do_not(two_uav, policy):
    """Head-on at 50 m/s closing, every step each UAV pushed at b = 3 m/s toward the other:
    with the robust backups no step comes closer than s (recomputed from the logged states);
    with the calm-air margins the same world breaks it."""
    robust = run(_head_on(two_uav, True), policy=policy)
    assert robust.metrics["separation_violations"] == 0
    assert _least_distance(list(robust.steps)) >= S
    assert all(s["uncertified_pairs"] == [] for s in robust.steps)
    calm = run(_head_on(two_uav, False), policy=policy)
    assert _least_distance(list(calm.steps)) < S


def _lagged_head_on(two_uav, robust: bool, tau: float = 1.0, b: float = 1.0, tau_v=0.0):
    sc = _head_on(two_uav, robust, b)
    return replace(sc, **{"uav.bank_time_constant": tau, "uav.speed_time_constant": tau_v})


@pytest.mark.parametrize(
    ("policy", "tau_v"),
    [("nbo", 0.0), ("greedy", 0.0), ("fixed", 0.0), ("centralized", 0.0), ("nbo", 1.0)],
)
def test_through_a_bank_lag_under_the_adversary_the_windowed_loiter_keeps_s(two_uav, policy, tau_v):
    """Head-on, every step each UAV pushed at b = 1 m/s toward the other, the bank flown
    through a 1 s lag (and the speed through ``tau_v``): the windowed centre loiter's
    protocol keeps s (recomputed from the logged states) and every UAV stays in its
    committed disk; the calm-air margins in the same world do not keep s."""
    sc = _lagged_head_on(two_uav, True, tau_v=tau_v)
    assert backup.windowed(sc) and backup.outside_guarantee(sc) is None
    result = run(sc, policy=policy)
    steps = list(result.steps)
    assert result.metrics["separation_violations"] == 0
    assert _least_distance(steps) >= S
    assert result.metrics["backup_decisions"] > 0  # the loiter was flown
    for before, after in zip(steps, steps[1:], strict=False):
        for (cx, cy, r), p in zip(before["backup_disks"], after["uavs"], strict=True):
            assert math.hypot(p[0] - cx, p[1] - cy) <= r
    calm = run(_lagged_head_on(two_uav, False, tau_v=tau_v), policy=policy)
    assert _least_distance(list(calm.steps)) < S


def test_a_bound_the_windowed_loiter_cannot_reject_is_refused_naming_the_key(two_uav):
    with pytest.raises(ScenarioError, match="'wind.gust_bound'.*windowed loiter"):
        replace(
            two_uav,
            **{"uav.min_separation": S, "uav.bank_time_constant": 0.4, "wind.gust_bound": 6.0},
        )


DISTURBED_SLICE = 12  # the stress set's first scenes: each kind three times, N = 2..4
WORLDS = {  # each scene's world, in turn: the adversary, wind with it, the lags, and the
    # adversary through a bank lag and through both lags (the windowed loiter)
    0: {"wind.gust_model": "toward-nearest", "wind.gust_bound": 1.0},
    1: {"wind.gust_model": "toward-nearest", "wind.gust_bound": 2.0, "wind.velocity": [9.0, -5.0]},
    2: {"wind.gust_model": "toward-nearest", "wind.gust_bound": 1.5, "wind.velocity": [-12.0, 0.0]},
    3: {"uav.bank_time_constant": 1.0, "uav.speed_time_constant": 1.5, "wind.velocity": [5.0, 5.0]},
    4: {"wind.gust_model": "toward-nearest", "wind.gust_bound": 1.0, "uav.bank_time_constant": 1.5},
    5: {
        "wind.gust_model": "toward-nearest",
        "wind.gust_bound": 1.0,
        "uav.bank_time_constant": 1.0,
        "uav.speed_time_constant": 1.0,
    },
}


@pytest.mark.parametrize("policy", ["nbo", "greedy", "fixed", "centralized"])
def test_the_disturbed_stress_slice_keeps_the_separation_for_every_policy(two_uav, policy):
    """The stress set's head-on, overtaking, converging and random starts in a mean wind of
    up to 12 m/s, every UAV pushed toward its nearest neighbour at the bound every step, or
    flown with bank and speed lags, or pushed so through a bank lag or both lags: no step of a start
    recoverable under the robust disks comes closer than s, by the distances recomputed
    from the logged states."""
    recovered = 0
    for n, (name, spec) in enumerate(
        load_tool("stress_separation").stress_scenes(DISTURBED_SLICE, seed=0, max_uavs=4)
    ):
        data = two_uav.to_dict()
        data.update(name=name, steps=6, policy=policy, uavs=spec["uavs"], targets=spec["targets"])
        data["planner"].update(spec["planner"], horizon=3, history=0, search="fast")
        data["uav"]["min_separation"] = S
        del data["n_uavs"], data["n_targets"]
        sc = parse_scenario(data, f"disturbed {name}", WORLDS[n % len(WORLDS)])
        result = run(sc)
        if not result.metrics["recoverable_start"]:
            continue
        recovered += 1
        assert result.metrics["separation_violations"] == 0, name
        assert _least_distance(list(result.steps)) >= S - 1e-6, name
    assert recovered >= 8


def test_the_lagged_backup_disk_holds_the_whole_backup_flight(two_uav):
    """From any flown bank and speed reference, the backup command flown with the lags for
    400 steps (long after they settle) never leaves the disk."""
    from nbo_casadi.kinematics import flown_step

    rng = np.random.default_rng(7)
    for tau_phi, tau_v in ((0.5, 0.0), (2.0, 0.0), (0.0, 2.0), (1.5, 1.0)):
        sc = replace(
            two_uav,
            **{
                "uav.min_separation": S,
                "uav.bank_time_constant": tau_phi,
                "uav.speed_time_constant": tau_v,
            },
        )
        assert backup.lagged(sc)
        for _ in range(12):
            s = np.array([*rng.normal(0, 100, 2), rng.uniform(sc.v_min, sc.v_max), rng.normal()])
            bank, ref = rng.uniform(-sc.phi_max, sc.phi_max), rng.uniform(sc.v_min, sc.v_max)
            side = int(rng.choice([1, -1]))
            centre, radius = backup.flown_backup_disk(s, side, sc, bank, ref)
            assert radius >= backup.backup_radius(ref, sc) - 1e-6
            for _ in range(400):
                s, bank, ref = flown_step(s, [0.0, side * sc.phi_max], sc, None, bank, ref)
                assert np.linalg.norm(s[0:2] - np.ravel(centre)) <= radius


def _rolled_out_disk(state, side, sc, bank, ref):
    """The lagged backup disk by its definition: flown_step, one step at a time, until the
    lags settle; the settled state's calm disk, widened to the farthest position."""
    from nbo_casadi.kinematics import flown_step

    command = np.array([0.0, side * sc.phi_max])
    s, positions = np.asarray(state, float), [np.asarray(state, float)[0:2]]
    while abs(bank - command[1]) > backup.LAG_SETTLED or abs(s[2] - ref) > backup.LAG_SETTLED:
        s, bank, ref = flown_step(s, command, sc, None, bank, ref)
        positions.append(s[0:2])
    centre, rho = backup.backup_disk(s, side, sc)
    far = max(float(np.hypot(*(p - np.ravel(centre)))) for p in positions)
    return centre, max(rho, far) + 1e-6


def test_the_lagged_backup_disk_is_the_flown_step_rollout_to_the_bit_and_its_lookup_too(two_uav):
    """flown_backup_disk gives the flown_step rollout's disk to the last bit, on a first call
    and on a repeated one (the lookup), and a caller's edit of the returned centre does not
    reach the next caller."""
    rng = np.random.default_rng(11)
    backup._FLOWN_DISKS.clear()
    for tau_phi, tau_v in ((0.5, 0.0), (2.0, 0.0), (0.0, 2.0), (1.5, 1.0), (0.05, 0.3)):
        sc = replace(
            two_uav,
            **{
                "uav.min_separation": S,
                "uav.bank_time_constant": tau_phi,
                "uav.speed_time_constant": tau_v,
            },
        )
        for _ in range(40):
            s = np.array([*rng.normal(0, 300, 2), rng.uniform(sc.v_min, sc.v_max), rng.normal()])
            bank, ref = rng.uniform(-sc.phi_max, sc.phi_max), rng.uniform(sc.v_min, sc.v_max)
            if rng.random() < 0.2:  # some starts already settled: no rollout step
                bank, ref = sc.phi_max, s[2]
            side = int(rng.choice([1, -1]))
            want_c, want_r = _rolled_out_disk(s, side, sc, bank, ref)
            for _ in range(2):
                centre, radius = backup.flown_backup_disk(s, side, sc, bank, ref)
                assert radius == want_r and np.ravel(centre).tobytes() == want_c.tobytes()
                centre[0] += 1e3
    other = replace(sc, **{"uav.bank_time_constant": 0.7})  # the limits are in the key
    assert (
        backup.flown_backup_disk(s, side, other, bank, ref)[1]
        == _rolled_out_disk(s, side, other, bank, ref)[1]
    )


def test_with_bank_lag_the_lag_aware_protocol_keeps_s_and_the_lag_free_one_does_not(three_uav):
    """three_uav with a 0.5 s bank lag: the protocol that flies the known lag keeps every
    step s apart (recomputed from the logged states); the lag-free one comes within 6 m."""
    lag = {"uav.bank_time_constant": 0.5, "seed": 5, "steps": 14, "uav.min_separation": S}
    aware = run(replace(three_uav, **lag))
    assert aware.metrics["separation_violations"] == 0
    assert aware.metrics["uncertified_steps"] == 0
    assert _least_distance(list(aware.steps)) >= S - 1e-6
    free = run(replace(three_uav, **lag, **{"planner.robust_separation": False}))
    assert free.metrics["min_uav_distance_between_steps"] < S


def test_the_stress_set_spreads_a_start_its_world_does_not_certify_until_it_does():
    tool = load_tool("stress_separation")
    name, spec = tool.stress_scenes(8, seed=0)[4]  # head-on at 150 degrees
    wider = tool.spread(spec, 2.0)
    xy = np.array([(u["x"], u["y"]) for u in spec["uavs"]])
    xy2 = np.array([(u["x"], u["y"]) for u in wider["uavs"]])
    centre = xy.mean(axis=0)
    np.testing.assert_allclose(xy2 - centre, 2.0 * (xy - centre), atol=1e-9)
    assert [u["heading_deg"] for u in wider["uavs"]] == [u["heading_deg"] for u in spec["uavs"]]
    assert wider["targets"] == spec["targets"]
    # a 4 m/s gust bound: disks several times the calm ones, the drawn start not certified
    world = {"wind.gust_std": 1.0, "wind.gust_bound": 4.0}
    drawn = tool.scene_scenario(name, spec, "nbo", 4, 3, world)
    assert not backup.recoverable(np.array(drawn.uav_states), drawn)
    spec2, factor, sc = tool.recoverable_start(name, spec, "nbo", 4, 3, world)
    assert factor > 1.0 and backup.recoverable(np.array(sc.uav_states), sc)
    smaller = [f for f in tool.SPREADS if f < factor]
    for f in smaller:  # the first factor that certifies it
        tight = tool.scene_scenario(name, tool.spread(spec, f), "nbo", 4, 3, world)
        assert not backup.recoverable(np.array(tight.uav_states), tight)


@pytest.mark.parametrize(
    ("world", "covered"),
    [
        ({}, True),
        ({"wind.velocity": [8.0, -6.0]}, True),
        ({"uav.bank_time_constant": 1.0, "uav.speed_time_constant": 0.5}, True),
        ({"wind.gust_model": "toward-nearest", "wind.gust_bound": 1.0}, True),
        ({"wind.gust_std": 1.0}, False),
        ({"wind.gust_std": 1.0, "wind.gust_bound": 3.0}, False),
        (  # a bank lag under a gust bound: the windowed centre loiter's world
            {
                "wind.gust_model": "toward-nearest",
                "wind.gust_bound": 1.0,
                "uav.bank_time_constant": 0.5,
            },
            True,
        ),
        (  # both lags under a gust bound: the windowed loiter settles its speed first
            {
                "wind.gust_model": "toward-nearest",
                "wind.gust_bound": 1.0,
                "uav.bank_time_constant": 0.5,
                "uav.speed_time_constant": 0.5,
            },
            True,
        ),
        ({"uav.bank_time_constant": 1.0, "planner.robust_separation": False}, False),
    ],
)
def test_the_worlds_outside_the_proof_are_named_on_the_users_screen(
    two_uav, world, covered, capsys
):
    from nbo_casadi.cli import warn_unrecoverable

    sc = replace(two_uav, **{"uav.min_separation": S, **world})
    assert (backup.outside_guarantee(sc) is None) == covered
    warn_unrecoverable(sc, "nbo-solve")
    said = capsys.readouterr().err
    assert ("not guaranteed in this world" in said) == (not covered)


# ----- the stress set flown on JSBSim (tools/stress_separation.py --world flown) -----------------


def test_the_flown_family_flies_the_flight_scenes_band_with_the_speeds_in_order():
    tool = load_tool("stress_separation")
    flight = load_scenario(SCENARIOS / "two_uav_flight.yaml")
    robust, nominal = tool.world_draws("flown", 3), tool.world_draws("flown", 2, margins="nominal")
    assert robust == [robust[0]] * 3 and len(nominal) == 2
    assert robust[0] == {
        "world.dynamics": "jsbsim",
        "uav.speed_min": 22.0,
        "uav.speed_max": 30.0,
        "wind.gust_bound": round(loiter.largest_bound(flight) - 0.01, 3),
    }
    assert nominal[0] == {
        "world.dynamics": "jsbsim",
        "uav.speed_min": 22.0,
        "uav.speed_max": 30.0,
        "planner.robust_separation": False,
    }
    # two_uav's 10-30 m/s onto 22-30: V' = 22 + (V - 10) 8 / 20
    spec = {"uavs": [{"x": 1.0, "y": 2.0, "speed": v, "heading_deg": 30.0} for v in (10, 20, 30)]}
    spec["targets"], spec["planner"] = [], {}
    mapped = tool.flown_spec(spec)
    assert [u["speed"] for u in mapped["uavs"]] == [22.0, 26.0, 30.0]
    assert [(u["x"], u["y"], u["heading_deg"]) for u in mapped["uavs"]] == [(1.0, 2.0, 30.0)] * 3


def test_a_flown_stress_row_flies_jsbsim_and_counts_the_flown_pair_steps(monkeypatch):
    from nbo_casadi.flight.fdm import missing

    if (why := missing()) is not None:
        if os.environ.get("NBO_REQUIRE_JSBSIM") == "1":
            pytest.fail(f"{why}, but NBO_REQUIRE_JSBSIM=1 says it is installed")
        pytest.skip(why)
    tool = load_tool("stress_separation")
    name, spec = tool.stress_scenes(2, seed=0)[1]  # overtaking: 10-18 m/s behind 24-30 m/s
    ran = []

    def recorded(sc):
        ran.append(sc)
        return run(sc)

    monkeypatch.setattr(tool, "run", recorded)
    keys = tool.world_draws("flown", 1, margins="nominal")[0]
    row = tool.run_scene((name, spec, "fixed", 4, 3, "flown", keys, "recoverable"))
    (sc,) = ran
    assert sc.dynamics == "jsbsim" and (sc.v_min, sc.v_max) == (22.0, 30.0)
    speeds = [u["speed"] for u in spec["uavs"]]
    assert [st[2] for st in sc.uav_states] == pytest.approx(
        [22 + (v - 10) * 0.4 for v in speeds], abs=5e-4
    )  # to 1e-3
    assert row["world"] == "flown" and row["error"] is None and row["steps"] == 4
    assert row["pair_steps"] == 4  # one pair, every step flown (the log has the FDM's ticks)
    assert "steps_beyond_model" in row  # a flown row says how far its flight left the model
    calm = tool.run_scene((name, spec, "fixed", 4, 3, "calm", {}, "recoverable"))
    assert calm["pair_steps"] == 4  # the kinematic world's last step extrapolated
    assert "steps_beyond_model" not in calm


@pytest.mark.parametrize("scene, policy", [("044_head_on_30", "greedy"), ("039_random_2", "nbo")])
def test_the_measured_margins_keep_s_on_the_flown_aircraft_where_the_nominal_do_not(scene, policy):
    """Two stress scenes flown on JSBSim (docs/reproduction.md, "The stress set flown"):
    with the nominal margins the flown UAVs come closer than s; with the lag-aware protocol
    and the measured departures kept (stress_separation.MEASURED) they do not, and no step
    departs from the model by more than the margins."""
    from nbo_casadi.flight.fdm import missing

    if (why := missing()) is not None:
        if os.environ.get("NBO_REQUIRE_JSBSIM") == "1":
            pytest.fail(f"{why}, but NBO_REQUIRE_JSBSIM=1 says it is installed")
        pytest.skip(why)
    tool = load_tool("stress_separation")
    index = int(scene[:3])
    name, spec = tool.stress_scenes(index + 1, seed=0, max_uavs=4)[index]
    assert name == scene
    rows = {
        margins: tool.run_scene(
            (name, spec, policy, 12, 4, "flown", tool.flown_keys(margins), "recoverable")
        )
        for margins in ("nominal", "measured")
    }
    assert rows["nominal"]["violations"] > 0 and rows["nominal"]["steps_beyond_model"] > 0
    kept = rows["measured"]
    assert kept["recoverable"] and kept["spread"] == 1.0
    assert kept["violations"] == 0 and kept["pair_violations"] == 0
    assert kept["min_distance"] >= S and kept["steps_beyond_model"] == 0
    assert kept["max_flown_shift"] <= tool.MEASURED["planner.centre_shift"]


def test_a_planner_unaware_of_the_wind_keeps_the_committed_disks_drifting_with_the_air(three_uav):
    """three_uav with a 0.5 s bank lag in an 8, -6 m/s wind, planned as if calm: the
    protocol still works in the air mass (a kept disk drifts with the air), so every UAV
    that flies its backup stays inside its committed disk there, and no step comes within
    s (the same lagged scene as above, which flies backups)."""
    from nbo_casadi.simulation import protocol_states

    world = {
        "uav.bank_time_constant": 0.5,
        "seed": 5,
        "steps": 14,
        "uav.min_separation": S,
        "wind.velocity": [8.0, -6.0],
        "planner.wind_aware": False,
    }
    sc = replace(three_uav, **world)
    result = run(sc)
    steps = list(result.steps)
    assert result.metrics["separation_violations"] == 0
    assert _least_distance(steps) >= S - 1e-6
    checked = 0
    for k, (now, after) in enumerate(zip(steps[:-1], steps[1:], strict=True)):
        reached = protocol_states(sc, np.asarray(after["uavs"], float), k + 1)
        for d in now["decisions"]:
            if d.get("blend") == 0.0:
                cx, cy, r = now["backup_disks"][d["agent"]]
                gap = float(np.hypot(*(reached[d["agent"], 0:2] - (cx, cy))))
                assert gap <= r + 1e-6, (k, d["agent"], gap, r)
                checked += 1
    assert checked >= 3
