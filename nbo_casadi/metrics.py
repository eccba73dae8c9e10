"""Metrics of one run (docs/model.md, 13).

- average target-location error: per step, the squared distance between each target's true
  position and each agent's estimate of it, averaged over agents and targets; then the mean
  over the run's steps;
- average communication cost: per step, the sum over sending agents of the path cost alpha D
  of the message sent; then the mean over the run's steps;
- mean target-to-nearest-UAV distance: per step, the mean over targets of the horizontal
  distance from the target's true position to the nearest UAV; then the mean over the run's
  steps (how well the team covers the targets);
- time per decision: wall time of one agent's plan (all comm candidates included);
- minimum UAV distance: min over the run's steps and UAV pairs of the simulated distance
  |p_a - p_b| (``min_uav_distance``), and the same along the straight flight between steps
  (``min_uav_distance_between_steps``, <= the former); with a minimum separation, the steps
  that come closer than it, at the step or on the way to the next (``separation_violations``),
  and the decisions whose chosen plan fell short of it (``planned_separation_violations``);
  whether the start was recoverable (``recoverable_start``: every pair certified, docs/model.md,
  11; None with no separation), the steps with an uncertified pair (``uncertified_steps``) and
  the decisions that flew their backup circle instead of the plan (``backup_decisions``).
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


def summarize(step_log: Sequence[dict]) -> dict:
    """Run metrics from the per-step log written by :func:`nbo_casadi.simulation.run`."""
    errors = [s["location_error"] for s in step_log]
    costs = [s["comm_cost"] for s in step_log]
    coverage = [s["target_uav_distance"] for s in step_log]
    times = [d["seconds"] for s in step_log for d in s["decisions"]]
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
    return {
        "steps": len(step_log),
        "avg_location_error": float(np.mean(errors)) if errors else float("nan"),
        "avg_comm_cost": float(np.mean(costs)) if costs else float("nan"),
        "avg_target_uav_distance": float(np.mean(coverage)) if coverage else float("nan"),
        "messages_sent": int(sent),
        "decisions": len(times),
        "solves": int(solves),
        "solver_failures": int(failures),
        "fallbacks": int(fallbacks),
        "decision_time_median": float(np.median(times)) if times else float("nan"),
        "decision_time_p95": float(np.percentile(times, 95)) if times else float("nan"),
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
    }


TIMING_KEYS = ("seconds", "decision_time_median", "decision_time_p95", "wall_time")
