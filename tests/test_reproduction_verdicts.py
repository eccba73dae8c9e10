"""The reproduction tool's statistics and verdicts on hand-made run records: each mean,
standard error, ratio and paired figure by hand, and every verdict and PASS/FAIL target on
both sides of its threshold (at the threshold itself where it is inclusive)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from nbo_casadi.reproduction.paper import (
    BETAS,
    CENTRAL,
    COMM,
    DIST,
    ERR,
    FIXED,
    GREEDY,
    REFERENCES,
    TRADEOFF_BETAS,
    nbo,
)
from nbo_casadi.reproduction.plan import cell_key, sensitivity_variants
from nbo_casadi.reproduction.stats import (
    first,
    mean,
    mean_sem,
    objective_rows,
    ok,
    paired,
    paired_fraction_lower,
    pass_fail,
    ratio,
    sem,
    stats_row,
    tradeoff_curve,
    tradeoff_point,
    values,
)
from nbo_casadi.reproduction.verdicts import (
    SENS_VERDICTS,
    distance_within_2x,
    fig9_tradeoff_target,
    paper_claims,
    reproduction_targets,
    sensitivity_table,
    verdict,
)


def record(index, err=10.0, comm=1.0, dist=50.0, status="ok"):
    metrics = {ERR: err, COMM: comm, DIST: dist} if status == "ok" else {}
    return {"index": index, "status": status, "metrics": metrics}


def runs(errs, comms=None, dists=None):
    """Finished runs 0, 1, ... with these errors (and comm costs, distances)."""
    n = len(errs)
    comms = [1.0] * n if comms is None else comms
    dists = [50.0] * n if dists is None else dists
    return [record(i, e, c, d) for i, (e, c, d) in enumerate(zip(errs, comms, dists, strict=True))]


class Cells:
    """A CellRecords of hand-made cells: ``cells(scene, over, runs)`` as the tool's."""

    def __init__(self):
        self.table: dict[tuple, list[dict]] = {}
        self.asked: list[tuple] = []

    def set(self, scene, over, recs):
        self.table[(scene, cell_key(over))] = recs
        return self

    def __call__(self, scene, over, runs=None):
        self.asked.append((scene, cell_key(over), runs))
        recs = self.table[(scene, cell_key(over))]
        return recs if runs is None else first(recs, runs)


# ----- stats -------------------------------------------------------------------------------------
def test_finished_runs_first_runs_and_values():
    recs = [record(0, 4.0), record(1, status="error"), record(2, 8.0), record(3, 30.0)]
    assert [r["index"] for r in ok(recs)] == [0, 2, 3]
    assert [r["index"] for r in first(recs, 3)] == [0, 1, 2]
    assert values(first(recs, 3), ERR) == [4.0, 8.0]  # the failed run has no metric
    assert mean(first(recs, 3), ERR) == 6.0
    assert pass_fail(True) == "PASS" and pass_fail(False) == "FAIL"


def test_mean_and_standard_error_by_hand():
    # 1, 2, 3, 4: mean 2.5, sample variance (2.25 + 0.25 + 0.25 + 2.25) / 3 = 5/3
    m, s = mean_sem([1.0, 2.0, 3.0, 4.0])
    assert m == 2.5 and s == pytest.approx(math.sqrt(5 / 3) / 2, rel=1e-15)
    m, s = mean_sem([7.0])
    assert m == 7.0 and math.isnan(s)  # one run: no standard error
    assert all(math.isnan(x) for x in mean_sem([]))
    recs = runs([1.0, 2.0, 3.0, 4.0]) + [record(4, status="error")]
    assert mean(recs, ERR) == 2.5 and sem(recs, ERR) == pytest.approx(math.sqrt(5 / 3) / 2)
    assert math.isnan(mean([record(0, status="error")], ERR))


def test_ratio_is_nan_unless_the_denominator_is_positive():
    assert ratio(3.0, 2.0) == 1.5 and ratio(0.0, 2.0) == 0.0
    for b in (0.0, -1.0, float("nan")):
        assert math.isnan(ratio(1.0, b))


