"""The flown world (docs/model.md, "Flying on JSBSim"): the Aerosonde's trim against the book's
equations, the JSBSim model against that trim, the autopilot's step responses, straight and
level flight against the kinematic step, the frame conversion, and the scenario's refusals.

Tests that need the jsbsim package skip without it; with NBO_REQUIRE_JSBSIM=1 (.ci/run sets it
with the flight extra installed) they fail instead."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from nbo_casadi.cli import solve_main
from nbo_casadi.cli import summary_table as solve_table
from nbo_casadi.flight import aerosonde as ac
from nbo_casadi.flight import frames
from nbo_casadi.kinematics import uav_step
from nbo_casadi.scenario import ScenarioError, load_scenario, parse_scenario

from .conftest import skip_or_fail

SCENES = os.path.join(os.path.dirname(__file__), "..", "scenarios")


@pytest.fixture(scope="module")
def jsbsim():
    """Skip (or, with NBO_REQUIRE_JSBSIM=1, fail) unless the jsbsim package imports."""
    from nbo_casadi.flight.fdm import missing

    skip_or_fail(missing(), "NBO_REQUIRE_JSBSIM")


# --- frames (no FDM) -----------------------------------------------------------------------


def test_the_least_distance_along_the_ticks_is_the_pairs_closest_approach():
    """Two UAVs crossing at right angles, 20 m/s east from (-50, 0) and north from
    (0, -40): their relative position r(t) = (20 t - 50, -20 t + 40) comes nearest at
    t = 2.25 s, |r| = 5 sqrt(2); a third far away; sampled at 100 Hz over 4 s."""
    from nbo_casadi.flight.departures import pair_tick_distances

    t = np.linspace(0.0, 4.0, 401)
    paths = np.array([
        np.column_stack([-50 + 20 * t, 0 * t]),
        np.column_stack([0 * t, -40 + 20 * t]),
        np.column_stack([500 + 0 * t, 500 + 0 * t]),
    ])  # fmt: skip
    d01, d02, d12 = pair_tick_distances(paths)
    assert d01 == pytest.approx(5 * math.sqrt(2), abs=1e-9)
    assert d02 == pytest.approx(math.hypot(500 - 30, 500), abs=1e-9)  # UAV 0's end, (30, 0)
    assert d12 == pytest.approx(math.hypot(500, 500 - 40), abs=1e-9)  # UAV 1's end, (0, 40)


def test_departures_by_hand():
    """A flight 1.5 m outside its model's disk (radius 50 - e, e = 1.5) and a reached disk
    3 m from the predicted one and 0.5 m wider: excess 1.5, shift 3.5, beyond d = 3 by the
    shift alone; a backup's shift is 0."""
    from types import SimpleNamespace

    from nbo_casadi.flight.departures import beyond, departures

    sc = SimpleNamespace(disk_excess=1.5, centre_shift=3.0)
    path = np.array([[[0.0, 48.5], [0.0, 50.0], [0.0, 50.0]], [[0.0, 0.0]] * 3])
    committed = [(np.array([0.0, 0.0]), 50.0), (np.array([0.0, 10.0]), 20.0)]
    predicted = [(np.array([[1.0], [1.0]]), 20.0), None]
    reached = [(np.array([4.0, 1.0]), 20.5), (np.array([9.0, 9.0]), 20.0)]
    excess, shift = departures(sc, path, committed, predicted, reached)
    assert excess == pytest.approx([50.0 - 48.5, 10.0 - 18.5])
    assert shift == pytest.approx([3.5, 0.0])
    assert beyond(sc, excess, shift) == [0]
    assert beyond(SimpleNamespace(disk_excess=1.5, centre_shift=3.5), excess, shift) == []


def test_frames_round_trip():
    rng = np.random.default_rng(0)
    for x, y in rng.uniform(-20e3, 20e3, (50, 2)):
        lat, lon = frames.to_geodetic(x, y, 100.0)
        assert frames.to_local(lat, lon, 100.0) == pytest.approx((x, y), abs=1e-6)
    for theta in rng.uniform(-10, 10, 20):
        assert frames.psi_to_heading(frames.heading_to_psi(theta)) == pytest.approx(theta)
    assert frames.heading_to_psi(math.pi / 2) == 0.0  # scenario north is true heading 0


