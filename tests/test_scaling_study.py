"""The reproduction tool's scaling study and the team scenes it runs on: the shipped team
YAMLs are the generator's scenes, every cell a valid scenario of the mode it names, the
statistics on hand-made run records (each by hand), and one small pass end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nbo_casadi import teams
from nbo_casadi.reproduction import main, plan_cells, run_counts
from nbo_casadi.reproduction import plan as plan_module
from nbo_casadi.reproduction import scaling_study as ss
from nbo_casadi.reproduction.paper import SCENARIOS
from nbo_casadi.reproduction.summary import _fmt
from nbo_casadi.scenario import load_scenario


@pytest.mark.parametrize("n", ss.SCALING_SIZES)
def test_the_shipped_team_scenes_are_the_generators(n):
    path = SCENARIOS / f"team_{n}.yaml"
    assert path.read_text() == teams.team_yaml(n)
    shipped = load_scenario(path)
    over = {"planner.coordination": "shared"} if n > teams.SHARED_ABOVE else {}
    generated = teams.team_scenario(n, n, over)
    assert shipped.to_dict() == generated.to_dict()
    assert (shipped.n_uavs, shipped.n_targets, shipped.steps) == (n, n, teams.TEAM_STEPS)
    xs = [u[0] for u in shipped.uav_states]
    assert np.allclose(np.diff(xs), teams.UAV_SPACING) and np.isclose(np.mean(xs), 0.0)
    # the rest is two_uav's
    two = load_scenario(SCENARIOS / "two_uav.yaml").to_dict()
    mine = shipped.to_dict()
    for key in ("uav", "sensor", "network", "target_motion", "solver"):
        assert mine[key] == two[key]


def test_each_cell_is_a_valid_scenario_of_its_mode():
    for n in ss.SCALING_SIZES:
        modes = [m for m in ss.SCALING_MODES if ss.mode_cell(m, n) is not None]
        expected = list(ss.SCALING_MODES)
        if n > ss.REFERENCE_MAX:
            expected = [m for m in expected if m not in ("fixed", "centralized")]
        if n > ss.JOINT_MAX:
            expected.remove("joint")
        if n <= ss.NEIGHBOURS + 1 or n > ss.NEIGHBOURS_MAX:
            expected.remove("neighbours 2")  # K >= N - 1 is the joint plan
        assert modes == expected
        for mode in modes:
            sc = load_scenario(SCENARIOS / f"{ss.team_scene(n)}.yaml", ss.mode_cell(mode, n))
            policy = {"greedy": "greedy", "fixed": "fixed", "centralized": "centralized"}
            assert sc.policy == policy.get(mode, policy.get(mode.split()[0], "nbo"))
            if mode == "fixed shared":
                assert sc.coordination == "shared"
            if sc.policy == "nbo":
                assert sc.beta == ss.SCALING_BETA
                assert sc.coordination == ("shared" if mode == "shared" else "joint")
                assert sc.neighbours == (ss.NEIGHBOURS if mode == "neighbours 2" else 0)


def test_the_plan_runs_every_cell_on_its_team_scene():
    n = run_counts(0.1, None, None)
    plan = plan_cells(["scaling"], n, 40)
    assert set(plan) == {ss.team_scene(k) for k in ss.SCALING_SIZES}
    for k in ss.SCALING_SIZES:
        cells = plan[ss.team_scene(k)]
        assert len(cells) == len(ss.scaling_cells(k))
        assert {p.runs for p in cells.values()} == {2}
        assert {p.full_runs for p in cells.values()} == {20}


def _rec(i, err, comm, least, viol, t_med, t_p95, status="ok"):
    return {
        "index": i,
        "status": status,
        "metrics": {
            "avg_location_error": err,
            "avg_comm_cost": comm,
            "avg_target_uav_distance": 100.0,
            "min_uav_distance": least,
            "separation_violations": viol,
        },
        "timing": {"decision_time_median_warm": t_med, "decision_time_p95_warm": t_p95},
    }


def test_the_statistics_by_hand(monkeypatch):
    monkeypatch.setattr(ss, "SCALING_SIZES", (4,))
    recs = {
        "joint": [_rec(0, 10.0, 2.0, 40.0, 0, 0.2, 0.5), _rec(1, 14.0, 4.0, 30.0, 1, 0.4, 0.9)],
        "shared": [_rec(0, 11.0, 1.0, 50.0, 0, 0.1, 0.2), _rec(1, 16.0, 2.0, 45.0, 0, 0.3, 0.6)],
        "greedy": [
            _rec(0, 20.0, 0.0, 35.0, 0, 0.01, 0.02),
            _rec(1, 18.0, 0.0, 60.0, 0, 0.03, 0.04),
        ],
        "centralized": [_rec(0, 5.0, 0.0, 70.0, 0, 1.0, 2.0), _rec(1, 7.0, 0.0, 80.0, 0, 3.0, 4.0)],
    }
    by_key = {}
    for mode, r in recs.items():
        by_key[tuple(sorted(ss.mode_cell(mode, 4).items()))] = r

    def cell(scene, over, runs=None):
        assert scene == "team_4"
        return by_key.get(tuple(sorted(over.items())))

    res = ss.scaling_results(cell, 2)["sizes"]["4"]
    rows = {r["mode"]: r for r in res["rows"]}
    assert set(rows) == set(recs)
    j = rows["joint"]
    assert j["error"] == pytest.approx(12.0) and j["comm"] == pytest.approx(3.0)
    assert j["error_sem"] == pytest.approx(np.std([10.0, 14.0], ddof=1) / np.sqrt(2))
    assert (j["least_distance"], j["violations"]) == (30.0, 1)
    assert j["time_median"] == pytest.approx(0.3) and j["time_p95"] == pytest.approx(0.9)
    assert j["error_vs_centralized"] == pytest.approx(12.0 / 6.0)
    assert rows["centralized"]["error_vs_centralized"] == pytest.approx(1.0)
    versus = {(v["mode"], v["against"]): v for v in res["versus"]}
    # against joint: shared (greedy and centralized are not compared with joint)
    assert set(versus) == {("shared", "joint"), ("joint", "greedy"), ("shared", "greedy")}
    d = versus[("shared", "joint")]["error"]
    assert d["mean"] == pytest.approx(1.5) and d["sem"] == pytest.approx(0.5)
    assert d["share_lower"] == 0.0
    c = versus[("shared", "greedy")]["comm"]
    assert c["mean"] == pytest.approx(1.5)
    assert versus[("joint", "greedy")]["error"]["share_lower"] == 1.0
    lines = "\n".join(ss.scaling_markdown(ss.scaling_results(cell, 2), _fmt))
    assert "| 4 | joint | 2 | 12.00 (2.00) | 2.00 | 3.000 (1.000) | 30.0 | 1 | 300 | 900 |" in lines


def test_a_small_pass_runs_every_mode_and_draws_the_figure(tmp_path, monkeypatch):
    monkeypatch.setattr(ss, "SCALING_SIZES", (2, 4))
    monkeypatch.setattr(plan_module, "SCALING_SIZES", (2, 4))
    out = tmp_path / "scaling"
    argv = ["--out", str(out), "--runs-scale", "0.1", "--steps", "2", "--horizon", "2"]
    assert main([*argv, "--workers", "1", "--quiet", "--only", "scaling"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (out / summary["figures"]["scaling"]).stat().st_size > 0
    sizes = summary["scaling"]["sizes"]
    assert [r["mode"] for r in sizes["2"]["rows"]] == [
        "joint",
        "shared",
        "greedy",
        "fixed",
        "fixed shared",
        "centralized",
    ]
    assert [r["mode"] for r in sizes["4"]["rows"]] == list(ss.SCALING_MODES)
    for res in sizes.values():
        for r in res["rows"]:
            assert r["runs"] == 2 and r["error"] > 0 and r["time_median"] > 0
            assert r["violations"] == 0 and r["least_distance"] > 25.0
    # two UAVs: shared plans are the joint plan for the agent's own UAV (docs/model.md, 9b)
    joint, shared = (
        next(r for r in sizes["2"]["rows"] if r["mode"] == m) for m in ("joint", "shared")
    )
    assert shared["error"] == pytest.approx(joint["error"], rel=1e-3)
    assert "## Scaling the team" in (out / "summary.md").read_text()
    # --report runs nothing: a pass cut to run 0 at N = 4 is summarized over the runs it has
    path = out / "team_4" / "results.jsonl"
    kept = [ln for ln in path.read_text().splitlines() if json.loads(ln)["index"] == 0]
    path.write_text("\n".join(kept) + "\n")
    assert main([*argv, "--quiet", "--only", "scaling", "--report"]) == 0
    again = json.loads((out / "summary.json").read_text())
    assert path.read_text() == "\n".join(kept) + "\n"
    assert set(again["runs_computed"].values()) == {0}
    assert again["scaling"]["sizes"]["2"]["rows"] == sizes["2"]["rows"]
    assert {r["runs"] for r in again["scaling"]["sizes"]["4"]["rows"]} == {1}
    assert [r["mode"] for r in again["scaling"]["sizes"]["4"]["rows"]] == list(ss.SCALING_MODES)


def test_a_report_of_no_runs_is_bad_input(tmp_path, capsys):
    out = tmp_path / "empty"
    assert main(["--out", str(out), "--quiet", "--only", "scaling", "--report"]) == 2
    assert "holds no finished run" in capsys.readouterr().err
