"""A small Monte Carlo study from Python: nbo against greedy and fixed on paired seeds
===================================================================================

From a checkout::

    python examples/small_study.py [--runs 4] [--steps 15] [--out out/examples/study]

Every cell runs the same seeds (run i of every cell uses child i of the study seed), so the
paired-difference plot it writes (``paired_location_error.png``: each run's error minus
greedy's on the same seed) shows what the policy changes, run by run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import nbo_casadi as nbo

ROOT = Path(__file__).resolve().parents[1]

# %%
# :func:`nbo_casadi.study` takes a grid of dotted keys (every combination a cell) and runs
# ``runs`` paired runs per cell in ``workers`` processes, writing the folder ``nbo-mc``
# writes (a study run again resumes). It returns one summary row per cell.


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("out/examples/study"))
    args = ap.parse_args(argv)

    scene = nbo.make_scenario(ROOT / "scenarios" / "two_uav.yaml", {"steps": args.steps})
    rows = nbo.study(
        scene,
        {"policy": ["greedy", "nbo", "fixed"]},  # the first cell is the paired baseline
        runs=args.runs,
        seed=2026,
        out=args.out,
        workers=args.workers,
    )
    for row in rows:
        err, comm = row["avg_location_error"]["mean"], row["avg_comm_cost"]["mean"]
        print(f"{row['cell']:16} runs {row['runs']}  error {err:8.2f}  comm {comm:6.3f}")
    print(f"wrote {args.out / 'paired_location_error.png'} and the ECDFs beside it")
    return 0


if __name__ == "__main__":
    main()