def test_paired_reads_the_runs_both_cells_finished_in_index_order():
    a = [record(2, 5.0), record(0, 1.0), record(1, status="error"), record(3, 7.0)]
    b = [record(0, 2.0), record(1, 9.0), record(2, 5.0)]  # run 3 missing
    va, vb = paired(a, b, ERR)
    np.testing.assert_array_equal(va, [1.0, 5.0])  # runs 0 and 2
    np.testing.assert_array_equal(vb, [2.0, 5.0])
    # a lower on run 0, tied on run 2: a tie is not lower
    assert paired_fraction_lower(a, b, ERR) == 0.5
    assert paired_fraction_lower(b, a, ERR) == 0.0
    assert math.isnan(paired_fraction_lower(a, [record(1, 0.0)], ERR))  # nothing shared


def test_rows_and_points_of_a_cell():
    recs = runs([10.0, 20.0, 30.0], [1.0, 2.0, 6.0], [40.0, 50.0, 90.0])
    recs.append(record(3, status="error"))
    assert stats_row("x", recs) == {
        "cell": "x",
        "runs": 3,
        "error": 20.0,
        "comm": 3.0,
        "distance": 60.0,
    }
    point = tradeoff_point(recs)
    assert point["runs"] == 3 and point["error"] == 20.0 and point["comm"] == 3.0
    assert point["error_sem"] == pytest.approx(10.0 / math.sqrt(3))  # sd 10
    assert point["comm_sem"] == pytest.approx(math.sqrt(7.0) / math.sqrt(3))  # var (4+1+9)/2
    assert point["distance"] == 60.0


def test_tradeoff_curve_reads_the_first_runs_of_each_beta_and_reference():
    cells = Cells()
    for b in TRADEOFF_BETAS:  # error 10 + beta; a third run that must not be read
        cells.set("three_uav", nbo(b), runs([10.0 + b, 10.0 + b, 1e6]))
    for k, over in enumerate(REFERENCES.values()):
        cells.set("three_uav", over, runs([100.0 + k, 100.0 + k, 1e6]))
    curve = tradeoff_curve(cells, "three_uav", 2)
    assert curve["scene"] == "three_uav" and curve["runs"] == 2
    assert [p["beta"] for p in curve["nbo"]] == list(TRADEOFF_BETAS)
    assert [p["error"] for p in curve["nbo"]] == [10.0 + b for b in TRADEOFF_BETAS]
    assert all(p["runs"] == 2 and p["error_sem"] == 0.0 for p in curve["nbo"])
    assert {k: p["error"] for k, p in curve["references"].items()} == {
        "greedy": 100.0,
        "fixed": 101.0,
        "centralized": 102.0,
    }


def test_objective_rows_pair_the_two_objectives_per_beta():
    cells = Cells()
    for b in BETAS:
        # the shipped objective lower on runs 0 and 1 of 3, Eq. 6 on run 2
        cells.set("two_uav", nbo(b), runs([1.0 * b, 2.0 * b, 9.0 * b]))
        cells.set("two_uav", nbo(b, "none"), runs([2.0 * b, 3.0 * b, 5.0 * b]))
    for over in REFERENCES.values():
        cells.set("two_uav", over, runs([50.0, 50.0, 50.0]))
    out = objective_rows(cells, {"runs_beta": 3})
    assert out["scene"] == "two_uav" and out["runs"] == 3
    rows = out["nbo"]
    assert [(r["beta"], r["ectg"]) for r in rows] == [
        (b, e) for b in BETAS for e in ("shipped", "none")
    ]
    for r in rows:
        want = (12.0 if r["ectg"] == "shipped" else 10.0) * r["beta"] / 3
        assert r["error"] == pytest.approx(want)
        frac = r["paired_fraction_lower_error_than_other"]
        assert frac == pytest.approx(2 / 3 if r["ectg"] == "shipped" else 1 / 3)
    assert [r["cell"] for r in out["references"]] == list(REFERENCES)


# ----- verdicts ----------------------------------------------------------------------------------
def test_verdict_of_its_parts():
    assert verdict([True, True]) == "reproduced"
    assert verdict([True, False]) == verdict([False, True]) == "partly reproduced"
    assert verdict([False, False]) == "not reproduced"


