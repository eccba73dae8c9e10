"""The communication network (docs/model.md, 5).

A link joins UAVs i and j at a step iff d_ij < d_c; its cost is alpha d_ij. The path cost
alpha D^{i,j} uses D = the shortest-path length over the links (Dijkstra), or the scenario
constant ``no_path_cost`` when no path exists.

Dijkstra runs on the (N, N) link lengths directly: the planner asks for every plan step's
paths many times per decision, where building a graph object each time would cost more than
the search. Among paths of equal length it returns the one networkx's Dijkstra returns (nodes
settled in order of distance, then of discovery; a neighbour's path replaced only by a
strictly shorter one; neighbours visited in index order), which the tests check.
"""

from __future__ import annotations

import functools
import heapq
from collections.abc import Mapping
from itertools import combinations
from types import MappingProxyType

import numpy as np


def link_lengths(positions: np.ndarray) -> np.ndarray:
    """(N, N) distances d_ij [m] between the UAVs' positions."""
    p = np.asarray(positions, float)
    diff = p[:, None, :] - p[None, :, :]
    return np.hypot(diff[..., 0], diff[..., 1])


def dijkstra(
    positions: np.ndarray, comm_range: float, source: int, target: int | None = None
) -> tuple[dict[int, float], dict[int, list[int]]]:
    """({node: D^{source,node}}, {node: node path}) over the links d_ij < d_c, for every UAV
    reachable from ``source``, in the order they are settled (stopping once ``target`` is
    settled, if given)."""
    d = link_lengths(positions).tolist()
    n = len(d)
    settled: dict[int, float] = {}
    seen = {source: 0.0}
    paths = {source: [source]}
    heap = [(0.0, 0, source)]
    count = 1
    while heap:
        dist, _, v = heapq.heappop(heap)
        if v in settled:
            continue
        settled[v] = dist
        if v == target:
            break
        row = d[v]
        for u in range(n):
            if u == v or u in settled or not row[u] < comm_range:
                continue
            du = dist + row[u]
            if u not in seen or du < seen[u]:
                seen[u] = du
                heapq.heappush(heap, (du, count, u))
                count += 1
                paths[u] = paths[v] + [u]
    return settled, {u: paths[u] for u in settled}


def shortest_path(
    positions: np.ndarray, comm_range: float, source: int, target: int
) -> tuple[list[int] | None, float]:
    """(node list, length D [m]) of the shortest path, or (None, inf) if there is none."""
    lengths, paths = dijkstra(positions, comm_range, source, target)
    if target not in lengths:
        return None, float("inf")
    return paths[target], float(lengths[target])


def relay_paths(positions: np.ndarray, comm_range: float, source: int) -> dict[int, list[int]]:
    """The shortest path from ``source`` to every reachable UAV (one search; the same paths
    :func:`shortest_path` returns one at a time)."""
    return dijkstra(positions, comm_range, source)[1]


def path_length(
    positions: np.ndarray, comm_range: float, source: int, target: int, no_path_cost: float
) -> float:
    """D^{source,target}: shortest path length, or ``no_path_cost`` when no path exists."""
    path, length = shortest_path(positions, comm_range, source, target)
    return length if path is not None else no_path_cost


def pair_index(n_uavs: int) -> Mapping[tuple[int, int], int]:
    """Index of each unordered UAV pair (a < b), the order links are encoded in the NLP (one
    read-only mapping per N)."""
    return _pair_index(n_uavs)


@functools.lru_cache(maxsize=16)
def _pair_index(n_uavs: int) -> Mapping[tuple[int, int], int]:
    return MappingProxyType({pair: n for n, pair in enumerate(combinations(range(n_uavs), 2))})


def path_links(path: list[int]) -> list[tuple[int, int]]:
    """The links (a < b) a node path uses."""
    return [(min(a, b), max(a, b)) for a, b in zip(path[:-1], path[1:], strict=True)]
