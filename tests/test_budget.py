"""The comm budget: the dual step's account identity, beta's bounds, each agent's beta moved
by its own cost alone, a short run pulled to its budget, and the budget off changing
nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbo_casadi.budget import WINDUP, CommBudget
from nbo_casadi.scenario import ScenarioError, load_scenario, replace
from nbo_casadi.simulation import run

from .conftest import SCENARIOS


def controller(C=0.5, gain=0.5, beta=1.0, lo=0.01, hi=1e4):
    sc = load_scenario(
        SCENARIOS / "two_uav.yaml",
        {
            "planner.comm_budget": C,
            "planner.budget_gain": gain,
            "planner.beta": beta,
            "planner.budget_beta_min": lo,
            "planner.budget_beta_max": hi,
        },
    )
    return CommBudget.start(sc)


def test_the_mean_miss_is_how_far_the_multiplier_travelled():
    """(1/T) sum c - C = C (log lambda_T - log lambda_0) / (eta T), for any costs (inside the
    outer band), to rounding."""
    rng = np.random.default_rng(3)
    b = controller(C=0.8, gain=0.7, beta=20.0)
    start = b.log_multiplier
    costs = rng.choice([0.0, 0.0, 0.0, 1.3, 2.9], size=60)
    for c in costs:
        b.update(float(c))
    assert b.steps == 60 and b.mean_cost == pytest.approx(costs.mean(), rel=1e-12)
    miss = b.budget * (b.log_multiplier - start) / (b.gain * b.steps)
    assert costs.mean() - 0.8 == pytest.approx(miss, abs=1e-12)


def test_beta_stays_in_its_bounds_and_the_account_in_its_band():
    b = controller(C=0.5, gain=2.0, beta=1.0, lo=0.1, hi=100.0)
    for _ in range(40):  # a silent agent: lambda falls, beta stops at beta_min
        b.update(0.0)
        assert 0.1 <= b.beta <= 100.0
    assert b.beta == 0.1 and b.log_multiplier == pytest.approx(math.log(0.1 / WINDUP))
    for _ in range(40):  # an agent paying 10 C a step: beta rises to beta_max and stays
        b.update(5.0)
    assert b.beta == 100.0 and b.log_multiplier == pytest.approx(math.log(100.0 * WINDUP))
    b = controller(C=0.5, gain=1.0, beta=1.0)
    b.update(0.0)  # one silent step: exp(-eta)
    assert b.beta == pytest.approx(math.exp(-1.0))
    b.update(1.5)  # one step at 3 C: exp(+2 eta)
    assert b.beta == pytest.approx(math.exp(1.0))


def test_off_by_default_and_bad_bounds_are_refused():
    sc = load_scenario(SCENARIOS / "two_uav.yaml")
    assert sc.comm_budget == 0.0 and CommBudget.start(sc) is None
    with pytest.raises(ScenarioError, match="planner.budget_beta_max"):
        controller(lo=10.0, hi=1.0)


SHORT = {"steps": 16, "planner.horizon": 3, "planner.history": 0, "planner.beta": 1.0}


@pytest.fixture(scope="module")
def free_run():
    return run(load_scenario(SCENARIOS / "two_uav.yaml", SHORT))


@pytest.fixture(scope="module")
def budget_run(free_run):
    # a budget of a third of what each agent spends at beta = 1 without one
    C = free_run.metrics["avg_comm_cost"] / 2 / 3
    return C, run(load_scenario(SCENARIOS / "two_uav.yaml", {**SHORT, "planner.comm_budget": C}))


def _own_costs(result, agent):
    return [
        sum(m["path_cost"] for m in s["messages"] if m["sender"] == agent) for s in result.steps
    ]


def test_each_agent_moves_its_own_beta_by_its_own_cost(budget_run):
    """Replaying an agent's own paid costs through a fresh controller gives exactly the betas
    it logged: no other agent's spending enters."""
    C, result = budget_run
    for agent in range(2):
        b = controller(C=C)
        for s, cost in zip(result.steps, _own_costs(result, agent), strict=True):
            entry = s["comm_budget"][agent]
            assert entry["agent"] == agent and entry["beta"] == b.beta
            b.update(cost)
            assert entry["next_beta"] == b.beta
            assert entry["mean_comm_cost"] == pytest.approx(b.mean_cost, rel=1e-12)


def test_a_budget_pulls_the_mean_comm_down_to_it(free_run, budget_run):
    """At beta = 1 each agent spends 3 C (a message every step, about 3 C each); with the
    budget its mean over 16 steps comes to within 60 % of C (it was 41 % over when this test
    was written: the first steps, beta still near its start, overspend, and 16 steps
    resolve the mean only to a fifth of C), and the beta it plans with rises."""
    C, result = budget_run
    for agent in range(2):
        mean = np.mean(_own_costs(result, agent))
        assert abs(mean - C) <= 0.6 * C, (agent, mean, C)
        assert max(e[agent]["beta"] for e in (s["comm_budget"] for s in result.steps)) > 1.0
    assert result.metrics["avg_comm_cost"] < 0.6 * free_run.metrics["avg_comm_cost"]


def test_budget_off_logs_nothing_new(free_run):
    sc = load_scenario(SCENARIOS / "two_uav.yaml", SHORT)
    assert replace(sc, **{"planner.comm_budget": 0.0}) == sc
    assert all("comm_budget" not in s for s in free_run.steps)
