"""The comm budget: the dual step's account identities and allowances, beta's bounds, each
agent's beta moved by its own cost alone, a short run pulled to its budget, and the budget
off giving the numbers of the model before the budget existed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbo_casadi.budget import WINDUP, CommBudget
from nbo_casadi.scenario import ScenarioError, load_scenario, replace
from nbo_casadi.simulation import run

from .conftest import SCENARIOS


def controller(C=0.5, gain=0.5, beta=1.0, lo=0.01, hi=1e4, steps=60):
    sc = load_scenario(
        SCENARIOS / "two_uav.yaml",
        {
            "steps": steps,
            "planner.comm_budget": C,
            "planner.budget_gain": gain,
            "planner.beta": beta,
            "planner.budget_beta_min": lo,
            "planner.budget_beta_max": hi,
        },
    )
    return CommBudget.start(sc)


def test_the_account_identities_hold_for_any_costs():
    """sum (c_k - a_k) = C (log lambda_T - log lambda_0) / eta (inside the outer band), and
    the run's total misses C T by what the last step missed its allowance; each allowance is
    the budget left over the steps left, and C past the run's end. To rounding."""
    rng = np.random.default_rng(3)
    b = controller(C=0.8, gain=0.7, beta=20.0, steps=60)
    start = b.log_multiplier
    costs = rng.choice([0.0, 0.0, 0.0, 1.3, 2.9], size=60)
    allowances = []
    for k, c in enumerate(costs):
        allowances.append(b.allowance)
        assert allowances[-1] == pytest.approx((0.8 * 60 - costs[:k].sum()) / (60 - k), rel=1e-12)
        b.update(float(c))
    assert b.steps == 60 and b.mean_cost == pytest.approx(costs.mean(), rel=1e-12)
    travelled = b.budget * (b.log_multiplier - start) / b.gain
    assert np.sum(costs - allowances) == pytest.approx(travelled, abs=1e-10)
    assert costs.sum() - 0.8 * 60 == pytest.approx(costs[-1] - allowances[-1], abs=1e-10)
    assert b.allowance == 0.8  # past the run's end: C itself


def test_an_overspend_lowers_every_later_allowance():
    b = controller(C=0.5, steps=10)
    assert b.allowance == 0.5
    b.update(2.5)  # 2 over: the 9 steps left share 5 - 2.5
    assert b.allowance == pytest.approx(2.5 / 9)
    for _ in range(4):
        b.update(0.0)  # silent steps give it back
    assert b.allowance == pytest.approx(2.5 / 5)
    b.update(3.0)  # more than is left: the allowance goes negative, beta keeps rising
    assert b.allowance == pytest.approx(-0.5 / 4)


def test_beta_stays_in_its_bounds_and_the_account_in_its_band():
    b = controller(C=0.5, gain=2.0, beta=1.0, lo=0.1, hi=100.0)
    for _ in range(40):  # a silent agent: lambda falls, beta stops at beta_min
        b.update(0.0)
        assert 0.1 <= b.beta <= 100.0
    assert b.beta == 0.1 and b.log_multiplier == pytest.approx(math.log(0.1 / WINDUP))
    for _ in range(40):  # an agent paying 10 C a step: beta rises to beta_max and stays
        b.update(5.0)
    assert b.beta == 100.0 and b.log_multiplier == pytest.approx(math.log(100.0 * WINDUP))
    b = controller(C=0.5, gain=1.0, beta=1.0, steps=1000)
    b.update(0.0)  # one silent step at an allowance of C: exp(-eta)
    assert b.beta == pytest.approx(math.exp(-1.0))
    allowance = b.allowance  # C + C / 999
    b.update(1.5)  # one step at 3 C: exp(eta (3 C - allowance) / C)
    assert b.beta == pytest.approx(math.exp(-1.0 + (1.5 - allowance) / 0.5))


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
        b = controller(C=C, steps=SHORT["steps"])
        for s, cost in zip(result.steps, _own_costs(result, agent), strict=True):
            entry = s["comm_budget"][agent]
            assert entry["agent"] == agent and entry["beta"] == b.beta
            assert entry["allowance"] == b.allowance
            b.update(cost)
            assert entry["next_beta"] == b.beta
            assert entry["mean_comm_cost"] == pytest.approx(b.mean_cost, rel=1e-12)


