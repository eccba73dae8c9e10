"""The Python face (``import nbo_casadi as nbo``): scenarios from files and mappings with the
CLI's validation, a run and its plots, a study, and the examples that use them."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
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


def _run_example(tmp_path, script, *args):
    """The example's printed lines (exit code 0 asserted)."""
    env = {**os.environ, "NBO_COMPILE": "0"}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.splitlines()


def test_the_custom_scene_example_prints_the_metrics_it_saves(tmp_path):
    """Its table has a row per policy with the four metrics it names, each the saved run's
    to the printed 3 decimals; the saved runs agree with their own logs (the error and comm
    cost recomputed from each step's tracks and messages, GOSPA within its bound by the
    error, the least distance between steps below the least at the steps), and greedy,
    which never talks, prints a zero comm cost."""
    lines = _run_example(tmp_path, "custom_scene.py", "--steps", "2")
    header, *rows, wrote = lines
    keys = header.split()[1:]
    assert header.split()[0] == "policy"
    assert keys == [
        "avg_location_error",
        "avg_gospa",
        "avg_comm_cost",
        "min_uav_distance_between_steps",
    ]
    assert wrote == f"wrote {tmp_path}/nbo and {tmp_path}/greedy"
    printed = {row.split()[0]: [float(v) for v in row.split()[1:]] for row in rows}
    assert list(printed) == ["nbo", "greedy"]
    for policy, numbers in printed.items():
        assert (tmp_path / policy / "report.png").stat().st_size > 10_000
        data = json.loads((tmp_path / policy / "results.json").read_text())
        m, steps = data["metrics"], data["steps"]
        assert data["policy"] == policy and m["steps"] == len(steps) == 2
        for key, value in zip(keys, numbers, strict=True):
            assert math.isfinite(value) and value == pytest.approx(m[key], abs=5e-4), key
        errors, comms, least_at = [], [], []
        for step in steps:
            truth = np.array(step["targets"])[:, 0:2]
            means = np.array([t["means"] for t in step["tracks"]])[:, :, 0:2]
            errors.append(np.mean(np.sum((means - truth) ** 2, axis=-1)))
            comms.append(sum(msg["path_cost"] for msg in step["messages"]))
            uavs = np.array(step["uavs"])[:, 0:2]
            least_at.append(min(math.dist(a, b) for i, a in enumerate(uavs) for b in uavs[i + 1 :]))
        assert m["avg_location_error"] == pytest.approx(np.mean(errors), rel=1e-12)
        assert m["avg_comm_cost"] == pytest.approx(np.mean(comms), rel=1e-12, abs=1e-12)
        # per agent, GOSPA^2 (p = 2) is at most the identity pairing's sum of squared errors,
        # M times the agent's error: the run's mean GOSPA is within sqrt(M x its error)
        n_targets = len(steps[0]["targets"])
        assert 0 < m["avg_gospa"] <= math.sqrt(n_targets * m["avg_location_error"])
        assert 0 < m["min_uav_distance_between_steps"] <= min(least_at) + 1e-9
    assert printed["greedy"][2] == 0.0  # greedy sends nothing
    assert printed["nbo"][2] > 0.0  # four UAVs crossing: nbo talks


def test_the_small_study_example_prints_the_means_of_its_runs(tmp_path):
    """A row per cell, greedy first, with its run count and the mean error and comm cost of
    its runs in results.jsonl; every cell ran the same seeds; greedy's comm is zero and
    fixed's, which talks every step, positive."""
    lines = _run_example(tmp_path, "small_study.py", "--runs", "2", "--steps", "2")
    *rows, wrote = lines
    assert wrote == f"wrote {tmp_path / 'paired_location_error.png'} and the ECDFs beside it"
    assert (tmp_path / "paired_location_error.png").stat().st_size > 10_000
    records = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert len(records) == 3 * 2 and all(r["status"] == "ok" for r in records)
    seeds = {}
    for r in records:
        seeds.setdefault(r["index"], set()).add(r["seed"])
    assert sorted(seeds) == [0, 1] and all(len(s) == 1 for s in seeds.values())  # paired
    printed = {}
    for row in rows:
        cell, runs_word, runs, err_word, err, comm_word, comm = row.split()
        assert (runs_word, err_word, comm_word) == ("runs", "error", "comm")
        printed[cell] = (int(runs), float(err), float(comm))
    assert list(printed) == ["policy=greedy", "policy=nbo", "policy=fixed"]
    for cell, (runs, err, comm) in printed.items():
        mine = [r["metrics"] for r in records if r["cell"] == cell]
        assert runs == len(mine) == 2
        want_err = np.mean([x["avg_location_error"] for x in mine])
        want_comm = np.mean([x["avg_comm_cost"] for x in mine])
        assert err == pytest.approx(want_err, abs=5e-3) and err > 0, cell
        assert comm == pytest.approx(want_comm, abs=5e-4), cell
    assert printed["policy=greedy"][2] == 0.0 and printed["policy=fixed"][2] > 0.0
