"""The autopilot: successive loop closure (Beard and McLain, *Small Unmanned Aircraft*, 2012,
chapter 6), one per UAV at the FDM rate (docs/model.md, "Flying on JSBSim").

Transfer-function coefficients of the Aerosonde at the design airspeed V* and density rho
(section 5.4), with Gamma = Jx Jz - Jxz^2, Gamma3 = Jz / Gamma, Gamma4 = Jxz / Gamma::

    roll     a_phi1 = -1/2 rho V*^2 S b C_pp b / (2 V*),   a_phi2 = 1/2 rho V*^2 S b C_pda
             C_pp = Gamma3 C_lp + Gamma4 C_np,   C_pda = Gamma3 C_lda + Gamma4 C_nda
    pitch    a_th1 = -rho V*^2 c S C_mq c / (2 V*) / (2 Jy),   a_th2 = -rho V*^2 c S C_ma / (2 Jy)
             a_th3 = rho V*^2 c S C_mde / (2 Jy)
    speed    a_V1 = rho V* S C_D(alpha*) / m + rho S_prop C_prop V* / m
             a_V2 = rho S_prop C_prop k_motor^2 dt* / m

The loops and their gains (section 6.3, with e_max the error that saturates the surface,
zeta the damping, omega the natural frequency)::

    roll     da = da* + kp_phi (phi_c - phi) + ki_phi int(phi_c - phi) - kd_phi p    (6.6)
             kp_phi = da_max / e_phi_max,  omega_phi = sqrt(|a_phi2| da_max / e_phi_max)
             kd_phi = (2 zeta_phi omega_phi - a_phi1) / a_phi2
    pitch    de = de* + kp_th (th_c - th) - kd_th (q - q_turn)                        (6.22)
             kp_th = de_max / e_th_max sign(a_th3),  omega_th = sqrt(a_th2 + kp_th a_th3)
             kd_th = (2 zeta_th omega_th - a_th1) / a_th3,  K_th = kp_th a_th3 / omega_th^2
    altitude th_c = th* + kp_h (h_c - h) + ki_h int(h_c - h) - kd_h h'                (6.24)
             omega_h = omega_th / W_h,  kp_h = 2 zeta_h omega_h / (K_th V*),
             ki_h = omega_h^2 / (K_th V*); kd_h (climb-rate damping) tuned on the FDM
    airspeed dt = dt* + kp_V (V_c - V) + ki_V int(V_c - V)                           (6.31)
             kp_V = (2 zeta_V omega_V - a_V1) / a_V2,  ki_V = omega_V^2 / a_V2
    sideslip dr = dr* - kp_beta beta - ki_beta int(beta)                             (6.14)

(*: feed-forward: the throttle of :func:`nbo_casadi.flight.aerosonde.trim` at the commanded
speed and bank; alpha* and de* of :func:`nbo_casadi.flight.aerosonde.linear_trim` at the
flown airspeed and bank, every tick, and th* = alpha* cos(phi), the pitch of a level turn;
da* and dr*, k_ff times the surfaces that hold the steady coordinated turn at the flown
airspeed and bank (:func:`nbo_casadi.flight.aerosonde.turn_surfaces`), every tick, so the
roll integrator holds only what they leave (without them it carried the turn's aileron, and
kept the opposite turn's across a reversal, since it runs near the command only); k_ff =
0.5 tuned on the FDM: the whole trim, fed back through the flown bank, softens the roll
loop, which was designed without the turn's moments, to a 2.6 deg overshoot at 22 m/s;
q_turn = (g / V) tan(phi)
sin(phi) cos(th), the body pitch rate of a level turn at the flown bank, which the damper
must not fight.) The sideslip loop closes
through the yaw moment (C_n_dr < 0: dr < 0 yaws right and takes out beta > 0), not through
the side force the book's a_beta uses, whose sign is the opposite; its gains are tuned on
the FDM. The integrators are clamped (anti-windup) to what saturates their surface; the roll
and speed integrators run only within 5 deg and 1 m/s of the command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import aerosonde as ac


@dataclass(frozen=True)
class Design:
    """The loops' design parameters (the stated tuning)."""

    airspeed: float = 25.0  # V* [m/s]
    rho: float = 1.213  # kg/m^3 at 100 m (the FDM's standard atmosphere)
    e_phi_max: float = math.radians(60.0)  # roll error at full aileron
    zeta_phi: float = 1.2
    ki_phi: float = 2.0  # 1/s, rad of aileron per rad s of roll error
    e_theta_max: float = math.radians(30.0)  # pitch error at full elevator
    zeta_theta: float = 0.9
    bandwidth_h: float = 8.0  # W_h: altitude loop omega_theta / W_h
    zeta_h: float = 1.0
    kd_h: float = 0.1  # rad per m/s of climb rate: the altitude loop's damping
    omega_v: float = 1.5  # rad/s: airspeed loop
    zeta_v: float = 1.0
    kp_beta: float = 2.0  # rad of rudder per rad of sideslip
    ki_beta: float = 1.0  # 1/s
    turn_ff: float = 0.5  # the weight of the steady turn's aileron and rudder feed-forward


