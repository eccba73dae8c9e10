"""The backup loiter under bounded gusts with the autopilot's lags: the windowed centre loiter
(docs/model.md, 11, "The windowed centre loiter").

The centre. A UAV at (p, theta) on the polygon of turn Delta = g T tan(phi_b) / V and circle
rho = V T / (2 sin(Delta / 2)) keeps its centre c = p + rho e(theta + pi/2 - Delta/2) (left
loiter; a right one is its mirror image) fixed step after step, and a gust g_k moves it by
exactly g_k; a step that turns by Delta + eps moves it by rho (e(psi + eps) - e(psi)). Heading,
bank and speed do not depend on the position, so over any stretch flown open loop the
centre is its gust-free rollout plus the sum of the stretch's gusts, exactly.

The windows. Every m steps the UAV picks, from its state, the turn modulation

    eps_j = w_j (alpha cos(j Delta) + beta sin(j Delta)),  w_j = sin^2(pi (j + 1/2) / m)

whose gust-free rollout ends with the centre on the committed c* (:func:`solve`, Newton on
alpha and beta), and flies it through the bank lag by inverting it: the command phi = (phibar
- c phi_f) / (1 - c) flies the wanted mean bank phibar = atan((Delta + eps) V / (g T))
exactly (c = (tau / T)(1 - exp(-T / tau)), :func:`nbo_casadi.kinematics.lagged_bank`). Each
window ends with the centre within m b T of c*; within one the centre is within |z_0 + D_j|
+ j b T of it (z_0 its start offset, D_j its gust-free centre path), every position within
rho of its centre and every straight step within rho + b T.

The commit. From any flown bank the UAV first rolls to phi_b through the lag, the command
clipped to phi_max, until its flown bank is within the roll-in tolerance of phi_b
(:func:`roll_in`): the least carried bank error over the speeds, so every window starts
with a bank error the checks cover. The disk's centre is the gust-free roll-in's last
centre.

:func:`disk_radius` checks a loiter bank and window at one speed over start offsets in 16
directions and 4 sizes, the carried bank error either way and both full banks at commit,
and returns the radius of the disk that holds the whole flight; :func:`window_loiter` picks,
for a scenario's limits, the steepest loiter bank of BANKS_DEG and then the shortest window
of WINDOWS that pass at every sampled speed. With a speed lag the backup holds its speed
reference: the roll-in also waits for the speed to settle on it (from either end of the
speed band, in the checks), and a window's rollout carries the lag. The protocol's backup
(:mod:`nbo_casadi.backup`) flies it by :func:`loiter_command` and holds each UAV to
:func:`loiter_disk`.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .backend import column
from .kinematics import lag_coefficient, lagged_bank, lagged_speed, uav_step
from .loiter import LoiterError, polygon_radius

SPEED_SAMPLES = 11  # speeds in [Vmin, Vmax] at which a loiter is checked
DIRECTIONS = 16  # start offsets checked per size
SIZES = (0.25, 0.5, 0.75, 1.0)  # start offsets checked, as shares of m b T
BANKS_DEG = (10.0, 15.0, 20.0, 25.0, 30.0, 35.0)  # loiter banks tried
WINDOWS = (4, 6, 8, 10, 12, 16)  # window lengths tried
SOLVE_TOL = 1e-9  # m: how close a window's gust-free centre must end to c*
MAX_ROLL_IN = 40  # steps of roll-in tried before a commit is given up
ROLL_TOL = 1e-3  # rad: the roll-in ends with the flown bank this close to phi_b
SPEED_TOL = 1e-6  # m/s: and with a speed lag, the speed this close to its reference
NEWTON_STEPS = 30


def _speed_after(V, speed):
    """The speed after a step of the backup (f = 0) under ``speed`` = (reference, tau_V,
    Vmin, Vmax, T), or V without a speed lag (None)."""
    if speed is None:
        return V
    ref, tau_v, v_min, v_max, T = speed
    return lagged_speed(V, ref, 0.0, T, tau_v, v_min, v_max)[0]


def lag_share(T: float, tau: float) -> float:
    """c = (tau / T)(1 - a): the share of the step's start bank in its mean flown bank."""
    return (tau / T) * (1.0 - lag_coefficient(T, tau)) if tau > 0 else 0.0


