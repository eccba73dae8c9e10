"""The backup loiter under bounded gusts (docs/model.md, 11: "Bounded gusts").

With ``wind.gust_bound`` b > 0 a UAV's backup is no longer the open-loop full-bank polygon,
which a gust would carry away, but a loiter about its committed centre c, flown by an aim law:
at speed V, with chord l = V T and delta = b T, each step it predicts its next position
``q = p + l e(theta)`` and banks so that its next chord, from q, ends on the circle of radius
R about c (the intersection ahead, on its side sigma):

    theta' = angle(c - q) - sigma chi,   cos chi = (|c - q|^2 + l^2 - R^2) / (2 |c - q| l)
    phi    = atan((theta' - theta) V / (g T))

A gust moves each step's end by at most delta, so every predicted start q lies within delta
of the circle and every position within 2 delta: the flight stays inside the disk of radius
R + 2 delta about c, forever, as long as every bank it asks for is within phi_max.

That holds when the loiter's nominal turn Delta_b = g T tan(phi_b) / V leaves room for the
correction: with r, r' the radii of two consecutive predicted starts in [R - delta, R +
delta], the turn between their chords is Delta_b + epsilon with

    epsilon = sigma (beta(r) - beta(R) + gamma(r') - gamma(r)) + eta,  |eta| <= asin(delta / R)
    cos beta(r)  = (r^2 + R^2 - l^2) / (2 r R)      (the chord's central angle)
    cos gamma(r) = (R^2 - r^2 - l^2) / (2 r l)      (its angle to the outward radial)

and :func:`turn_error` bounds |epsilon| over that box. The loiter bank phi_b is the largest
for which Delta_b + epsilon <= g T tan(phi_max) / V at every speed in [Vmin, Vmax]
(:func:`loiter_bank`); with b = 0 it is phi_max and the loiter is the polygon of the calm
backup.
"""

from __future__ import annotations

import functools
import math

import numpy as np

SPEED_SAMPLES = 65  # speeds in [Vmin, Vmax] at which the loiter's turn room is checked
RADIUS_SAMPLES = 201  # radii in [R - delta, R + delta] over which epsilon is bounded
BISECTIONS = 60


class LoiterError(ValueError):
    """No loiter bank rejects the stated gust bound with these speed and bank limits."""


def polygon_radius(V: float, T: float, turn: float) -> float:
    """R = V T / (2 sin(turn / 2)): the circle of the regular polygon with sides V T and
    the given turn per step."""
    return V * T / (2.0 * math.sin(turn / 2.0))


def turn_error(V: float, T: float, radius: float, delta: float) -> float:
    """The bound on |epsilon| of the module docstring at speed V for a circle of ``radius``
    and a per-step displacement ``delta``; inf when a chord from the band cannot reach the
    circle."""
    return float(_turn_errors(np.array([V]), T, np.array([radius]), delta)[0])


def _turn_errors(V: np.ndarray, T: float, radius: np.ndarray, delta: float) -> np.ndarray:
    """:func:`turn_error` at each (V, radius) pair, one row of sampled radii a pair."""
    chord = V * T
    out = np.full(V.shape, math.inf)
    ok = ~((delta >= chord) | (chord >= 2.0 * radius - delta) | (delta >= radius))
    if not ok.any():
        return out
    R, chord = radius[ok][:, None], chord[ok][:, None]
    r = np.linspace(R - delta, R + delta, RADIUS_SAMPLES, axis=1)[:, :, 0]

    def beta(x):
        return np.arccos(np.clip((x * x + R * R - chord * chord) / (2.0 * x * R), -1.0, 1.0))

    def gamma(x):
        return np.arccos(np.clip((R * R - x * x - chord * chord) / (2.0 * x * chord), -1.0, 1.0))

    first = beta(r) - gamma(r) - (beta(R) - gamma(R))  # depends on r
    second = gamma(r) - gamma(R)  # depends on r'
    spread = np.maximum(
        first.max(axis=1) + second.max(axis=1), -(first.min(axis=1) + second.min(axis=1))
    )
    out[ok] = spread + np.array([math.asin(delta / x) for x in radius[ok]])
    return out


