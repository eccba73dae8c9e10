"""The tracker at each agent (docs/model.md, 7): one Kalman filter per target, local to the agent.

Each step: predict with F, Q; update with the agent's own observation; fuse every received
observation. A received observation generated at an earlier step l (out of sequence) is fused
exactly by keeping the last ``window`` steps of the filter (priors, posteriors and the
observations of each step) and re-filtering from l.

Covariance update in the 2x2-innovation form (no 4x4 inverse):

    P+ = P - P H^T (H P H^T + R)^-1 H P,   x+ = x + P H^T (H P H^T + R)^-1 (z - H x)

The filter uses the R that travels with each observation: R evaluated at the measured
position z and the sensing UAV's position (the agent cannot know the true target position).

Missed detections and clutter (docs/model.md, 7a). An observation holds the detections of
one scan: labelled (each row names its target; a target not named was missed and only
predicts), or unlabelled (with false alarms) and associated to the M tracks, whose number
is known, by global nearest neighbour within a chi-square gate:

    d2_mi = (z_i - H x_m)^T S_mi^-1 (z_i - H x_m),   S_mi = H P_m H^T + R_i,
    gated: d2_mi < gamma = -2 ln(1 - P_G)   (the chi-square quantile, 2 dof),
    min over one-to-one partial maps a: sum_{(m, i) in a} d2_mi + gamma (M - |a|),

a track left out predicts only. A received observation goes through the same association
against the receiver's own tracks, and a re-filter (out-of-sequence) associates again.

Or by the joint probabilistic data association filter (JPDAF; Bar-Shalom, Willett and Tian,
Tracking and Data Fusion, 2011, ch. 6; Fortmann, Bar-Shalom and Scheffe 1983), every joint
event theta (each track with one gated detection or none, no detection twice) enumerated:

    P(theta) ~ prod_{(m, i) in theta} Pd_m N(z_i; H x_m, S_mi) / lambda_c
               prod_{m missed in theta} (1 - Pd_m P_G),
    beta_mi = sum_{theta with (m, i)} P(theta),   beta_m0 = 1 - sum_i beta_mi,
    x_m+ = sum_i beta_mi x_mi,   P_m+ = sum_i beta_mi (P_mi + (x_mi - x_m+)(x_mi - x_m+)^T),

(x_m0, P_m0) the prediction and (x_mi, P_mi) its Kalman update with z_i; lambda_c the
clutter's spatial density and Pd_m the detection probability at the track's predicted
position seen from the sensing UAV.
"""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .backend import matrix
from .metrics import assignment
from .sensor import detection_probability


@dataclass(frozen=True)
class Observation:
    """One UAV's scan at one step: what a message carries. ``z`` and ``R`` hold one row per
    detection (none: nothing was detected, a valid scan). Row m is target m when ``targets``
    is None (every target detected, labelled); else ``targets[i]`` is row i's target; with
    ``labelled`` false the rows name no target and the receiver associates them."""

    step: int
    sensor: int  # index of the UAV that made it
    z: np.ndarray  # (K, 2) measured positions
    R: np.ndarray  # (K, 2, 2) their noise covariances
    position: np.ndarray  # (2,) the sensing UAV's position at that step
    targets: np.ndarray | None = None  # (K,) each row's target; None: row m is target m
    labelled: bool = True  # False: unlabelled detections (clutter among them)

    def rows_of(self) -> list[tuple[int, int]]:
        """(row, target) of a labelled scan."""
        if self.targets is None:
            return [(m, m) for m in range(len(self.z))]
        return [(i, int(m)) for i, m in enumerate(self.targets)]


def gate_threshold(gate_probability: float) -> float:
    """gamma = -2 ln(1 - P_G): the chi-square quantile of 2 degrees of freedom."""
    return -2.0 * float(np.log1p(-gate_probability))


