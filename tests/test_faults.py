"""Worker faults and concurrent users: a dask worker or a pool worker killed mid-study loses
no run; two nbo-mc on one folder do not both write; two processes compiling one NLP at
once end with one valid cached library."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import psutil
import pytest

from nbo_casadi import compile as cc
from nbo_casadi.montecarlo import Engine, load_study, read_results, run_study

from .test_montecarlo import comparable, lines, write_study

ROOT = Path(__file__).resolve().parents[1]


def _kill_when(results: Path, pick, done: dict, timeout: float = 90.0) -> threading.Thread:
    """A thread that, once ``results`` has a line, SIGKILLs the pid ``pick()`` returns."""

    def watch():
        deadline = time.time() + timeout
        while time.time() < deadline:
            if results.exists() and lines(results):
                pid = pick()
                if pid is not None:
                    done["lines"] = len(lines(results))
                    done["pid"] = pid
                    os.kill(pid, signal.SIGKILL)
                    return
            time.sleep(0.05)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def _check_complete(outcome, study, serial):
    assert outcome.failed == 0
    records, _ = read_results(study.results_path)
    keys = [(r["cell"], r["index"]) for r in records]
    assert len(keys) == len(study.tasks()) and len(set(keys)) == len(keys)  # each run once
    assert comparable(records) == comparable(serial)  # same results as a serial study


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The reference: the study run in process."""
    folder = tmp_path_factory.mktemp("serial")
    study = load_study(write_study(folder, runs=4, steps=3), out=folder / "serial")
    return run_study(study, Engine(1), progress=False, log=None).records


def test_dask_worker_killed_mid_study_loses_no_run(tmp_path, serial):
    study = load_study(write_study(tmp_path, runs=4, steps=3), out=tmp_path / "dask")
    killed: dict = {}
    with Engine(2, dask=True) as engine:
        client = engine.client()
        client.wait_for_workers(2, timeout=60)
        pids = client.run(os.getpid)  # worker address -> pid

        def busy_worker():
            busy = [addr for addr, keys in client.processing().items() if keys]
            return pids.get(busy[0]) if busy else None

        watcher = _kill_when(study.results_path, busy_worker, killed)
        outcome = run_study(study, engine, progress=False, log=None)
        watcher.join(timeout=5)
    assert "pid" in killed, "no worker was killed"
    assert killed["lines"] < len(study.tasks())  # mid-study
    proc = psutil.Process(killed["pid"]) if psutil.pid_exists(killed["pid"]) else None
    assert proc is None or proc.status() == psutil.STATUS_ZOMBIE
    _check_complete(outcome, study, serial)


def test_pool_worker_killed_mid_study_loses_no_run(tmp_path, serial):
    study = load_study(write_study(tmp_path, runs=4, steps=3), out=tmp_path / "pool")
    before = {p.pid for p in multiprocessing.active_children()}
    killed: dict = {}

    def pool_worker():
        new = [p.pid for p in multiprocessing.active_children() if p.pid not in before]
        return new[0] if new else None

    watcher = _kill_when(study.results_path, pool_worker, killed)
    outcome = run_study(study, Engine(2), progress=False, log=None)
    watcher.join(timeout=5)
    assert "pid" in killed and killed["lines"] < len(study.tasks())
    _check_complete(outcome, study, serial)


MC = "import sys; from nbo_casadi.cli import mc_main; sys.exit(mc_main(sys.argv[1:]))"


def test_two_nbo_mc_on_one_folder_one_runs_the_other_exits_2(tmp_path):
    study_file = write_study(tmp_path, runs=3, steps=3)
    out = tmp_path / "shared"
    args = [str(study_file), "--workers", "1", "--quiet", "--no-plot", "--out", str(out)]
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", MC, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=300) for p in procs]
    codes = [p.returncode for p in procs]
    assert sorted(codes) == [0, 2], (codes, outputs)
    winner, loser = (0, 1) if codes[0] == 0 else (1, 0)
    err = outputs[loser][1]
    assert f"is in use by nbo-mc (pid {procs[winner].pid}" in err, err
    assert "Traceback" not in err
    text = lines(out / "results.jsonl")
    records = [json.loads(line) for line in text]  # every line whole: nothing interleaved
    keys = [(r["cell"], r["index"]) for r in records]
    assert len(keys) == 6 and len(set(keys)) == 6  # nothing duplicated


COMPILE = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from nbo_casadi import compile as cc, nbo
    from nbo_casadi.comm import CommParams
    from nbo_casadi.nbo import PlanInputs, ProblemStructure
    from nbo_casadi.scenario import load_scenario, parse_scenario
    from nbo_casadi.simulation import prior_covariance

    data = load_scenario(sys.argv[1]).to_dict()
    data["planner"].update(horizon=2, history=0)
    data["targets"], data["n_targets"] = data["targets"][:1], 1
    s = parse_scenario(data, "one-target")
    problem = nbo._build(s, ProblemStructure(2, 1, 2, 0, own_sensor_only=True))
    solver, info = cc.compiled_nlpsol(
        "nbo", problem.nlp, problem.options, sys.argv[2], ("-O0",)
    )
    uavs = np.array([[-100.0, -300.0, 20.0, np.pi / 2], [100.0, -300.0, 20.0, np.pi / 2]])
    inputs = PlanInputs(uavs, np.array([[60.0, 0.0, 3.0, 3.0]]), prior_covariance(s)[None],
                        np.zeros((0, 2, 2)), np.zeros((0, 1, 2)), np.array([1.0, 0.0]), 1.0)
    p = problem.pack_params(inputs, CommParams.none(problem.structure))
    sol = solver(x0=problem.nlp_x0(problem.initial_guess(uavs, None), p), p=p, lbx=problem.lbx,
                 ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg)
    print(json.dumps({"compiled": info.compiled, "hit": info.cache_hit,
                      "library": str(info.library), "f": float(sol["f"]),
                      "status": solver.stats()["return_status"]}))
    """
)


@pytest.mark.skipif(cc.find_compiler() is None, reason="no C compiler")
def test_two_processes_compiling_one_nlp_at_once_share_one_valid_library(tmp_path):
    cache = tmp_path / "cache"
    env = {**os.environ, "NBO_COMPILE": "1"}
    cmd = [sys.executable, "-c", COMPILE, str(ROOT / "scenarios" / "two_uav.yaml"), str(cache)]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    runs = [json.loads(out.strip().splitlines()[-1]) for out, _ in outputs]
    assert all(r["compiled"] for r in runs), runs
    assert sorted(r["hit"] for r in runs) == [False, True]  # one built, the other loaded it
    assert runs[0]["library"] == runs[1]["library"]
    assert all(r["status"] == "Solve_Succeeded" for r in runs)
    assert runs[0]["f"] == pytest.approx(runs[1]["f"], rel=1e-10)
    libraries = sorted(p.name for p in cache.glob("*.so"))
    metas = sorted(cache.glob("*.json"))
    assert len(libraries) == 1 and len(metas) == 1, sorted(p.name for p in cache.iterdir())
    meta = json.loads(metas[0].read_text())
    assert meta["sha256"] == cc._sha256(cache / libraries[0])  # whole, not half written
    assert not [p for p in cache.iterdir() if p.name.startswith(".build_")]  # no leftovers