@pytest.mark.parametrize(
    "d100, holds",
    [
        ([20.0] * 10, True),  # exactly 2x on every seed
        ([20.0] * 9 + [20.5], False),  # 90 % within, but the mean is 2.005x
        ([25.0, 15.0] + [20.0] * 8, True),  # mean 2x, 90 % of the seeds within
        ([25.0, 25.0, 10.0, 10.0] + [20.0] * 6, False),  # mean 1.9x, only 80 % within
    ],
)
def test_distance_within_2x_on_average_and_on_90_percent_of_the_seeds(d100, holds):
    r1 = [record(i, dist=10.0) for i in range(10)]
    r100 = [record(i, dist=d) for i, d in enumerate(d100)]
    passed, numbers = distance_within_2x(r1, r100)
    assert passed is holds
    assert numbers["mean_target_uav_distance"] == {1: 10.0, 100: pytest.approx(np.mean(d100))}
    assert numbers["paired_runs"] == 10
    assert numbers["ratio_100_over_1"] == pytest.approx(np.mean(d100) / 10.0)


def test_distance_within_2x_pairs_the_seeds_and_fails_on_none():
    # run 0 failed at beta 1, run 2 missing at beta 100: runs 1 and 3 pair, both within
    r1 = [record(0, status="error"), record(1, dist=10.0), record(2, dist=10.0)]
    r1.append(record(3, dist=30.0))
    r100 = [record(0, dist=500.0), record(1, dist=20.0), record(3, dist=40.0)]
    passed, numbers = distance_within_2x(r1, r100)
    assert passed and numbers["paired_runs"] == 2
    assert numbers["mean_target_uav_distance"] == {1: 20.0, 100: 30.0}
    assert numbers["paired_fraction_within_2x"] == 1.0
    passed, numbers = distance_within_2x(r1, [])
    assert not passed and numbers["paired_runs"] == 0
    assert math.isnan(numbers["paired_fraction_within_2x"])


N = {"runs_beta": 2, "runs_greedy": 3, "runs_fixed": 2, "runs_central": 2}


def paper_cells(
    e=(20.0, 30.0, 40.0),
    c=(4.0, 2.0, 1.0),
    greedy=50.0,
    fixed=(20.0, 6.0),
    nbo3=(20.0, 3.0),
    central=20.0,
):
    """The paper study's cells: nbo on two_uav at beta 1, 50, 100 with errors ``e`` and
    comm ``c`` (beta 1's third run, read by the greedy comparison only, equal to the first
    two), greedy; fixed and nbo (beta 1 and 50) on three_uav as (error, comm); centralized."""
    cells = Cells()
    for b, eb, cb in zip(BETAS, e, c, strict=True):
        cells.set("two_uav", nbo(b), runs([eb] * 3, [cb] * 3))
    cells.set("two_uav", GREEDY, runs([greedy] * 3))
    cells.set("three_uav", FIXED, runs([fixed[0]] * 2, [fixed[1]] * 2))
    for b in (1, 50):
        cells.set("three_uav", nbo(b), runs([nbo3[0]] * 2, [nbo3[1]] * 2))
    cells.set("two_uav", CENTRAL, runs([central] * 2))
    return cells


def claims_of(cells):
    """paper_claims with two studies of one nbo cell each, decision times 0.4, 0.6, 2.0 s."""
    studies, outcomes = {}, {}
    for scene, times in (("two_uav", (0.4, 0.6, 2.0)), ("three_uav", (1.0, 3.0, 5.0))):
        studies[scene] = SimpleNamespace(cells=[SimpleNamespace(name="nbo1", overrides=nbo(1))])
        recs = [
            {"cell": "nbo1", "index": i, "status": "ok", "metrics": {}, "timing": {}}
            for i in range(3)
        ]
        for r, t in zip(recs, times, strict=True):
            r["timing"] = {"decision_time_median": t, "wall_time": 1.0}
        outcomes[scene] = SimpleNamespace(records=recs)
    claims = paper_claims(cells, N, {"planner.horizon": 6}, studies, outcomes)
    return {c["claim"].split(" (")[0].split(":")[0]: c for c in claims}


