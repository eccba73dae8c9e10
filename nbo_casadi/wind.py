"""Wind and gusts (docs/model.md, 2): the air the UAVs fly in.

Mean wind ``w`` (``wind.velocity``): a UAV's ground velocity is its air velocity plus ``w``.
Gusts (``wind.gust_std`` sigma, ``wind.gust_time`` tau): each UAV's own gust velocity
``u``, per axis a first-order Gauss-Markov process, the first-order form of the Dryden
turbulence model, sampled exactly at the step T:

    u_{k+1} = a u_k + sigma sqrt(1 - a^2) n_k,   a = exp(-T / tau),   n_k ~ N(0, I)
    u_0 ~ N(0, sigma^2 I)   (stationary: E u_k = 0, E u_k u_{k+j}^T = sigma^2 a^|j| I)

The bound's worst case (``wind.gust_model: toward-nearest``, for stress tests): every step
each UAV's gust is ``b`` (``wind.gust_bound``) toward its nearest other UAV
(:func:`toward_nearest`).

The air mass. Seen from axes that drift with the mean wind, a position x at step k is
``x - w k T`` and a velocity v is ``v - w``: there the UAVs fly in calm air, the targets move
at ``v - w``, and every relative position (measurement geometry, link lengths, UAV
distances) is the ground's. A wind-aware planner plans in those axes (:func:`air_view`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


def gust_coefficient(T: float, tau: float) -> float:
    """a = exp(-T / tau): the gust's correlation from one step to the next."""
    return math.exp(-T / tau)


def gust_start(n_uavs: int, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """(N, 2) gust velocities drawn from the stationary law N(0, sigma^2 I)."""
    return rng.normal(0.0, sigma, (n_uavs, 2))


def gust_step(
    u: np.ndarray, sigma: float, tau: float, T: float, rng: np.random.Generator
) -> np.ndarray:
    """u_{k+1} = a u_k + sigma sqrt(1 - a^2) n_k for every UAV and axis."""
    a = gust_coefficient(T, tau)
    return a * u + sigma * math.sqrt(1.0 - a * a) * rng.normal(0.0, 1.0, u.shape)


def toward_nearest(positions: np.ndarray, bound: float) -> np.ndarray:
    """(N, 2) gusts of speed ``bound``, each toward the nearest other UAV (the lowest index
    among equals; none for one UAV or a UAV on top of its nearest)."""
    positions = np.asarray(positions, float)
    out = np.zeros_like(positions)
    for i, p in enumerate(positions):
        others = [j for j in range(len(positions)) if j != i]
        if not others:
            continue
        gaps = [np.linalg.norm(positions[j] - p) for j in others]
        n = int(np.argmin(gaps))
        if gaps[n] > 0:
            out[i] = bound * (positions[others[n]] - p) / gaps[n]
    return out


def air_offset(wind, step: int, T: float) -> np.ndarray:
    """w k T: how far the air mass has drifted from the ground axes at ``step``."""
    return np.asarray(wind, float) * (step * T)


def air_view(view, wind, T: float):
    """An agent's view (:class:`nbo_casadi.policies.AgentView`) in the air mass: positions
    at step j less ``w j T``, target velocities less ``w``; covariances as they are."""
    w = np.asarray(wind, float)
    k, L = view.step, len(view.uav_history)
    uavs = view.uav_states.copy()
    uavs[:, 0:2] -= air_offset(w, k, T)
    tracks = view.track_means.copy()
    tracks[:, 0:2] -= air_offset(w, k, T)
    tracks[:, 2:4] -= w
    past = np.array([air_offset(w, k - L + c, T) for c in range(L)]).reshape(L, 1, 2)
    return dataclasses.replace(
        view,
        uav_states=uavs,
        uav_history=view.uav_history - past,
        track_means=tracks,
        track_history=view.track_history - past,
    )


def ground_disks(disks: list, wind, step: int, T: float) -> list:
    """Disks (c, r) of the air mass in ground axes at ``step``: c + w k T."""
    off = air_offset(wind, step, T)
    return [(np.asarray(c, float) + off.reshape(np.shape(c)), r) for c, r in disks]