def test_a_budget_pulls_the_mean_comm_down_to_it(free_run, budget_run):
    """At beta = 1 each agent spends 3 C (a message every step, about 3 C each); with the
    budget its mean over the 16 steps comes to within 15 % of C (1.00 C and 0.92 C when this
    test was written; the early steps, beta still near its start, overspend and the later
    allowances pay it back), and the beta it plans with rises."""
    C, result = budget_run
    for agent in range(2):
        mean = np.mean(_own_costs(result, agent))
        assert abs(mean - C) <= 0.15 * C, (agent, mean, C)
        assert max(e[agent]["beta"] for e in (s["comm_budget"] for s in result.steps)) > 1.0
    assert result.metrics["avg_comm_cost"] < 0.45 * free_run.metrics["avg_comm_cost"]


# two_uav as shipped (25 m separation), 16 steps, H = 3, L = 0, beta 50, exhaustive search
# from the plan (solver.warm_start false), uncompiled, seed 1: recorded with the model before
# the budget existed (the commit before planner.comm_budget was added); talks at 7 steps of 16
PRE_BUDGET = {**SHORT, "planner.beta": 50.0, "planner.search": "exhaustive"}
PRE_BUDGET |= {"solver.warm_start": False}
PRE_BUDGET_TALKS = (0, 2, 3, 5, 6, 7, 10)  # both agents send their newest observation then
PRE_BUDGET_METRICS = {"avg_location_error": 41.52693525637137, "avg_comm_cost": 1.5283430174886448}


def test_budget_off_gives_the_results_of_the_model_before_it_had_one(free_run):
    """The default (no budget) against the numbers of the model before the budget existed:
    the same messages, the same error and comm cost; and nothing new in the log."""
    sc = load_scenario(SCENARIOS / "two_uav.yaml", PRE_BUDGET)
    assert sc.comm_budget == 0.0 and replace(sc, **{"planner.comm_budget": 0.0}) == sc
    result = run(sc)
    messages = [
        (s["step"], m["sender"], m["receiver"], m["observation_step"])
        for s in result.steps
        for m in s["messages"]
    ]
    assert messages == [(k, a, 1 - a, k) for k in PRE_BUDGET_TALKS for a in (0, 1)]
    for key, value in PRE_BUDGET_METRICS.items():
        assert result.metrics[key] == pytest.approx(value, rel=1e-6)
    assert all("comm_budget" not in s for r in (result, free_run) for s in r.steps)


def test_the_summary_table_states_the_budget_against_each_agents_own_mean(budget_run):
    """C is each agent's own mean per step: the table's per-agent figure is the mean of the
    agents' own means (their budgets' last mean_comm_cost), the team's N times it."""
    from nbo_casadi.cli import summary_table

    C, result = budget_run
    rows = dict(
        line.rsplit("  ", 1) for line in summary_table(result.metrics, result.scenario).splitlines()
    )
    rows = {
        k.strip(): float(v)
        for k, v in rows.items()
        if k.strip().startswith(("comm", "average comm"))
    }
    own = [e["mean_comm_cost"] for e in result.steps[-1]["comm_budget"]]
    assert rows["comm budget C (each agent, per step)"] == pytest.approx(C, abs=5e-4)
    each = rows["average communication cost (each agent, per step)"]
    assert each == pytest.approx(np.mean(own), abs=5e-4)
    team = rows["average communication cost (team, per step)"]
    assert team == pytest.approx(len(own) * np.mean(own), abs=1e-3)