def test_paper_claims_beta_trend_is_non_strict():
    key = "beta up -> location error up, comm cost down"
    assert claims_of(paper_cells())[key]["verdict"] == "reproduced"
    flat = claims_of(paper_cells(e=(30.0, 30.0, 30.0), c=(2.0, 2.0, 2.0)))[key]
    assert flat["verdict"] == "reproduced"  # equal means: not against the trend
    dip = claims_of(paper_cells(e=(30.0, 29.0, 40.0)))[key]
    assert dip["verdict"] == "partly reproduced"
    assert not dip["numbers"]["error_nondecreasing"] and dip["numbers"]["comm_nonincreasing"]
    both = claims_of(paper_cells(e=(30.0, 29.0, 40.0), c=(1.0, 2.0, 1.0)))[key]
    assert both["verdict"] == "not reproduced"
    assert claims_of(paper_cells())[key]["numbers"]["runs_per_beta"] == {1: 2, 50: 2, 100: 2}


@pytest.mark.parametrize(
    "greedy, want",
    [
        (50.0, "reproduced"),  # 2.5x exactly
        (49.0, "partly reproduced (nbo better, by less)"),  # 2.45x
        (20.5, "partly reproduced (nbo better, by less)"),  # 1.025x
        (20.0, "not reproduced"),  # 1x: not better
        (10.0, "not reproduced"),
    ],
)
def test_paper_claims_greedy_ratio_thresholds(greedy, want):
    claim = claims_of(paper_cells(greedy=greedy))["Dec-POMDP vs greedy"]
    assert claim["verdict"] == want
    numbers = claim["numbers"]
    assert numbers["ratio_greedy_over_nbo"] == greedy / 20.0
    assert numbers["runs"] == {"nbo": 3, "greedy": 3}  # the greedy comparison's 3 runs
    assert numbers["paired_fraction_nbo_better"] == (1.0 if greedy > 20.0 else 0.0)


@pytest.mark.parametrize(
    "nbo3, want",
    [
        ((20.0, 3.0), "reproduced"),  # fixed's error equal, nbo's comm exactly half
        ((21.0, 2.0), "reproduced"),
        ((19.0, 3.0), "partly reproduced"),  # nbo's error below fixed's
        ((20.0, 3.5), "partly reproduced"),  # more than half of fixed's comm
        ((19.0, 3.5), "not reproduced"),
    ],
)
def test_paper_claims_fig9_thresholds(nbo3, want):
    claims = claims_of(paper_cells(fixed=(20.0, 6.0), nbo3=nbo3))
    fig9 = [c for k, c in claims.items() if "Fig 9" in c["claim"]]
    assert len(fig9) == 2  # at beta 1 and at beta 50
    for claim in fig9:
        assert claim["verdict"] == want
        assert claim["numbers"]["comm_ratio_nbo_over_fixed"] == nbo3[1] / 6.0


def test_paper_claims_centralized_and_the_decision_time():
    claims = claims_of(paper_cells(central=20.0))
    central = claims["beyond the paper"]
    assert central["verdict"] == "as expected"  # equal: centralized not worse
    assert claims_of(paper_cells(central=20.5))["beyond the paper"]["verdict"] == "not as expected"
    assert central["numbers"]["ratio_nbo_over_centralized"] == 1.0
    timing = claims["5.2 s per UAV per decision, H = 6, MATLAB fmincon, Intel i7-860"]
    assert timing["numbers"]["median_decision_time_two_uav_nbo_s"] == 0.6
    assert timing["numbers"]["median_decision_time_three_uav_nbo_s"] == 3.0
    assert timing["numbers"]["horizon"] == 6


def target_cells(
    e=(20.0, 30.0, 40.0), c=(4.0, 2.0, 1.0), greedy=50.0, d=(10.0, 20.0), central=16.0, none=None
):
    """The targets' cells: nbo (shipped and Eq. 6, alike unless ``none`` gives Eq. 6's
    errors) at the three betas, greedy, centralized; distances d at beta 1 and 100."""
    cells = Cells()
    for ectg, errors in (("shipped", e), ("none", none or e)):
        for b, eb, cb in zip(BETAS, errors, c, strict=True):
            dist = {1: d[0], 100: d[1]}.get(b, 15.0)
            cells.set("two_uav", nbo(b, ectg), runs([eb] * 3, [cb] * 3, [dist] * 3))
    cells.set("two_uav", GREEDY, runs([greedy] * 3))
    cells.set("two_uav", CENTRAL, runs([central] * 2))
    return cells


