"""Error-comm fronts: an objective's trade-off points over beta, and its error at a matched
comm level, interpolated on the front, compared between objectives on the same seeds.

A front is a list of :class:`FrontPoint`, one per beta, each holding every finished run's
error and comm by run index. Its mean comm values are sorted; the error at a comm level c
between two neighbouring points j, j+1 (mean comms c_j <= c <= c_{j+1}) is the linear
interpolation with t = (c - c_j) / (c_{j+1} - c_j):

    e(c) = (1 - t) e_j + t e_{j+1}

applied to each run index the two points share, so that an objective's error at c is a
per-run value too, and two objectives' errors at c are compared run by run (paired: the
same seeds), with the standard error of the mean paired difference. Two objectives are
also compared at the same beta (:func:`same_beta`: what a user who keeps beta and changes
the objective sees, in error and in comm), and a front's comm reach (:func:`reach`) says
where it can be compared at all.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .paper import COMM, ERR
from .stats import mean_sem, ok


@dataclass(frozen=True)
class FrontPoint:
    """One beta's runs: error and comm per run index."""

    beta: float
    error: dict[int, float]
    comm: dict[int, float]

    @staticmethod
    def from_records(beta: float, recs: list[dict]) -> FrontPoint:
        done = ok(recs)
        return FrontPoint(
            beta,
            {r["index"]: r["metrics"][ERR] for r in done},
            {r["index"]: r["metrics"][COMM] for r in done},
        )

    @property
    def mean_comm(self) -> float:
        return float(np.mean(list(self.comm.values()))) if self.comm else float("nan")

    @property
    def mean_error(self) -> float:
        return float(np.mean(list(self.error.values()))) if self.error else float("nan")


def sorted_front(points: Sequence[FrontPoint]) -> list[FrontPoint]:
    """The points with runs, by increasing mean comm."""
    return sorted((p for p in points if p.comm), key=lambda p: p.mean_comm)


def bracket(front: Sequence[FrontPoint], level: float) -> tuple[int, float] | None:
    """(j, t) with level = (1 - t) c_j + t c_{j+1} on the sorted ``front`` (t in [0, 1]), or
    None when ``level`` is outside the front's comm range."""
    comms = [p.mean_comm for p in front]
    for j in range(len(comms) - 1):
        lo, hi = comms[j], comms[j + 1]
        if lo <= level <= hi:
            return j, 0.0 if hi == lo else (level - lo) / (hi - lo)
    if len(comms) == 1 and comms[0] == level:
        return 0, 0.0
    return None


def error_at(front: Sequence[FrontPoint], level: float) -> dict[int, float] | None:
    """Each run index's error interpolated at comm ``level`` (the indices both bracketing
    points share), or None outside the front."""
    front = sorted_front(front)
    where = bracket(front, level)
    if where is None:
        return None
    j, t = where
    if t == 0.0:
        return dict(front[j].error)
    a, b = front[j].error, front[j + 1].error
    return {i: (1 - t) * a[i] + t * b[i] for i in sorted(set(a) & set(b))}


def paired_difference(a: dict[int, float], b: dict[int, float]) -> tuple[float, float, int]:
    """Mean and SEM of a[i] - b[i] over the run indices both have, and their count."""
    common = sorted(set(a) & set(b))
    diff, sem = mean_sem([a[i] - b[i] for i in common])
    return diff, sem, len(common)


def beyond(difference: float | None, sem: float | None, z: float) -> int:
    """-1 where a paired difference is below 0 by more than ``z`` SEM, +1 where above,
    0 otherwise (within, or no difference or SEM to read)."""
    if difference is None or sem is None:
        return 0
    if difference + z * sem < 0:
        return -1
    return 1 if difference - z * sem > 0 else 0


@dataclass(frozen=True)
class Matched:
    """An objective's error at a comm level, and its paired difference to a reference."""

    level: float
    error: float  # mean over runs of the interpolated error (nan outside the front)
    error_sem: float
    difference: float = float("nan")  # mean paired (this - reference); nan for the reference
    difference_sem: float = float("nan")
    runs: int = 0


def matched(
    fronts: dict[str, Sequence[FrontPoint]], levels: Sequence[float], reference: str
) -> dict[str, list[Matched]]:
    """Every front's error at each comm level, with its paired difference to the
    ``reference`` front's error at that level (run indices both have)."""
    out: dict[str, list[Matched]] = {}
    for name, front in fronts.items():
        rows = []
        for level in levels:
            mine = error_at(front, level)
            if mine is None:
                rows.append(Matched(level, float("nan"), float("nan")))
                continue
            err, err_sem = mean_sem(list(mine.values()))
            ref = None if name == reference else error_at(fronts[reference], level)
            if ref is None:
                rows.append(Matched(level, err, err_sem, runs=len(mine)))
                continue
            diff, diff_sem, runs = paired_difference(mine, ref)
            rows.append(Matched(level, err, err_sem, diff, diff_sem, runs))
        out[name] = rows
    return out


def separated(rows: Sequence[Matched], z: float = 2.0) -> tuple[list[float], list[float]]:
    """The comm levels where a front is below, and where above, the reference by more than
    ``z`` paired SEM: ``difference + z sem < 0`` and ``difference - z sem > 0``."""
    below = [m.level for m in rows if beyond(m.difference, m.difference_sem, z) < 0]
    above = [m.level for m in rows if beyond(m.difference, m.difference_sem, z) > 0]
    return below, above


def reach(front: Sequence[FrontPoint]) -> tuple[float, float]:
    """The least and the largest mean comm of a front's points (nan, nan if it has none)."""
    comms = [p.mean_comm for p in sorted_front(front)]
    return (comms[0], comms[-1]) if comms else (float("nan"), float("nan"))


@dataclass(frozen=True)
class Paired:
    """One beta: a front's mean paired difference to the reference's point at that beta."""

    beta: float
    error: float
    error_sem: float
    comm: float
    comm_sem: float
    runs: int


def same_beta(front: Sequence[FrontPoint], reference: Sequence[FrontPoint]) -> list[Paired]:
    """Per beta both fronts have: error and comm of ``front`` minus ``reference`` on the run
    indices both points share (mean +- SEM)."""
    ref = {p.beta: p for p in reference}
    out = []
    for p in front:
        if p.beta not in ref:
            continue
        r = ref[p.beta]
        e, e_sem, runs = paired_difference(p.error, r.error)
        c, c_sem, _ = paired_difference(p.comm, r.comm)
        out.append(Paired(p.beta, e, e_sem, c, c_sem, runs))
    return out
