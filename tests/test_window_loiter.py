"""The windowed centre loiter of tools/window_loiter_room.py (docs/model.md, 11): its window
is the flight of the world's own flown_step, and flown closed loop through a bank lag under
bounded gusts (constant, rotating, toward the worst side, random) it stays in the disk the
tool computes for it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbo_casadi.kinematics import flown_step
from nbo_casadi.scenario import replace

from .conftest import load_tool

tool = load_tool("window_loiter_room")
TAU, B, V, PHI_B, M = 1.0, 1.0, 20.0, math.radians(25.0), 8


def _scene(two_uav):
    return replace(two_uav, **{"uav.bank_time_constant": TAU})


def _rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _centre(state):
    turn = tool.G * tool.T * math.tan(PHI_B) / state[2]
    rho = state[2] * tool.T / (2 * math.sin(turn / 2))
    off = math.pi / 2 - turn / 2
    return state[0:2] + rho * np.array([math.cos(state[3] + off), math.sin(state[3] + off)])


def test_the_tools_window_is_the_flown_step_flight(two_uav):
    sc = _scene(two_uav)
    alpha, beta, phi_f0 = np.array([0.03]), np.array([-0.02]), PHI_B + 0.02
    D, phi, phi_f = tool.window(V, PHI_B, M, TAU, phi_f0, alpha, beta)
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
    radius = tool.disk(V, PHI_B, M, TAU, B)
    assert radius is not None
    gust = _gusts(kind, np.random.default_rng(3))
    # commit at full right bank: the roll-in to phi_b, its gust-free centre the disk's
    s, bank = np.array([0.0, 0.0, V, 0.3]), -tool.PHI_MAX
    a, c = tool.lag(TAU)
    free, free_bank = s.copy(), bank
    while abs(free_bank - PHI_B) > 1e-3:
        phi = min(tool.PHI_MAX, max(-tool.PHI_MAX, (PHI_B - c * free_bank) / (1 - c)))
        free, free_bank, _ = flown_step(free, [0.0, phi], sc, None, free_bank, V)
    centre = _centre(free)
    farthest, k = 0.0, 0
    while abs(bank - PHI_B) > 1e-3:  # the same roll-in, with the gusts
        phi = min(tool.PHI_MAX, max(-tool.PHI_MAX, (PHI_B - c * bank) / (1 - c)))
        before = s[0:2]
        s, bank, _ = flown_step(s, [0.0, phi], sc, gust(k, _centre(s) - centre), bank, V)
        farthest = max(farthest, np.linalg.norm(before - centre), np.linalg.norm(s[0:2] - centre))
        k += 1
    for _ in range(40):  # 40 windows
        z0 = _rot(-s[3]) @ (_centre(s) - centre)  # the offset in the window's frame
        x, residual = tool.solve(V, PHI_B, M, TAU, bank, z0[None])
        assert residual < 1e-9
        _, phi, _ = tool.window(V, PHI_B, M, TAU, bank, x[:, 0], x[:, 1])
        for j in range(M):
            s, bank, _ = flown_step(s, [0.0, phi[j, 0]], sc, gust(k, _centre(s) - centre), bank, V)
            farthest = max(farthest, np.linalg.norm(s[0:2] - centre))
            k += 1
    # every position (and so every straight step, within b T of its chord) in the disk
    assert farthest + B * tool.T <= radius
    assert farthest > radius - 15.0  # and not loose: the flights come within 15 m of it
