"""The NLP's minimum-separation rows (``uav.min_separation`` s > 0; docs/model.md, 11).

The rows keep backup disks (:mod:`nbo_casadi.backup`) apart, not positions: a UAV's step
from node k to k + 1 is a chord of its disk at node k, so disks s apart at every node keep
the plans s apart at every instant, with smooth rows and no separating-direction variables.
With D_j(k) = D(state of UAV j at node k, sigma_j) and margin(D, D') = |c - c'| - rho - rho'
- s:

- ``commit`` (a, b), node 1: margin(D_a(1), D_b(0)) >= 0 for the agent's own UAV a against
  every other UAV's (and obstacle's) committed disk now: the protocol's step 1, the one
  condition the closed loop relies on. Weight w = sense_a (every UAV in a centralized plan).
  The backup control keeps D_a(1) = D_a(0), so the row is feasible whenever the pair is
  certified.
- ``plan`` (a, b), nodes 1..H: margin(D_a(k), D_b(k)) >= 0 for every pair with a booked UAV
  (w = 1 - (1 - sense_a)(1 - sense_b); in the agent frame only the agent's own pairs are
  built): the plan the agent expects, in which the others keep their sides.
- ``obstacle`` (a, o), nodes 2..H: a greedy UAV against an unplanned UAV's committed disk
  (node 1 is its commit row).

Each row is divided by c = s + max(0, d_0 - reach) (d_0 the pair's distance now, reach the
most a pair's disks can close within the plan), so rows of far-apart pairs stay O(1), and
has a slack sigma >= 0: w (margin - buffer) / c + sigma >= 0 (buffer = PLAN_BUFFER, plus
2 b T under a gust bound: each disk a control reaches is known to b T), with rho_sep sum sigma in
the NLP's objective: an exact penalty, whose slacks are 0 wherever a separated plan exists
(always, from a certified start: everyone flying their backup is one). A plan with slack
left is not flown: the protocol checks the control itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .backup import backup_disk, backup_radius, centre_uncertainty

# rho_sep: cost of a unit of normalised shortfall sigma (s short at the least = 1)
SEPARATION_PENALTY = 1.0e4
# the NLP's slack variable is sigma / SLACK_SCALE: IPOPT then sees a penalty gradient of
# rho_sep SLACK_SCALE = 10 (with sigma itself it scaled the whole objective down 100x)
SLACK_SCALE = 1.0e-3
# m: the rows ask this much more than s, so that a plan solved to IPOPT's tolerance passes
# the protocol's exact check (margin >= 0)
PLAN_BUFFER = 0.05
# what :meth:`NBOProblem.separation_values` reports, one entry per row
SEPARATION_OUTPUTS = ("margin", "weight", "least_slack")


@dataclass(frozen=True)
class Row:
    """One separation row: ``kind`` commit | plan | obstacle, node k, UAV a, and b (a UAV
    index, or "o<n>" for obstacle n)."""

    kind: str
    node: int
    a: int
    b: int | str

    @property
    def label(self) -> str:
        return f"separation_{self.kind}[{self.node}]({self.a},{self.b})"


def separation_rows(structure) -> list[Row]:
    """Every row of the block, in NLP order (module docstring)."""
    N, K, H = structure.n_uavs, structure.n_obstacles, structure.horizon
    owners = [0] if structure.own_sensor_only else list(range(N))
    obstacles = [f"o{n}" for n in range(K)]
    rows = [Row("commit", 1, a, b) for a in owners for b in range(N) if b != a]
    rows += [Row("commit", 1, a, o) for a in range(N) for o in obstacles]
    if structure.own_sensor_only:
        pairs = [(0, b) for b in range(1, N)]
    else:
        pairs = [(a, b) for a in range(N) for b in range(a + 1, N)]
    rows += [Row("plan", k, a, b) for k in range(1, H + 1) for a, b in pairs]
    rows += [Row("obstacle", k, a, o) for k in range(2, H + 1) for a in range(N) for o in obstacles]
    return rows


@dataclass(frozen=True)
class SeparationBlock:
    """The NLP's separation block (all empty when min_separation = 0)."""

    slack: ca.SX  # the NLP's slack variables sigma / SLACK_SCALE >= 0, one per row
    rows: ca.SX  # every row >= 0
    penalty: ca.SX  # SEPARATION_PENALTY sum sigma, the NLP objective's added term
    report: dict[str, ca.SX]  # SEPARATION_OUTPUTS, for :meth:`NBOProblem.separation_values`


