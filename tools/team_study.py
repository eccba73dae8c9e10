"""Large teams with shared plans against greedy and fixed: the table and figure of nbo-mc
studies of the team scenes, beside the benchmark's time per decision.

    nbo-mc scenarios/team_32.yaml --runs 20 --policy nbo greedy --steps 10 \
        --set planner.coordination=shared --out out/t32
    nbo-mc scenarios/team_32.yaml --runs 20 --policy fixed --steps 10 \
        --set planner.coordination=shared --out out/t32_fixed
    python tools/bench.py --only teams --team-sizes 16 32 64 --joint-max 0 --json bench.json
    python tools/team_study.py out/t16 out/t32 out/t32_fixed --bench bench.json --figure teams.png

The study folders hold team scenes' results.jsonl files with the cells ``policy=nbo`` (with
shared plans, as above), ``policy=greedy`` and, optionally, ``policy=fixed`` (shared plans
too) on paired seeds (run i of every cell of one scene has the same seed, in
whichever folder it ran); records are grouped by the scene's N. Per N and policy: the
finished runs, the mean tracking error (the paper's location error, m^2) and comm per step
with their SEM, the least UAV distance over all runs and the steps closer than the
separation, the runs' median and largest p95 decision time after the first step (wall);
and, on the greedy and fixed rows, the paired difference nbo - that policy of error and
comm. The figure draws the benchmark's CPU per decision (median, p95 bar) and the studies'
error and comm against N.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from nbo_casadi.montecarlo.log import read_results
from nbo_casadi.reproduction.paper import COMM, ERR
from nbo_casadi.reproduction.stats import mean_sem, ok, paired, values

POLICIES = ("nbo", "greedy", "fixed")
REQUIRED = ("nbo", "greedy")
LABELS = {"nbo": "nbo, shared plans", "greedy": "greedy", "fixed": "fixed, shared plans"}


def team_size(record: dict) -> int:
    """N of the team scene a record ran (its study is ``team_<N>_mc``)."""
    return int(record["study"].split("_")[1])


def study_rows(folders: list[Path]) -> list[dict]:
    """The rows of the studies in ``folders`` (module docstring), by N, nbo first."""
    by_n: dict[int, list[dict]] = {}
    for folder in folders:
        records, _ = read_results(folder / "results.jsonl")
        if not records:
            raise SystemExit(f"{folder}: no results.jsonl records")
        for r in records:
            by_n.setdefault(team_size(r), []).append(r)
    rows = []
    for n, records in sorted(by_n.items()):
        cells = {p: [r for r in records if r["cell"] == f"policy={p}"] for p in POLICIES}
        missing = [p for p in REQUIRED if not ok(cells[p])]
        if missing:
            raise SystemExit(f"N = {n}: no finished run of policy {', '.join(missing)}")
        for policy in POLICIES:
            recs = cells[policy]
            done = ok(recs)
            if not done:
                continue
            err, err_sem = mean_sem(values(recs, ERR))
            comm, comm_sem = mean_sem(values(recs, COMM))
            row = {
                "n": n,
                "policy": policy,
                "runs": len(done),
                "error": err,
                "error_sem": err_sem,
                "comm": comm,
                "comm_sem": comm_sem,
                "least_distance": min(r["metrics"]["min_uav_distance"] for r in done),
                "closer_steps": sum(r["metrics"]["separation_violations"] for r in done),
                "time_median_ms": 1e3
                * float(np.median([r["timing"]["decision_time_median_warm"] for r in done])),
                "time_p95_ms": 1e3 * max(r["timing"]["decision_time_p95_warm"] for r in done),
            }
            if policy != "nbo":
                for metric, key in ((ERR, "error"), (COMM, "comm")):
                    a, b = paired(cells["nbo"], recs, metric)
                    row[f"{key}_paired"], row[f"{key}_paired_sem"] = mean_sem(a - b)
                row["paired_runs"] = int(a.size)
            rows.append(row)
    return rows


def markdown(rows: list[dict]) -> str:
    """The study table."""
    out = [
        "| N | policy | runs | error (SEM) | nbo - it, paired | comm | least distance [m] "
        "| steps closer than s | decision median / p95 [ms] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        diff = (
            f"{r['error_paired']:+.1f} +- {r['error_paired_sem']:.1f}"
            if "error_paired" in r
            else ""
        )
        out.append(
            f"| {r['n']} | {LABELS[r['policy']]} | {r['runs']} | {r['error']:.1f} "
            f"({r['error_sem']:.1f}) | {diff} | {r['comm']:.1f} | {r['least_distance']:.1f} "
            f"| {r['closer_steps']} | {r['time_median_ms']:.0f} / {r['time_p95_ms']:.0f} |"
        )
    return "\n".join(out)


def figure(rows: list[dict], bench: list[dict], path: Path) -> None:
    """CPU per decision (benchmark), error and comm (studies) against N."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13.0, 4.2))
    sizes = sorted({r["n"] for r in rows} | {int(b["n_uavs"]) for b in bench})
    if bench:
        n = [int(b["n_uavs"]) for b in bench]
        med = np.array([b["cpu_median_ms"] for b in bench])
        p95 = np.array([b["cpu_p95_ms"] for b in bench])
        axes[0].errorbar(
            n, med, yerr=[0 * med, p95 - med], fmt="o-", capsize=3, label="nbo, shared plans"
        )
        axes[0].set_ylabel("CPU per decision [ms] (median, bar to p95)")
        axes[0].set_yscale("log")
    for policy, color in zip(POLICIES, ("C0", "C1", "C2"), strict=True):
        pts = [r for r in rows if r["policy"] == policy]
        if not pts:
            continue
        x = [r["n"] for r in pts]
        for ax, key, label in (
            (axes[1], "error", "location error [m^2]"),
            (axes[2], "comm", "comm per step"),
        ):
            ax.errorbar(
                x, [r[key] for r in pts], yerr=[r[f"{key}_sem"] for r in pts], fmt="o-",
                color=color, capsize=3, label=LABELS[policy],
            )  # fmt: skip
            ax.set_ylabel(label)
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_xticks(sizes, [str(s) for s in sizes])
        ax.set_xlabel("team size N (N UAVs, N targets)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    runs = ", ".join(f"{r['paired_runs']} at {r['n']}" for r in rows if r["policy"] == "greedy")
    against = " and fixed" if any(r["policy"] == "fixed" for r in rows) else ""
    fig.suptitle(f"Large teams: shared plans against greedy{against} (paired with greedy: {runs})")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("studies", nargs="+", help="nbo-mc output folders of team scenes")
    ap.add_argument("--bench", help="tools/bench.py --json output with its teams rows")
    ap.add_argument("--figure", help="write the figure here (PNG)")
    ap.add_argument("--json", help="write the rows here")
    args = ap.parse_args(argv)
    rows = study_rows([Path(folder) for folder in args.studies])
    print(markdown(rows))
    bench = []
    if args.bench:
        data = json.loads(Path(args.bench).read_text())
        bench = [b for b in data.get("teams", []) if b.get("coordination") == "shared"]
        if not bench:
            raise SystemExit(f"{args.bench}: no shared-plan teams rows")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "bench": bench}, indent=1))
    if args.figure:
        figure(rows, bench, Path(args.figure))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