@pytest.mark.parametrize("d", [100.0, 1500.0, 3000.0])
def test_flat_earth_error_against_the_exact_tangent_plane(d):
    """|flat earth - exact tangent plane (through earth-centred axes)| <= 1e-7 d^2 (0.23 m at
    1.5 km, 0.9 m at 3 km): the error is second order in d / R."""
    for ang in np.linspace(0, 2 * math.pi, 25):
        x, y = d * math.cos(ang), d * math.sin(ang)
        lat, lon = frames.to_geodetic(x, y, 100.0)
        e = frames.enu_exact(lat, lon, 100.0, 100.0)
        assert math.hypot(e[0] - x, e[1] - y) <= 1e-7 * d * d + 1e-6
    # the origin's tangent plane and its flat earth agree to first order: 1 m east is 1 m
    lat, lon = frames.to_geodetic(1.0, 0.0, 0.0)
    assert frames.enu_exact(lat, lon, 0.0)[0] == pytest.approx(1.0, abs=1e-9)


# --- trim (the book's equations, no FDM) ---------------------------------------------------


@pytest.mark.parametrize("V, bank_deg", [(22.0, 45.0), (25.0, 0.0), (30.0, 30.0)])
def test_trim_balances_the_forces_and_the_pitching_moment(V, bank_deg):
    rho, g = 1.213, 9.81
    bank = math.radians(bank_deg)
    t = ac.trim(V, bank, rho, g)
    q = 0.5 * rho * V * V
    fp = ac.thrust(t.throttle, V, rho)
    cm = ac.CM0 + ac.CM_A * t.alpha + ac.CM_DE * t.elevator
    assert cm == pytest.approx(0.0, abs=1e-12)
    lift = q * ac.S * ac.lift_coefficient(t.alpha, t.elevator) + fp * math.sin(t.alpha)
    assert lift == pytest.approx(ac.MASS * g / math.cos(bank), rel=1e-9)
    assert fp * math.cos(t.alpha) == pytest.approx(q * ac.S * ac.drag_coefficient(t.alpha))


def test_the_paper_speed_band_is_refused_below_the_aerosonde_stall():
    """At 13.5 kg and 45 deg bank the stall speed is ~17.8 m/s: 10 m/s cannot be flown, and
    the scenario says so naming uav.speed_min (the CLI exits 2)."""
    vs = ac.stall_speed(math.radians(45.0), ac.standard_density(100.0))
    assert 17.0 < vs < 18.5
    assert "stall speed" in ac.flyable(10.0, math.radians(45.0))
    assert ac.flyable(22.0, math.radians(45.0), ac.standard_density(100.0)) is None


def test_scenario_refuses_what_the_aircraft_cannot_fly(jsbsim, tmp_path, capsys):
    with pytest.raises(ScenarioError, match="uav.speed_min.*cannot fly it.*stall"):
        load_scenario(os.path.join(SCENES, "two_uav.yaml"), {"world.dynamics": "jsbsim"})
    with pytest.raises(ScenarioError, match="time_step"):
        load_scenario(os.path.join(SCENES, "two_uav_flight.yaml"), {"time_step": 0.005})
    scene = os.path.join(SCENES, "two_uav.yaml")
    code = solve_main([scene, "--quiet", "--set", "world.dynamics=jsbsim", "--out", str(tmp_path)])
    assert code == 2
    assert "cannot fly" in capsys.readouterr().err


def test_kinematic_is_the_default_and_unknown_dynamics_are_refused():
    s = load_scenario(os.path.join(SCENES, "two_uav.yaml"))
    assert s.dynamics == "kinematic"
    assert load_scenario(os.path.join(SCENES, "two_uav.yaml"), {"world.dynamics": "kinematic"}) == s
    with pytest.raises(ScenarioError, match="world.dynamics"):
        parse_scenario({**s.to_dict(), "world": {"dynamics": "6dof"}})


