"""The reproduction tool's sensing study: its cells (every one a valid scenario, the shared
points one cell), its run counts, its statistics on hand-made run records (each mean,
relative error and paired difference by hand), its figures and summary section, and one
small pass end to end whose clutter cells really saw false alarms."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nbo_casadi.reproduction import PAPER, main, plan_cells, run_counts
from nbo_casadi.reproduction import sensing_study as ss
from nbo_casadi.reproduction.paper import COMM, ERR, FIXED, GREEDY, SCENARIOS, nbo
from nbo_casadi.reproduction.plan import cell_key
from nbo_casadi.reproduction.stats import first
from nbo_casadi.reproduction.summary import _fmt
from nbo_casadi.scenario import load_scenario


def test_every_cell_is_a_valid_scenario_and_the_base_sensor_is_one_cell():
    cells = ss.sensing_cells()
    keys = [cell_key(c) for c in cells]
    assert len(keys) == len(set(keys))
    # the ideal sensor (3 policies: unaware is nbo there) and 7 distinct sensors x 4 policies
    settings = {(c.get(ss.RANGE), c.get(ss.PD), c.get(ss.CLUTTER)) for c in cells}
    assert settings == {
        (None, None, None),
        (250.0, 0.9, None),
        (350.0, 0.9, None),
        (500.0, 0.9, None),
        (350.0, 0.5, None),
        (350.0, 0.7, None),
        (350.0, 0.9, 1.0),
        (350.0, 0.9, 4.0),
    }
    assert len(cells) == 3 + 7 * 4
    assert {cell_key(c) for c in cells if ss.RANGE not in c} == {
        cell_key(nbo(1)),
        cell_key(GREEDY),
        cell_key(FIXED),
    }  # the ideal sensor's cells are the other studies' cells
    unaware = [c for c in cells if "planner.sensing_aware" in c]
    assert len(unaware) == 7 and all(c["planner.sensing_aware"] is False for c in unaware)
    assert all(c["policy"] == "nbo" and c["planner.beta"] == 1.0 for c in unaware)
    for scene in ss.SENSING_SCENES:
        for c in cells:
            sc = load_scenario(SCENARIOS / f"{scene}.yaml", c)
            assert sc.sensing == (ss.RANGE in c)
            if ss.RANGE in c:
                assert (sc.max_range, sc.detection_probability) == (c[ss.RANGE], c[ss.PD])
                assert sc.clutter_rate == c.get(ss.CLUTTER, 0.0)


def test_sensor_overrides_leave_the_default_clutter_out():
    assert ss.sensor_overrides(None) == {}
    assert ss.sensor_overrides(ss.CLUTTER, 0.0) == ss.sensor_overrides(ss.RANGE, 350.0)
    assert ss.sensor_overrides(ss.PD, 0.5) == {ss.RANGE: 350.0, ss.PD: 0.5}
    assert ss.sensor_overrides(ss.CLUTTER, 4) == {ss.RANGE: 350.0, ss.PD: 0.9, ss.CLUTTER: 4.0}
    assert ss.policy_cell("nbo unaware", {}) is None
    assert ss.policy_cell("fixed", {ss.RANGE: 250.0}) == {"policy": "fixed", ss.RANGE: 250.0}


@pytest.mark.parametrize("scale, runs", [(1.0, 20), (0.25, 5), (0.15, 3), (0.01, 2)])
def test_the_plan_runs_every_cell_on_both_scenes_with_the_scaled_count(scale, runs):
    assert PAPER["runs_sensing"] == 20
    n = run_counts(scale, None, None)
    plan = plan_cells(("sensing",), n, 40)
    assert set(plan) == set(ss.SENSING_SCENES)
    for cells in plan.values():
        assert set(cells) == {cell_key(c) for c in ss.sensing_cells()}
        assert all(p.runs == runs and p.full_runs == 20 for p in cells.values())
    # shared with the paper study: nbo at beta 1 keeps the larger count
    both = plan_cells(("sensing", "paper"), n, 40)
    assert both["two_uav"][cell_key(nbo(1))].runs == n["runs_greedy"]


def rec(i, err, comm, gospa, missed=0, false=0, swaps=0):
    metrics = {
        ERR: err,
        COMM: comm,
        ss.GOSPA: gospa,
        ss.MISSED: missed,
        ss.FALSE: false,
        ss.SWAPS: swaps,
        "avg_target_uav_distance": 50.0,
    }
    return {"index": i, "status": "ok", "metrics": metrics}


class Table:
    """A CellRecords of hand-made cells: every cell gets the same three runs, shifted per
    policy and sensor so each statistic has a value to compute by hand."""

    SHIFT = {"nbo aware": 0.0, "nbo unaware": 2.0, "greedy": 10.0, "fixed": 20.0}

    def __init__(self):
        self.table = {}
        for key, value in ss.sensor_points():
            sensor = ss.sensor_overrides(key, value)
            for policy in ss.POLICIES:
                over = ss.policy_cell(policy, sensor)
                if over is None:
                    continue
                worse = 0.0 if not sensor else sensor[ss.RANGE] / 10.0  # 25, 35, 50
                worse += 100.0 * sensor.get(ss.CLUTTER, 0.0)
                s = self.SHIFT[policy]
                self.table[cell_key(over)] = [
                    rec(i, 10.0 + s + worse + i, 1.0 + s / 10 + i, 5.0 + s + i, 7, 3 * i, i % 2)
                    for i in range(3)
                ]
        self.asked = []

    def __call__(self, scene, over, runs=None):
        self.asked.append(runs)
        recs = self.table.get(cell_key(over))
        return recs if runs is None or recs is None else first(recs, runs)


def test_results_by_hand():
    table = Table()
    res = ss.sensing_results(table, 3)
    assert set(table.asked) == {3}
    two = res["scenes"]["two_uav"]
    ideal = {r["policy"]: r for r in two["ideal"]}
    assert ideal["nbo aware"]["error"] == pytest.approx(11.0)  # 10, 11, 12
    assert ideal["fixed"]["error"] == pytest.approx(31.0)
    rows = {(r["policy"], r["value"]): r for r in two["axes"][ss.RANGE]["rows"]}
    r = rows[("nbo aware", 250.0)]
    assert r["error"] == pytest.approx(36.0) and r["runs"] == 3
    assert r["error_sem"] == pytest.approx(np.std([35, 36, 37], ddof=1) / np.sqrt(3))
    assert r["error_vs_ideal"] == pytest.approx(36.0 / 11.0 - 1.0)
    assert r["gospa"] == pytest.approx(6.0) and r["comm"] == pytest.approx(2.0)
    assert (r["missed"], r["false_alarms"], r["swaps"]) == (7.0, 3.0, pytest.approx(1 / 3))
    # unaware on the ideal sensor is nbo: its relative error is against nbo's
    assert rows[("nbo unaware", 500.0)]["error_vs_ideal"] == pytest.approx(63.0 / 11.0 - 1.0)
    aw = {a["value"]: a for a in two["axes"][ss.CLUTTER]["awareness"]}
    assert set(aw) == {0.0, 1.0, 4.0}
    assert aw[4.0]["error"]["mean"] == pytest.approx(-2.0) and aw[4.0]["error"]["sem"] == 0.0
    assert aw[4.0]["comm"]["mean"] == pytest.approx(-0.2)
    assert aw[4.0]["gospa"]["share_lower"] == 1.0 and aw[4.0]["error"]["runs"] == 3
    vs = {(v["value"], v["against"]): v for v in two["axes"][ss.PD]["versus"]}
    assert vs[(0.5, "fixed")]["error"]["mean"] == pytest.approx(-20.0)
    assert vs[(0.7, "greedy")]["comm"]["mean"] == pytest.approx(-1.0)
    # the first ``runs`` runs only
    short = ss.sensing_results(Table(), 2)["scenes"]["three_uav"]["axes"][ss.RANGE]["rows"]
    assert all(r["runs"] == 2 for r in short)


def test_results_skip_cells_not_run():
    table = Table()
    drop = cell_key(ss.policy_cell("greedy", ss.sensor_overrides(ss.PD, 0.5)))
    del table.table[drop]
    axis = ss.sensing_results(table, 3)["scenes"]["two_uav"]["axes"][ss.PD]
    assert ("greedy", 0.5) not in {(r["policy"], r["value"]) for r in axis["rows"]}
    assert (0.5, "greedy") not in {(v["value"], v["against"]) for v in axis["versus"]}
    assert (0.5, "fixed") in {(v["value"], v["against"]) for v in axis["versus"]}


def test_figures_and_summary_section(tmp_path):
    res = ss.sensing_results(Table(), 3)
    small = tmp_path / "small"
    small.mkdir()
    figs = ss.sensing_figures(res, tmp_path, small)
    assert set(figs) == {f"sensing_{s}" for s in ss.SENSING_SCENES}
    for path in figs.values():
        assert path.stat().st_size > 0 and (small / path.name).stat().st_size > 0
    text = "\n".join(ss.sensing_markdown(res, _fmt))
    assert text.startswith("## Limited range, missed detections, clutter")
    assert "| nbo aware | 250 | 3 | 36.00 (0.58) | +227.3 % |" in text
    assert text.count("Awareness, aware - unaware (paired):") == 2 * len(ss.SENSING_AXES)


def test_figures_and_summary_of_a_pass_not_finished(tmp_path):
    """--report draws a pass part-way: one scene with no cell run, the other with only the
    ideal sensor's nbo and the clutter axis (a log panel with nothing on it stays linear)."""
    table = Table()
    keep = {cell_key(ss.policy_cell("nbo aware", {}))}
    keep |= {
        cell_key(ss.policy_cell(p, ss.sensor_overrides(ss.CLUTTER, v)))
        for p in ss.POLICIES
        for v in ss.SENSING_AXES[ss.CLUTTER]
    }
    table.table = {k: v for k, v in table.table.items() if k in keep}

    def partial(scene, over, runs=None):
        return table(scene, over, runs) if scene == "two_uav" else None

    res = ss.sensing_results(partial, 3)
    assert res["scenes"]["three_uav"]["ideal"] == []
    assert [r["policy"] for r in res["scenes"]["two_uav"]["ideal"]] == ["nbo aware", "nbo unaware"]
    # the range axis has only its base value, the cell the clutter axis shares with it
    range_rows = res["scenes"]["two_uav"]["axes"][ss.RANGE]["rows"]
    assert {r["value"] for r in range_rows} == {ss.SENSING_BASE[ss.RANGE]}
    figs = ss.sensing_figures(res, tmp_path, None)
    assert all(path.stat().st_size > 0 for path in figs.values())
    text = "\n".join(ss.sensing_markdown(res, _fmt))
    assert "### three_uav" in text


