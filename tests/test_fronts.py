"""Error-comm fronts and the error at matched comm levels, against hand-made curves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbo_casadi.reproduction.fronts import (
    FrontPoint,
    bracket,
    error_at,
    matched,
    reach,
    same_beta,
    separated,
    sorted_front,
)
from nbo_casadi.reproduction.objective_study import comm_levels, objective_target


def point(beta, errors, comms):
    return FrontPoint(beta, dict(enumerate(errors)), dict(enumerate(comms)))


# two runs per beta; front A: error = 100 - 10 comm on each run, front B: 5 above A
A = [point(100, [90.0, 92.0], [1.0, 1.0]), point(1, [60.0, 58.0], [4.0, 4.0])]
A += [point(50, [80.0, 78.0], [2.0, 2.0])]
B = [point(b.beta, [e + 5.0 for e in b.error.values()], list(b.comm.values())) for b in A]


def test_the_front_is_sorted_by_mean_comm_and_bracketed():
    front = sorted_front(A)
    assert [p.beta for p in front] == [100, 50, 1]
    assert bracket(front, 1.5) == (0, 0.5)
    assert bracket(front, 3.0) == (1, 0.5)
    assert bracket(front, 2.0) == (0, 1.0)
    assert bracket(front, 0.5) is None and bracket(front, 4.5) is None


def test_error_at_interpolates_each_run_linearly():
    # run 0: 90 at comm 1, 80 at comm 2 -> 85 at 1.5; run 1: 92, 78 -> 85
    assert error_at(A, 1.5) == pytest.approx({0: 85.0, 1: 85.0})
    # between comm 2 and 4 at 3: run 0 (80 + 60) / 2, run 1 (78 + 58) / 2
    assert error_at(A, 3.0) == pytest.approx({0: 70.0, 1: 68.0})
    assert error_at(A, 1.0) == {0: 90.0, 1: 92.0}
    assert error_at(A, 9.0) is None


def test_matched_levels_give_the_paired_difference_and_its_sem():
    rows = matched({"A": A, "B": B}, [1.5, 3.0, 9.0], reference="A")
    a, b = rows["A"], rows["B"]
    assert a[0].error == pytest.approx(85.0) and math.isnan(a[0].difference)
    assert a[1].error == pytest.approx(69.0) and a[1].error_sem == pytest.approx(1.0)
    # B is A + 5 on every run: a paired difference of exactly 5, zero spread
    assert b[1].difference == pytest.approx(5.0) and b[1].difference_sem == pytest.approx(0.0)
    assert b[1].runs == 2
    assert math.isnan(b[2].error) and math.isnan(b[2].difference)  # outside both fronts


def test_paired_sem_uses_only_shared_runs():
    """A front missing run 1 at one beta compares on run 0 alone there."""
    C = [point(100, [95.0, 90.0], [1.0, 1.0]), FrontPoint(50, {0: 81.0}, {0: 2.0})]
    rows = matched({"A": A, "C": C}, [1.5], reference="A")
    c = rows["C"][0]
    assert c.runs == 1 and c.difference == pytest.approx((95.0 + 81.0) / 2 - 85.0)
    assert math.isnan(c.difference_sem)


def test_from_records_keeps_finished_runs():
    recs = [
        {"index": 0, "status": "ok", "metrics": {"avg_location_error": 10.0, "avg_comm_cost": 1.0}},
        {"index": 1, "status": "error", "metrics": {}},
        {"index": 2, "status": "ok", "metrics": {"avg_location_error": 14.0, "avg_comm_cost": 3.0}},
    ]
    p = FrontPoint.from_records(50.0, recs)
    assert p.error == {0: 10.0, 2: 14.0} and p.mean_comm == 2.0
    assert p.mean_error == pytest.approx(np.mean([10.0, 14.0]))


def test_levels_span_the_union_of_the_reaches_and_separated_reads_the_sem():
    """Front D reaches only comm 1-2 (A 1-4): the levels run over 1-4 (D is out of reach
    above 2, not the levels cut to D's range). At comm 2 D is 1 below A on one run and 3 on
    the other (difference -2 +- 1): below A beyond 1.5 SEM, not beyond 3; at comm 1 it is
    +1 and -1 (0 +- 1): at no level."""
    D = [point(100, [91.0, 91.0], [1.0, 1.0]), point(50, [79.0, 75.0], [2.0, 2.0])]
    assert reach(A) == (1.0, 4.0) and reach(D) == (1.0, 2.0)
    levels = comm_levels({"A": A, "D": D}, n=4)
    assert levels == pytest.approx([1.0, 2.0, 3.0, 4.0])
    rows = matched({"A": A, "D": D}, levels, reference="A")
    d = rows["D"]
    assert [math.isfinite(m.error) for m in d] == [True, True, False, False]
    assert d[1].difference == pytest.approx(-2.0) and d[1].difference_sem == pytest.approx(1.0)
    assert separated(d, z=1.5) == ([2.0], [])  # level 1: +1 and -1, 0 +- 1
    assert separated(d, z=3.0) == ([], [])
    assert separated(rows["A"], z=1.0) == ([], [])  # the reference: no difference (NaN)


def test_same_beta_pairs_error_and_comm_by_beta_and_run():
    """B is A + 5 in error at every beta, at the same comm; a front missing a beta has
    no row there."""
    rows = same_beta(B, A)
    assert [r.beta for r in rows] == [100, 1, 50]
    assert all(r.error == pytest.approx(5.0) and r.error_sem == pytest.approx(0.0) for r in rows)
    assert all(r.comm == pytest.approx(0.0) and r.runs == 2 for r in rows)
    E = [point(1, [50.0, 60.0], [3.0, 5.0])]  # beta 1 only: -10 and +2 against A's 60, 58
    (row,) = same_beta(E, A)
    assert (
        row.beta == 1 and row.error == pytest.approx(-4.0) and row.error_sem == pytest.approx(6.0)
    )
    assert row.comm == pytest.approx(0.0) and row.comm_sem == pytest.approx(1.0)


def test_objective_target_fails_only_when_an_objective_is_below_beyond_2_sem_at_beta_1():
    """The decision's target reads the same-beta rows at the scene's default beta (1 in
    scenarios/two_uav.yaml): -3 +- 1 beats the shipped objective, -1 +- 1 does not, and a
    row at another beta is not read, beside a beta-1 row or alone."""

    def panel_rows(scene, rows):
        """A panel whose objective X has a same-beta row per (beta, difference, sem)."""
        diffs = [
            {"beta": b, "error": d, "error_sem": e, "comm": 0.0, "comm_sem": 0.0}
            for b, d, e in rows
        ]
        return {"scene": scene, "steps": 40, "same_beta": {"X": diffs}}

    def panel(diff, sem, beta=1.0):
        return panel_rows("two_uav", [(beta, diff, sem)])

    def status(*panels):
        return objective_target({"panels": list(panels)})

    assert status(panel(-1.0, 1.0))["status"] == "PASS"
    failed = status(panel(-1.0, 1.0), panel(-3.0, 1.0))
    assert failed["status"] == "FAIL"
    assert failed["by_objective"]["shipped"]["numbers"]["beaten_on"] == [
        "two_uav 40 steps, beta 1: X"
    ]
    # a row at beta 50 beside the one at beta 1 is not read: -3 +- 1 there would fail the
    # target, the beta-1 row's -1 +- 1 passes it, and the panel's lowest is the beta-1 row's
    both = status(panel_rows("two_uav", [(50.0, -3.0, 1.0), (1.0, -1.0, 1.0)]))
    assert both["status"] == "PASS"
    numbers = both["by_objective"]["shipped"]["numbers"]
    assert numbers["beaten_on"] == []
    lowest = numbers["lowest_other_by_panel"]["two_uav 40 steps, beta 1"]
    assert lowest == {"lowest_other": "X", "difference": -1.0, "sem": 1.0}
    # and the other way round: beta 50's +1 +- 1 does not hide beta 1's -3 +- 1
    assert status(panel_rows("two_uav", [(50.0, 1.0, 1.0), (1.0, -3.0, 1.0)]))["status"] == "FAIL"
    # a panel with no row at beta 1 is no evidence, whatever its difference at beta 50
    for diff in (-3.0, 0.0, 3.0):
        assert status(panel(diff, 1.0, beta=50.0))["status"] == "FAIL"
