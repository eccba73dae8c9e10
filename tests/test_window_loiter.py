"""The windowed centre loiter (nbo_casadi/centre_loiter.py, docs/model.md, 11): its window is
the flight of the world's own flown_step, and flown closed loop through a bank lag under
bounded gusts (constant, rotating, outward, random) it stays in the disk it computes for
itself, and leaves it at three times the bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nbo_casadi import centre_loiter as cl
from nbo_casadi.kinematics import flown_step
from nbo_casadi.scenario import replace

TAU, B, V, PHI_B, M = 1.0, 1.0, 20.0, math.radians(25.0), 8
T, G, PHI_MAX = 1.0, 9.81, math.radians(45.0)


def _scene(two_uav):
    return replace(two_uav, **{"uav.bank_time_constant": TAU})


def _rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _centre(state):
    return cl.centre(state, PHI_B, T, G)


def test_the_tools_window_is_the_flown_step_flight(two_uav):
    sc = _scene(two_uav)
    alpha, beta, phi_f0 = np.array([0.03]), np.array([-0.02]), PHI_B + 0.02
    D, phi, phi_f = cl.window(V, PHI_B, M, T, G, TAU, phi_f0, alpha, beta)
    s, bank = np.array([0.0, 0.0, V, 0.0]), phi_f0
    start = _centre(s)
    for j in range(M):
        s, bank, _ = flown_step(s, [0.0, phi[j, 0]], sc, None, bank, V)
        np.testing.assert_allclose(_centre(s) - start, D[j + 1, 0], rtol=0, atol=1e-9)
    assert bank == pytest.approx(phi_f[0], abs=1e-12)


def _gusts(kind, rng):
    """A gust sequence of norm B: constant, rotating against the loiter, random, or always
    pushing the centre outward along its own offset (the worst side, ``None`` here: decided
    in the loop)."""
    if kind == "constant":
        return lambda k, z: np.array([B, 0.0])
    if kind == "rotating":
        return lambda k, z: B * np.array([math.cos(-0.21 * k), math.sin(-0.21 * k)])
    if kind == "random":
        return lambda k, z: (lambda u: B * u / np.linalg.norm(u))(rng.normal(size=2))
    return lambda k, z: B * z / np.linalg.norm(z) if np.linalg.norm(z) > 0 else np.array([B, 0])


@pytest.mark.parametrize("kind", ["constant", "rotating", "random", "outward"])
def test_flown_closed_loop_it_stays_in_its_disk(two_uav, kind):
    sc = _scene(two_uav)
    radius, _ = cl.disk_radius(V, PHI_B, M, T, G, TAU, B, PHI_MAX)
    gust = _gusts(kind, np.random.default_rng(3))
    # commit at full right bank: the roll-in to phi_b, its gust-free centre the disk's
    s, bank = np.array([0.0, 0.0, V, 0.3]), -PHI_MAX
    _, centre, _ = cl.roll_in(s, bank, PHI_B, T, G, TAU, PHI_MAX, 1e-3)
    farthest, k = 0.0, 0
    while abs(bank - PHI_B) > 1e-3:  # the same roll-in, flown with the gusts
        phi = cl.roll_command(PHI_B, bank, T, TAU, PHI_MAX)
        before = s[0:2]
        s, bank, _ = flown_step(s, [0.0, phi], sc, gust(k, _centre(s) - centre), bank, V)
        farthest = max(farthest, np.linalg.norm(before - centre), np.linalg.norm(s[0:2] - centre))
        k += 1
    for _ in range(40):  # 40 windows
        z0 = _rot(-s[3]) @ (_centre(s) - centre)  # the offset in the window's frame
        x, residual = cl.solve(V, PHI_B, M, T, G, TAU, bank, z0[None])
        assert residual < 1e-9
        _, phi, _ = cl.window(V, PHI_B, M, T, G, TAU, bank, x[:, 0], x[:, 1])
        for j in range(M):
            s, bank, _ = flown_step(s, [0.0, phi[j, 0]], sc, gust(k, _centre(s) - centre), bank, V)
            farthest = max(farthest, np.linalg.norm(s[0:2] - centre))
            k += 1
    # every position (and so every straight step, within b T of its chord) in the disk
    assert farthest + B * T <= radius
    assert farthest > radius - 15.0  # and not loose: the flights come within 15 m of it


TAU_V = 1.0  # s: the speed lag of the tests below


def test_the_window_with_a_speed_lag_is_the_flown_step_flight(two_uav):
    sc = replace(two_uav, **{"uav.bank_time_constant": TAU, "uav.speed_time_constant": TAU_V})
    alpha, beta, phi_f0, ref = np.array([0.03]), np.array([-0.02]), PHI_B + 0.02, 23.0
    speed = (ref, TAU_V, sc.v_min, sc.v_max, T)
    D, phi, phi_f = cl.window(V, PHI_B, M, T, G, TAU, phi_f0, alpha, beta, speed)
    s, bank = np.array([0.0, 0.0, V, 0.0]), phi_f0
    start = _centre(s)
    for j in range(M):
        s, bank, r = flown_step(s, [0.0, phi[j, 0]], sc, None, bank, ref)
        assert r == ref  # the backup holds its speed reference
        turn = G * T * math.tan(PHI_B) / s[2]  # the centre of the polygon at the speed flown
        rho, off = cl.polygon_radius(s[2], T, turn), math.pi / 2 - turn / 2
        c = s[0:2] + rho * np.array([math.cos(s[3] + off), math.sin(s[3] + off)])
        np.testing.assert_allclose(c - start, D[j + 1, 0], rtol=0, atol=1e-9)
    assert s[2] == pytest.approx(ref + (V - ref) * math.exp(-M * T / TAU_V), abs=1e-9)


def _both_lags(two_uav, b: float):
    """The protocol's windowed loiter with both lags (TAU, TAU_V) under a gust bound b."""
    keys = {"uav.bank_time_constant": TAU, "uav.speed_time_constant": TAU_V}
    return replace(two_uav, **keys, **{"wind.gust_bound": b, "planner.robust_separation": True})