def mahalanobis2(x: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray) -> np.ndarray:
    """d2[m, i] = (z_i - H x_m)^T (H P_m H^T + R_i)^-1 (z_i - H x_m); x (M, 4), P (M, 4, 4),
    z (K, 2), R (K, 2, 2)."""
    d2 = np.empty((len(x), len(z)))
    for m in range(len(x)):
        for i in range(len(z)):
            nu = z[i] - x[m, 0:2]
            d2[m, i] = nu @ np.linalg.solve(P[m, 0:2, 0:2] + R[i], nu)
    return d2


def gnn_associate(d2: np.ndarray, gamma: float) -> list[tuple[int, int]]:
    """Global nearest neighbour: the one-to-one partial map of tracks m to detections i,
    each pair within the gate (d2 < gamma), that minimises sum d2 + gamma (unassigned
    tracks); returns its (m, i) pairs sorted by m. Solved as a square assignment with one
    "missed" column per track (cost gamma) and one "unused" row per detection (cost 0)."""
    n_t, n_d = d2.shape
    if n_t == 0 or n_d == 0:
        return []
    big = 1e6 * (gamma + 1.0) * (n_t + n_d)  # forbids a pair outside the gate
    n = n_t + n_d
    cost = np.zeros((n, n))
    cost[:n_t, :n_d] = np.where(d2 < gamma, d2, big)
    cost[:n_t, n_d:] = np.where(np.eye(n_t, dtype=bool), gamma, big)
    cost[n_t:, n_d:] = 0.0  # an unused detection meets an unused "missed" column
    cost[n_t:, :n_d] = 0.0
    col = assignment(cost)
    return [(m, int(col[m])) for m in range(n_t) if col[m] < n_d and d2[m, col[m]] < gamma]


@dataclass(frozen=True)
class JpdaModel:
    """What JPDA needs of the sensor: Pd(rho) = pd0 S((R_max - rho) / w) (sensor.py; R_max 0:
    pd0 everywhere) and the clutter's spatial density lambda_c [1/m^2]."""

    pd0: float
    max_range: float
    falloff: float
    clutter_density: float

    def pd(self, track_xy: np.ndarray, sensor_xy: np.ndarray) -> float:
        """Pd of a target at ``track_xy`` seen from ``sensor_xy``."""
        return float(
            detection_probability(track_xy, sensor_xy, self.pd0, self.max_range, self.falloff)
        )


def gaussian_logpdf2(nu: np.ndarray, S: np.ndarray) -> float:
    """ln N(nu; 0, S) of a 2-D innovation: -ln(2 pi) - ln(det S) / 2 - nu^T S^-1 nu / 2."""
    det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    return float(-np.log(2.0 * np.pi) - 0.5 * np.log(det) - 0.5 * nu @ np.linalg.solve(S, nu))


def jpda_weights(
    log_lik: np.ndarray,
    d2: np.ndarray,
    pd: np.ndarray,
    gamma: float,
    gate_probability: float,
    clutter_density: float,
) -> np.ndarray:
    """beta[m, 0] (track m missed) and beta[m, 1 + i] (detection i is track m's) from the
    enumerated joint events (module docstring); ``log_lik[m, i]`` = ln N(z_i; H x_m, S_mi),
    a pair is a candidate iff d2 <= gamma and Pd_m > 0."""
    n_t, n_d = d2.shape
    with np.errstate(divide="ignore"):
        log_miss = np.log1p(-pd * gate_probability)
        log_hit = np.log(pd)[:, None] + log_lik - np.log(clutter_density)
    options = [
        [-1] + [i for i in range(n_d) if d2[m, i] <= gamma and pd[m] > 0] for m in range(n_t)
    ]
    events, logs = [], []
    for event in itertools.product(*options):
        used = [i for i in event if i >= 0]
        if len(used) != len(set(used)):
            continue
        events.append(event)
        logs.append(sum(log_miss[m] if i < 0 else log_hit[m, i] for m, i in enumerate(event)))
    logs = np.array(logs)
    w = np.exp(logs - logs.max())
    w /= w.sum()
    beta = np.zeros((n_t, n_d + 1))
    for event, p in zip(events, w, strict=True):
        for m, i in enumerate(event):
            beta[m, i + 1] += p
    return beta