def _offset(turn: float) -> float:
    return math.pi / 2 - turn / 2


def centre(state, phi_b: float, T: float, g: float) -> np.ndarray:
    """The left loiter polygon's centre of ``state`` (p, q, V, theta) at bank phi_b."""
    V, theta = float(state[2]), float(state[3])
    turn = g * T * math.tan(phi_b) / V
    rho = polygon_radius(V, T, turn)
    off = _offset(turn)
    return np.array(
        [state[0] + rho * math.cos(theta + off), state[1] + rho * math.sin(theta + off)]
    )


def window(V, phi_b, m, T, g, tau, phi_f0, alpha, beta, speed=None):
    """The gust-free flight of one window from (0, 0) heading 0 (left loiter) at speed V:
    (the centre path D_j, j = 0..m, relative to the start centre, (m + 1, n, 2); the
    commands (m, n); the flown bank at its end (n,)), vectorised over alpha, beta (n,).
    ``speed``: (reference, tau_V, Vmin, Vmax, T) with a speed lag (the speed then moves
    toward its reference; the centre and the loiter's turn follow it)."""
    c = lag_share(T, tau)
    turn0 = g * T * math.tan(phi_b) / V
    n = np.broadcast(alpha, beta).shape
    s = np.zeros((4,) + n)
    s[2] = V
    phi_f = np.full(n, phi_f0, float)

    def centre_of(s, V):
        turn = g * T * math.tan(phi_b) / V
        rho, off = polygon_radius(V, T, turn), _offset(turn)
        return np.stack([s[0] + rho * np.cos(s[3] + off), s[1] + rho * np.sin(s[3] + off)], -1)

    centres, commands = [centre_of(s, V)], []
    for j in range(m):
        w = math.sin(math.pi * (j + 0.5) / m) ** 2
        eps = w * (alpha * math.cos(j * turn0) + beta * math.sin(j * turn0))
        wanted = np.arctan((g * T * math.tan(phi_b) / V + eps) * V / (g * T))
        phi = (wanted - c * phi_f) / (1.0 - c)
        commands.append(phi)
        mean_bank, phi_f = lagged_bank(phi, phi_f, T, tau)
        s = uav_step(s, np.stack([np.zeros(n), mean_bank]), T, g)
        V = _speed_after(V, speed)
        s[2] = V
        centres.append(centre_of(s, V))
    return np.stack(centres) - centres[0], np.stack(commands), phi_f


def solve(V, phi_b, m, T, g, tau, phi_f0, z0, speed=None):
    """(alpha, beta) (n, 2) of the windows that end with the centre on c* from start offsets
    z0 (n, 2) (in the window's frame), by Newton with a finite-difference Jacobian; and the
    largest residual [m]. ``speed``: as in :func:`window`."""
    x = np.zeros((len(z0), 2))
    h = 1e-6
    for step in range(NEWTON_STEPS):
        D, _, _ = window(V, phi_b, m, T, g, tau, phi_f0, x[:, 0], x[:, 1], speed)
        r = z0 + D[-1]
        if np.max(np.linalg.norm(r, axis=1)) < SOLVE_TOL:
            break
        if step % 4 == 0:  # the Jacobian, renewed every fourth step (the map is near-linear)
            Da, _, _ = window(V, phi_b, m, T, g, tau, phi_f0, x[:, 0] + h, x[:, 1], speed)
            Db, _, _ = window(V, phi_b, m, T, g, tau, phi_f0, x[:, 0], x[:, 1] + h, speed)
            J = np.stack([(Da[-1] - D[-1]) / h, (Db[-1] - D[-1]) / h], -1)
        x = x - np.linalg.solve(J, r[..., None])[..., 0]
    D, _, _ = window(V, phi_b, m, T, g, tau, phi_f0, x[:, 0], x[:, 1], speed)
    return x, float(np.max(np.linalg.norm(z0 + D[-1], axis=1)))