def targets_of(cells):
    return {t["target"].split(":")[0]: t for t in reproduction_targets(cells, N)}


MONOTONE = "beta 1 -> 50 -> 100"
BELOW_GREEDY = "nbo mean error <= greedy's at every beta in {1, 50, 100}"


def test_targets_monotone_is_strict():
    assert targets_of(target_cells())[MONOTONE]["status"] == "PASS"
    for e, c in [((20.0, 20.0, 40.0), (4.0, 2.0, 1.0)), ((20.0, 30.0, 40.0), (4.0, 2.0, 2.0))]:
        t = targets_of(target_cells(e=e, c=c))[MONOTONE]
        assert t["status"] == "FAIL"  # a tie is not a rise (or a fall)
    # the Eq. 6 cells are judged on their own, beside the shipped objective's
    t = targets_of(target_cells(none=(20.0, 45.0, 40.0)))[MONOTONE]
    assert t["status"] == "PASS" and t["by_objective"]["none"]["status"] == "FAIL"


@pytest.mark.parametrize("e100, status", [(50.0, "PASS"), (50.5, "FAIL")])
def test_targets_below_greedy_at_every_beta(e100, status):
    t = targets_of(target_cells(e=(20.0, 30.0, e100), greedy=50.0))[BELOW_GREEDY]
    assert t["status"] == status  # equal to greedy's counts as not above it
    assert t["by_objective"]["shipped"]["numbers"]["mean_location_error_greedy"] == 50.0


@pytest.mark.parametrize("e1, status", [(20.0, "PASS"), (20.25, "FAIL")])
def test_targets_forty_percent_of_greedy(e1, status):
    assert 0.4 * 50.0 == 20.0  # the threshold itself is exact
    targets = [
        t
        for t in reproduction_targets(target_cells(e=(e1, 30.0, 40.0), central=e1), N)
        if t["target"].startswith("beta 1: nbo mean error <= 0.4")
    ]
    (t,) = targets
    assert t["status"] == status
    shipped, none = t["by_objective"]["shipped"]["numbers"], t["by_objective"]["none"]["numbers"]
    assert shipped["runs"] == 3 and none["runs"] == 2  # greedy's runs; Eq. 6: the beta cells'
    assert shipped["ratio_nbo_over_greedy"] == e1 / 50.0


@pytest.mark.parametrize("d100, status", [(20.0, "PASS"), (20.5, "FAIL")])
def test_targets_distance_within_twice_beta_1s(d100, status):
    (t,) = [
        t
        for t in reproduction_targets(target_cells(d=(10.0, d100)), N)
        if t["target"].startswith("beta 100: mean target-to-nearest-UAV distance")
    ]
    assert t["status"] == status
    assert t["by_objective"]["shipped"]["numbers"]["paired_runs"] == 2


@pytest.mark.parametrize("central, status", [(16.0, "PASS"), (15.9, "FAIL")])
def test_targets_decentralized_within_25_percent_of_centralized(central, status):
    assert 1.25 * 16.0 == 20.0
    (t,) = [
        t
        for t in reproduction_targets(target_cells(central=central), N)
        if "within 25 % of centralized" in t["target"]
    ]
    assert t["status"] == t["by_objective"]["shipped"]["status"] == status
    assert t["by_objective"]["shipped"]["numbers"]["ratio_nbo_over_centralized"] == 20.0 / central


@pytest.mark.parametrize(
    "point, good",
    [
        ({"error": 22.0, "comm": 2.0}, True),  # 1.1x the error, half the comm: both at the edge
        ({"error": 22.5, "comm": 2.0}, False),
        ({"error": 22.0, "comm": 2.25}, False),
        ({"error": 10.0, "comm": 1.0}, True),
    ],
)
def test_fig9_tradeoff_target_needs_half_the_comm_at_most_1_1x_the_error(point, good):
    assert 1.1 * 20.0 == 22.0 and 0.5 * 4.0 == 2.0
    curve = {
        "runs": 20,
        "references": {"fixed": {"error": 20.0, "comm": 4.0}},
        "nbo": [{"beta": 1, "error": 15.0, "comm": 4.0}, {"beta": 50, **point}],
    }
    t = fig9_tradeoff_target(curve)
    assert t["status"] == ("PASS" if good else "FAIL")
    numbers = t["by_objective"]["shipped"]["numbers"]
    assert numbers["betas_satisfying"] == ([50] if good else [])
    assert numbers["nbo_error_ratio_by_beta"] == {1: 0.75, 50: point["error"] / 20.0}