def jpda_update(x: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray, beta: np.ndarray):
    """One track's mixture of its prediction (weight beta[0]) and its Kalman updates with
    each z_i (beta[1 + i]), reduced to one Gaussian by its first two moments."""
    means, covs, weights = [x], [P], [beta[0]]
    for i in range(len(z)):
        if beta[1 + i] > 0:
            xi, Pi = kalman_update(x, P, z[i], R[i])
            means.append(xi), covs.append(Pi), weights.append(beta[1 + i])
    w = np.array(weights) / np.sum(weights)
    mean = np.einsum("k,kj->j", w, np.array(means))
    d = np.array(means) - mean
    cov = np.einsum("k,kij->ij", w, np.array(covs)) + np.einsum("k,ki,kj->ij", w, d, d)
    return mean, 0.5 * (cov + cov.T)


def jpda_fuse(x: np.ndarray, P: np.ndarray, obs, model: JpdaModel, gamma: float, pg: float):
    """Every track of (x, P) (M, 4), (M, 4, 4) updated by JPDA with one unlabelled scan
    ``obs``; returns (x, P, beta)."""
    n_t, n_d = len(x), len(obs.z)
    if n_d == 0:
        return x, P, np.hstack([np.ones((n_t, 1)), np.zeros((n_t, 0))])
    d2 = mahalanobis2(x, P, obs.z, obs.R)
    log_lik = np.array(
        [
            [gaussian_logpdf2(obs.z[i] - x[m, 0:2], P[m, 0:2, 0:2] + obs.R[i]) for i in range(n_d)]
            for m in range(n_t)
        ]
    ).reshape(n_t, n_d)
    pd = np.array([model.pd(x[m, 0:2], obs.position) for m in range(n_t)])
    beta = jpda_weights(log_lik, d2, pd, gamma, pg, model.clutter_density)
    out = [jpda_update(x[m], P[m], obs.z, obs.R, beta[m]) for m in range(n_t)]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out]), beta


def innovation_inverse(S):
    """Closed-form inverse of a 2x2 matrix (numbers or CasADi symbols)."""
    det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    return matrix([[S[1, 1], -S[0, 1]], [-S[1, 0], S[0, 0]]]) / det


def covariance_update(P, R, weight=1.0):
    """P+ = P - w P H^T (H P H^T + R)^-1 H P, H = [I2 0]; ``weight`` w in {0, 1} gates it.

    Works on numpy arrays and CasADi symbols (used by the tracker and by the NBO problem).
    """
    PHt = P[:, 0:2]
    return P - PHt @ (weight * innovation_inverse(P[0:2, 0:2] + R)) @ PHt.T


def kalman_update(x: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray):
    """Measurement update of mean and covariance (2x2 innovation form)."""
    PHt = P[:, 0:2]
    K = PHt @ innovation_inverse(P[0:2, 0:2] + R)
    x_new = x + K @ (z - x[0:2])
    P_new = P - K @ PHt.T
    return x_new, 0.5 * (P_new + P_new.T)


def kalman_predict(x: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray):
    """x- = F x,  P- = F P F^T + Q."""
    P_new = F @ P @ F.T + Q
    return F @ x, 0.5 * (P_new + P_new.T)


@dataclass
class _StepRecord:
    step: int
    x_prior: np.ndarray  # (M, 4)
    P_prior: np.ndarray  # (M, 4, 4)
    observations: list[Observation] = field(default_factory=list)
    x_post: np.ndarray | None = None
    P_post: np.ndarray | None = None