def test_kinematic_world_is_unchanged_by_the_keys():
    """world.dynamics: kinematic written out gives the default run, record for record (the
    sha256 fingerprints of tests/test_wind.py pin the default run itself)."""
    from nbo_casadi.simulation import run

    path = os.path.join(SCENES, "two_uav.yaml")
    base = load_scenario(path, {"steps": 3, "policy": "fixed"})
    same = load_scenario(path, {"steps": 3, "policy": "fixed", "world.dynamics": "kinematic"})
    a, b = run(base), run(same)
    assert [r["uavs"] for r in a.steps] == [r["uavs"] for r in b.steps]
    for key in ("targets", "location_error", "comm_cost", "min_uav_distance"):
        assert [r[key] for r in a.steps] == [r[key] for r in b.steps]


# --- the FDM -------------------------------------------------------------------------------


def _uav(V=25.0, theta=0.0, wind=(0.0, 0.0)):
    from nbo_casadi.flight.fdm import FlownUAV

    return FlownUAV([0.0, 0.0, V, theta], 100.0, wind=wind)


def test_jsbsim_model_holds_the_book_trim_open_loop(jsbsim):
    """The XML against the book's equations: from the numpy trim, with the surfaces and the
    throttle fixed, JSBSim stays level for 3 s (alpha within 0.05 deg, V within 0.1 m/s,
    height within 1 m)."""
    u = _uav(25.0)
    f = u.fdm
    alpha0 = f["aero/alpha-rad"]
    for _ in range(300):
        f.run()
        assert abs(f["aero/alpha-rad"] - alpha0) < math.radians(0.05)
        assert abs(f["velocities/vt-fps"] * 0.3048 - 25.0) < 0.1
        assert abs(f["position/h-sl-ft"] * 0.3048 - 100.0) < 1.0
    rho = f["atmosphere/rho-slugs_ft3"] * 515.378818
    assert alpha0 == pytest.approx(ac.trim(25.0, 0.0, rho, 9.8229).alpha, abs=1e-3)


def test_autopilot_bank_step(jsbsim):
    """0 -> 45 deg at 25 m/s: within 2 deg of the command from 1.0 s on (8 s), airspeed within
    1 m/s, height within 5 m, sideslip within 3 deg."""
    u = _uav(25.0)
    u.autopilot.command(math.radians(45.0), 25.0)
    for n in range(800):
        u.tick()
        m = u.measured()
        if n >= 100:
            assert abs(math.degrees(m.bank) - 45.0) < 2.0
        assert abs(m.airspeed - 25.0) < 1.0
        assert abs(m.altitude - 100.0) < 5.0
        assert abs(math.degrees(m.sideslip)) < 3.0


@pytest.mark.parametrize("V", [22.0, 30.0])
def test_the_turn_feed_forward_is_the_aileron_the_fdm_needs(jsbsim, V):
    """aerosonde.turn_surfaces against the FDM: an autopilot without the feed-forward
    (turn_ff = 0) holding a 45 deg turn for 30 s settles its roll integrator at the aileron
    the steady turn needs, ki int(e) = da*, within 5 % (0.072 rad at 22 m/s, 0.040 at 30)."""
    from nbo_casadi.flight.autopilot import Design, design
    from nbo_casadi.flight.fdm import FlownUAV

    u = FlownUAV([0.0, 0.0, V, 0.0], 100.0, gains=design(Design(turn_ff=0.0)))
    for _ in range(30):
        u.fly((0.0, math.radians(-45.0)), 1.0, 22.0, 30.0)  # the FDM's +45 deg: right
    a = u.autopilot
    da, _ = ac.turn_surfaces(V, math.radians(45.0), a.rho, a.g)
    assert a.k.ki_phi * a.i_phi == pytest.approx(da, rel=0.05)