@dataclass(frozen=True)
class Gains:
    """The loops' gains (module docstring), from :func:`design`."""

    kp_phi: float
    ki_phi: float
    kd_phi: float
    kp_theta: float
    kd_theta: float
    kp_h: float
    ki_h: float
    kd_h: float
    kp_v: float
    ki_v: float
    kp_beta: float
    ki_beta: float
    turn_ff: float


def design(d: Design = Design()) -> Gains:
    """The gains of successive loop closure at ``d``'s airspeed (module docstring)."""
    V, rho = d.airspeed, d.rho
    gamma = ac.JX * ac.JZ - ac.JXZ**2
    g3, g4 = ac.JZ / gamma, ac.JXZ / gamma
    c_pp = g3 * ac.CLL_P + g4 * ac.CN_P
    c_pda = g3 * ac.CLL_DA + g4 * ac.CN_DA
    a_phi1 = -0.5 * rho * V * V * ac.S * ac.B * c_pp * ac.B / (2 * V)
    a_phi2 = 0.5 * rho * V * V * ac.S * ac.B * c_pda
    da_max = ac.SURFACE_MAX
    kp_phi = da_max / d.e_phi_max * math.copysign(1.0, a_phi2)
    w_phi = math.sqrt(abs(a_phi2) * da_max / d.e_phi_max)
    kd_phi = (2 * d.zeta_phi * w_phi - a_phi1) / a_phi2

    q_term = rho * V * V * ac.C * ac.S / (2 * ac.JY)
    a_th1 = -q_term * ac.CM_Q * ac.C / (2 * V)
    a_th2 = -q_term * ac.CM_A
    a_th3 = q_term * ac.CM_DE
    kp_th = ac.SURFACE_MAX / d.e_theta_max * math.copysign(1.0, a_th3)
    w_th = math.sqrt(a_th2 + kp_th * a_th3)
    kd_th = (2 * d.zeta_theta * w_th - a_th1) / a_th3
    k_th = kp_th * a_th3 / (a_th2 + kp_th * a_th3)
    w_h = w_th / d.bandwidth_h
    kp_h = 2 * d.zeta_h * w_h / (k_th * V)
    ki_h = w_h * w_h / (k_th * V)

    t = ac.trim(V, 0.0, rho)
    a_v1 = (
        rho * V * ac.S * ac.drag_coefficient(t.alpha) / ac.MASS
        + rho * ac.S_PROP * ac.C_PROP * V / ac.MASS
    )
    a_v2 = rho * ac.S_PROP * ac.C_PROP * ac.K_MOTOR**2 * t.throttle / ac.MASS
    kp_v = (2 * d.zeta_v * d.omega_v - a_v1) / a_v2
    ki_v = d.omega_v**2 / a_v2
    return Gains(kp_phi, d.ki_phi, kd_phi, kp_th, kd_th, kp_h, ki_h, d.kd_h, kp_v, ki_v, d.kp_beta,
                 d.ki_beta, d.turn_ff)  # fmt: skip


@dataclass(frozen=True)
class Measured:
    """What the autopilot reads from the FDM each tick (SI, radians)."""

    bank: float  # phi
    pitch: float  # theta (attitude)
    roll_rate: float  # p
    pitch_rate: float  # q
    airspeed: float  # V_a
    altitude: float  # h
    climb_rate: float  # h' [m/s]
    sideslip: float  # beta


