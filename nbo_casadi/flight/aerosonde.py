"""The Aerosonde UAV's published data and its trim (docs/model.md, "Flying on JSBSim").

Beard and McLain, *Small Unmanned Aircraft* (2012), appendix E, table E.2, as written in
``aircraft/aerosonde/aerosonde.xml``; mass 13.5 kg (the table; the book's errata give 25 kg).
The book's force model (4.9-4.11, 4.18), with beta = 0 and p = q = r = 0 in a steady level
turn at bank phi (load factor n = 1 / cos phi):

    Cm0 + Cm_a alpha + Cm_de de = 0                              (pitch trim)
    q S C_L(alpha, de) + F_p sin(alpha) = n m g                  (lift, normal to V)
    F_p cos(alpha) = q S C_D(alpha)                              (thrust, along V)
    F_p = 1/2 rho S_prop C_prop ((k_motor dt)^2 - V^2)

solved for (alpha, de, dt) by :func:`trim`. The aircraft flies a speed V at bank phi
(:func:`flyable`) when that trim exists within the surfaces' and throttle's travel and its
lift coefficient is at most C_Lmax / 1.44 (V at least 1.2 times the stall speed in the turn).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

# appendix E, table E.2 (SI)
MASS = 13.5  # kg
JX, JY, JZ, JXZ = 0.8244, 1.135, 1.759, 0.1204  # kg m^2
S, B, C = 0.55, 2.8956, 0.18994  # wing area [m^2], span [m], chord [m]
S_PROP, K_MOTOR, C_PROP = 0.2027, 80.0, 1.0  # m^2, m/s, -
E_OSWALD = 0.9
M_BLEND, ALPHA0 = 50.0, 0.4712
CL0, CL_A, CL_DE = 0.28, 3.45, -0.36
CD_P = 0.0437
CM0, CM_A, CM_Q, CM_DE = -0.02338, -0.38, -3.6, -0.5
CY_B, CY_DR = -0.98, -0.17
CLL_B, CLL_P, CLL_R, CLL_DA, CLL_DR = -0.12, -0.26, 0.14, 0.08, 0.105
CN_B, CN_P, CN_R, CN_DA, CN_DR = 0.25, 0.022, -0.35, 0.06, -0.032
SURFACE_MAX = math.radians(25.0)  # rad: elevator, aileron, rudder travel (the XML's)
STALL_MARGIN = 1.2  # flown speeds >= 1.2 x the stall speed at the load factor
ASPECT = B * B / S


def sigma(alpha):
    """The blending function (4.10): 0 for attached flow, 1 past the stall."""
    a = np.exp(-M_BLEND * (alpha - ALPHA0))
    b = np.exp(M_BLEND * (alpha + ALPHA0))
    return (1 + a + b) / ((1 + a) * (1 + b))


def lift_coefficient(alpha, de=0.0):
    """C_L(alpha) + C_L_de de (4.9)."""
    s = sigma(alpha)
    flat = 2 * np.sign(alpha) * np.sin(alpha) ** 2 * np.cos(alpha)
    return (1 - s) * (CL0 + CL_A * alpha) + s * flat + CL_DE * de


def drag_coefficient(alpha):
    """C_Dp + (C_L0 + C_La alpha)^2 / (pi e AR) (4.11)."""
    return CD_P + (CL0 + CL_A * alpha) ** 2 / (math.pi * E_OSWALD * ASPECT)


def standard_density(h: float) -> float:
    """rho [kg/m^3] of the 1976 standard atmosphere's troposphere at height h [m]."""
    return 1.225 * (1.0 - 2.25577e-5 * h) ** 4.25588


def pitch_trim_elevator(alpha):
    """de with Cm = 0 at zero pitch rate."""
    return -(CM0 + CM_A * alpha) / CM_DE


def linear_trim(V: float, bank: float, rho: float, g: float) -> tuple[float, float]:
    """(alpha, de) of the level turn in the attached-flow model (sigma = 0, thrust's lift
    F_p sin(alpha) neglected): with de = -(Cm0 + Cm_a alpha) / Cm_de the lift coefficient is
    linear in alpha, C_L = A + B alpha, A = C_L0 - C_L_de Cm0 / Cm_de,
    B = C_La - C_L_de Cm_a / Cm_de, so alpha = (n m g / (q S) - A) / B."""
    a = CL0 - CL_DE * CM0 / CM_DE
    b = CL_A - CL_DE * CM_A / CM_DE
    alpha = (MASS * g / (math.cos(bank) * 0.5 * rho * V * V * S) - a) / b
    return alpha, -(CM0 + CM_A * alpha) / CM_DE


# Beard and McLain (3.13): the inertia terms of the roll and yaw rate equations
_GAMMA = JX * JZ - JXZ**2
_G1 = JXZ * (JX - JY + JZ) / _GAMMA
_G2 = (JZ * (JZ - JY) + JXZ**2) / _GAMMA
_G3, _G4, _G8 = JZ / _GAMMA, JXZ / _GAMMA, JX / _GAMMA
_G7 = ((JX - JY) * JX + JXZ**2) / _GAMMA


