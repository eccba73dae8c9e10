"""The Python face (``import nbo_casadi as nbo``): scenarios from files and mappings with the
CLI's validation, a run and its plots, a study, and the examples that use them."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import yaml

import nbo_casadi as nbo
from nbo_casadi.cli import solve_main

from .conftest import ROOT, SCENARIOS

SMALL = {"steps": 2, "planner.horizon": 2, "planner.history": 0}


def test_a_bad_mapping_gets_the_clis_message_and_key_path(tmp_path, capsys):
    data = yaml.safe_load((SCENARIOS / "two_uav.yaml").read_text())
    data["uavs"][1]["speed"] = 99.0
    data["sensor"]["bearing_std"] = -1.0
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert solve_main([str(path)]) == 2
    cli = capsys.readouterr().err.strip().removeprefix("nbo-solve: error: ")
    with pytest.raises(nbo.ScenarioError) as exc:
        nbo.make_scenario(data, name=str(path))
    assert str(exc.value) == cli
    assert "'sensor.bearing_std'" in cli  # the key path
    data["sensor"]["bearing_std"] = 0.03
    with pytest.raises(nbo.ScenarioError, match=r"'uavs\[1\].speed' must lie in"):
        nbo.make_scenario(data)


def test_make_scenario_takes_a_file_a_mapping_or_a_scenario_with_overrides():
    from_file = nbo.make_scenario(SCENARIOS / "two_uav.yaml", {"planner.beta": 50})
    assert from_file.beta == 50.0
    again = nbo.make_scenario(from_file, {"steps": 7})
    assert again.steps == 7 and again.beta == 50.0 and again.uav_states == from_file.uav_states
    three = [{"x": 300.0 * j, "y": 0.0, "speed": 20.0, "heading_deg": 90.0} for j in range(3)]
    custom = nbo.make_scenario(from_file.to_dict(), {"uavs": three})  # the counts follow
    assert custom.n_uavs == 3


def test_simulate_returns_the_metrics_the_log_and_plots(tmp_path):
    sc = nbo.make_scenario(SCENARIOS / "two_uav.yaml", SMALL)
    result = nbo.simulate(sc, seed=4, policy="greedy")
    assert isinstance(result, nbo.RunResult)
    assert result.seed == 4 and result.policy == "greedy" and len(result.steps) == 2
    assert {"avg_location_error", "avg_gospa", "avg_ospa"} <= set(result.metrics)
    assert result.save(tmp_path).name == "results.json"
    assert result.plot_report(tmp_path / "report.png").stat().st_size > 10_000
    assert result.plot_trajectories(tmp_path / "t.png").exists()
    assert [p.suffix for p in result.animate(tmp_path / "a.gif")][0] == ".gif"


def test_study_from_a_scenario_built_in_python(tmp_path):
    sc = nbo.make_scenario(SCENARIOS / "two_uav.yaml", SMALL)
    rows = nbo.study(sc, {"policy": ["greedy", "fixed"]}, runs=2, seed=3, out=tmp_path / "s")
    assert [r["cell"] for r in rows] == ["policy=greedy", "policy=fixed"]
    assert all(r["runs"] == 2 and r["failed"] == 0 for r in rows)
    assert (tmp_path / "s" / "scenario.yaml").exists()  # the study's base, resolved
    assert (tmp_path / "s" / "paired_location_error.png").exists()
    # the same call again resumes: nothing to run, the same rows
    again = nbo.study(sc, {"policy": ["greedy", "fixed"]}, runs=2, seed=3, out=tmp_path / "s")
    assert [r["avg_location_error"] for r in again] == [r["avg_location_error"] for r in rows]


@pytest.mark.parametrize(
    "script,args,made",
    [
        ("custom_scene.py", ["--steps", "2"], ["nbo/report.png", "greedy/results.json"]),
        ("small_study.py", ["--runs", "2", "--steps", "2"], ["paired_location_error.png"]),
    ],
)
def test_the_examples_run(tmp_path, script, args, made):
    env = {**os.environ, "NBO_COMPILE": "0"}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    for name in made:
        assert (tmp_path / name).exists(), name
