"""An independent reference of the NBO cost: plain numpy loops, no CasADi.

This is the formulation the paper solved with MATLAB's fmincon: single shooting over the
controls, the speed clip inside the simulation, the true Dijkstra path length for D. It
shares no code with the NLP builder (``nbo.py``) or the models it uses, so agreement between
the two is evidence that both implement the model of docs/model.md. Keep it free of any
CasADi import.

    s_{k+1}  = kin(s_k, a_k)  with V' = clip(V + f T, Vmin, Vmax)
    xi_{k+1} = F xi_k,  P- = F P F^T + Q
    P+ = Kalman update of P- with R(xi_{k+1}, s^j_{k+1}) for each booked sensor j
         (with a sensor that misses and a sensing-aware planner, Pd of it at the planned
         target and UAV: P- - Pd K H P-; with clutter q2 of it, the PDA information reduction)
    P+ = Kalman update of P+ with R(xi_{l_k}, s^{g_k}_{l_k})  if a message (g_k, l_k) is booked
         (sent at plan step k, booked at node k + 1 + d with weight 1 - p: P+ - (1 - p) K H P+,
         or after the horizon in the end covariance of the ECTG; the delay-unaware planner
         books it at k + 1 in full; times Pd at the sender's geometry as above)
    J  = sum_k [ sum_m Tr P+_{m,k+1} + beta alpha D_k ] + sum_m ECTG_m
    ECTG_m = w sum_{j=1}^{n_m} Tr(predicted P+_{m,H} after j steps)   (planner.ectg: own, team)

:func:`solve_single_shooting` minimises J over the controls alone as fmincon's ``sqp`` did:
``scipy.optimize.minimize(method="SLSQP")`` with forward finite-difference gradients and the
control bounds |f| <= f_max, |phi| <= phi_max as simple bounds; there are no state variables
and no constraints (the clip keeps V in [Vmin, Vmax], a missing path is priced inside J).
scipy is imported lazily: the cost itself needs only numpy and networkx.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import networkx as nx
import numpy as np


def simulate_uavs(uav_states, controls, T, g, v_min, v_max) -> np.ndarray:
    """(H+1, N, 4) states from (N, 4) initial states and (N, H, 2) controls, speed clipped."""
    n, horizon = len(uav_states), np.shape(controls)[1]
    out = np.zeros((horizon + 1, n, 4))
    out[0] = uav_states
    for j in range(n):
        p, q, v, th = (float(c) for c in uav_states[j])
        for k in range(horizon):
            f, phi = controls[j][k]
            p, q, v, th = (
                p + v * T * math.cos(th),
                q + v * T * math.sin(th),
                min(max(v + f * T, v_min), v_max),
                th + g * T * math.tan(phi) / v,
            )
            out[k + 1, j] = (p, q, v, th)
    return out


def sensor_cov(target_xy, uav_xy, h, range_frac, bearing_std) -> np.ndarray:
    """R = G(b) diag(sigma_g^2, sigma_c^2) G(b)^T, b = atan2, slant range r, and the
    ground-plane radial variance sigma_g^2 = (sigma_r |d| / r)^2 + (sigma_c h / r)^2."""
    dx, dy = target_xy[0] - uav_xy[0], target_xy[1] - uav_xy[1]
    r = math.sqrt(dx * dx + dy * dy + h * h)
    b = math.atan2(dy, dx)
    G = np.array([[math.cos(b), -math.sin(b)], [math.sin(b), math.cos(b)]])
    ground = math.hypot(dx, dy) / r
    var_g = (range_frac * r * ground) ** 2 + (bearing_std * h) ** 2
    return G @ np.diag([var_g, (bearing_std * r) ** 2]) @ G.T


def detection_prob(sc, target_xy, uav_xy) -> float:
    """The booked Pd: 1 unless the sensor misses (range, pd0 < 1, clutter) and the planner
    is sensing-aware; else pd0 (no range limit), 0 beyond R_max, pd0 within R_max - w, and
    pd0 (10 t^3 - 15 t^4 + 6 t^5), t = (R_max - rho) / w, between; rho the ground range
    regularised by 1 mm."""
    misses = sc.max_range > 0 or sc.detection_probability < 1 or sc.clutter_rate > 0
    if not (misses and sc.sensing_aware):
        return 1.0
    if sc.max_range == 0:
        return sc.detection_probability
    rho = math.sqrt((target_xy[0] - uav_xy[0]) ** 2 + (target_xy[1] - uav_xy[1]) ** 2 + 1e-6)
    t = (sc.max_range - rho) / sc.range_falloff
    if t <= 0:
        return 0.0
    if t >= 1:
        return sc.detection_probability
    return sc.detection_probability * (10 * t**3 - 15 * t**4 + 6 * t**5)


#: (a, b) of q2, fitted by tools/fit_pda_q2.py (the same numbers as nbo_casadi.sensor's)
PDA_Q2_FIT = (0.5573, 1.3816)


def booked_share(sc, P, R, target_xy, uav_xy) -> float:
    """The share of an update the plan books: Pd (:func:`detection_prob`), or with clutter
    and a sensing-aware planner the PDA information reduction q2 = Pd P_G / (1 + a n Pd^-b)
    (Pd^-b at Pd >= 1e-3), n = lambda gamma sqrt(det S) / R_max^2 the expected false alarms
    in the gate, S = H P H^T + R, gamma = -2 ln(1 - P_G)."""
    pd = detection_prob(sc, target_xy, uav_xy)
    if sc.clutter_rate == 0 or not sc.sensing_aware:
        return pd
    a, b = PDA_Q2_FIT
    S = P[0:2, 0:2] + R
    gamma = -2.0 * math.log(1.0 - sc.gate_probability)
    n = sc.clutter_rate * gamma * math.sqrt(np.linalg.det(S)) / sc.max_range**2
    return pd * sc.gate_probability / (1.0 + a * n * max(pd, 1e-3) ** (-b))


_H = np.hstack([np.eye(2), np.zeros((2, 2))])
_I4 = np.eye(4)


def kalman_cov(P, R) -> np.ndarray:
    """Textbook covariance update P - K H P with K = P H^T S^-1 (full inverse of S)."""
    K = P @ _H.T @ np.linalg.inv(_H @ P @ _H.T + R)
    return (_I4 - K @ _H) @ P


def dijkstra_length(positions, source, target, comm_range):
    """Shortest path length over links shorter than comm_range, or None if none."""
    graph = nx.Graph()
    graph.add_nodes_from(range(len(positions)))
    for a in range(len(positions)):
        for b in range(a + 1, len(positions)):
            d = math.dist(positions[a], positions[b])
            if d < comm_range:
                graph.add_edge(a, b, w=d)
    try:
        return nx.dijkstra_path_length(graph, source, target, weight="w")
    except nx.NetworkXNoPath:
        return None


def nbo_cost(
    scenario,
    agent,
    controls,
    uav_states,
    track_means,
    track_covs,
    uav_history,
    track_history,
    sense,
    beta,
    sequence,
):
    """Return (J, trace terms (M, H), comm terms (H,), ECTG terms (M,)) of the NBO cost.

    ``controls`` (N, H, 2) of all UAVs; ``uav_history`` (L, N, 2) and ``track_history``
    (L, M, 2) the positions at the L steps before the plan; ``sequence`` H entries of None or
    (g, lag): at plan step k book g's observation of step k - lag.
    """
    sc = scenario
    horizon = np.shape(controls)[1]
    L = len(uav_history)
    T = sc.T
    F = np.eye(4)
    F[0, 2] = F[1, 3] = T
    Q = sc.q_tilde * np.array(
        [
            [T**3 / 3, 0, T**2 / 2, 0],
            [0, T**3 / 3, 0, T**2 / 2],
            [T**2 / 2, 0, T, 0],
            [0, T**2 / 2, 0, T],
        ]
    )
    traj = simulate_uavs(np.asarray(uav_states, float), controls, sc.T, sc.g, sc.v_min, sc.v_max)

    def uav_xy(j, n):
        return np.asarray(uav_history[L + n][j]) if n < 0 else traj[n, j, 0:2]

    def R(t, u):
        return sensor_cov(t, u, sc.altitude, sc.range_std_frac, sc.bearing_std)

    # Dijkstra at each plan step's positions: None = no path (no benefit, no_path_cost)
    lengths = [
        None
        if sequence[k] is None
        else dijkstra_length(traj[k, :, 0:2], agent, sequence[k][0], sc.comm_range)
        for k in range(horizon)
    ]
    delay, keep = sc.booking_delay, sc.booked_share  # where and how much a message is booked
    trace_terms = np.zeros((len(track_means), horizon))
    end_means, end_covs = [], []  # nominal target mean and covariance at the horizon's end
    for m in range(len(track_means)):
        xi = [np.asarray(track_means[m], float)]
        for _ in range(horizon):
            xi.append(F @ xi[-1])

        def tgt_xy(n, m=m, xi=xi):
            return np.asarray(track_history[L + n][m]) if n < 0 else xi[n][0:2]

        P = np.asarray(track_covs[m], float)
        end_means.append(xi[horizon])

        def booked(P, sent, tgt_xy=tgt_xy):
            """P after (1 - p) of the update by the message of plan step ``sent``, if any."""
            if sequence[sent] is None or lengths[sent] is None:
                return P
            g, lag = sequence[sent]
            where = (tgt_xy(sent - lag), uav_xy(g, sent - lag))
            Rm = R(*where)
            share = keep * booked_share(sc, P, Rm, *where)  # expected over arrival, detection
            return P - share * (P - kalman_cov(P, Rm))

        for k in range(horizon):
            P = F @ P @ F.T + Q
            for j in range(len(uav_states)):
                if sense[j]:
                    where = (tgt_xy(k + 1), uav_xy(j, k + 1))
                    Rm = R(*where)
                    P = P - booked_share(sc, P, Rm, *where) * (P - kalman_cov(P, Rm))
            if k - delay >= 0:  # the message of plan step k - delay arrives at node k + 1
                P = booked(P, k - delay)
            trace_terms[m, k] = np.trace(P)
        for sent in range(max(horizon - delay, 0), horizon):  # arriving after the horizon:
            P = booked(P, sent)  # in the covariance the cost-to-go starts from
        end_covs.append(P)
    comm_terms = np.zeros(horizon)
    for k in range(horizon):
        if sequence[k] is not None:
            d = lengths[k]
            comm_terms[k] = beta * sc.alpha * (sc.no_path_cost if d is None else d)
    ectg_terms = np.zeros(len(track_means))
    if sc.ectg != "none":
        counted = [j for j in range(len(uav_states)) if sc.ectg == "team" or sense[j]]
        for m in range(len(track_means)):
            ectg_terms[m] = sc.ectg_weight * travel_cost_to_go(
                sc, end_covs[m], end_means[m][0:2], traj[horizon, counted, 0:2], F, Q
            )
    J = trace_terms.sum() + comm_terms.sum() + ectg_terms.sum()
    return float(J), trace_terms, comm_terms, ectg_terms


def travel_cost_to_go(sc, P, target_xy, uav_xys, F, Q) -> float:
    """The travel ECTG of one target, from explicit matrices: the trace of the predicted
    covariance G(j) = Tr(F^j P F^jT + sum_{i<j} F^i Q F^iT) is a cubic in j; it is
    interpolated from j = 0..3 and summed over j = 1..n with Faulhaber's polynomials, n the
    soft-minimum travel (in steps of Vmax T) of the UAVs to the target."""
    d = np.sqrt(np.sum((np.asarray(uav_xys) - target_xy) ** 2, axis=1) + 1.0)
    n_j = d / (sc.v_max * sc.T)
    n = np.sum(n_j**-8.0) ** (-1 / 8)
    values, Pj, Qj = [], np.asarray(P, float), np.zeros((4, 4))
    for _ in range(4):
        values.append(np.trace(Pj + Qj))
        Pj, Qj = F @ Pj @ F.T, F @ Qj @ F.T + Q
    c = np.polyfit(np.arange(4.0), values, 3)[::-1]  # G(j) = c0 + c1 j + c2 j^2 + c3 j^3
    sums = [n, n * (n + 1) / 2, n * (n + 1) * (2 * n + 1) / 6, (n * (n + 1) / 2) ** 2]
    return float(np.dot(c, sums))


@dataclass(frozen=True)
class ReferenceSolution:
    """Outcome of :func:`solve_single_shooting`."""

    controls: np.ndarray  # (N, H, 2)
    objective: float
    trace_terms: np.ndarray  # (M, H)
    comm_terms: np.ndarray  # (H,)
    speeds: np.ndarray  # (H+1, N) clipped speeds along the solved trajectory
    success: bool
    message: str
    iterations: int
    evaluations: int  # objective evaluations, finite differences included
    seconds: float


def solve_single_shooting(
    scenario,
    agent,
    controls0,
    uav_states,
    track_means,
    track_covs,
    uav_history,
    track_history,
    sense,
    beta,
    sequence,
    ftol: float = 1e-10,
    maxiter: int = 400,
    fd_step: float = 1.4901161193847656e-08,
) -> ReferenceSolution:
    """Minimise :func:`nbo_cost` over the (N, H, 2) controls from ``controls0`` with SLSQP.

    Gradients are forward differences with absolute step ``fd_step`` (sqrt of machine
    epsilon, fmincon's default step for |x| <= 1); scipy keeps the difference points inside
    the bounds. ``ftol`` is SLSQP's precision goal on J.
    """
    from scipy.optimize import minimize

    sc = scenario
    controls0 = np.asarray(controls0, float)
    shape = controls0.shape
    lower = np.tile([-sc.f_max, -sc.phi_max], shape[0] * shape[1])
    upper = np.tile([sc.f_max, sc.phi_max], shape[0] * shape[1])
    x0 = np.clip(controls0.ravel(), lower, upper)

    def cost(v):
        return nbo_cost(
            sc,
            agent,
            v.reshape(shape),
            uav_states,
            track_means,
            track_covs,
            uav_history,
            track_history,
            sense,
            beta,
            sequence,
        )[0]

    start = time.perf_counter()
    res = minimize(
        cost,
        x0,
        method="SLSQP",
        bounds=list(zip(lower, upper, strict=True)),
        options={"ftol": ftol, "maxiter": maxiter, "eps": fd_step},
    )
    seconds = time.perf_counter() - start
    x = np.asarray(res.x, float).reshape(shape)  # SLSQP keeps its iterates inside the bounds
    J, trace, comm, _ = nbo_cost(
        sc,
        agent,
        x,
        uav_states,
        track_means,
        track_covs,
        uav_history,
        track_history,
        sense,
        beta,
        sequence,
    )
    traj = simulate_uavs(np.asarray(uav_states, float), x, sc.T, sc.g, sc.v_min, sc.v_max)
    return ReferenceSolution(
        x,
        J,
        trace,
        comm,
        traj[:, :, 2],
        bool(res.success),
        str(res.message),
        int(res.nit),
        int(res.nfev),
        seconds,
    )


def inert_controls(cost, controls, lower, upper, delta: float = 1e-3) -> np.ndarray:
    """(N, H, 2) mask of controls that do not change ``cost`` (a function of (N, H, 2)
    controls) at all when moved by +-``delta`` inside the bounds: controls that never reach
    the objective (the last plan step's, since positions use the current V and theta) and
    accelerations whose effect the speed clip removes. An optimiser is free to leave them
    anywhere, so comparing them between solvers says nothing."""
    u = np.asarray(controls, float)
    lower, upper = np.broadcast_to(lower, u.shape), np.broadcast_to(upper, u.shape)
    base = cost(u)
    mask = np.zeros(u.shape, bool)
    for idx in np.ndindex(u.shape):
        same = True
        for step in (delta, -delta):
            v = u.copy()
            v[idx] = min(max(u[idx] + step, lower[idx]), upper[idx])
            if v[idx] != u[idx] and cost(v) != base:
                same = False
                break
        mask[idx] = same
    return mask
