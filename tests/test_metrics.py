"""GOSPA, OSPA and the covariance trace: hand-computed values, the assignment against brute
force, Stone Soup's reference implementations where installed, and the run's log."""

from __future__ import annotations

import datetime
import itertools
import math

import numpy as np
import pytest

from nbo_casadi.metrics import assignment, gospa, ospa
from nbo_casadi.scenario import replace
from nbo_casadi.simulation import run

from .conftest import stone_soup


def test_the_assignment_is_the_cheapest_permutation():
    rng = np.random.default_rng(0)
    for n in range(1, 7):
        for _ in range(20):
            cost = rng.uniform(0.0, 10.0, (n, n))
            col = assignment(cost)
            assert sorted(col) == list(range(n))
            best = min(
                sum(cost[i, perm[i]] for i in range(n)) for perm in itertools.permutations(range(n))
            )
            assert cost[np.arange(n), col].sum() == pytest.approx(best, abs=1e-9)


def test_hand_computed_values():
    x = [[0.0, 0.0], [10.0, 0.0]]
    y = [[10.0, 3.0], [1.0, 0.0]]  # listed swapped: the assignment pairs them back
    assert gospa(x, y, p=2, c=100) == pytest.approx(math.sqrt(1 + 9))
    assert ospa(x, y, p=2, c=100) == pytest.approx(math.sqrt((1 + 9) / 2))
    assert gospa(x, y, p=1, c=100) == pytest.approx(4.0)
    # the cut-off: d = 3 counts as c = 2
    assert gospa(x, y, p=2, c=2) == pytest.approx(math.sqrt(1 + 4))
    # cardinality: one estimate, three truths: c^p / 2 per unassigned point (GOSPA), c^p (OSPA)
    z = [[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]]
    assert gospa([[0.0, 1.0]], z, p=2, c=10) == pytest.approx(math.sqrt(1 + 2 * 100 / 2))
    assert ospa([[0.0, 1.0]], z, p=2, c=10) == pytest.approx(math.sqrt((1 + 2 * 100) / 3))
    assert gospa([], [], 2, 10) == 0.0 and ospa([], [], 2, 10) == 0.0
    assert gospa(x, x) == 0.0


def _brute_force(x, y, p, c):
    """(GOSPA, OSPA) by the definitions, the assignment by enumeration: every injective map
    of the smaller set into the larger, the least sum of the cut-off distances' p-th powers."""
    x, y = np.asarray(x, float).reshape(-1, 2), np.asarray(y, float).reshape(-1, 2)
    if len(x) > len(y):
        x, y = y, x
    m, n = len(x), len(y)
    if n == 0:
        return 0.0, 0.0
    best = min(
        sum(min(math.dist(x[i], y[j]), c) ** p for i, j in enumerate(pick))
        for pick in itertools.permutations(range(n), m)
    )
    return (best + c**p / 2 * (n - m)) ** (1 / p), ((best + c**p * (n - m)) / n) ** (1 / p)


def test_gospa_and_ospa_against_brute_force_over_assignments():
    """Small point sets, both cardinality orders, cut-offs that bind on some pairs and not on
    others, p = 1, 2, 3: both metrics equal the definition with the assignment enumerated."""
    rng = np.random.default_rng(11)
    for p, c in [(1.0, 12.0), (2.0, 12.0), (2.0, 100.0), (3.0, 8.0)]:
        for m, n in [(1, 1), (2, 2), (3, 3), (4, 4), (2, 4), (4, 2), (1, 3), (0, 2), (5, 5)]:
            for _ in range(5):
                x, y = rng.uniform(0, 20, (m, 2)), rng.uniform(0, 20, (n, 2))
                want_g, want_o = _brute_force(x, y, p, c)
                assert gospa(x, y, p, c) == pytest.approx(want_g, rel=1e-12, abs=1e-12)
                assert ospa(x, y, p, c) == pytest.approx(want_o, rel=1e-12, abs=1e-12)