@functools.lru_cache(maxsize=1024)  # the commit's first windows repeat across starts
def check_windows(V, phi_b, m, T, g, tau, b, phi_max, carried, reach=None):
    """Over the start offsets up to ``reach`` b T (default m b T: a window's own gusts) and
    the flown-bank errors 0 and +-``carried``: (the largest centre excursion max_j |z_0 +
    D_j| + j b T [m], the largest |phi_f - phi_b| at a window's end), or None when a solve
    misses c* or a command exceeds phi_max."""
    delta = b * T
    reach = m if reach is None else reach
    angles = np.linspace(0.0, 2 * math.pi, DIRECTIONS, endpoint=False)
    z0 = np.array(
        [
            [s * reach * delta * math.cos(t), s * reach * delta * math.sin(t)]
            for s in SIZES
            for t in angles
        ]
    )
    worst, end_error = 0.0, 0.0
    for e in (-carried, 0.0, carried):
        x, residual = solve(V, phi_b, m, T, g, tau, phi_b + e, z0)
        if not residual < SOLVE_TOL:
            return None
        D, phi, phi_f = window(V, phi_b, m, T, g, tau, phi_b + e, x[:, 0], x[:, 1])
        if np.max(np.abs(phi)) > phi_max:
            return None
        steps = np.arange(m + 1)[:, None] * delta
        worst = max(worst, float(np.max(np.linalg.norm(z0[None] + D, axis=-1) + steps)))
        end_error = max(end_error, float(np.max(np.abs(phi_f - phi_b))))
    return worst, end_error


def roll_command(phi_b, bank, T, tau, phi_max) -> float:
    """The roll-in's command: the inverted lag toward phi_b, clipped to phi_max."""
    c = lag_share(T, tau)
    return min(phi_max, max(-phi_max, (phi_b - c * bank) / (1.0 - c)))


def rolled_in(bank, phi_b, tol, V, speed) -> bool:
    """Whether a roll-in has ended: the flown bank within ``tol`` of phi_b and, with a speed
    lag (``speed`` as in :func:`window`), the speed V within SPEED_TOL of its reference."""
    return abs(bank - phi_b) <= tol and (speed is None or abs(V - speed[0]) <= SPEED_TOL)


def roll_in(state, bank, phi_b, T, g, tau, phi_max, carried, b=0.0, speed=None):
    """(K, the gust-free roll-in's last centre, the farthest roll-in position from it plus
    k b T at step k [m]) from ``state`` with flown ``bank`` (left loiter), K the first step
    with |phi_f - phi_b| <= carried (and, with a speed lag, the speed within SPEED_TOL of
    its reference); None if that takes more than MAX_ROLL_IN steps. ``speed``: as in
    :func:`window`."""
    s, path = np.array(state, float), []
    for K in range(MAX_ROLL_IN + 1):
        path.append(s[0:2])
        if rolled_in(bank, phi_b, carried, s[2], speed):
            c = centre(s, phi_b, T, g)
            far = max(float(np.hypot(*(q - c))) + k * b * T for k, q in enumerate(path))
            return K, c, far
        phi = roll_command(phi_b, bank, T, tau, phi_max)
        mean_bank, bank = lagged_bank(phi, bank, T, tau)
        V = s[2]
        s = uav_step(s, np.array([0.0, mean_bank]), T, g)
        s[2] = _speed_after(V, speed)
    return None


@functools.lru_cache(maxsize=256)  # asked again by disk_radius
def carried_error(V, phi_b, m, T, g, tau, b, phi_max):
    """(the largest centre excursion of a window [m], the lag's carried bank error [rad]: a
    start error up to it leaves one no larger at the window's end, at least ROLL_TOL), or
    None (module docstring)."""
    carried = ROLL_TOL
    for _ in range(20):
        out = check_windows(V, phi_b, m, T, g, tau, b, phi_max, carried)
        if out is None:
            return None
        worst, end_error = out
        if end_error <= carried:
            return worst, carried
        carried = 1.1 * end_error + 1e-6
    return None


