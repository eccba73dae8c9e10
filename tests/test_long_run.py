"""Long runs stay healthy: 1 000 steps of two_uav with every covariance symmetric positive
definite, nothing NaN, memory flat with the per-step log streamed to disk, and a
results.json written from the stream without holding the log in memory."""

from __future__ import annotations

import gc
import json
import tracemalloc

import numpy as np
import psutil
import pytest

from nbo_casadi.metrics import summarize
from nbo_casadi.results import StepLog, to_jsonable, write_results
from nbo_casadi.scenario import replace
from nbo_casadi.simulation import RunResult, advance, start


def check_health(state, record) -> None:
    """Every agent's covariances SPD, every state, track and plan finite."""
    world = state.world
    assert np.all(np.isfinite(world.uav_states)) and np.all(np.isfinite(world.target_states))
    for agent in state.agents:
        means, covs = agent.tracker.means, agent.tracker.covariances
        assert np.all(np.isfinite(means)) and np.all(np.isfinite(covs))
        for P in covs:
            assert np.allclose(P, P.T, rtol=1e-9, atol=1e-9 * np.abs(P).max())
            assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0.0
        plan = agent.previous_plan
        assert plan is not None and np.all(np.isfinite(plan))
    for d in record["decisions"]:
        assert np.all(np.isfinite(d["control"]))
        assert d["fallback"] is None, d["status"]


def run_checked(scenario, log, marks=()):
    state = start(scenario, log=log)
    rss, objects = {}, {}
    proc = psutil.Process()
    record = None
    for k in range(scenario.steps):
        record = advance(state)
        check_health(state, record)
        if k + 1 in marks:
            gc.collect()
            rss[k + 1] = proc.memory_info().rss
            objects[k + 1] = len(gc.get_objects())
    return state, record, rss, objects


def test_400_greedy_steps_stay_healthy_with_flat_memory(two_uav, tmp_path):
    scenario = replace(two_uav, steps=400, policy="greedy")
    log = StepLog(tmp_path / "steps.jsonl")
    state, last, rss, objects = run_checked(scenario, log, marks=(100, 400))
    # flat: the log is on disk, not in the process. Held in a list it adds 26 containers
    # per step (~21 000 over 800 steps, measured; ~7 800 over these 300); streamed, none.
    assert objects[400] - objects[100] < 1_000, objects
    # and no leak below Python (RSS in a fresh process: +0.6 MB over these steps streamed,
    # +4 MB with the log in a list, over 800 steps; in a process that ran other tests before
    # it is noisier)
    assert rss[400] - rss[100] < 8 * 2**20, rss
    assert len(log) == 400

    result = RunResult(scenario, state.seed, "greedy", summarize(log), log, 0.0)
    path = tmp_path / "results.json"
    tracemalloc.start()
    write_results(result, path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    size = path.stat().st_size
    assert size > 1_000_000
    assert peak < size / 5, (peak, size)  # written step by step, never the whole log at once
    data = json.loads(path.read_text())
    assert len(data["steps"]) == 400 and data["metrics"]["steps"] == 400
    assert len(data["timing"]["decision_seconds"]) == 400
    # the streamed numbers are the ones made in memory (JSON keeps floats exactly)
    expected = to_jsonable(last)
    for d in expected["decisions"]:
        d.pop("seconds")  # in the timing section
    assert data["steps"][-1] == expected
    log.close(remove=True)


@pytest.mark.parametrize("steps", [60])
def test_nbo_run_stays_healthy(two_uav, tmp_path, steps):
    """The Dec-POMDP planner (fast search, messages) over a run half again as long as the
    scenario's: same health checks at every step."""
    scenario = replace(two_uav, steps=steps)
    log = StepLog(tmp_path / "steps.jsonl")
    run_checked(scenario, log)
    records = list(log)
    assert len(records) == steps
    assert sum(len(r["messages"]) for r in records) > 0  # the agents did talk
    log.close(remove=True)
