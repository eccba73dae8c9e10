"""Metrics of one run (docs/model.md, 13).

- average target-location error: per step, the squared distance between each target's true
  position and each agent's estimate of it, averaged over agents and targets; then the mean
  over the run's steps;
- average communication cost: per step, the sum over sending agents of the path cost alpha D
  of the message sent; then the mean over the run's steps;
- mean target-to-nearest-UAV distance: per step, the mean over targets of the horizontal
  distance from the target's true position to the nearest UAV; then the mean over the run's
  steps (how well the team covers the targets);
- GOSPA and OSPA (order p, cut-off c: ``metrics.ospa_order`` 2, ``metrics.ospa_cutoff``
  100 m) between each agent's estimated target positions and the true ones, per step the
  mean over agents, then the mean over the run's steps (:func:`gospa`, :func:`ospa`);
- mean position-covariance trace: per step, the mean over agents and targets of
  Tr P[0:2, 0:2] of the agent's track [m^2], then the mean over the run's steps;
- time per decision: wall time of one agent's plan (all comm candidates included), its
  median and p95 over the run, and over the steps after the first (``_warm``: the first
  step's decisions build or load the NLPs);
- minimum UAV distance: min over the run's steps and UAV pairs of the simulated distance
  |p_a - p_b| (``min_uav_distance``), and the same along the straight flight between steps
  (``min_uav_distance_between_steps``, <= the former; in a flown world along the FDM's
  ticks, straight between them); with a minimum separation, the steps
  that come closer than it, at the step or on the way to the next (``separation_violations``),
  and the decisions whose chosen plan fell short of it (``planned_separation_violations``);
  whether the start was recoverable (``recoverable_start``: every pair certified, docs/model.md,
  11; None with no separation), the steps with an uncertified pair (``uncertified_steps``) and
  the decisions that flew their backup circle instead of the plan (``backup_decisions``) or
  a blend between the two (``blended_decisions``);
- in a flown world with a minimum separation (docs/model.md, 16): ``max_flown_excess`` and
  ``max_flown_shift``, the largest departures of the flight from the protocol's model, and
  ``steps_beyond_model``, the steps in which some UAV departed more than the scenario's
  ``planner.disk_excess`` or ``planner.centre_shift``;
- with sensing on (docs/model.md, 4a): ``track_swaps``, per agent and step the tracks whose
  assigned truth (the least-squared-distance assignment of tracks to targets) changed since
  the step before, summed; ``missed_detections`` and ``false_alarms`` over all scans.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def location_error(truth: np.ndarray, estimates: np.ndarray) -> float:
    """Mean over agents a and targets m of |pos_m - est_{a,m}|^2; truth (M, 4), est (A, M, 4)."""
    d = np.asarray(estimates)[:, :, 0:2] - np.asarray(truth)[None, :, 0:2]
    return float(np.mean(np.sum(d * d, axis=-1)))


def nearest_uav_distance(truth: np.ndarray, uav_states: np.ndarray) -> float:
    """Mean over targets m of min_j |pos_m - p_j|; truth (M, 4), uav_states (N, 4)."""
    d = np.asarray(truth)[:, None, 0:2] - np.asarray(uav_states)[None, :, 0:2]
    return float(np.mean(np.min(np.hypot(d[..., 0], d[..., 1]), axis=1)))


def assignment(cost: np.ndarray) -> np.ndarray:
    """The column assigned to each row of a square cost matrix that minimises the total cost
    (the Hungarian algorithm, O(n^3)): ``col[i]`` for row i."""
    cost = np.asarray(cost, float)
    n = len(cost)
    u, v = np.zeros(n + 1), np.zeros(n + 1)
    match = np.zeros(n + 1, int)  # match[j]: the row (1-based) assigned to column j
    for i in range(1, n + 1):
        match[0], j0 = i, 0
        least, used = np.full(n + 1, np.inf), np.zeros(n + 1, bool)
        way = np.zeros(n + 1, int)
        while match[j0]:
            used[j0] = True
            i0, delta, j1 = match[j0], np.inf, 0
            for j in range(1, n + 1):
                if not used[j]:
                    reduced = cost[i0 - 1, j - 1] - u[i0] - v[j]
                    if reduced < least[j]:
                        least[j], way[j] = reduced, j0
                    if least[j] < delta:
                        delta, j1 = least[j], j
            for j in range(n + 1):
                if used[j]:
                    u[match[j]] += delta
                    v[j] -= delta
                else:
                    least[j] -= delta
            j0 = j1
        while j0:
            j1 = way[j0]
            match[j0] = match[j1]
            j0 = j1
    col = np.zeros(n, int)
    for j in range(1, n + 1):
        col[match[j] - 1] = j - 1
    return col


def _cut_assignment(x: np.ndarray, y: np.ndarray, p: float, c: float) -> tuple[float, int, int]:
    """(min over assignments of sum_i min(d(x_i, y_pi(i)), c)^p, m, n) for point sets x
    (m, 2) and y (n, 2) ordered so that m <= n."""
    x, y = np.asarray(x, float).reshape(-1, 2), np.asarray(y, float).reshape(-1, 2)
    if len(x) > len(y):
        x, y = y, x
    m, n = len(x), len(y)
    if m == 0:
        return 0.0, m, n
    d = np.minimum(np.linalg.norm(x[:, None] - y[None], axis=-1), c) ** p
    square = np.vstack([d, np.zeros((n - m, n))])  # dummy rows for the unassigned y
    col = assignment(square)
    return float(d[np.arange(m), col[:m]].sum()), m, n


def _gospa(total: float, m: int, n: int, p: float, c: float) -> float:
    return float((total + c**p / 2.0 * (n - m)) ** (1.0 / p))


def _ospa(total: float, m: int, n: int, p: float, c: float) -> float:
    return 0.0 if n == 0 else float(((total + c**p * (n - m)) / n) ** (1.0 / p))


def gospa(estimates: np.ndarray, truth: np.ndarray, p: float = 2.0, c: float = 100.0) -> float:
    """GOSPA with alpha = 2 (Rahmathullah, Garcia-Fernandez, Svensson, 2017) between two
    point sets: (min_pi sum_i min(d_i, c)^p + c^p / 2 (n - m))^(1/p), m <= n the sizes."""
    return _gospa(*_cut_assignment(estimates, truth, p, c), p, c)


def ospa(estimates: np.ndarray, truth: np.ndarray, p: float = 2.0, c: float = 100.0) -> float:
    """OSPA (Schuhmacher, Vo, Vo, 2008) between two point sets:
    ((min_pi sum_i min(d_i, c)^p + c^p (n - m)) / n)^(1/p), m <= n; 0 for two empty sets."""
    return _ospa(*_cut_assignment(estimates, truth, p, c), p, c)


def track_metrics(truth: np.ndarray, means: np.ndarray, covs: np.ndarray, p: float, c: float):
    """One step's (GOSPA, OSPA, position-covariance trace), each the mean over agents:
    truth (M, 4), means (A, M, 4), covs (A, M, 4, 4). One assignment per agent serves both."""
    pos = np.asarray(truth)[:, 0:2]
    cuts = [_cut_assignment(est[:, 0:2], pos, p, c) for est in np.asarray(means)]
    g = [_gospa(*cut, p, c) for cut in cuts]
    o = [_ospa(*cut, p, c) for cut in cuts]
    trace = np.asarray(covs)[..., 0, 0] + np.asarray(covs)[..., 1, 1]
    return float(np.mean(g)), float(np.mean(o)), float(np.mean(trace))


def track_assignment(truth: np.ndarray, estimates: np.ndarray) -> list[int]:
    """The truth each track follows at one step: the assignment of an agent's M tracks
    (M, 4) to the M true targets (M, 4) that minimises the summed squared position
    distance."""
    d = np.asarray(estimates)[:, None, 0:2] - np.asarray(truth)[None, :, 0:2]
    return assignment(np.sum(d * d, axis=-1)).tolist()


def track_swaps(assignments: Sequence[Sequence[Sequence[int]]]) -> int:
    """Swaps over a run: per agent, the tracks whose assigned truth (:func:`track_assignment`)
    differs from the step before; before step 0 track m follows target m (the common prior
    is drawn about each target). ``assignments[k][a]``: step k, agent a."""
    count, previous = 0, None
    for step in assignments:
        step = np.asarray(step)
        before = (
            np.arange(step.shape[1])[None].repeat(len(step), 0) if previous is None else previous
        )
        count += int(np.sum(step != before))
        previous = step
    return count


def summarize(step_log: Sequence[dict]) -> dict:
    """Run metrics from the per-step log written by :func:`nbo_casadi.simulation.run`."""
    errors = [s["location_error"] for s in step_log]
    costs = [s["comm_cost"] for s in step_log]
    coverage = [s["target_uav_distance"] for s in step_log]
    times = [d["seconds"] for s in step_log for d in s["decisions"]]
    warm = [d["seconds"] for s in step_log[1:] for d in s["decisions"]]
    failures = sum(d["n_failed"] for s in step_log for d in s["decisions"])
    fallbacks = sum(d["fallback"] is not None for s in step_log for d in s["decisions"])
    solves = sum(d["n_candidates"] for s in step_log for d in s["decisions"])
    sent = sum(len(s["messages"]) for s in step_log)
    distances = [s["min_uav_distance"] for s in step_log if s.get("min_uav_distance") is not None]
    along = [
        s["min_uav_distance_to_next"]
        for s in step_log
        if s.get("min_uav_distance_to_next") is not None
    ]

    def mean_of(key):
        values = [s[key] for s in step_log if s.get(key) is not None]
        return float(np.mean(values)) if values else float("nan")

    return {
        "steps": len(step_log),
        "avg_location_error": float(np.mean(errors)) if errors else float("nan"),
        "avg_gospa": mean_of("gospa"),
        "avg_ospa": mean_of("ospa"),
        "avg_position_cov_trace": mean_of("position_cov_trace"),
        "avg_comm_cost": float(np.mean(costs)) if costs else float("nan"),
        "avg_target_uav_distance": float(np.mean(coverage)) if coverage else float("nan"),
        "messages_sent": int(sent),
        "decisions": len(times),
        "solves": int(solves),
        "solver_failures": int(failures),
        "fallbacks": int(fallbacks),
        "decision_time_median": float(np.median(times)) if times else float("nan"),
        "decision_time_p95": float(np.percentile(times, 95)) if times else float("nan"),
        "decision_time_median_warm": float(np.median(warm)) if warm else float("nan"),
        "decision_time_p95_warm": float(np.percentile(warm, 95)) if warm else float("nan"),
        "min_uav_distance": float(min(distances)) if distances else float("nan"),
        "min_uav_distance_between_steps": float(min(along)) if along else float("nan"),
        "separation_violations": sum(bool(s.get("separation_violated")) for s in step_log),
        "planned_separation_violations": sum(
            bool(d.get("separation_violated")) for s in step_log for d in s["decisions"]
        ),
        "recoverable_start": None
        if not step_log or "uncertified_pairs" not in step_log[0]
        else not step_log[0]["uncertified_pairs"],
        "uncertified_steps": sum(bool(s.get("uncertified_pairs")) for s in step_log),
        "backup_decisions": sum(
            d.get("backup") is not None for s in step_log for d in s["decisions"]
        ),
        "blended_decisions": sum(
            0.0 < (d.get("blend") or 1.0) < 1.0 for s in step_log for d in s["decisions"]
        ),
        **_network_faults(step_log),
        **_sensing(step_log),
        **_flight(step_log),
    }


def _flight(step_log: Sequence[dict]) -> dict:
    """A flown world's departures from the protocol's model (nbo_casadi.simulation.
    flight_departures): the largest excess and shift [m] and the steps in which some UAV
    went beyond planner.disk_excess or planner.centre_shift; nothing for other worlds."""
    if not step_log or "flown_excess" not in step_log[0]:
        return {}
    return {
        "max_flown_excess": float(max(max(s["flown_excess"]) for s in step_log)),
        "max_flown_shift": float(max(max(s["flown_shift"]) for s in step_log)),
        "steps_beyond_model": sum(bool(s["beyond_model"]) for s in step_log),
    }


def _sensing(step_log: Sequence[dict]) -> dict:
    """With sensing on (steps carry ``detections``): ``track_swaps`` (:func:`track_swaps`),
    ``missed_detections`` and ``false_alarms`` over the run's scans; absent otherwise."""
    if not step_log or "detections" not in step_log[0]:
        return {}
    n_targets = len(step_log[0]["targets"])
    scans = [d["origin"] for s in step_log for d in s["detections"]]
    return {
        "track_swaps": track_swaps([s["track_assignment"] for s in step_log]),
        "missed_detections": sum(n_targets - sum(o >= 0 for o in scan) for scan in scans),
        "false_alarms": sum(sum(o < 0 for o in scan) for scan in scans),
    }


def _network_faults(step_log: Sequence[dict]) -> dict:
    """``messages_lost`` with a loss probability (messages carry ``lost``), and
    ``messages_dropped`` when an arrival was too old to fuse; absent otherwise, so a run on
    a perfect network reports what it always did."""
    out = {}
    if any("lost" in m for s in step_log for m in s["messages"]):
        out["messages_lost"] = sum(bool(m.get("lost")) for s in step_log for m in s["messages"])
    dropped = sum(len(s.get("dropped_messages", ())) for s in step_log)
    if dropped:
        out["messages_dropped"] = dropped
    return out


TIMING_KEYS = (
    "seconds",
    "decision_time_median",
    "decision_time_p95",
    "decision_time_median_warm",
    "decision_time_p95_warm",
    "wall_time",
)