@pytest.mark.parametrize("V", [22.0, 25.0])
def test_a_reversal_after_a_long_turn_holds_the_new_bank(jsbsim, V):
    """After 12 s at 45 deg one way, the reversal to 45 deg the other way is within 1.5 deg
    of the command from 1 s on at the low speeds (without the turn feed-forward the roll
    integrator kept the old turn's aileron: 3.5 deg off at 22 m/s)."""
    u = _uav(V)
    for _ in range(12):
        u.fly((0.0, math.radians(-45.0)), 1.0, 22.0, 30.0)
    u.autopilot.command(math.radians(-45.0), V)  # the FDM's sense: the scenario's +45
    for n in range(600):
        u.tick()
        if n >= 100:
            assert math.degrees(u.measured().bank) == pytest.approx(-45.0, abs=1.5)


@pytest.mark.parametrize("v0, v1", [(25.0, 29.0), (29.0, 22.0), (22.0, 30.0)])
def test_autopilot_speed_step(jsbsim, v0, v1):
    """Airspeed steps wings level: within 0.5 m/s of the command from 1.5 s on (8 s), the
    bank within 1 deg, the height within 5 m."""
    u = _uav(v0)
    u.autopilot.command(0.0, v1)
    for n in range(800):
        u.tick()
        m = u.measured()
        if n >= 150:
            assert abs(m.airspeed - v1) < 0.5
        assert abs(math.degrees(m.bank)) < 1.0
        assert abs(m.altitude - 100.0) < 5.0


@pytest.mark.parametrize("V", [22.0, 30.0])
def test_straight_and_level_matches_the_kinematic_step(jsbsim, V):
    """Calm air, wings level, constant speed: each 1 s step within 1 cm of uav_step from the
    flown state, speed within 1 cm/s, heading within 2e-4 rad (the earth's rotation)."""
    u = _uav(V, math.radians(30.0))
    for _ in range(10):
        s = u.state()
        pred = uav_step(s, np.zeros(2), 1.0, 9.81)
        nxt = u.fly((0.0, 0.0), 1.0, 22.0, 30.0)
        assert math.hypot(*(nxt[:2] - pred[:2])) < 0.01
        assert abs(nxt[2] - pred[2]) < 0.01
        assert abs(nxt[3] - pred[3]) < 2e-4


def test_wind_drifts_the_flown_uav(jsbsim):
    """A steady wind w: the air-relative state is as in calm air and the ground track moves
    w T per step more (within 10 cm over 5 steps)."""
    calm, windy = _uav(25.0), _uav(25.0, wind=(4.0, -3.0))
    for _ in range(5):
        a = calm.fly((0.0, 0.0), 1.0, 22.0, 30.0)
        b = windy.fly((0.0, 0.0), 1.0, 22.0, 30.0, (4.0, -3.0))
    assert b[:2] - a[:2] == pytest.approx([20.0, -15.0], abs=0.1)
    assert b[2:] == pytest.approx(a[2:], abs=1e-3)


def test_flown_run_logs_the_fdm_states(jsbsim):
    """Two steps of the flight scene: the UAVs move as the FDM flies them (a step of the
    state's speed, to 2 m), the log has them."""
    from nbo_casadi.simulation import run

    s = load_scenario(os.path.join(SCENES, "two_uav_flight.yaml"), {"steps": 2, "policy": "fixed"})
    r = run(s)
    p0, p1 = np.array(r.steps[0]["uavs"]), np.array(r.steps[1]["uavs"])
    assert np.hypot(*(p1[:, :2] - p0[:, :2]).T) == pytest.approx(p0[:, 2], abs=2.0)


def _arc(s, phi: float, T: float = 1.0, g: float = 9.81) -> np.ndarray:
    """The exact level turn at bank phi for T: radius V / omega, omega = g tan(phi) / V."""
    x, y, V, th = s
    w = g * math.tan(phi) / V
    return np.array(
        [
            x + V / w * (math.sin(th + w * T) - math.sin(th)),
            y - V / w * (math.cos(th + w * T) - math.cos(th)),
            V,
            th + w * T,
        ]
    )