def sensitivity_rows(base, pushed):
    """sensitivity_table's rows by variant, each cell's two runs at the numbers ``base``
    (e1, e100, eg errors, c1, c100 comm, d1, d100 distances) with the variant's ``pushed``."""
    cells = Cells()
    variants = sensitivity_variants(40)
    assert [v["name"] for v in variants] == list(pushed)
    for v in [{"name": "baseline"}] + variants:
        scene, extra = v.get("scene", "two_uav"), v.get("over", {})
        x = {**base, **pushed.get(v["name"], {})}
        cells.set(scene, {**nbo(1), **extra}, runs([x["e1"]] * 2, [x["c1"]] * 2, [x["d1"]] * 2))
        cells.set(
            scene, {**nbo(100), **extra}, runs([x["e100"]] * 2, [x["c100"]] * 2, [x["d100"]] * 2)
        )
        cells.set(scene, {**GREEDY, **extra}, runs([x["eg"]] * 2 + [1e6]))  # run 2 not read
    table = sensitivity_table(cells, 2, 40)
    assert table["runs"] == 2 and table["verdicts"] == SENS_VERDICTS
    return {r["variant"]: r for r in table["rows"]}


BASE = {"e1": 20.0, "e100": 50.0, "eg": 50.0, "c1": 4.0, "c100": 1.0, "d1": 10.0, "d100": 20.0}


def failing(row):
    return [k for k, holds in row["verdicts"].items() if not holds]


def test_sensitivity_verdicts_each_on_both_sides_of_its_edge():
    """Baseline: e1 = 20 = 0.4 x greedy's 50, e100 = 50 = greedy's, comm 4 -> 1, distance
    10 -> 20 (exactly 2x): every verdict holds, at the edge of each inclusive one. Each
    variant pushes one number just past one edge, and moves that verdict alone."""
    pushed = {
        "process_noise": {"e1": 20.5},
        "comm_range": {"e100": 20.0},  # e100 = e1: not up
        "speed_min": {"e100": 50.5},
        "far_start": {"d100": 20.5},
        "steps": {"c100": 4.0},  # comm not down
    }
    moved = {
        "process_noise": ["nbo1_le_0.4_greedy"],
        "comm_range": ["beta_up"],
        "speed_min": ["nbo100_le_greedy"],
        "far_start": ["dist100_le_2x"],
        "steps": ["beta_up"],
    }
    rows = sensitivity_rows(BASE, pushed)
    assert list(rows) == ["baseline", *pushed]
    assert failing(rows["baseline"]) == [] and rows["baseline"]["moved"] == []
    for name in pushed:
        assert rows[name]["moved"] == failing(rows[name]) == moved[name], name
    assert rows["baseline"]["error"] == {"nbo1": 20.0, "nbo100": 50.0, "greedy": 50.0}
    assert rows["baseline"]["runs"] == {"nbo1": 2, "nbo100": 2, "greedy": 2}
    assert rows["baseline"]["ratio_nbo1_over_greedy"] == 0.4


def test_sensitivity_moved_is_against_the_baseline_not_the_verdict():
    """The baseline fails the distance verdict (2.05x); a variant that meets it moves it,
    the variants that fail it as the baseline does move nothing."""
    pushed = {"process_noise": {}, "comm_range": {}, "speed_min": {}, "far_start": {"d100": 20.0}}
    rows = sensitivity_rows({**BASE, "d100": 20.5}, pushed | {"steps": {}})
    assert failing(rows["baseline"]) == ["dist100_le_2x"]
    assert rows["far_start"]["moved"] == ["dist100_le_2x"] and failing(rows["far_start"]) == []
    for name in ("process_noise", "comm_range", "speed_min", "steps"):
        assert rows[name]["moved"] == [] and failing(rows[name]) == ["dist100_le_2x"], name