def disk_radius(V, phi_b, m, T, g, tau, b, phi_max, roll_tol=None, speeds=None):
    """(the disk radius [m] that holds the loiter's whole flight at speed V, the lag's
    carried bank error [rad]), or None (module docstring). ``roll_tol``: the bank error at
    which the roll-in ends (default: the carried error at V; it must not exceed it).
    ``speeds``: (tau_V, Vmin, Vmax) with a speed lag: the roll-in then starts from either
    end of the speed band toward V, the loiter's reference."""
    out = carried_error(V, phi_b, m, T, g, tau, b, phi_max)
    if out is None:
        return None
    worst, carried = out
    roll_tol = carried if roll_tol is None else min(roll_tol, carried)
    rho = polygon_radius(V, T, g * T * math.tan(phi_b) / V)
    radius = rho + worst + b * T
    starts = [(bank, V, None) for bank in (-phi_max, phi_max)]
    if speeds is not None:
        tau_v, v_min, v_max = speeds
        lagged = (V, tau_v, v_min, v_max, T)
        starts = [(bank, v0, lagged) for bank in (-phi_max, phi_max) for v0 in (v_min, v_max)]
    for bank, v0, speed in starts:
        r = roll_in([0.0, 0.0, v0, 0.0], bank, phi_b, T, g, tau, phi_max, roll_tol, b, speed)
        if r is None:
            return None
        K, _, far = r
        if K > m:  # the first window starts up to K b T out, farther than the steady ones
            first = check_windows(V, phi_b, m, T, g, tau, b, phi_max, carried, reach=K)
            if first is None:
                return None
            radius = max(radius, rho + first[0] + b * T)
            if first[1] > carried:  # it may leave a larger bank error: the windows after it
                after = check_windows(V, phi_b, m, T, g, tau, b, phi_max, first[1])
                if after is None or after[1] > first[1]:
                    return None
                radius = max(radius, rho + after[0] + b * T)
        radius = max(radius, far + b * T)
    return radius, carried


@functools.lru_cache(maxsize=32)
def _window_loiter(T, g, phi_max, v_min, v_max, tau, b, tau_v=0.0):
    lag = (tau_v, v_min, v_max) if tau_v > 0 else None
    speeds = [float(V) for V in np.linspace(v_min, v_max, SPEED_SAMPLES)]
    order = [len(speeds) - 1, 0, *range(1, len(speeds) - 1)]  # the ends fail first
    for phi_deg in sorted(BANKS_DEG, reverse=True):  # the steepest bank, the shortest window
        phi_b = math.radians(phi_deg)
        if phi_b >= phi_max:
            continue
        for m in WINDOWS:
            carried = {}
            for i in order:
                out = carried_error(speeds[i], phi_b, m, T, g, tau, b, phi_max)
                if out is None:
                    break
                carried[i] = out[1]
            else:
                roll_tol = min(carried.values())  # one roll-in end for every speed
                radii = []
                for i in order:
                    out = disk_radius(speeds[i], phi_b, m, T, g, tau, b, phi_max, roll_tol, lag)
                    if out is None:
                        break
                    radii.append((i, out[0]))
                else:
                    radii = tuple(r for _, r in sorted(radii))
                    return phi_b, m, radii, roll_tol, tuple(speeds)
    return None


def window_loiter(scenario):
    """(phi_b, m, radius per sampled speed, the roll-in's end bank error, the speeds) of the
    scenario's windowed loiter (module docstring). Raises
    :class:`~nbo_casadi.loiter.LoiterError` when no bank and window of those tried pass."""
    sc = scenario
    out = _window_loiter(
        sc.T,
        sc.g,
        sc.phi_max,
        sc.v_min,
        sc.v_max,
        sc.bank_time_constant,
        sc.gust_bound,
        sc.speed_time_constant,
    )
    if out is None:
        raise LoiterError(
            f"a gust bound of {sc.gust_bound:g} m/s with a bank lag of "
            f"{sc.bank_time_constant:g} s and a speed lag of {sc.speed_time_constant:g} s "
            "cannot be rejected by the windowed loiter with speeds "
            f"[{sc.v_min:g}, {sc.v_max:g}] m/s, bank {math.degrees(sc.phi_max):g} deg and "
            f"T = {sc.T:g} s (docs/model.md, 11)"
        )
    return out


# ----- the backup of the separation protocol (nbo_casadi.backup) ----------------------------
def plan_pad(scenario) -> float:
    """The windowed loiter's largest room beyond its circle over the sampled speeds [m]: what
    the plans' rows add to the circle (the protocol holds each UAV to its own disk,
    :func:`loiter_disk`)."""
    phi_b, _, radii, _, speeds = window_loiter(scenario)
    sc = scenario
    return max(
        r - polygon_radius(V, sc.T, sc.g * sc.T * math.tan(phi_b) / V)
        for V, r in zip(speeds, radii, strict=True)
    )