def test_ospa_at_p_2_assigns_by_the_squared_distances():
    """x_0 = y_0, |x_0 - y_1| = |x_1 - y_0| = 5, |x_1 - y_1| = 9.5: pairing x_0-y_0, x_1-y_1
    has the smaller sum of distances (9.5 < 10), the crossed pairing the smaller sum of
    squares (50 < 90.25). OSPA at p = 2 is the crossed pairing's sqrt(50 / 2) = 5; at p = 1
    the straight one's 9.5 / 2."""
    cos_t = 1 - 9.5**2 / 50  # |x_1 - y_1|^2 = 50 - 50 cos t for x_1 = 5 (cos t, sin t)
    x = [[0.0, 0.0], [5 * cos_t, 5 * math.sqrt(1 - cos_t**2)]]
    y = [[0.0, 0.0], [5.0, 0.0]]
    assert math.dist(x[1], y[1]) == pytest.approx(9.5, rel=1e-12)
    assert ospa(x, y, p=2, c=100) == pytest.approx(5.0, rel=1e-12)
    assert ospa(x, y, p=1, c=100) == pytest.approx(4.75, rel=1e-12)
    assert gospa(x, y, p=2, c=100) == pytest.approx(math.sqrt(50.0), rel=1e-12)
    assert (ospa(x, y, 2, 100), gospa(x, y, 2, 100)) == pytest.approx(
        _brute_force(x, y, 2, 100)[::-1]
    )


def _stone_soup_ospametric():
    """Stone Soup's OSPA module (conftest.stone_soup)."""
    return stone_soup("stonesoup.metricgenerator.ospametric")


def test_against_stone_soup():
    ospametric = _stone_soup_ospametric()
    from stonesoup.measures import Euclidean
    from stonesoup.types.state import State

    t = datetime.datetime(2026, 1, 1)

    def states(points):
        return [State(np.array([[px], [py]]), timestamp=t) for px, py in points]

    rng = np.random.default_rng(7)
    for p, c in [(1, 10.0), (2, 20.0), (2, 100.0), (3, 5.0)]:
        ref_g = ospametric.GOSPAMetric(c=c, p=p, measure=Euclidean((0, 1)))
        ref_o = ospametric.OSPAMetric(c=c, p=p, measure=Euclidean((0, 1)))
        for m, n in [(2, 2), (3, 1), (1, 4), (4, 4)]:
            x, y = rng.uniform(0, 30, (m, 2)), rng.uniform(0, 30, (n, 2))
            want = ref_g.compute_gospa_metric(states(x), states(y))[0].value["distance"]
            assert gospa(x, y, p, c) == pytest.approx(want, rel=1e-12)
            want = ref_o.compute_OSPA_distance(states(x), states(y)).value
            # Stone Soup's OSPA assigns by the sum of cut-off distances, then sums their p-th
            # powers; the definition (ours) assigns by the sum of p-th powers. Equal at p = 1;
            # at p > 1 ours is the enumerated assignment's and never larger.
            if p == 1:
                assert ospa(x, y, p, c) == pytest.approx(want, rel=1e-12)
            else:
                exact = _brute_force(x, y, p, c)[1]
                assert ospa(x, y, p, c) == pytest.approx(exact, rel=1e-12)
                assert exact <= want * (1 + 1e-12)


def test_a_run_logs_them_per_step_and_averages_them(tiny):
    sc = replace(tiny, **{"metrics.ospa_cutoff": 50.0, "metrics.ospa_order": 1.0})
    result = run(sc)
    for step in result.steps:
        truth = np.array(step["targets"])[:, 0:2]
        per_agent = [gospa(np.array(t["means"])[:, 0:2], truth, 1.0, 50.0) for t in step["tracks"]]
        assert step["gospa"] == pytest.approx(np.mean(per_agent))
        # equal cardinalities: OSPA is GOSPA / M^(1/p)
        assert step["ospa"] == pytest.approx(step["gospa"] / len(truth))
        assert 0 < step["position_cov_trace"] < np.mean([t["cov_traces"] for t in step["tracks"]])
    m = result.metrics
    assert m["avg_gospa"] == pytest.approx(np.mean([s["gospa"] for s in result.steps]))
    assert m["avg_position_cov_trace"] == pytest.approx(
        np.mean([s["position_cov_trace"] for s in result.steps])
    )
