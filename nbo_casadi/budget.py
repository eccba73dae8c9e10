"""The comm budget (docs/model.md, 15): each agent adapts its own beta online so that its
mean comm cost over the run meets a budget C per step.

Agent i's constraint is (1/T) sum_k c_k <= C over the run's T steps, with c_k the cost
alpha D it paid at step k (0 when it sent nothing). Its beta comes from the constraint's
Lagrange multiplier lambda, updated after every step by a dual-ascent step in log space
against the step's allowance a_k, the budget left over the steps left:

    a_k = (C T - sum_{j<k} c_j) / (T - k)            (a_k = C past the run's T steps)
    log lambda_{k+1} = log lambda_k + eta (c_k - a_k) / C
    beta_k = clip(lambda_k, beta_min, beta_max)

so a step that spends more than its allowance raises beta, a silent step lowers it, and
what one step overspends lowers every later allowance (the early steps, planned from
``planner.beta`` before lambda has found its level, are paid back over the rest of the run
instead of staying in its mean). The planner only ever sees the bounded beta; lambda keeps
the whole account (bounded only far outside, at beta_min / WINDUP and beta_max * WINDUP,
for a budget that cannot be met). Two identities hold exactly (the first while lambda stays
inside that band):

    sum_k (c_k - a_k) = C (log lambda_T - log lambda_0) / eta
    sum_k c_k - C T   = c_{T-1} - a_{T-1}

the second because a_{T-1} is all that is left: the run's total misses C T by what the last
step missed its allowance (a message is spent whole). ``planner.beta`` is the start.
Everything here is the agent's own: its cost, its multiplier, its allowance; no agent reads
another's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .scenario import Scenario

WINDUP = 1.0e3  # lambda's outer band: [beta_min / WINDUP, beta_max * WINDUP]


@dataclass
class CommBudget:
    """One agent's multiplier under a comm budget, and what it has spent."""

    budget: float  # C: mean comm cost per step [alpha m]
    gain: float  # eta: the dual step in log lambda per unit relative overspend
    beta_min: float
    beta_max: float
    log_multiplier: float  # log lambda
    run_steps: int  # T: the steps of the run the budget is kept over
    spent: float = 0.0  # sum of the agent's comm costs so far
    steps: int = 0

    @staticmethod
    def start(scenario: Scenario) -> CommBudget | None:
        """The controller at step 0 (lambda = ``planner.beta``, or beta_min for beta 0), or
        None when the budget is off (``planner.comm_budget`` 0)."""
        s = scenario
        if s.comm_budget <= 0:
            return None
        start = s.beta if s.beta > 0 else s.budget_beta_min
        return CommBudget(
            s.comm_budget,
            s.budget_gain,
            s.budget_beta_min,
            s.budget_beta_max,
            math.log(start),
            s.steps,
        )

    @property
    def beta(self) -> float:
        """The beta the agent plans with: lambda within [beta_min, beta_max]."""
        return min(max(math.exp(self.log_multiplier), self.beta_min), self.beta_max)

    @property
    def mean_cost(self) -> float:
        """The running mean comm cost per step (0 before the first step)."""
        return self.spent / self.steps if self.steps else 0.0

    @property
    def allowance(self) -> float:
        """a_k, what the coming step may spend for the run to end at C: the budget left over
        the steps left (negative once overspent), C past the run's T steps."""
        left = self.run_steps - self.steps
        if left <= 0:
            return self.budget
        return (self.budget * self.run_steps - self.spent) / left

    def update(self, cost: float) -> None:
        """After a step in which the agent paid ``cost``: the dual step of the module
        docstring against the step's allowance (in place)."""
        allowance = self.allowance
        self.spent += cost
        self.steps += 1
        lo, hi = math.log(self.beta_min / WINDUP), math.log(self.beta_max * WINDUP)
        step = self.gain * (cost - allowance) / self.budget
        self.log_multiplier = min(max(self.log_multiplier + step, lo), hi)