def test_a_small_pass_runs_its_cells_with_their_sensors(tmp_path, monkeypatch):
    """End to end on a smaller grid (the base sensor, and clutter 2 beside it): every cell
    runs with its sensor keys, the clutter cells count false alarms, the summary has every
    row and the figures exist."""
    monkeypatch.setattr(ss, "SENSING_AXES", {ss.CLUTTER: (0.0, 2.0)})
    out = tmp_path / "sens"
    argv = ["--out", str(out), "--runs-scale", "0.01", "--steps", "3", "--horizon", "2"]
    assert main([*argv, "--workers", "1", "--quiet", "--only", "sensing"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    res = summary["sensing"]
    assert res["runs"] == 2 and set(res["scenes"]) == set(ss.SENSING_SCENES)
    for scene, r in res["scenes"].items():
        rows = r["axes"][ss.CLUTTER]["rows"]
        assert {(x["policy"], x["value"]) for x in rows} == {
            (p, v) for p in ss.POLICIES for v in (0.0, 2.0)
        }
        assert all(x["runs"] == 2 and x["error"] > 0 for x in rows)
        assert all(x["false_alarms"] > 0 for x in rows if x["value"] == 2.0)
        assert all(x["false_alarms"] == 0 for x in rows if x["value"] == 0.0)
        assert len(r["axes"][ss.CLUTTER]["awareness"]) == 2
        assert (out / f"sensing_{scene}.png").stat().st_size > 0
    records = [json.loads(line) for line in (out / "two_uav" / "results.jsonl").open()]
    unaware = [x for x in records if x["overrides"].get("planner.sensing_aware") is False]
    assert len(unaware) == 4 and all(x["status"] == "ok" for x in unaware)
    assert "## Limited range, missed detections, clutter" in (out / "summary.md").read_text()