def _room(phi_b, T, g, phi_max, v_min, v_max, b) -> float:
    """min over speeds of Delta_max - Delta_b - epsilon [rad]: >= 0 when phi_b loiters."""
    speeds = np.linspace(v_min, v_max, SPEED_SAMPLES)
    turn_max = np.array([g * T * math.tan(phi_max) / V for V in speeds])
    turn = np.array([g * T * math.tan(phi_b) / V for V in speeds])
    R = np.array([polygon_radius(V, T, t) for V, t in zip(speeds, turn, strict=True)])
    return float(np.min(turn_max - turn - _turn_errors(speeds, T, R, b * T)))


@functools.lru_cache(maxsize=64)
def _loiter_bank(T: float, g: float, phi_max: float, v_min: float, v_max: float, b: float):
    """The largest bank with room >= 0 (None: none): the best of 64 probes in (0, phi_max],
    then bisection between it and the next probe up."""
    if b == 0.0:
        return phi_max
    limits = (T, g, phi_max, v_min, v_max, b)
    probe = np.linspace(phi_max / 64, phi_max, 64)
    feasible = [p for p in probe if _room(p, *limits) >= 0.0]
    if not feasible:
        return None
    lo = max(feasible)
    hi = min((p for p in probe if p > lo), default=phi_max)
    if _room(hi, *limits) >= 0.0:
        return hi
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _room(mid, *limits) >= 0.0 else (lo, mid)
    return lo


def loiter_bank(scenario) -> float:
    """phi_b: the loiter's nominal bank for ``wind.gust_bound`` (module docstring); phi_max
    when the bound is 0. Raises :class:`LoiterError` when no bank leaves room."""
    sc = scenario
    phi = _loiter_bank(sc.T, sc.g, sc.phi_max, sc.v_min, sc.v_max, sc.gust_bound)
    if phi is None:
        raise LoiterError(
            f"a gust bound of {sc.gust_bound:g} m/s cannot be rejected with speeds "
            f"[{sc.v_min:g}, {sc.v_max:g}] m/s, bank {math.degrees(sc.phi_max):g} deg and "
            f"T = {sc.T:g} s: the largest these limits reject is {largest_bound(sc):.3g} m/s"
        )
    return phi


def largest_bound(scenario) -> float:
    """The largest gust bound b [m/s] for which a loiter bank exists (to 1e-3 m/s)."""
    sc = scenario
    return _largest_bound(sc.T, sc.g, sc.phi_max, sc.v_min, sc.v_max)


@functools.lru_cache(maxsize=16)
def _largest_bound(T: float, g: float, phi_max: float, v_min: float, v_max: float) -> float:
    lo, hi = 0.0, v_min
    while hi - lo > 1e-3:
        mid = 0.5 * (lo + hi)
        ok = _loiter_bank(T, g, phi_max, v_min, v_max, mid) is not None
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


def aim_bank(state, centre, radius: float, side: int, scenario) -> float:
    """The aim law's bank (module docstring) for ``state`` (p, q, V, theta) loitering about
    ``centre`` at ``radius`` to ``side``, clipped to +-phi_max."""
    sc = scenario
    p, V, theta = np.asarray(state[0:2], float), float(state[2]), float(state[3])
    chord = V * sc.T
    q = p + chord * np.array([math.cos(theta), math.sin(theta)])
    to_centre = np.asarray(centre, float) - q
    dist = float(np.hypot(*to_centre))
    cos_chi = (dist * dist + chord * chord - radius * radius) / (2.0 * dist * chord)
    chi = math.acos(min(1.0, max(-1.0, cos_chi)))
    heading = math.atan2(to_centre[1], to_centre[0]) - side * chi
    turn = math.remainder(heading - theta, 2.0 * math.pi)
    phi = math.atan(turn * V / (sc.g * sc.T))
    return max(-sc.phi_max, min(sc.phi_max, phi))