@pytest.mark.parametrize("phi_deg", [45.0, -45.0, 20.0])
def test_a_held_bank_turns_as_the_kinematic_model(jsbsim, phi_deg):
    """The scenario's bank phi > 0 turns left (theta grows, docs/model.md, 2), as the FDM
    flies it: after the roll-in step, each 1 s step at 25 m/s turns g T tan(phi) / V within
    1.5 deg (uav_step's heading) and ends within 0.5 m of the exact arc from the flown state
    (uav_step's Euler position is up to V T^2 omega / 2 = 4.9 m off the arc at 45 deg)."""
    u = _uav(25.0, 0.0)
    phi = math.radians(phi_deg)
    u.fly((0.0, phi), 1.0, 22.0, 30.0)  # roll in
    for _ in range(6):
        s = u.state()
        nxt = u.fly((0.0, phi), 1.0, 22.0, 30.0)
        pred = uav_step(s, np.array([0.0, phi]), 1.0, 9.81)
        assert math.degrees(nxt[3] - pred[3]) == pytest.approx(0.0, abs=1.5)
        assert math.hypot(*(nxt[:2] - _arc(s, phi)[:2])) < 0.5
    assert u.bank() == pytest.approx(phi, abs=math.radians(2.0))


def test_the_flown_world_is_outside_the_separation_guarantee(jsbsim):
    from nbo_casadi.backup import outside_guarantee

    flown = load_scenario(os.path.join(SCENES, "two_uav_flight.yaml"))
    assert "world.dynamics" in outside_guarantee(flown)
    kin = load_scenario(
        os.path.join(SCENES, "two_uav_flight.yaml"), {"world.dynamics": "kinematic"}
    )
    assert outside_guarantee(kin) is None


def test_measured_margins_name_their_bounds_and_stay_outside_the_proof(jsbsim):
    from nbo_casadi.backup import outside_guarantee

    keys = {"planner.disk_excess": 2.0, "planner.centre_shift": 9.5}
    flown = load_scenario(os.path.join(SCENES, "two_uav_flight.yaml"), keys)
    why = outside_guarantee(flown)
    assert "planner.disk_excess = 2 m" in why and "planner.centre_shift = 9.5 m" in why


def test_a_flown_run_logs_its_departures_from_the_protocols_model(jsbsim):
    """Each step's shift is the distance of the disk a control reached from the one the
    protocol predicted (recomputed here from the logged states, banks and speed references
    with the lag-aware protocol's own step and disk); the excess is at least the start's
    least the distance outside the committed disk (logged the step before) of both ends of
    the step, its first and last ticks; the least distance along a step is over the FDM's
    ticks, at most the steps' own; a step beyond the margins is listed."""
    from nbo_casadi import backup
    from nbo_casadi.kinematics import flown_step
    from nbo_casadi.simulation import run

    keys = {"steps": 6, "uav.bank_time_constant": 0.4, "planner.centre_shift": 3.0}
    sc = load_scenario(os.path.join(SCENES, "two_uav_flight.yaml"), keys)
    r = run(sc, seed=1)
    steps = r.steps
    for k in range(len(steps) - 1):
        rec, nxt = steps[k], steps[k + 1]
        for i in range(len(rec["uavs"]) if k else 0):
            cx, cy, radius = steps[k - 1]["backup_disks"][i]
            for p in (rec["uavs"][i], nxt["uavs"][i]):
                outside = math.hypot(p[0] - cx, p[1] - cy) - radius
                assert rec["flown_excess"][i] >= outside - 1e-9
        for i, d in enumerate(rec["decisions"]):
            if d["blend"] == 0.0:
                assert rec["flown_shift"][i] == 0.0
                continue
            s, b, ref = flown_step(
                rec["uavs"][i], d["control"], sc, None, rec["flown_banks"][i], rec["speed_refs"][i]
            )
            side = nxt["backup_sides"][i]
            hat = backup.flown_backup_disk(s, side, sc, b, ref)
            got = backup.flown_backup_disk(
                nxt["uavs"][i], side, sc, nxt["flown_banks"][i], nxt["speed_refs"][i]
            )
            shift = math.hypot(*(np.ravel(got[0]) - np.ravel(hat[0]))) + max(0.0, got[1] - hat[1])
            assert rec["flown_shift"][i] == pytest.approx(shift, abs=1e-9)
            beyond = rec["flown_shift"][i] > 3.0 + 1e-6 or rec["flown_excess"][i] > 1e-6
            assert (i in rec["beyond_model"]) == beyond
        assert rec["min_uav_distance_to_next"] <= min(
            rec["min_uav_distance"], nxt["min_uav_distance"]
        )
    m = r.metrics
    assert m["max_flown_shift"] == max(max(s["flown_shift"]) for s in steps) > 0.0
    assert m["steps_beyond_model"] == sum(bool(s["beyond_model"]) for s in steps)
    lines = (line.rsplit("  ", 1) for line in solve_table(m, sc).splitlines())
    rows = {k.strip(): v.strip() for k, v in lines}
    assert rows["steps beyond planner.disk_excess / centre_shift"] == str(m["steps_beyond_model"])
    kinematic = run(load_scenario(os.path.join(SCENES, "two_uav_flight.yaml"), {
        "steps": 2, "world.dynamics": "kinematic"}))  # fmt: skip
    assert "flown_excess" not in kinematic.steps[0] and "max_flown_shift" not in kinematic.metrics