def separation_block(scenario, structure, state, P: dict) -> SeparationBlock:
    """The rows of the module docstring. ``state(j, k)``: UAV j's planned state at node k
    (k = 0 the current one); P: the parameters ``s0`` (4, N), ``sense`` (N,), ``sides`` (N,),
    and with obstacles ``obstacles`` (4, K) and ``obstacle_sides`` (K,)."""
    s, T = scenario.min_separation, scenario.T
    rows_ = separation_rows(structure) if s > 0 else []
    if not rows_:  # off, or one UAV with nothing to keep clear of
        empty = ca.SX(0, 1)
        return SeparationBlock(empty, empty, ca.SX(0), {k: empty for k in SEPARATION_OUTPUTS})
    sense = P["sense"]
    reach = 2.0 * structure.horizon * T * scenario.v_max + 4.0 * backup_radius(
        scenario.v_max, scenario
    )

    disks: dict = {}  # each disk built once, shared by its rows

    def disk(j, k):  # UAV or obstacle j's backup disk at node k (an obstacle's: committed)
        key = (j, 0) if isinstance(j, str) else (j, k)
        if key not in disks:
            if isinstance(j, str):
                n = int(j[1:])
                disks[key] = backup_disk(P["obstacles"][:, n], P["obstacle_sides"][n], scenario)
            else:
                disks[key] = backup_disk(state(j, k), P["sides"][j], scenario)
        return disks[key]

    def position0(j):
        return P["obstacles"][0:2, int(j[1:])] if isinstance(j, str) else P["s0"][0:2, j]

    def weight(row: Row):
        if row.kind == "plan":
            return 1.0 - (1.0 - sense[row.a]) * (1.0 - sense[row.b])
        return sense[row.a]

    # under a gust bound each reached disk is known to b T: the rows ask for both ends'
    buffer = PLAN_BUFFER + 2.0 * centre_uncertainty(scenario)
    slack = ca.SX.sym("separation_slack", len(rows_))
    sigma = SLACK_SCALE * slack
    g, out = [], {k: [] for k in SEPARATION_OUTPUTS}
    for n, row in enumerate(rows_):
        (c_a, r_a) = disk(row.a, row.node)
        (c_b, r_b) = disk(row.b, 0 if row.kind != "plan" else row.node)
        margin = ca.sqrt(ca.sumsqr(c_a - c_b) + 1e-6) - r_a - r_b - s
        scale = s + ca.fmax(0.0, ca.norm_2(position0(row.a) - position0(row.b)) - reach)
        w = weight(row)
        g.append(w * (margin - buffer) / scale + sigma[n])
        out["margin"].append(margin)
        out["weight"].append(w)
        out["least_slack"].append(w * ca.fmax(0.0, buffer - margin) / scale)
    report = {k: ca.vertcat(*v) for k, v in out.items()}
    return SeparationBlock(slack, ca.vertcat(*g), SEPARATION_PENALTY * ca.sum1(sigma), report)


def closest_point(r0, r1):
    """The point of the segment r0 -> r1 nearest the origin, on numpy arrays (..., 2):
    r0 + t (r1 - r0), t = clip(-r0 . (r1 - r0) / |r1 - r0|^2, 0, 1). With r the relative
    position of two UAVs flying straight, its norm is their least distance in the step."""
    r0, r1 = np.asarray(r0, float), np.asarray(r1, float)
    d = r1 - r0
    t = np.clip(-np.sum(r0 * d, axis=-1) / np.maximum(np.sum(d * d, axis=-1), 1e-12), 0.0, 1.0)
    return r0 + t[..., None] * d