@pytest.mark.parametrize("scale, inside", [(1.0, True), (3.0, False)])
def test_with_both_lags_the_protocols_loiter_stays_in_its_disk(two_uav, scale, inside):
    """Committed slow (12 m/s) with the autopilot's speed reference at 26 m/s and full
    opposite bank: the roll-in waits for the speed to settle; then the windows. Gusts of
    ``scale`` b pushing the centre outward: inside the disk at the bound, out of it at 3x."""
    b = 1.0
    sc = _both_lags(two_uav, b)
    s, bank, ref = np.array([0.0, 0.0, 12.0, 0.3]), -sc.phi_max, 26.0
    (c, radius) = cl.loiter_disk(s, 1, sc, bank, ref)
    c = np.ravel(c)
    program, farthest = None, 0.0
    for _ in range(200):
        control, program = cl.loiter_command(1, sc, s, (c, radius), bank, program, ref)
        phi_b = cl.window_loiter(sc)[0]
        z = cl.centre(s, phi_b, T, G) - c
        gust = scale * b * z / np.linalg.norm(z) if np.linalg.norm(z) > 0 else np.array([b, 0])
        before = s[0:2]
        s, bank, ref = flown_step(s, control, sc, gust, bank, ref)
        assert ref == 26.0
        farthest = max(farthest, np.linalg.norm(before - c), np.linalg.norm(s[0:2] - c))
    assert abs(s[2] - ref) < 1e-6  # settled on its reference
    assert bool(farthest + b * T <= radius) is inside


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    speed=st.floats(10.0, 30.0),
    ref=st.floats(10.0, 30.0),
    heading=st.floats(-math.pi, math.pi),
    bank=st.floats(-math.radians(45.0), math.radians(45.0)),
    side=st.sampled_from([1, -1]),
    seed=st.integers(0, 2**16),
)
def test_from_any_commit_any_bounded_gusts_stay_in_the_disk(
    two_uav, speed, ref, heading, bank, side, seed
):
    """Both lags 1 s, b = 1 m/s: from any speed, speed reference, heading, flown bank and
    side at commit, 120 steps of the protocol's loiter under gusts of random direction and
    norm up to b (a fresh draw each step) never leave the committed disk."""
    b = 1.0
    sc = _both_lags(two_uav, b)
    rng = np.random.default_rng(seed)
    s = np.array([0.0, 0.0, speed, heading])
    (c, radius) = cl.loiter_disk(s, side, sc, bank, ref)
    c, program = np.ravel(c), None
    for _ in range(120):
        control, program = cl.loiter_command(side, sc, s, (c, radius), bank, program, ref)
        u = rng.normal(size=2)
        gust = b * rng.uniform() * u / np.linalg.norm(u)
        s, bank, ref = flown_step(s, control, sc, gust, bank, ref)
        assert np.linalg.norm(s[0:2] - c) + b * T <= radius