class Tracker:
    """One agent's tracks of all M targets, with a sliding window for exact OOS fusion."""

    def __init__(
        self,
        x0: np.ndarray,
        P0: np.ndarray,
        F: np.ndarray,
        Q: np.ndarray,
        window: int,
        gate_probability: float = 0.99,
        jpda: JpdaModel | None = None,
    ):
        """``jpda``: associate unlabelled scans by JPDA with this sensor model; None: GNN."""
        self.F, self.Q = F, Q
        self.gate_probability, self.jpda = gate_probability, jpda
        self.gamma = gate_threshold(gate_probability)
        # per step: the (target, row) pairs each sensor's scan was fused with (last filter);
        # with JPDA each track's most probable row, if more probable than none
        self.associations: dict[int, dict[int, list[tuple[int, int]]]] = {}
        self._x0, self._P0 = np.array(x0, float), np.array(P0, float)
        self._records: deque[_StepRecord] = deque(maxlen=max(window, 1))

    @property
    def step(self) -> int:
        return self._records[-1].step

    @property
    def window(self) -> int:
        """How many steps the filter keeps: observations that old or newer are fused exactly."""
        return self._records.maxlen

    @property
    def means(self) -> np.ndarray:
        """Posterior means (M, 4) at the current step."""
        return self._records[-1].x_post

    @property
    def covariances(self) -> np.ndarray:
        """Posterior covariances (M, 4, 4) at the current step."""
        return self._records[-1].P_post

    def posterior_at(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Filtered (means, covariances) at an earlier step still in the window."""
        return self._records[self._index(step)].x_post, self._records[self._index(step)].P_post

    def _index(self, step: int) -> int:
        first = self._records[0].step
        if not first <= step <= self.step:
            raise ValueError(f"step {step} is outside the tracker window [{first}, {self.step}]")
        return step - first

    def advance(self, step: int, observations: list[Observation]) -> None:
        """Predict to ``step`` (the prior at step 0), then fuse ``observations`` (any steps)."""
        if not self._records:
            if step != 0:
                raise ValueError("the first tracker step must be 0")
            x, P = self._x0, self._P0
        else:
            if step != self.step + 1:
                raise ValueError(f"tracker is at step {self.step}, cannot advance to {step}")
            last = self._records[-1]
            x, P = zip(
                *(
                    kalman_predict(last.x_post[m], last.P_post[m], self.F, self.Q)
                    for m in range(len(last.x_post))
                ),
                strict=True,
            )
            x, P = np.array(x), np.array(P)
        self._records.append(_StepRecord(step, x, P))
        self.fuse(observations, refilter_from=step)

    def fuse(self, observations: list[Observation], refilter_from: int | None = None) -> None:
        """Add observations to the steps that generated them and re-filter from the earliest."""
        earliest = self.step if refilter_from is None else refilter_from
        for obs in observations:
            rec = self._records[self._index(obs.step)]
            if any(o.sensor == obs.sensor for o in rec.observations):
                continue  # the same observation again (re-sent): fusing it twice would lie
            rec.observations.append(obs)
            earliest = min(earliest, obs.step)
        self._refilter(earliest)

    def _refilter(self, start: int) -> None:
        for n in range(self._index(start), len(self._records)):
            rec = self._records[n]
            if n > self._index(start):
                prev = self._records[n - 1]
                pred = [
                    kalman_predict(prev.x_post[m], prev.P_post[m], self.F, self.Q)
                    for m in range(len(prev.x_post))
                ]
                rec.x_prior = np.array([p[0] for p in pred])
                rec.P_prior = np.array([p[1] for p in pred])
            x, P = rec.x_prior.copy(), rec.P_prior.copy()
            used = {}
            for obs in sorted(rec.observations, key=lambda o: o.sensor):
                if not obs.labelled and self.jpda is not None:
                    x, P, beta = jpda_fuse(x, P, obs, self.jpda, self.gamma, self.gate_probability)
                    best = np.argmax(beta, axis=1)
                    used[obs.sensor] = [(m, int(b) - 1) for m, b in enumerate(best) if b > 0]
                    continue
                if obs.labelled:
                    pairs = [(m, i) for i, m in obs.rows_of()]
                else:
                    pairs = gnn_associate(mahalanobis2(x, P, obs.z, obs.R), self.gamma)
                for m, i in pairs:
                    x[m], P[m] = kalman_update(x[m], P[m], obs.z[i], obs.R[i])
                used[obs.sensor] = pairs
            rec.x_post, rec.P_post = x, P
            self.associations[rec.step] = used
        first = self._records[0].step
        for old in [k for k in self.associations if k < first]:
            del self.associations[old]
