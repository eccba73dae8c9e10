"""A loiter for gusts and a bank lag together, checked to a number (docs/model.md, 11, "Why
lags and gusts together are not covered yet"): the windowed centre loiter. Not part of the
protocol: the analysis behind the design the guarantee would take.

    python tools/window_loiter_room.py                        # tau 0-2 s x b 0.5-6 m/s
    python tools/window_loiter_room.py --taus 0.4 --bounds 1 6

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
loiter bank and window that pass with the smallest disk at 20 m/s, the disk radius at 10,
20 and 30 m/s. Speed lags are not in it (the speed is the settled one).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nbo_casadi.loiter import polygon_radius  # noqa: E402

PHI_MAX = math.radians(45.0)
T, G = 1.0, 9.81
SPEEDS = np.linspace(10.0, 30.0, 11)
DIRECTIONS = 16
SIZES = (0.25, 0.5, 0.75, 1.0)
BANKS_DEG = (10.0, 15.0, 20.0, 25.0, 30.0, 35.0)
WINDOWS = (4, 6, 8, 10, 12, 16)
SOLVE_TOL = 1e-9  # m: how close the window's gust-free centre must end to c*
MAX_ROLL_IN = 40


def lag(tau: float) -> tuple[float, float]:
    """(a, c): the flown bank's decay over a step and the share of the old bank in the step's
    mean, a = exp(-T / tau), c = (tau / T)(1 - a); (0, 0) without a lag."""
    if tau <= 0:
        return 0.0, 0.0
    a = math.exp(-T / tau)
    return a, (tau / T) * (1.0 - a)


def window(V, phi_b, m, tau, phi_f0, alpha, beta):
    """The gust-free flight of one window from heading 0 (left loiter): (centre path D_j,
    j = 0..m, relative to the start centre, (m + 1, n, 2); the commands (m, n); the flown
    bank at the end (n,)), vectorised over alpha, beta (n,)."""
    a, c = lag(tau)
    turn = G * T * math.tan(phi_b) / V
    rho = polygon_radius(V, T, turn)
    off = math.pi / 2 - turn / 2
    n = np.broadcast(alpha, beta).shape
    theta, phi_f = np.zeros(n), np.full(n, phi_f0, float)
    p = np.zeros(n + (2,))
    centres = [rho * np.stack([np.cos(theta + off), np.sin(theta + off)], -1)]
    commands = []
    for j in range(m):
        w = math.sin(math.pi * (j + 0.5) / m) ** 2
        eps = w * (alpha * math.cos(j * turn) + beta * math.sin(j * turn))
        phibar = np.arctan((turn + eps) * V / (G * T))
        phi = (phibar - c * phi_f) / (1.0 - c)
        commands.append(phi)
        phi_f = phi + (phi_f - phi) * a
        p = p + V * T * np.stack([np.cos(theta), np.sin(theta)], -1)
        theta = theta + turn + eps
        centres.append(p + rho * np.stack([np.cos(theta + off), np.sin(theta + off)], -1))
    D = np.stack(centres) - centres[0]
    return D, np.stack(commands), phi_f


def solve(V, phi_b, m, tau, phi_f0, z0):
    """(alpha, beta) (n,) whose window ends with the centre on c* from start offsets z0 (n,
    2), by Newton with a finite-difference Jacobian; and the residual [m]."""
    n = len(z0)
    x = np.zeros((n, 2))
    h = 1e-6
    for _ in range(30):
        D, _, _ = window(V, phi_b, m, tau, phi_f0, x[:, 0], x[:, 1])
        r = z0 + D[-1]
        if np.max(np.linalg.norm(r, axis=1)) < SOLVE_TOL:
            break
        Da, _, _ = window(V, phi_b, m, tau, phi_f0, x[:, 0] + h, x[:, 1])
        Db, _, _ = window(V, phi_b, m, tau, phi_f0, x[:, 0], x[:, 1] + h)
        J = np.stack([(Da[-1] - D[-1]) / h, (Db[-1] - D[-1]) / h], -1)  # (n, 2, 2)
        x = x - np.linalg.solve(J, r[..., None])[..., 0]
    D, _, _ = window(V, phi_b, m, tau, phi_f0, x[:, 0], x[:, 1])
    return x, float(np.max(np.linalg.norm(z0 + D[-1], axis=1)))


def check_windows(V, phi_b, m, tau, b, carried: float):
    """Over the start offsets and flown-bank errors up to ``carried``: (the largest centre
    excursion max_j |z_0 + D_j| + j b T [m], the largest |phi_f - phi_b| at a window's end),
    or None when a solve misses c* or a command exceeds phi_max."""
    delta = b * T
    Z0 = m * delta
    angles = np.linspace(0.0, 2 * math.pi, DIRECTIONS, endpoint=False)
    z0 = np.array([[s * Z0 * math.cos(t), s * Z0 * math.sin(t)] for s in SIZES for t in angles])
    worst, end_error = 0.0, 0.0
    for e in (-carried, 0.0, carried):
        x, residual = solve(V, phi_b, m, tau, phi_b + e, z0)
        if not residual < SOLVE_TOL:
            return None
        D, phi, phi_f = window(V, phi_b, m, tau, phi_b + e, x[:, 0], x[:, 1])
        if np.max(np.abs(phi)) > PHI_MAX:
            return None
        steps = np.arange(m + 1)[:, None] * delta
        worst = max(worst, float(np.max(np.linalg.norm(z0[None] + D, axis=-1) + steps)))
        end_error = max(end_error, float(np.max(np.abs(phi_f - phi_b))))
    return worst, end_error


def roll_in(V, phi_b, tau, b, carried: float, phi_0: float):
    """From flown bank phi_0 at commit: (K, the roll-in's farthest distance from its final
    centre plus its gusts [m]) for the first K with |phi_f - phi_b| <= carried, commanding
    the inverted lag clipped to phi_max; None if it takes more than MAX_ROLL_IN steps."""
    a, c = lag(tau)
    turn = G * T * math.tan(phi_b) / V
    rho = polygon_radius(V, T, turn)
    off = math.pi / 2 - turn / 2
    theta, phi_f, p = 0.0, phi_0, np.zeros(2)
    path = [p.copy()]
    for K in range(MAX_ROLL_IN + 1):
        if abs(phi_f - phi_b) <= carried:
            centre = p + rho * np.array([math.cos(theta + off), math.sin(theta + off)])
            far = max(np.linalg.norm(q - centre) + k * b * T for k, q in enumerate(path))
            return K, float(far)
        phi = min(PHI_MAX, max(-PHI_MAX, (phi_b - c * phi_f) / (1.0 - c)))
        phibar = phi + (phi_f - phi) * c
        phi_f = phi + (phi_f - phi) * a
        p = p + V * T * np.array([math.cos(theta), math.sin(theta)])
        theta += G * T * math.tan(phibar) / V
        path.append(p.copy())
    return None


def disk(V, phi_b, m, tau, b):
    """The loiter's disk radius at speed V [m] (module docstring), or None."""
    carried = 0.0
    for _ in range(20):  # the lag's carried error at a window's start: a bound it keeps
        out = check_windows(V, phi_b, m, tau, b, carried)
        if out is None:
            return None
        worst, end_error = out
        if end_error <= carried:
            break
        carried = 1.1 * end_error + 1e-6
    else:
        return None
    turn = G * T * math.tan(phi_b) / V
    rho = polygon_radius(V, T, turn)
    radius = rho + worst + b * T
    for phi_0 in (-PHI_MAX, PHI_MAX):
        r = roll_in(V, phi_b, tau, b, max(carried, 1e-3), phi_0)
        if r is None:
            return None
        K, far = r
        if K > m:  # the first window starts farther out than the steady ones: checked too
            first = check_windows(V, phi_b, K, tau, b, carried)
            if first is None:
                return None
            radius = max(radius, rho + first[0] + b * T)
        radius = max(radius, far + b * T)
    return radius


def best(tau: float, b: float):
    """(phi_b [deg], m, disk radius at 10, 20, 30 m/s) of the passing loiter with the
    smallest disk at 20 m/s, or None."""
    found = None
    for phi_deg in BANKS_DEG:
        for m in WINDOWS:
            radii = [disk(V, math.radians(phi_deg), m, tau, b) for V in SPEEDS]
            if any(r is None for r in radii):
                continue
            at = {float(V): r for V, r in zip(SPEEDS, radii, strict=True)}
            if found is None or at[20.0] < found[2][1]:
                found = (phi_deg, m, (at[10.0], at[20.0], at[30.0]))
    return found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--taus", type=float, nargs="+", default=[0.0, 0.4, 1.0, 2.0])
    ap.add_argument("--bounds", type=float, nargs="+", default=[0.5, 1.0, 3.0, 6.0])
    args = ap.parse_args(argv)
    print("| tau_phi [s] | b [m/s] | loiter bank | window m | disk at 10 / 20 / 30 m/s [m] |")
    print("|---|---|---|---|---|")
    for tau in args.taus:
        for b in args.bounds:
            out = best(tau, b)
            if out is None:
                print(f"| {tau:g} | {b:g} | none | | |")
            else:
                phi, m, r = out
                radii = " / ".join(f"{x:.0f}" for x in r)
                print(f"| {tau:g} | {b:g} | {phi:g} deg | {m} | {radii} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
