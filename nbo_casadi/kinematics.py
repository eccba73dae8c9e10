"""UAV kinematics (docs/model.md, 2): state s = (p, q, V, theta), control a = (f, phi).

    V'     = V + f T          (the simulator clips to [Vmin, Vmax]; the NLP bounds V instead)
    theta' = theta + g T tan(phi) / V
    p'     = p + V T cos(theta)
    q'     = q + V T sin(theta)

Explicit Euler: the position update uses the current V and theta.

The world flies more than the plan assumes (:func:`flown_step`): a ground drift ``d`` (mean
wind plus gust, :mod:`nbo_casadi.wind`) moves the position, and first-order lags stand between
the commanded and the flown bank (tau_phi) and airspeed (tau_V). The autopilot holds a speed
reference ``V_r`` that the commanded acceleration moves; over one step, with
``a_x = exp(-T / tau_x)`` (0 for tau_x = 0):

    V_r'   = clip(V_r + f T, Vmin, Vmax)
    V'     = V_r' + (V - V_r') a_V                          (V_r = V when tau_V = 0)
    phi_f' = phi + (phi_f - phi) a_phi                      flown bank at the step's end
    phibar = phi + (phi_f - phi) (tau_phi / T) (1 - a_phi)  its mean over the step
    theta' = theta + g T tan(phibar) / V
    p'     = p + V T cos(theta) + d_x T,   q' = q + V T sin(theta) + d_y T

V and phi_f are the exact first-order responses to a command held over the step; the heading
turns with the step's mean flown bank. With no drift and no lags it is
:func:`uav_step_clipped`.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import column, ops

STATE_SIZE = 4
CONTROL_SIZE = 2


def uav_step(s, a, T: float, g: float):
    """One step of the unclipped law; works on numpy arrays and CasADi symbols."""
    m = ops(s, a)
    p, q, V, theta = s[0], s[1], s[2], s[3]
    f, phi = a[0], a[1]
    return column(
        p + V * T * m.cos(theta),
        q + V * T * m.sin(theta),
        V + f * T,
        theta + g * T * m.tan(phi) / V,
    )


def uav_step_clipped(s, a, T: float, g: float, v_min: float, v_max: float) -> np.ndarray:
    """The simulator's law: :func:`uav_step` with ``V' = clip(V + f T, Vmin, Vmax)``."""
    nxt = uav_step(np.asarray(s, float), np.asarray(a, float), T, g)
    nxt[2] = np.clip(nxt[2], v_min, v_max)
    return nxt


def lag_coefficient(T: float, tau: float) -> float:
    """a = exp(-T / tau), the share of a lag's error left after one step (0: no lag)."""
    return math.exp(-T / tau) if tau > 0 else 0.0


def lagged_bank(phi, bank, T: float, tau: float):
    """(the step's mean flown bank, the flown bank at its end) of a first-order bank lag
    ``tau`` from flown ``bank`` under the command ``phi`` held over the step (module
    docstring); ``(phi, phi)`` without a lag. Works on numpy arrays."""
    a = lag_coefficient(T, tau)
    mean_bank = phi
    if a > 0:
        mean_bank = phi + (bank - phi) * (tau / T) * (1.0 - a)
    return mean_bank, phi + (bank - phi) * a


def lagged_speed(V, ref, f, T: float, tau: float, v_min: float, v_max: float):
    """(the airspeed at the step's end, the autopilot's speed reference after it): the
    reference moved by the commanded acceleration and clipped, the speed its first-order
    response ``tau`` (module docstring). Works on numpy arrays."""
    ref_next = np.clip(ref + f * T, v_min, v_max)
    if np.ndim(ref_next) == 0:
        ref_next = float(ref_next)
    return ref_next + (V - ref_next) * lag_coefficient(T, tau), ref_next


def flown_step(
    s,
    a,
    scenario,
    drift=None,
    bank: float = 0.0,
    speed_ref: float | None = None,
) -> tuple[np.ndarray, float, float]:
    """One step of the world's UAV (module docstring): ``(next state, next flown bank, next
    speed reference)`` from state ``s``, command ``a`` = (f, phi), the ground ``drift`` [m/s]
    over the step (None: none), the flown bank and the autopilot's speed reference (None:
    V). :func:`uav_step` with the step's mean flown bank, then the drift and the speed lag;
    with neither drift nor lags it is :func:`uav_step_clipped`, to the bit."""
    sc = scenario
    s = np.asarray(s, float)
    f, phi = float(a[0]), float(a[1])
    V = s[2]
    ref = V if speed_ref is None else speed_ref
    mean_bank, next_bank = lagged_bank(phi, bank, sc.T, sc.bank_time_constant)
    nxt = uav_step(s, np.array([f, mean_bank]), sc.T, sc.g)
    if drift is not None:
        nxt[0:2] += np.asarray(drift, float) * sc.T
    nxt[2], ref_next = lagged_speed(V, ref, f, sc.T, sc.speed_time_constant, sc.v_min, sc.v_max)
    return nxt, next_bank, ref_next


def level_flight() -> np.ndarray:
    """The safe fallback control: no acceleration, wings level."""
    return np.zeros(CONTROL_SIZE)