def _mirrored(state, side: int) -> np.ndarray:
    """A right (side -1) loiter's state in the mirror image where it loiters left."""
    s = np.array(state, float)
    if side < 0:
        s[1], s[3] = -s[1], -s[3]
    return s


def _mirror_point(point, side: int) -> np.ndarray:
    """A point in (or back from) that mirror image."""
    p = np.array(np.ravel(point), float)
    if side < 0:
        p[1] = -p[1]
    return p


def _speed_lag(scenario, ref: float):
    """The windowed loiter's speed-lag argument toward ``ref`` (None without a speed lag)."""
    sc = scenario
    if sc.speed_time_constant <= 0:
        return None
    return (float(ref), sc.speed_time_constant, sc.v_min, sc.v_max, sc.T)


def loiter_disk(state, side: int, scenario, bank: float, speed_ref: float | None = None):
    """(c, r): the disk holding the whole windowed-loiter flight of a UAV at ``state``
    (p, q, V, theta) loitering to ``side`` with flown ``bank``: centred on the gust-free
    roll-in's last centre, its radius the loiter's at the speed it settles on (the larger of
    the two sampled speeds around it) or the roll-in's farthest position plus b T, plus
    1e-6 m. ``speed_ref``: the autopilot's speed reference (None: the state's speed)."""
    sc = scenario
    ref = float(state[2]) if speed_ref is None else float(speed_ref)
    phi_b, _, radii, roll_tol, speeds = window_loiter(sc)
    out = roll_in(
        _mirrored(state, side),
        side * bank,
        phi_b,
        sc.T,
        sc.g,
        sc.bank_time_constant,
        sc.phi_max,
        roll_tol,
        sc.gust_bound,
        _speed_lag(sc, ref),
    )
    if out is None:
        raise ValueError("the windowed loiter's roll-in did not reach its bank")
    _, c, far = out
    hi = min(int(np.searchsorted(speeds, ref)), len(speeds) - 1)
    lo = max(hi - 1, 0)
    radius = max(radii[lo], radii[hi], far + sc.gust_bound * sc.T)
    return column(*_mirror_point(c, side)), radius + 1e-6


def loiter_command(
    side: int, scenario, state, disk, bank: float, program, speed_ref: float | None = None
):
    """(the control, the program after it) of a UAV flying its windowed loiter about the
    committed ``disk``'s centre from ``state`` with flown ``bank``. ``program``: the rest
    of the window it is in (a tuple of bank commands, left-loiter frame, and how many it
    has flown), or None before its first window. The roll-in's command until the flown bank
    is within the roll-in tolerance of phi_b (and, with a speed lag, the speed within
    SPEED_TOL of ``speed_ref``), then windows back to back, each solved from the state at
    its start."""
    sc = scenario
    phi_b, m, _, roll_tol, _ = window_loiter(sc)
    tau = sc.bank_time_constant
    if program is not None and program[1] < len(program[0]):
        commands, j = program
        return np.array([0.0, side * commands[j]]), (commands, j + 1)
    s, b = _mirrored(state, side), side * float(bank)
    speed = _speed_lag(sc, s[2] if speed_ref is None else speed_ref)
    if program is None and not rolled_in(b, phi_b, roll_tol, s[2], speed):  # the roll-in
        phi = roll_command(phi_b, b, sc.T, tau, sc.phi_max)
        return np.array([0.0, side * phi]), None
    theta = s[3]
    rot = np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
    z0 = rot @ (centre(s, phi_b, sc.T, sc.g) - _mirror_point(disk[0], side))
    x, _ = solve(s[2], phi_b, m, sc.T, sc.g, tau, b, z0[None], speed)
    _, phis, _ = window(s[2], phi_b, m, sc.T, sc.g, tau, b, x[:, 0], x[:, 1], speed)
    commands = tuple(float(np.clip(p, -sc.phi_max, sc.phi_max)) for p in phis[:, 0])
    return np.array([0.0, side * commands[0]]), (commands, 1)
