"""CPU per decision on bench.py's generated N x M scene, for paired A/B runs of two checkouts
or two formulations.

    python tools/decision_cpu.py --n 16 --coordination shared            # this checkout
    python tools/decision_cpu.py --root ../old --n 16                   # another one
    python tools/decision_cpu.py --n 32 --policy greedy                  # the baseline
    python tools/decision_cpu.py --n 64 --scorer                         # the comm scorer alone
    python tools/decision_cpu.py --n 3 --targets 4 --coordination joint --formulation lifted

Runs ``--steps`` steps of the nbo policy and reports the median and p95 CPU of every
decision after the first step (the first may wait on a compile), one process, warm compile
cache (``NBO_COMPILE=wait`` builds it first). Alternate the two checkouts a few times and
compare medians: the ratio holds on a loaded machine where the absolute figures do not
(``tools/bench.py --only teams`` gives those, on an empty cache). ``--scorer`` times only
the shared-plan comm scorer's construction (``search.SequenceScorer``) on agent 0's step-1
snapshot, uncompiled (nothing it runs is compiled code), 15 times.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", default=str(Path(__file__).resolve().parents[1]))
    ap.add_argument("--n", type=int, default=16, help="N = M of the generated scene")
    ap.add_argument("--targets", type=int, default=None, help="M, if not N")
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--coordination", default="shared", choices=["joint", "shared"])
    ap.add_argument("--policy", default="nbo", choices=["nbo", "greedy"])
    ap.add_argument("--formulation", default="auto", choices=["auto", "nested", "lifted", "mapped"])
    ap.add_argument("--scorer", action="store_true", help="time the comm scorer's build alone")
    args = ap.parse_args(argv)
    root = str(Path(args.root).resolve())
    sys.path[:0] = [root, os.path.join(root, "tools")]
    os.environ.setdefault("NBO_COMPILE", "0" if args.scorer else "wait")
    import bench

    from nbo_casadi import simulation as sim
    from nbo_casadi.policies import make_planner

    extra = {"planner.coordination": args.coordination} if args.coordination != "joint" else {}
    extra["solver.formulation"] = args.formulation
    m = args.n if args.targets is None else args.targets
    sc = bench.generated(args.n, m, steps=args.steps, **extra)
    if args.scorer:
        return _scorer(root, sc)
    state = sim.start(sc, planner=make_planner(sc, args.policy))
    cpu = []
    for _ in range(args.steps):
        sim.sense_and_track(state)
        decisions = []
        for view in sim.views(state):
            t = time.process_time()
            decisions.append(state.planner.plan(view))
            if view.step >= 1:
                cpu.append(time.process_time() - t)
        sim.act(state, decisions)
    ms = 1000.0 * np.asarray(cpu)
    print(
        f"{root} N = {args.n}, M = {m} {args.policy} {args.coordination} {args.formulation}: CPU "
        "per decision median "
        f"{np.median(ms):.1f} ms, p95 {np.percentile(ms, 95):.1f} ms ({len(ms)} decisions)"
    )
    return 0


def _scorer(root: str, sc) -> int:
    """CPU of building agent 0's shared-plan SequenceScorer at step 1, 15 times."""
    from nbo_casadi import simulation as sim
    from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem
    from nbo_casadi.policies import shifted_plans
    from nbo_casadi.search import SequenceScorer

    N, M, H, L = sc.n_uavs, sc.n_targets, sc.horizon, sc.history
    st = ProblemStructure(N, M, H, L, own_sensor_only=True, shared_plans=True)
    problem = build_problem(sc, st)
    state = sim.start(sc)
    sim.advance(state)
    sim.sense_and_track(state)
    view = sim.views(state)[0]
    inputs = PlanInputs(
        view.uav_states, view.track_means, view.track_covs, view.uav_history,
        view.track_history, np.eye(N)[0], sc.beta, backup_sides=view.backup_sides,
        other_plans=shifted_plans(view, sc)[1:],
    )  # fmt: skip
    rng = np.random.default_rng(1)
    x = problem.rollout(inputs.uav_states, rng.uniform(-0.3, 0.3, (1, H, 2)))
    cpu = []
    for _ in range(15):
        t = time.process_time()
        SequenceScorer(problem, inputs, 0, view.step, x)
        cpu.append(time.process_time() - t)
    ms = 1000.0 * np.asarray(cpu)
    print(f"{root} N = M = {sc.n_uavs}: scorer build CPU median {np.median(ms):.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
