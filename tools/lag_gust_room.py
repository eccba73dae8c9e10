"""How much bank lag the gust loiter could take (docs/model.md, 11, "Why lags and gusts
together are not covered"): for each bank time constant tau and gust bound b, the largest
loiter bank phi_b at which the aim law, flown through the lag by inverting it, keeps every
command within phi_max at every speed and from every flown bank at commit. Not a test and
not part of the protocol: the analysis behind what the guarantee leaves out.

    python tools/lag_gust_room.py                          # tau 0.25-2 s x b 0.5-3 m/s
    python tools/lag_gust_room.py --taus 0.4 --bounds 0.25 0.5 1

The lag-inverting command. With a = exp(-T / tau) and c = (tau / T)(1 - a) the step's mean
flown bank is phibar = phi + (phi_f - phi) c; commanding

    phi = (phibar_d - c phi_f) / (1 - c)

flies the aim law's wanted mean bank phibar_d exactly, so the loiter's proof holds while
|phi| <= phi_max. With e = phi_f - phibar_d the flown bank's lead, e' = -kappa e + (phibar_d
- phibar_d'), kappa = (c - a) / (1 - c), and the command is phibar_d - c e / (1 - c).

The flight from commit to loiter. From a flown bank phi_0 the UAV first holds the command
sigma phi_b open loop for K steps (its bank and heading are then known exactly; a gust moves
it at most K b T off the gust-free flight), then aims. The first aimed turn is off the
polygon's by at most K b T |grad theta'| (theta' the aim heading, a function of the
predicted position q only, |grad theta'| = sqrt(1 / d^2 + chi'(d)^2) at distance d from the
centre), the second by loiter.turn_error at K b T, the rest by loiter.turn_error at b T. K is
the first number of steps after which the three conditions

    step K:       |phibar - c phi_f,K| <= (1 - c) phi_max  over the first turn's banks
    step K + 1:   |phibar| + c e_1 / (1 - c) <= phi_max,   e_1 = kappa G + W_12
    steps > K+1:  |phibar| + c max(e_2, W / (1 - kappa)) / (1 - c) <= phi_max

hold (G the lead at K over the first banks, W_12 and W_23 the largest changes between the
steps' bank bands, e_2 = kappa e_1 + W_23, W the loiter band's width). A bank phi_b works when
some K <= 60 exists at every speed and from phi_0 = +-phi_max.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nbo_casadi.loiter import polygon_radius, turn_error  # noqa: E402

MAX_OPEN_LOOP = 60  # steps of open-loop roll-in tried before a commit is given up
BANK_PROBES = 200
SPEEDS = 21
PHI_MAX = math.radians(45.0)  # the shipped bank limit


def lag_constants(T: float, tau: float) -> tuple[float, float, float]:
    """(a, c, kappa) of the module docstring."""
    a = math.exp(-T / tau)
    c = (tau / T) * (1.0 - a)
    return a, c, (c - a) / (1.0 - c)


def aim_gradient(V: float, T: float, R: float, offset: float) -> float:
    """max |grad theta'| over the annulus R +- offset: how fast the aim heading turns with
    the predicted position."""
    chord = V * T
    d = np.linspace(R - offset, R + offset, 401)
    chi = np.arccos(np.clip((d * d + chord * chord - R * R) / (2.0 * d * chord), -1.0, 1.0))
    dchi = np.gradient(chi, d) if offset > 0 else np.zeros_like(d)
    return float(np.max(np.sqrt(1.0 / d**2 + dchi**2)))


def bank_band(V: float, T: float, g: float, turn: float, error: float) -> tuple[float, float]:
    """The mean banks that turn by turn +- error in one step at speed V."""
    return math.atan((turn - error) * V / (g * T)), math.atan((turn + error) * V / (g * T))


def roll_in_steps(V, phi_b, b, tau, phi_0, T=1.0, g=9.81, phi_max=PHI_MAX):
    """The open-loop steps K after which the aimed loiter flies within phi_max from a flown
    bank phi_0 (module docstring), or None."""
    a, c, kappa = lag_constants(T, tau)
    delta = b * T
    turn = g * T * math.tan(phi_b) / V
    R = polygon_radius(V, T, turn)
    lo3, hi3 = bank_band(V, T, g, turn, turn_error(V, T, R, delta))
    width = hi3 - lo3
    if not math.isfinite(width) or hi3 + c * width / ((1 - c) * (1 - kappa)) > phi_max:
        return None
    for K in range(MAX_OPEN_LOOP):
        offset = K * delta
        if offset >= V * T or offset >= R:
            return None
        phi_f = phi_b + (phi_0 - phi_b) * a**K
        lo1, hi1 = bank_band(V, T, g, turn, offset * aim_gradient(V, T, R, offset))
        if max(abs(lo1 - c * phi_f), abs(hi1 - c * phi_f)) > (1 - c) * phi_max:
            continue
        lead = max(abs(phi_f - lo1), abs(phi_f - hi1))
        e2_turn = turn_error(V, T, R, max(offset, delta))
        if not math.isfinite(e2_turn):
            continue
        lo2, hi2 = bank_band(V, T, g, turn, e2_turn)
        e_1 = kappa * lead + max(hi1 - lo2, hi2 - lo1)
        if max(abs(lo2), abs(hi2)) + c * e_1 / (1 - c) > phi_max:
            continue
        e_2 = kappa * e_1 + max(hi2 - lo3, hi3 - lo2)
        if hi3 + c * max(e_2, width / (1 - kappa)) / (1 - c) > phi_max:
            continue
        return K
    return None


def largest_bank(b: float, tau: float, v_min=10.0, v_max=30.0, phi_max=PHI_MAX):
    """(phi_b [deg], the largest K over speeds and starts) for the largest working loiter
    bank, or None."""
    for phi_b in np.linspace(phi_max, 0.02, BANK_PROBES):
        Ks = [
            roll_in_steps(V, phi_b, b, tau, phi_0, phi_max=phi_max)
            for V in np.linspace(v_min, v_max, SPEEDS)
            for phi_0 in (-phi_max, phi_max)
        ]
        if all(k is not None for k in Ks):
            return math.degrees(phi_b), max(Ks)
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--taus", type=float, nargs="+", default=[0.25, 0.5, 1.0, 1.5, 2.0])
    ap.add_argument("--bounds", type=float, nargs="+", default=[0.25, 0.5, 1.0, 2.0, 3.0])
    args = ap.parse_args(argv)
    print("| tau_phi [s] | " + " | ".join(f"b = {b:g} m/s" for b in args.bounds) + " |")
    print("|---|" + "---|" * len(args.bounds))
    for tau in args.taus:
        cells = []
        for b in args.bounds:
            best = largest_bank(b, tau)
            cells.append("none" if best is None else f"{best[0]:.1f} deg (K <= {best[1]})")
        print(f"| {tau:g} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