def test_flight_twin_pairs_a_flown_run_with_its_kinematic_twin(jsbsim, tmp_path):
    """tools/flight_twin.py: both runs start at the scenario's states, the first step's
    command is the same (same state, same draws), so after it the two paths differ by one
    step's tracking error (under the 6.2 m docs/model.md 16 measured); the kinematic twin is
    the plain kinematic run; the FDM clock counts time inside the flown run and unpatches."""
    from nbo_casadi.flight.fdm import FlownUAV
    from nbo_casadi.simulation import run

    from .conftest import load_tool

    tool = load_tool("flight_twin")
    before = (FlownUAV.__init__, FlownUAV.fly)
    path = os.path.join(SCENES, "two_uav_flight.yaml")
    r = tool.twin_runs(tool.Path(path), seed=2, policy="fixed", steps=3)
    assert (FlownUAV.__init__, FlownUAV.fly) == before
    gap = tool.path_gap(r["flown"], r["kinematic"])
    assert gap.shape == (3, 2)
    assert gap[0] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert np.all(gap[1] > 1e-3) and np.all(gap[1] < 6.5)
    assert 0.0 < r["fdm_seconds"] < r["flown"].wall_time
    twin = run(load_scenario(path, {"steps": 3, "world.dynamics": "kinematic"}), 2, "fixed")
    untimed = {k for k in twin.metrics if k.startswith("decision_time")}
    assert {k: v for k, v in twin.metrics.items() if k not in untimed} == {
        k: v for k, v in r["kinematic"].metrics.items() if k not in untimed
    }
    assert twin.steps[-1]["uavs"] == r["kinematic"].steps[-1]["uavs"]
    png = tool.plot(r["flown"], r["kinematic"], tmp_path / "twin.png", "t")
    assert png.stat().st_size > 0


def test_the_tracking_tools_arc_step_is_the_circular_arc():
    """The arc prediction of tools/flight_tracking_error.py: a constant turn rate omega at
    speed V ends on the circle of radius V / omega, (R sin(omega T), R (1 - cos(omega T)))
    from the start heading along x, moved by the drift; with no turn, the straight step."""
    from .conftest import load_tool

    tool = load_tool("flight_tracking_error")
    V, T = 25.0, 1.0
    for omega in (0.39, -0.2, 1e-15):
        state = np.array([10.0, -5.0, V, 0.0])
        pred = np.array([0.0, 0.0, V, omega * T])
        got = tool.arc_position(state, pred, T, np.array([1.0, 2.0]))
        if abs(omega) > 1e-9:
            R = V / omega
            want = [10.0 + R * math.sin(omega * T), -5.0 + R * (1 - math.cos(omega * T))]
        else:
            want = [10.0 + V * T, -5.0]
        np.testing.assert_allclose(got, np.array(want) + [1.0, 2.0], rtol=1e-12, atol=1e-9)
