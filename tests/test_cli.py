"""End-to-end nbo-solve runs and the malformed-scenario cases (exit 2, clear message)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from nbo_casadi.cli import solve_main
from nbo_casadi.results import without_timings

from .conftest import SCENARIOS

TINY = ["--steps", "2"]


def tiny_file(tmp_path, **changes):
    data = yaml.safe_load((SCENARIOS / "two_uav.yaml").read_text())
    data["planner"].update({"horizon": 2, "history": 0, "search": "exhaustive"})
    for key, value in changes.items():
        section, _, sub = key.rpartition(".")
        target = data[section] if section else data
        if value is DELETE:
            del target[sub]
        else:
            target[sub] = value
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


DELETE = object()


def test_nbo_solve_writes_results_and_figure_and_is_reproducible(tmp_path, capsys):
    scene = tiny_file(tmp_path)
    out1, out2 = tmp_path / "a", tmp_path / "b"
    assert solve_main([str(scene), "--out", str(out1), *TINY, "--seed", "3"]) == 0
    table = capsys.readouterr().out
    assert "average target-location error" in table and "solver failures" in table
    assert solve_main([str(scene), "--out", str(out2), *TINY, "--seed", "3", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    r1 = json.loads((out1 / "results.json").read_text())
    r2 = json.loads((out2 / "results.json").read_text())
    assert (out1 / "trajectory.png").stat().st_size > 10_000
    assert r1["seed"] == 3 and r1["scenario"]["steps"] == 2 and len(r1["steps"]) == 2
    assert {"uavs", "tracks", "messages", "decisions"} <= set(r1["steps"][0])
    assert r1["steps"][0]["decisions"][0]["status"] in (
        "Solve_Succeeded",
        "Solved_To_Acceptable_Level",
    )
    assert without_timings(r1) == without_timings(r2)


def test_console_script_runs_as_a_process(tmp_path):
    scene = tiny_file(tmp_path)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "nbo_casadi.cli",
            str(scene),
            "--steps",
            "1",
            "--out",
            str(tmp_path / "o"),
            "--beta",
            "5",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    res = json.loads((tmp_path / "o" / "results.json").read_text())
    assert res["scenario"]["planner"]["beta"] == 5.0


BAD = [
    ({"uav.speed_min": 40.0}, "uav.speed_min"),
    ({"planner.horizon": 0}, "planner.horizon"),
    ({"target_motion.process_noise": -1.0}, "target_motion.process_noise"),
    ({"n_uavs": 3}, "n_uavs"),
    ({"planner.horizn": 3}, "planner.horizn"),
    ({"colour": "red"}, "colour"),
    ({"steps": "many"}, "steps"),
    ({"steps": 2.5}, "steps"),
    ({"network.comm_range": True}, "network.comm_range"),
    ({"policy": "magic"}, "policy"),
    ({"uavs": []}, "uavs"),
    ({"targets": DELETE}, "targets"),
    ({"uav.bank_max_deg": 95.0}, "uav.bank_max_deg"),
    ({"sensor.bearing_std": 0.0}, "sensor.bearing_std"),
    ({"network.delay_steps": -1}, "network.delay_steps"),
    ({"network.delay_steps": 11}, "network.delay_steps"),  # beyond the tracker's buffer
    ({"network.delay_steps": 1.5}, "network.delay_steps"),
    ({"network.loss_probability": 1.2}, "network.loss_probability"),
    ({"network.loss_probability": -0.1}, "network.loss_probability"),
    ({"planner.delay_aware": "yes"}, "planner.delay_aware"),
]


@pytest.mark.parametrize("changes,key", BAD, ids=[k for _, k in BAD])
def test_malformed_scenario_exits_2_naming_key_and_file(tmp_path, capsys, changes, key):
    scene = tiny_file(tmp_path, **changes)
    assert solve_main([str(scene), "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"'{key}'" in err and str(scene) in err
    assert "Traceback" not in err
    assert not (tmp_path / "o" / "results.json").exists()


def test_uav_entry_errors_name_the_item(tmp_path, capsys):
    data = yaml.safe_load((SCENARIOS / "two_uav.yaml").read_text())
    data["uavs"][1]["speed"] = 50.0
    data["uavs"][0]["altitude"] = 3.0
    for bad, key in ((data, "uavs[0].altitude"),):
        path = tmp_path / "s.yaml"
        path.write_text(yaml.safe_dump(bad))
        assert solve_main([str(path), "--quiet"]) == 2
        assert key in capsys.readouterr().err
    del data["uavs"][0]["altitude"]
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    assert solve_main([str(path), "--quiet"]) == 2
    assert "uavs[1].speed" in capsys.readouterr().err


def test_unreadable_and_non_yaml_files(tmp_path, capsys):
    assert solve_main([str(tmp_path / "missing.yaml"), "--quiet"]) == 2
    assert "cannot read" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("planner: [1, 2\nsteps: 3\n")
    assert solve_main([str(bad), "--quiet"]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    assert solve_main([str(lst), "--quiet"]) == 2
    assert "mapping" in capsys.readouterr().err


def test_bad_flag_value_exits_2(tmp_path, capsys):
    scene = tiny_file(tmp_path)
    assert solve_main([str(scene), "--steps", "0", "--quiet"]) == 2
    assert "'steps'" in capsys.readouterr().err


def test_shipped_scenarios_load():
    from nbo_casadi.flight.fdm import missing
    from nbo_casadi.scenario import ScenarioError, load_scenario

    for path in sorted(p for p in Path(SCENARIOS).glob("*.yaml") if "study" not in p.name):
        flown = "jsbsim" in path.read_text()
        if flown and missing():  # without the flight extra the flown scenes say what is missing
            with pytest.raises(ScenarioError, match="world.dynamics.*flight"):
                load_scenario(path)
            continue
        sc = load_scenario(path)
        assert sc.n_uavs >= 1 and sc.n_targets >= 1


def test_set_overrides_any_key_and_a_bad_one_exits_2(tmp_path, capsys):
    scene = tiny_file(tmp_path)
    out = tmp_path / "set"
    argv = [str(scene), "--out", str(out), "--quiet", *TINY]
    sets = ["--set", "uav.min_separation=40", "--set", "planner.beta=7", "--set", "steps=9"]
    assert solve_main([*argv, *sets]) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["scenario"]["uav"]["min_separation"] == 40.0
    assert data["scenario"]["planner"]["beta"] == 7.0
    assert data["scenario"]["steps"] == 2  # --steps wins over --set steps=9
    assert data["metrics"]["recoverable_start"] is True  # the separation's summary is there
    for bad, says in [
        ("uav.min_separation", "--set expects KEY=VALUE"),
        ("uav.min_separation=-3", "'uav.min_separation' must be in [0, 10000]"),
        ("uav.wings=2", "'uav.wings' is not a known key"),
    ]:
        assert solve_main([*argv, "--set", bad]) == 2
        assert says in capsys.readouterr().err


def test_report_and_animation_of_a_5_step_run(tmp_path):
    from PIL import Image

    scene = tiny_file(tmp_path)
    out = tmp_path / "pictures"
    assert solve_main([str(scene), "--out", str(out), "--steps", "5", "--animate", "--quiet"]) == 0
    assert (out / "report.png").stat().st_size > 20_000
    with Image.open(out / "report.png") as im:
        assert im.size[1] > im.size[0]  # the trajectories above three time panels
    with Image.open(out / "trajectory.gif") as gif:
        assert gif.n_frames == 5  # one frame per step
    assert not list(out.glob(".trajectory.gif.*"))  # nothing temporary left behind
    data = json.loads((out / "results.json").read_text())
    d = data["steps"][0]["decisions"][0]
    assert len(d["planned_path"]) == 2  # H = 2 planned positions of the agent's own UAV
    assert np.shape(data["steps"][0]["tracks"][0]["position_covs"]) == (2, 2, 2)


def test_figures_drawn_by_the_worker_are_the_ones_drawn_here(tmp_path):
    """nbo-solve's figures from the forked worker (which reads the streamed step log through
    a pickled read-only copy) are byte-identical to those drawn in this process, and a
    worker that died leaves the drawing to this process."""
    import pickle

    from nbo_casadi.cli import draw_figures, start_figure_worker
    from nbo_casadi.results import StepLog
    from nbo_casadi.scenario import load_scenario
    from nbo_casadi.simulation import run

    scenario = load_scenario(tiny_file(tmp_path), {"steps": 3})
    with StepLog(tmp_path / ".steps.jsonl") as log:
        result = run(scenario, log=log)
        copy = pickle.loads(pickle.dumps(log))
        assert list(copy) == list(log) and len(copy) == 3
        with pytest.raises(ValueError, match="read-only"):
            copy.append({})
        worker = start_figure_worker()
        if worker is None:
            pytest.skip("no second core or no fork here: the figures are drawn in-process")
        try:
            here = draw_figures(result, tmp_path / "here")
            there = draw_figures(result, tmp_path / "there", worker)
            worker.submit(os._exit, 1)  # the worker dies
            again = draw_figures(result, tmp_path / "again", worker)
        finally:
            worker.shutdown(wait=False, cancel_futures=True)
    for a, b, c in zip(here, there, again, strict=True):
        assert a.name == b.name == c.name and a.read_bytes() == b.read_bytes() == c.read_bytes()
    assert [p.name for p in here] == ["trajectory.png", "report.png"]


@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_the_figure_worker_ends_with_nbo_solve_however_it_ends(tmp_path, how):
    """nbo-solve killed mid-run (terminated or killed outright) leaves no figure worker
    behind: the worker ends with its parent."""
    import signal
    import time

    psutil = pytest.importorskip("psutil")
    from nbo_casadi.cli import start_figure_worker

    probe = start_figure_worker()
    if probe is None:
        pytest.skip("no second core or no fork here: no figure worker")
    probe.shutdown()
    scene = tiny_file(tmp_path, steps=400)
    cmd = [sys.executable, "-m", "nbo_casadi.cli", str(scene), "--out", str(tmp_path / "o")]
    proc = subprocess.Popen([*cmd, "--quiet"], stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not psutil.Process(proc.pid).children() and time.monotonic() < deadline:
            time.sleep(0.05)
        children = psutil.Process(proc.pid).children()
        assert children, "the figure worker did not start"
        proc.send_signal(getattr(signal, how))
        proc.wait(timeout=60)
        gone, alive = psutil.wait_procs(children, timeout=10)
        assert not alive, alive
    finally:
        proc.kill()
