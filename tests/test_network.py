"""Links, Dijkstra path costs and no-path cases on small hand-made layouts, and the paths
against networkx's Dijkstra (an independent implementation) on random and tied layouts."""

import math

import networkx as nx
import numpy as np
import pytest

from nbo_casadi.network import (
    dijkstra,
    link_lengths,
    pair_index,
    path_length,
    path_links,
    relay_paths,
    shortest_path,
)


def test_links_only_below_comm_range():
    pts = [(0, 0), (100, 0), (0, 99.999), (300, 400)]
    lengths, paths = dijkstra(pts, 100.0, 0)
    assert paths == {0: [0], 2: [0, 2]}  # 100 m is not < 100 m
    assert lengths[2] == pytest.approx(99.999)
    assert link_lengths(pts)[3, 0] == pytest.approx(500.0)


def test_relay_is_shorter_than_no_path_and_dijkstra_picks_the_cheapest():
    # a line of three UAVs 800 m apart with d_c = 1000: 0 reaches 2 only through 1
    path, length = shortest_path([(0, 0), (800, 0), (1600, 0)], 1000.0, 0, 2)
    assert path == [0, 1, 2] and length == pytest.approx(1600.0)
    assert path_links(path) == [(0, 1), (1, 2)]
    # a square: direct diagonal (1414) vs two sides (2000) when both exist
    sq = [(0, 0), (1000, 0), (1000, 1000), (0, 1000)]
    path, length = shortest_path(sq, 1500.0, 0, 2)
    assert path == [0, 2] and length == pytest.approx(math.sqrt(2) * 1000)


def test_no_path_uses_the_constant():
    assert shortest_path([(0, 0), (5000, 0)], 1500.0, 0, 1) == (None, math.inf)
    assert path_length([(0, 0), (5000, 0)], 1500.0, 0, 1, no_path_cost=1e4) == 1e4
    assert path_length([(0, 0), (300, 400)], 1500.0, 0, 1, 1e4) == pytest.approx(500)


def _networkx_paths(pts, comm_range, source):
    g = nx.Graph()
    g.add_nodes_from(range(len(pts)))
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            d = float(np.hypot(*(np.asarray(pts[i], float) - np.asarray(pts[j], float))))
            if d < comm_range:
                g.add_edge(i, j, length=d)
    lengths, paths = nx.single_source_dijkstra(g, source, weight="length")
    return g, lengths, paths


LAYOUTS = [
    # random teams over an area a few comm ranges wide: relays and unreachable UAVs
    *[
        np.random.default_rng(seed).uniform(0, 3000, (n, 2))
        for seed, n in enumerate([5, 9, 16, 33])
    ],
    # a unit lattice with links to the 4 nearest only: many paths of exactly equal length
    np.array([(x, y) for x in range(5) for y in range(4)], float) * 1000.0,
    # two UAVs on one point and collinear relays
    np.array([(0, 0), (0, 0), (900, 0), (1800, 0), (900, 0)], float),
]


@pytest.mark.parametrize("pts", LAYOUTS, ids=lambda p: f"n{len(p)}")
def test_paths_and_lengths_are_networkx_dijkstras(pts):
    for source in range(len(pts)):
        g, want_len, want = _networkx_paths(pts, 1100.0, source)
        lengths, paths = dijkstra(pts, 1100.0, source)
        assert paths == want  # the same paths, ties included
        assert lengths == want_len  # to the bit: the same sums in the same order
        assert relay_paths(pts, 1100.0, source) == want
        for target in range(len(pts)):
            path, length = shortest_path(pts, 1100.0, source, target)
            if target in want:
                assert (path, length) == (want[target], want_len[target])
            else:
                assert not nx.has_path(g, source, target) and (path, length) == (None, math.inf)


def test_pair_index_order():
    assert pair_index(3) == {(0, 1): 0, (0, 2): 1, (1, 2): 2}