@dataclass(frozen=True)
class Surfaces:
    """Aileron, elevator, rudder [rad] and throttle [0, 1]."""

    aileron: float
    elevator: float
    rudder: float
    throttle: float


def _clip(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))


class Autopilot:
    """The loops of the module docstring with their integrators: :meth:`tick` at the FDM
    rate; :meth:`command` once per guidance step sets the commanded bank and speed."""

    def __init__(self, gains: Gains, altitude: float, rho: float = 1.213, g: float = 9.81):
        self.k, self.altitude, self.rho, self.g = gains, altitude, rho, g
        self.i_phi = self.i_h = self.i_v = self.i_beta = 0.0
        self.bank_cmd, self.speed_cmd = 0.0, None
        self.throttle_ff = 0.0

    def command(self, bank: float, speed: float) -> None:
        """Hold ``bank`` [rad] and airspeed ``speed`` [m/s] from now on; the throttle's
        feed-forward is the trim (:func:`nbo_casadi.flight.aerosonde.trim`) there."""
        self.bank_cmd, self.speed_cmd = bank, speed
        self.throttle_ff = self._trim(speed, bank).throttle

    def _trim(self, V: float, bank: float) -> ac.Trim:
        t = ac.trim(V, bank, self.rho, self.g) or ac.trim(V, 0.0, self.rho, self.g)
        return t or ac.trim(1.2 * ac.stall_speed(0.0, self.rho, self.g), 0.0, self.rho, self.g)

    def set_speed(self, speed: float) -> None:
        """Move the speed command within the step (the trim feed-forward stays)."""
        self.speed_cmd = speed

    def tick(self, m: Measured, dt: float) -> Surfaces:
        """One tick of every loop (module docstring) from the measurement ``m``."""
        k = self.k
        bank = _clip(m.bank, math.radians(60.0))
        speed = max(m.airspeed, 1.0)
        da_ff, dr_ff = (k.turn_ff * x for x in ac.turn_surfaces(speed, bank, self.rho, self.g))
        e_phi = self.bank_cmd - m.bank
        da = da_ff + k.kp_phi * e_phi + k.ki_phi * self.i_phi - k.kd_phi * m.roll_rate
        if abs(e_phi) < math.radians(5.0):  # integrate near the command only (anti-windup)
            self.i_phi = _clip(self.i_phi + e_phi * dt, ac.SURFACE_MAX / max(k.ki_phi, 1e-9))

        e_h = self.altitude - m.altitude
        # the level turn's alpha and elevator at the flown airspeed and bank, every tick
        alpha_ff, de_ff = ac.linear_trim(speed, bank, self.rho, self.g)
        theta_c = (
            alpha_ff * math.cos(bank) + k.kp_h * e_h + k.ki_h * self.i_h - k.kd_h * m.climb_rate
        )
        theta_c = _clip(theta_c, math.radians(30.0))
        # the damper acts on q less a level turn's own q = (g / V) tan(phi) sin(phi) cos(theta)
        q_turn = self.g / m.airspeed * math.tan(m.bank) * math.sin(m.bank) * math.cos(m.pitch)
        de = de_ff + k.kp_theta * (theta_c - m.pitch) - k.kd_theta * (m.pitch_rate - q_turn)
        if abs(theta_c) < math.radians(30.0):
            self.i_h = _clip(self.i_h + e_h * dt, math.radians(20.0) / max(k.ki_h, 1e-9))

        e_v = self.speed_cmd - m.airspeed
        dthr = self.throttle_ff + k.kp_v * e_v + k.ki_v * self.i_v
        if 0.0 < dthr < 1.0 and abs(e_v) < 1.0:
            self.i_v = _clip(self.i_v + e_v * dt, 0.5 / max(k.ki_v, 1e-9))

        dr = dr_ff - k.kp_beta * m.sideslip - k.ki_beta * self.i_beta
        if abs(dr) < ac.SURFACE_MAX:
            self.i_beta = _clip(self.i_beta + m.sideslip * dt, ac.SURFACE_MAX / k.ki_beta)
        return Surfaces(
            _clip(da, ac.SURFACE_MAX),
            _clip(de, ac.SURFACE_MAX),
            _clip(dr, ac.SURFACE_MAX),
            min(1.0, max(0.0, dthr)),
        )
