"""How far a flown step departs from the separation protocol's model (docs/model.md, 11 and
16), per UAV::

    excess  = max over the step's FDM ticks t of |x(t) - c| - (r - e)
    shift   = |c' - c_hat| + max(0, r' - r_hat)      (a UAV that flew a control; 0 for a backup)

with (c, r) the UAV's committed disk at the step's start, e = ``planner.disk_excess`` (the
model's disk is r - e), (c_hat, r_hat) the disk the protocol predicted the control reaches
and (c', r') the disk of the state the UAV reached. The protocol keeps margins for
excess <= e and shift <= d = ``planner.centre_shift``; :func:`beyond` names the UAVs whose
step went past them. Positions in the protocol's axes; and :func:`pair_tick_distances`, the
flown world's least distances along a step.
"""

from __future__ import annotations

import numpy as np

from .. import backup
from ..separation import closest_point


def predicted_disk(state, control, side: int, scenario, pilot, i: int):
    """The disk the protocol predicts UAV ``i`` reaches flying ``control`` from ``state``
    with the autopilot ``pilot`` (every UAV's flown bank and speed reference, or None): its
    model's next state's disk on ``side``."""
    nxt, after = backup.protocol_step(state, control, scenario, pilot, i)
    return backup.protocol_disk(nxt, side, scenario, after, i)


def departures(
    scenario, paths: np.ndarray, committed: list, predicted: list, reached: list
) -> tuple[list[float], list[float]]:
    """(excess, shift) of every UAV (module docstring) from its tick positions ``paths``
    (N, n + 1, 2), its committed disk, the predicted disk (None: it flew its backup) and
    the disk it reached."""
    e = scenario.disk_excess
    excess = [
        float(np.max(np.hypot(*(p - np.ravel(c)).T)) - (r - e))
        for p, (c, r) in zip(np.asarray(paths, float), committed, strict=True)
    ]
    shift = [
        0.0
        if hat is None
        else float(np.hypot(*(np.ravel(got[0]) - np.ravel(hat[0]))) + max(0.0, got[1] - hat[1]))
        for hat, got in zip(predicted, reached, strict=True)
    ]
    return excess, shift


def beyond(scenario, excess: list[float], shift: list[float]) -> list[int]:
    """The UAVs whose step went past the margins the protocol keeps (to its 1e-6 m)."""
    tol = backup.MARGIN_TOL
    return [
        i
        for i, (x, d) in enumerate(zip(excess, shift, strict=True))
        if x > scenario.disk_excess + tol or d > scenario.centre_shift + tol
    ]


def pair_tick_distances(paths: np.ndarray) -> np.ndarray:
    """min over the step's ticks of ``|p_a - p_b|`` for every UAV pair a < b (in
    ``numpy.triu_indices`` order), each UAV straight between ticks: the flown world's least
    distances along a step. ``paths`` (N, n + 1, 2): every UAV's positions at the step's
    ticks (``FlownUAV.path``)."""
    paths = np.asarray(paths, float)
    a, b = np.triu_indices(len(paths), 1)
    r = paths[a] - paths[b]
    return np.min(np.linalg.norm(closest_point(r[:, :-1], r[:, 1:]), axis=-1), axis=-1)
