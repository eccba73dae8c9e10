"""What a message is worth as the planner books it, against what it gives its receiver, on
the tracks of a run.

The NBO objective books agent i's message to g as if g had sent its own observation back to
i (docs/model.md, 9): the message's value is the drop of the trace of i's position
covariances when i's tracks are updated with a measurement taken from g's position. What the
message does in the world is the receiver's gain: g's tracks updated with a measurement
taken from i's position. For one measurement of target m,

    value(P, R) = Tr P - Tr (P - P (P + R)^-1 P)           (position block, H = [I 0])
    booked[i, g]   = sum_m value(P_i,m, R(x_i,m, s_g))
    received[i, g] = sum_m value(P_g,m, R(x_g,m, s_i))

with P and x each agent's position covariances and target estimates at the step (the
posterior the step log keeps) and s the UAV positions. The tool runs a scenario and prints,
at one step, per receiver the mean of both over the senders, the receiver each sender books
highest and the one that gains most, and their correlation over the pairs; and over the
whole run, the messages sent per agent and step, their mean path cost, and how many
messages a UAV received in a step (a histogram over UAVs and steps):

    python tools/message_value.py scenarios/team_16.yaml --steps 10 --at 5 \
        --set planner.coordination=shared --set planner.beta=1000 --set seed=3
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from nbo_casadi.scenario import Scenario, ScenarioError, load_scenario, parse_set
from nbo_casadi.sensor import measurement_covariance
from nbo_casadi.tracker import covariance_update


def message_value(P: np.ndarray, R: np.ndarray) -> float:
    """Tr P - Tr P+ of a 2 x 2 position covariance P updated by a measurement of noise R
    (the tracker's and the NLP's update, :func:`nbo_casadi.tracker.covariance_update`)."""
    return float(np.trace(P) - np.trace(covariance_update(P, R)))


def value_matrices(step: dict, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(booked, received), N x N, of the module docstring at ``step`` (a step log entry);
    the diagonal is 0."""
    uavs = np.asarray(step["uavs"], float)[:, :2]
    means = [np.asarray(t["means"], float)[:, :2] for t in step["tracks"]]
    covs = [np.asarray(t["position_covs"], float) for t in step["tracks"]]
    n = len(uavs)

    def R(x, s):
        return np.array(
            measurement_covariance(
                x, s, scenario.altitude, scenario.range_std_frac, scenario.bearing_std
            ),
            float,
        )

    def summed(agent: int, seen_from: int) -> float:  # agent's tracks, measured from a UAV
        return sum(
            message_value(P, R(x, uavs[seen_from]))
            for x, P in zip(means[agent], covs[agent], strict=True)
        )

    booked, received = np.zeros((n, n)), np.zeros((n, n))
    for i in range(n):
        for g in range(n):
            if g != i:
                booked[i, g] = summed(i, g)
                received[i, g] = summed(g, i)
    return booked, received


def received_counts(steps: Sequence[dict], n: int) -> np.ndarray:
    """How many UAV-steps received 0, 1, 2, ... messages (index: the count)."""
    counts = []
    for s in steps:
        per = np.zeros(n, int)
        for m in s["messages"]:
            per[m["receiver"]] += 1
        counts += per.tolist()
    return np.bincount(counts)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--at", type=int, default=None, help="the step of the values (default: last)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    try:
        over = {**parse_set(args.set), "steps": args.steps}
        scenario = load_scenario(args.scenario, over)
    except ScenarioError as exc:
        print(f"message_value: error: {exc}", file=sys.stderr)
        return 2
    at = args.steps - 1 if args.at is None else args.at
    if not 0 <= at < args.steps:
        print(
            f"message_value: error: --at {at} is not a step of 0..{args.steps - 1}", file=sys.stderr
        )
        return 2
    from nbo_casadi.simulation import run

    steps = run(scenario).steps
    n = scenario.n_uavs
    booked, received = value_matrices(steps[at], scenario)
    off = ~np.eye(n, dtype=bool)
    np.set_printoptions(precision=0, suppress=True, linewidth=160)
    print(f"{scenario.name}, {scenario.policy}, beta {scenario.beta:g}, step {at}:")
    print("  booked value, mean over senders, per receiver:  ", booked.sum(0) / (n - 1))
    print("  receiver's gain, mean over senders, per receiver:", received.sum(0) / (n - 1))
    print("  receiver booked highest, per sender:", booked.argmax(1))
    print("  receiver that gains most, per sender:", received.argmax(1))
    corr = np.corrcoef(booked[off], received[off])[0, 1]
    print(f"  correlation of booked and gained over the pairs: {corr:.2f}")
    messages = [m for s in steps for m in s["messages"]]
    cost = np.mean([m["path_cost"] for m in messages]) if messages else 0.0
    print(
        f"run of {len(steps)} steps: {len(messages) / (n * len(steps)):.2f} messages per agent "
        f"and step, mean path cost {cost:.2f}; UAV-steps that received 0, 1, 2, ... "
        f"messages: {received_counts(steps, n).tolist()}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