def turn_surfaces(V: float, bank: float, rho: float, g: float) -> tuple[float, float]:
    """(aileron, rudder) [rad] of the steady coordinated level turn at airspeed V and bank
    (the FDM's sense, > 0 right), beta = 0: with the turn rate w = g tan(bank) / V, the
    level turn's pitch th = alpha cos(bank) (:func:`linear_trim`'s alpha) and the body
    rates p = -w sin(th), q = w sin(bank) cos(th), r = w cos(bank) cos(th), the roll and
    yaw rate equations (Beard and McLain 3.13, 4.14-4.15) at rest,

        G1 p q - G2 q r + Qb (C_pp b p / 2V + C_pr b r / 2V + C_pda da + C_pdr dr) = 0
        G7 p q - G1 q r + Qb (C_rp b p / 2V + C_rr b r / 2V + C_rda da + C_rdr dr) = 0,

    Qb = 1/2 rho V^2 S b, C_p* = G3 C_l* + G4 C_n*, C_r* = G4 C_l* + G8 C_n*, solved for
    (da, dr)."""
    alpha, _ = linear_trim(V, bank, rho, g)
    th = alpha * math.cos(bank)
    w = g * math.tan(bank) / V
    p, q, r = (
        -w * math.sin(th),
        w * math.sin(bank) * math.cos(th),
        w * math.cos(bank) * math.cos(th),
    )
    qb, half = 0.5 * rho * V * V * S * B, B / (2.0 * V)

    def roll(cl, cn):
        return _G3 * cl + _G4 * cn

    def yaw(cl, cn):
        return _G4 * cl + _G8 * cn

    a = np.array(
        [
            [qb * roll(CLL_DA, CN_DA), qb * roll(CLL_DR, CN_DR)],
            [qb * yaw(CLL_DA, CN_DA), qb * yaw(CLL_DR, CN_DR)],
        ]
    )
    rest = np.array(
        [
            _G1 * p * q - _G2 * q * r + qb * half * (roll(CLL_P, CN_P) * p + roll(CLL_R, CN_R) * r),
            _G7 * p * q - _G1 * q * r + qb * half * (yaw(CLL_P, CN_P) * p + yaw(CLL_R, CN_R) * r),
        ]
    )
    da, dr = np.linalg.solve(a, -rest)
    return float(da), float(dr)


def thrust(dt: float, V: float, rho: float) -> float:
    """F_p [N] (4.18)."""
    return 0.5 * rho * S_PROP * C_PROP * ((K_MOTOR * dt) ** 2 - V * V)


@dataclass(frozen=True)
class Trim:
    """A steady level (turning) flight: angle of attack, elevator, throttle, lift coefficient."""

    alpha: float
    elevator: float
    throttle: float
    lift_coefficient: float


def _trim_residual(alpha: float, V: float, n: float, rho: float, g: float) -> float:
    q = 0.5 * rho * V * V
    de = pitch_trim_elevator(alpha)
    fp = q * S * drag_coefficient(alpha) / math.cos(alpha)
    return q * S * lift_coefficient(alpha, de) + fp * math.sin(alpha) - n * MASS * g


@functools.cache
def max_lift_alpha() -> float:
    """The angle of attack of the greatest trimmed lift coefficient (the stall), in (0, a0]."""
    alphas = np.linspace(0.0, ALPHA0, 4001)
    return float(alphas[np.argmax(lift_coefficient(alphas, pitch_trim_elevator(alphas)))])


def trim(V: float, bank: float = 0.0, rho: float = 1.225, g: float = 9.81) -> Trim | None:
    """The steady level flight at airspeed V [m/s] and bank [rad] (module docstring), by
    bisection on alpha below the stall; None if the lift cannot carry n m g there."""
    n = 1.0 / math.cos(bank)
    lo, hi = -0.2, max_lift_alpha()
    if _trim_residual(hi, V, n, rho, g) < 0 or _trim_residual(lo, V, n, rho, g) > 0:
        return None
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if _trim_residual(mid, V, n, rho, g) < 0:
            lo = mid
        else:
            hi = mid
    alpha = 0.5 * (lo + hi)
    de = pitch_trim_elevator(alpha)
    fp = 0.5 * rho * V * V * S * drag_coefficient(alpha) / math.cos(alpha)
    dt = math.sqrt(2 * fp / (rho * S_PROP * C_PROP) + V * V) / K_MOTOR
    return Trim(alpha, de, dt, float(lift_coefficient(alpha, de)))


def stall_speed(bank: float = 0.0, rho: float = 1.225, g: float = 9.81) -> float:
    """V_s(n) = sqrt(2 n m g / (rho S C_Lmax)), C_Lmax the trimmed lift's greatest."""
    a = max_lift_alpha()
    cl_max = float(lift_coefficient(a, pitch_trim_elevator(a)))
    return math.sqrt(2 * MASS * g / (math.cos(bank) * rho * S * cl_max))


def flyable(V: float, bank: float, rho: float = 1.225, g: float = 9.81) -> str | None:
    """Why the Aerosonde cannot hold airspeed V [m/s] at bank [rad] level (None: it can)."""
    vs = stall_speed(bank, rho, g)
    if V < STALL_MARGIN * vs:
        return (
            f"{V:g} m/s at {math.degrees(bank):g} deg bank is below {STALL_MARGIN:g} x its "
            f"stall speed there ({vs:.1f} m/s): needs >= {STALL_MARGIN * vs:.1f} m/s"
        )
    t = trim(V, bank, rho, g)
    if t is None:
        return f"no level trim at {V:g} m/s and {math.degrees(bank):g} deg bank"
    if abs(t.elevator) > SURFACE_MAX:
        return f"the elevator trim at {V:g} m/s is {math.degrees(t.elevator):.0f} deg (max 25)"
    if t.throttle > 1.0:
        return f"{V:g} m/s at {math.degrees(bank):g} deg bank needs throttle {t.throttle:.2f} > 1"
    return None
