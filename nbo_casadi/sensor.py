"""The sensor (docs/model.md, 4): every UAV measures every target's 2-D position.

    z = H chi + w,   H = [I2 0],   w ~ N(0, R(chi, s))
    R = G(b) diag(sigma_g^2, sigma_c^2) G(b)^T,  sigma_r = k_r r,  sigma_c = sigma_b r

with the slant range r = sqrt(dx^2 + dy^2 + h^2) (altitude h keeps R non-singular), b the
bearing from UAV to target, and sigma_g the ground-plane share of the line-of-sight errors:
the range error projects onto the ground by |d| / r and the angle error by h / r,

    sigma_g^2 = sigma_r^2 |d|^2 / r^2 + sigma_c^2 h^2 / r^2,   d = (dx, dy).

Far out (|d| >> h) this is the range error itself; right above a target every ground
direction is an angle error (R = sigma_c^2 I). Without atan2 the same matrix reads

    R = sigma_c^2 I + (sigma_r^2 - sigma_c^2) d d^T / r^2,

smooth everywhere (r >= h > 0) and positive definite.

Detection (docs/model.md, 4a). A target at ground range rho = |d| from the UAV is detected
with probability

    Pd(rho) = pd0 S(t),   t = clip((R_max - rho) / w, 0, 1),   S(t) = t^3 (10 - 15 t + 6 t^2)

(S the quintic smoothstep: S(0) = 0, S(1) = 1, S' and S'' vanish at both ends, so Pd is
twice continuously differentiable in the UAV and target positions; Pd = pd0 within
R_max - w, exactly 0 beyond R_max). With no range limit (R_max = 0: off) Pd = pd0.
rho is regularised, sqrt(|d|^2 + eps^2) with eps = 1 mm, so its derivative exists right
above a target. False alarms: a Poisson number (mean lambda, ``sensor.clutter_rate``) per
scan, uniform over the footprint, the ground disk of radius R_max around the UAV.

The PDA information reduction factor (docs/model.md, 9a) books clutter in the plan:

    q2 = Pd P_G / (1 + a n Pd^-b),   n = lambda gamma sqrt(det S) / R_max^2

n the expected false alarms in the chi-square gate (area pi gamma sqrt(det S) of the
clutter density lambda / (pi R_max^2)); the form is Kershaw and Evans' (1994), (a, b)
fitted to the definition by tools/fit_pda_q2.py.
"""

from __future__ import annotations

import numpy as np

from .backend import matrix, ops

H_MEAS = np.hstack([np.eye(2), np.zeros((2, 2))])
RANGE_EPS = 1e-3  # m: regularises the ground range so its derivative exists at rho = 0


def measurement_covariance(
    target_xy, uav_xy, altitude: float, range_std_frac: float, bearing_std: float
):
    """R(chi, s) for a target at ``target_xy`` seen from a UAV at ``uav_xy`` (numbers or SX)."""
    dx = target_xy[0] - uav_xy[0]
    dy = target_xy[1] - uav_xy[1]
    r2 = dx * dx + dy * dy + altitude * altitude
    var_c = bearing_std**2 * r2
    w = range_std_frac**2 - bearing_std**2  # (sigma_r^2 - sigma_c^2) / r^2
    return matrix([[var_c + w * dx * dx, w * dx * dy], [w * dx * dy, var_c + w * dy * dy]])


def measure(chi: np.ndarray, uav_xy: np.ndarray, R: np.ndarray, rng: np.random.Generator):
    """Draw z = H chi + w, w ~ N(0, R)."""
    return H_MEAS @ chi + rng.multivariate_normal(np.zeros(2), R)


def smoothstep(t):
    """S(t) = t^3 (10 - 15 t + 6 t^2) on t clipped to [0, 1] (numbers or SX)."""
    o = ops(t)
    t = o.fmin(o.fmax(t, 0.0), 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def detection_probability(target_xy, uav_xy, pd0: float, max_range: float, falloff: float):
    """Pd(rho) = pd0 S((R_max - rho) / w) (module docstring); pd0 alone with R_max = 0
    (no range limit). Numbers or CasADi symbols."""
    if max_range <= 0:
        return pd0
    dx = target_xy[0] - uav_xy[0]
    dy = target_xy[1] - uav_xy[1]
    rho = ops(dx, dy).sqrt(dx * dx + dy * dy + RANGE_EPS**2)
    return pd0 * smoothstep((max_range - rho) / falloff)


#: (a, b) of q2 = Pd P_G / (1 + a n Pd^-b), fitted by tools/fit_pda_q2.py (P_G = 0.99)
PDA_Q2_FIT = (0.5573, 1.3816)
PD_FLOOR = 1e-3  # Pd^-b is evaluated at max(Pd, this): finite, and q2 ~ Pd below it


def clutter_in_gate(S, clutter_rate: float, max_range: float, gamma: float):
    """n = lambda gamma sqrt(det S) / R_max^2: the expected false alarms inside the gate
    d2 < gamma of innovation covariance S (2x2; numbers or SX)."""
    det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    return clutter_rate * gamma * ops(det).sqrt(det) / max_range**2


def information_reduction(pd, gate_probability: float, n):
    """q2 = Pd P_G / (1 + a n max(Pd, PD_FLOOR)^-b) (numbers or SX)."""
    a, b = PDA_Q2_FIT
    o = ops(pd, n)
    return pd * gate_probability / (1.0 + a * n * o.fmax(pd, PD_FLOOR) ** (-b))


def footprint_points(uav_xy: np.ndarray, radius: float, n: int, rng: np.random.Generator):
    """n points uniform over the ground disk of ``radius`` around ``uav_xy``:
    rho = radius sqrt(u1), angle 2 pi u2 (area-uniform)."""
    u = rng.random((n, 2))
    rho, ang = radius * np.sqrt(u[:, 0]), 2.0 * np.pi * u[:, 1]
    return np.asarray(uav_xy, float) + np.column_stack([rho * np.cos(ang), rho * np.sin(ang)])
