"""The Fig 9 window study's verdicts, against hand-made paired runs."""

from __future__ import annotations

import pytest

from nbo_casadi.reproduction import fig9_study as f9
from nbo_casadi.reproduction.paper import FIXED, nbo


def recs(pairs):
    return [
        {
            "index": i,
            "status": "ok",
            "metrics": {"avg_location_error": e, "avg_comm_cost": c},
        }
        for i, (e, c) in enumerate(pairs)
    ]


def cell_from(table):
    def cell(scene, over, runs=None):
        assert scene == "three_uav"
        return table.get(tuple(sorted(over.items())))

    return cell


FIX = recs([(100.0, 4.0), (110.0, 4.4), (90.0, 3.6), (105.0, 4.2)])


def table(by_beta):
    out = {tuple(sorted(FIXED.items())): FIX}
    for b, pairs in by_beta.items():
        out[tuple(sorted(nbo(b).items()))] = recs(pairs)
    return out


def test_a_beta_clearly_inside_both_bounds_is_a_window(monkeypatch):
    monkeypatch.setattr(f9, "FIG9_BETAS", (60, 90))
    # beta 60: error 1.0x, comm 0.25x of fixed on every run (both met);
    # beta 90: comm 0.75x (missed) at the same error
    inside = [(e, 0.25 * c) for e, c in ((100, 4.0), (110, 4.4), (90, 3.6), (105, 4.2))]
    outside = [(e, 0.75 * c) for e, c in ((100, 4.0), (110, 4.4), (90, 3.6), (105, 4.2))]
    res = f9.fig9_results(cell_from(table({60: inside, 90: outside})), 4)
    rows = {r["beta"]: r for r in res["rows"]}
    assert rows[60]["comm"]["verdict"] == "met" and rows[60]["error"]["verdict"] == "met"
    assert rows[60]["comm"]["mean"] == pytest.approx(-0.25 * 4.05)
    assert rows[60]["error"]["mean"] == pytest.approx(-0.1 * 101.25)
    assert rows[90]["comm"]["verdict"] == "missed"
    assert rows[60]["comm_ratio"] == pytest.approx(0.25)
    assert res["window"] == "yes" and res["window_betas"] == [60]


def test_no_window_when_every_beta_misses_and_undecided_when_noise_hides_it(monkeypatch):
    monkeypatch.setattr(f9, "FIG9_BETAS", (70,))
    worse = [(1.3 * e, 0.3 * c) for e, c in ((100, 4.0), (110, 4.4), (90, 3.6), (105, 4.2))]
    assert f9.fig9_results(cell_from(table({70: worse})), 4)["window"] == "no"
    # error 1.1x on average, but +-20 run to run: neither bound clears 0
    noisy = [(110 + 20, 1.0), (121 - 20, 1.0), (99 + 20, 1.0), (115.5 - 20, 1.0)]
    res = f9.fig9_results(cell_from(table({70: noisy})), 4)
    assert res["rows"][0]["error"]["verdict"] == "undecided" and res["window"] == "undecided"
