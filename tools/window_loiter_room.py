"""The loiter for gusts and the autopilot's lags together, checked to a number (docs/model.md,
11, "the windowed centre loiter"): the windowed centre loiter of nbo_casadi/centre_loiter.py,
for each bank lag, speed lag and gust bound the loiter bank and window the protocol picks
(``centre_loiter.window_loiter``: the steepest bank, then the shortest window, that pass at
every sampled speed), and its disk radius at 10, 20 and 30 m/s.

    python tools/window_loiter_room.py                        # tau 0-2 s x b 0.5-6 m/s
    python tools/window_loiter_room.py --taus 0.4 --bounds 1 6
    python tools/window_loiter_room.py --taus 1 --speed-taus 0 1 2 --bounds 1 2

The centre. A UAV at (p, theta) flying the polygon of turn Delta = g T tan(phi_b) / V and
circle rho = V T / (2 sin(Delta / 2)) about c = p + rho e(theta + sigma (pi/2 - Delta/2))
keeps c fixed step after step, and a gust g_k moves it by exactly g_k; a step that turns by
Delta + eps instead moves c by rho (e(psi + sigma eps) - e(psi)), psi = theta' + sigma(pi/2 -
Delta/2): a turn modulation steers the centre. Heading, bank and speed do not depend on the
position, so over any stretch flown open loop the centre is its gust-free rollout plus the
sum of the stretch's gusts, exactly.

The windows. Every m steps the UAV, knowing its state, picks the turn modulation eps_j =
w_j (alpha cos(j Delta) + beta sin(j Delta)), w_j = sin^2(pi (j + 1/2) / m), j = 0..m-1,
whose gust-free rollout ends with the centre on the committed c* (two equations in alpha,
beta, solved by Newton), and flies it open loop through the lag by inverting it (phi =
(phibar - c phi_f) / (1 - c), lag_gust_room.py). So each window ends with the centre within
m b T of c*, whatever the gusts, and inside a window the centre is within |z_0 + D_j| + j b T
of c* (z_0 the window's start offset, D_j its gust-free centre path). Every position is within
rho of its centre and every straight step within rho + b T of it, so the flight stays in the
disk (c*, rho + max_j (|z_0 + D_j| + j b T) + b T). The commit: from any flown bank the UAV
first rolls to phi_b through the lag (command clipped to phi_max) for K steps, its disk's
centre the gust-free roll-in's centre; the first window starts within K b T.

What is checked, for each tau and b: at 11 speeds in [10, 30] m/s, start offsets |z_0| <= m b T
in 16 directions and 4 sizes, the flown bank at a window's start off phi_b by the lag's
carried error either way or not at all, and both full banks at commit: the Newton solve meets c*
to 1e-9 m and every command is within phi_max, and a flown-bank error at a window's start
(the carried one, and none) leaves one no larger at its end. The table gives, for the
loiter bank and window the protocol picks, the disk radius at 10, 20 and 30 m/s. With a
speed lag (``--speed-taus``) the roll-in also waits for the speed to settle on its
reference, from either end of the speed band in the checks, and each window's rollout
carries the lag.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nbo_casadi.centre_loiter import _window_loiter  # noqa: E402

PHI_MAX = math.radians(45.0)
T, G, V_MIN, V_MAX = 1.0, 9.81, 10.0, 30.0  # the shipped UAVs


def best(tau: float, b: float, tau_v: float = 0.0):
    """(phi_b [deg], m, disk radius at 10, 20, 30 m/s) of the protocol's loiter, or None."""
    out = _window_loiter(T, G, PHI_MAX, V_MIN, V_MAX, tau, b, tau_v)
    if out is None:
        return None
    phi_b, m, radii, _, speeds = out
    at = dict(zip(speeds, radii, strict=True))
    return math.degrees(phi_b), m, (at[10.0], at[20.0], at[30.0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--taus", type=float, nargs="+", default=[0.0, 0.4, 1.0, 2.0])
    ap.add_argument("--bounds", type=float, nargs="+", default=[0.5, 1.0, 3.0, 6.0])
    ap.add_argument("--speed-taus", type=float, nargs="+", default=[0.0])
    args = ap.parse_args(argv)
    print(
        "| tau_phi [s] | tau_V [s] | b [m/s] | loiter bank | window m "
        "| disk at 10 / 20 / 30 m/s [m] |"
    )
    print("|---|---|---|---|---|---|")
    for tau in args.taus:
        for tau_v in args.speed_taus:
            for b in args.bounds:
                out = best(tau, b, tau_v)
                if out is None:
                    print(f"| {tau:g} | {tau_v:g} | {b:g} | none | | |", flush=True)
                else:
                    phi, m, r = out
                    radii = " / ".join(f"{x:.0f}" for x in r)
                    print(
                        f"| {tau:g} | {tau_v:g} | {b:g} | {phi:.0f} deg | {m} | {radii} |",
                        flush=True,
                    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
