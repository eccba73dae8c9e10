"""CPU per decision on bench.py's generated N = M scene, for paired A/B runs of two checkouts.

    python tools/decision_cpu.py --n 16 --coordination shared            # this checkout
    python tools/decision_cpu.py --root ../old --n 16                   # another one
    python tools/decision_cpu.py --n 32 --policy greedy                  # the baseline

Runs ``--steps`` steps of the nbo policy and reports the median and p95 CPU of every
decision after the first step (the first may wait on a compile), one process, warm compile
cache (``NBO_COMPILE=wait`` builds it first). Alternate the two checkouts a few times and
compare medians: the ratio holds on a loaded machine where the absolute figures do not
(``tools/bench.py --only teams`` gives those, on an empty cache).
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
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--coordination", default="shared", choices=["joint", "shared"])
    ap.add_argument("--policy", default="nbo", choices=["nbo", "greedy"])
    args = ap.parse_args(argv)
    root = str(Path(args.root).resolve())
    sys.path[:0] = [root, os.path.join(root, "tools")]
    os.environ.setdefault("NBO_COMPILE", "wait")
    import bench

    from nbo_casadi import simulation as sim
    from nbo_casadi.policies import make_planner

    extra = {"planner.coordination": args.coordination} if args.coordination != "joint" else {}
    sc = bench.generated(args.n, args.n, steps=args.steps, **extra)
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
        f"{root} N = M = {args.n} {args.policy} {args.coordination}: CPU per decision median "
        f"{np.median(ms):.1f} ms, p95 {np.percentile(ms, 95):.1f} ms ({len(ms)} decisions)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
