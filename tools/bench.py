"""Benchmark of the comm search, the compiled NLPs and whole runs. Not a test:
it measures and prints; nothing here asserts a time.

    python tools/bench.py                      # everything, prints the tables (~30-40 min)
    python tools/bench.py --json bench.json    # and writes them for machines
    python tools/bench.py --quick              # a smaller smoke run (minutes)

Sections (each can be skipped, see --help):
- build: NLP build time, C compile time cold (from the cache's record of the build that made
  the library, or measured with --cold), and the cached load time;
- timing: wall time per UAV decision (median, p95) of ``fast`` (compiled and uncompiled)
  and ``exhaustive`` on the same snapshots of two_uav and three_uav (L = 1), in this
  process, one decision at a time (1 core);
- quality: ``fast`` against ``exhaustive`` (every candidate from the warm-start plan, the
  exact reference) on 306 snapshots of two_uav at beta in {1, 50, 100}: 204 with L = 0 (64
  candidates) and 102 with L = 1 (729): share with the same first-step action (same (g, l)
  and own control within 1 % of its bounds), mean and max relative cost gap. This part runs
  in ``--workers`` processes (its times are not the 1-core timing);
- scaling: fast search time per decision on generated scenes, N in {2, 3, 4, 6, 8} UAVs and
  M in {2, 4, 8} targets (exhaustive is infeasible beyond the timing section);
- teams (the scaling section per ``planner.coordination``), on N = M teams (``shared`` to
  64, ``joint`` to 8, ``joint`` with ``planner.neighbours`` K from ``--neighbours``): each
  size in a fresh process with an empty compile cache, its first compile (build, C code,
  gcc), the wall and CPU time per decision of whole steps of the policy, and the process's
  peak memory (and gcc's);
- separation: what the minimum UAV separation costs: the fast search's decisions on the
  snapshots of three_uav (12 steps) and generated scenes (3x4, 8x8) run with the shipped
  25 m, each decided again with ``uav.min_separation`` 0 and with the 25 m kept for gusts
  up to 1 m/s (``wind.gust_bound``: the loiter backups' wider disks and margins), uncompiled
  on every side (the same footing, no compile for the variants): the ratio of the CPU
  medians and the per-decision ratios;
- stress: the separation's stress set (``tools/stress_separation.py``): 200 generated scenes
  under every policy, violations and least distances per policy and start class;
- run: wall time of ``nbo-solve scenarios/two_uav.yaml`` end to end: uncompiled, compiled
  from a warm cache, and on an empty cache as on a fresh machine (compiling in the
  background).

Snapshots are the agents' views of real runs (driven by the fast search): own tracks, all
UAV states, the history, the shifted previous plan as warm start.
"""

from __future__ import annotations

import argparse
import functools
import json
import multiprocessing as mp
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nbo_casadi import compile as cc  # noqa: E402
from nbo_casadi import nbo  # noqa: E402
from nbo_casadi import simulation as sim  # noqa: E402
from nbo_casadi.nbo import ProblemStructure, build_problem  # noqa: E402
from nbo_casadi.policies import view_inputs  # noqa: E402
from nbo_casadi.scenario import load_scenario, replace  # noqa: E402
from nbo_casadi.search import exhaustive_search, fast_search  # noqa: E402
from nbo_casadi.teams import team_scenario  # noqa: E402

SCENARIOS = ROOT / "scenarios"
ACTION_TOL = 0.01  # own control within 1 % of its bound counts as the same kinematics


# ----- snapshots ---------------------------------------------------------------------------------
SECTIONS = ("build", "timing", "quality", "scaling", "teams", "separation", "stress", "run")


def scenario(name: str, **overrides):
    base = {"planner.history": 1, "planner.search": "fast"}
    base.update(overrides)
    return load_scenario(SCENARIOS / f"{name}.yaml", base)


def snapshots(sc, steps: int) -> list:
    """The agents' views at every step of a run of ``sc`` (driven by the fast search)."""
    state = sim.start(sc)
    out = []
    for _ in range(steps):
        sim.sense_and_track(state)
        views = sim.views(state)
        out += [(sc, v) for v in views]
        sim.act(state, sim.plan_all(state))
    return out


def plan_case(sc, view):
    """(problem, inputs, x_guess) exactly as the nbo policy builds them for ``view``."""
    structure = ProblemStructure(sc.n_uavs, sc.n_targets, sc.horizon, sc.history)
    problem = build_problem(sc, structure)
    inputs = view_inputs(view, sc.beta, booked_share=sc.booked_share)
    return problem, inputs, problem.initial_guess(view.uav_states, view.previous_plan)


def decide(search, sc, view):
    problem, inputs, x0 = plan_case(sc, view)
    t, c = time.perf_counter(), time.process_time()
    plan = search(problem, inputs, view.agent, view.step, x0)
    seconds, cpu = time.perf_counter() - t, time.process_time() - c
    control = problem.controls(plan.x)[view.agent, 0] if plan.success else None
    return {
        "seconds": seconds,
        "cpu": cpu,
        "cost": plan.cost,
        "first": None if plan.sequence is None else plan.sequence[0],
        "sequence": plan.sequence,
        "control": None if control is None else control.tolist(),
        "solves": plan.n_candidates,
        "scored": plan.n_scored,
        "iterations": plan.iterations,
    }


def stats(runs) -> dict:
    """Wall and CPU time statistics of decisions (CPU: this process's own time, which on a
    shared machine is the cost of a decision on one free core)."""
    a = np.array([r["seconds"] for r in runs], float)
    c = np.array([r["cpu"] for r in runs], float)
    return {
        "n": int(a.size),
        "median_ms": float(np.median(a) * 1e3),
        "p95_ms": float(np.percentile(a, 95) * 1e3),
        "mean_ms": float(a.mean() * 1e3),
        "cpu_median_ms": float(np.median(c) * 1e3),
        "cpu_p95_ms": float(np.percentile(c, 95) * 1e3),
    }


def set_compile(on: bool) -> None:
    """Switch compiled NLPs for the builds that follow (builds are cached per process)."""
    os.environ[cc.COMPILE_ENV] = "wait" if on else "0"
    nbo._cached_build.cache_clear()


# ----- sections ----------------------------------------------------------------------------------
def bench_build(cold: bool) -> dict:
    out = {}
    for name in ("two_uav", "three_uav"):
        sc = scenario(name)
        st = ProblemStructure(sc.n_uavs, sc.n_targets, sc.horizon, 1, own_sensor_only=True)
        t = time.perf_counter()
        problem = nbo._build(nbo._model_only(sc), st)
        row = {"build_s": time.perf_counter() - t}
        plain = casadi.nlpsol("nbo", "ipopt", problem.nlp, problem.options)
        hess = plain.get_function("nlp_hess_l")
        row["hessian_instructions"] = cc.instructions(hess)
        if cold:
            with tempfile.TemporaryDirectory() as tmp:
                _, info = cc.compiled_nlpsol("nbo", problem.nlp, problem.options, Path(tmp))
                row["compile_cold_s"], row["compile_cold_source"] = info.seconds, "measured"
        _, info = cc.compiled_nlpsol("nbo", problem.nlp, problem.options)
        if not cold:
            meta = info.library.with_suffix(".json") if info.library else None
            if info.cache_hit and meta is not None and meta.exists():
                record = json.loads(meta.read_text())
                row["compile_cold_s"] = record.get("build_seconds")
                row["compile_cold_source"] = "cache record"
            else:
                row["compile_cold_s"], row["compile_cold_source"] = info.seconds, "measured"
        _, again = cc.compiled_nlpsol("nbo", problem.nlp, problem.options)
        row["compile_cached_s"] = again.seconds
        row["compiled"] = again.compiled
        row["reason"] = again.reason
        out[name] = row
    return out


def bench_timing(snaps: dict, n_exhaustive: dict, passes: int = 3) -> dict:
    """Fast search on every snapshot, ``passes`` times over (on a shared virtual machine a
    whole pass can run slow): the pass with the least median is reported, with every
    pass's median beside it."""
    out = {}
    for name, items in snaps.items():
        row = {}
        for compiled in (False, True):
            set_compile(compiled)
            decide(fast_search, *items[0])  # builds (and compiles / loads) before timing
            each = [[decide(fast_search, sc, v) for sc, v in items] for _ in range(passes)]
            runs = min(each, key=lambda rs: stats(rs)["median_ms"])
            label = "fast_compiled" if compiled else "fast_uncompiled"
            row[label] = stats(runs)
            row[label]["pass_medians_ms"] = [stats(rs)["median_ms"] for rs in each]
            row[label]["solves_mean"] = float(np.mean([r["solves"] for r in runs]))
            row[label]["scored_mean"] = float(np.mean([r["scored"] for r in runs]))
        set_compile(True)
        runs = [decide(exhaustive_search, sc, v) for sc, v in items[: n_exhaustive[name]]]
        if runs:
            row["exhaustive_compiled"] = stats(runs)
            row["exhaustive_compiled"]["solves_mean"] = float(np.mean([r["solves"] for r in runs]))
        out[name] = row
    return out


BUDGETS = (1, 2, 3)  # max_solves of the fast search compared in the quality section
# the exact reference: every candidate solved from the plan, to IPOPT's tight tolerance
REFERENCE_SOLVER = {
    "solver.warm_start": False,
    "solver.tol": 1e-8,
    "solver.acceptable_tol": 1e-6,
    "solver.acceptable_iter": 15,  # IPOPT's default: the reference stops at tol
}


def _quality_item(item):
    """The fast search at each budget against the exact reference: exhaustive with every
    candidate solved from the warm-start plan to tol 1e-8 (REFERENCE_SOLVER)."""
    sc, view = item
    exact = decide(exhaustive_search, replace(sc, **REFERENCE_SOLVER), view)
    fast = {b: decide(functools.partial(fast_search, max_solves=b), sc, view) for b in BUDGETS}
    return fast, exact


def same_action(sc, fast, exact) -> bool:
    if fast["control"] is None or exact["control"] is None:
        return False
    tol = ACTION_TOL * np.array([sc.f_max, sc.phi_max])
    close = np.all(np.abs(np.subtract(fast["control"], exact["control"])) <= tol)
    return bool(close and fast["first"] == exact["first"])


def bench_quality(items, workers: int) -> dict:
    ctx = mp.get_context("spawn")
    t = time.perf_counter()
    with ctx.Pool(workers) as pool:
        results = []
        for n, r in enumerate(pool.imap(_quality_item, items, chunksize=1)):
            results.append(r)
            if (n + 1) % 20 == 0:
                print(f"  quality: {n + 1}/{len(items)} snapshots", flush=True)
    out = {
        "budgets": {
            str(b): _quality_summary(items, [(f[b], e) for f, e in results]) for b in BUDGETS
        },
        "exhaustive_cpu_median_s": float(np.median([e["cpu"] for _, e in results])),
        "exhaustive_solves_mean": float(np.mean([e["solves"] for _, e in results])),
        "wall_s": time.perf_counter() - t,
        "workers": workers,
        "snapshots": len(items),
    }
    return out


def _quality_summary(items, results) -> dict:
    same, gaps, same_seq, by_beta = [], [], [], {}
    for (sc, _), (fast, exact) in zip(items, results, strict=True):
        s = same_action(sc, fast, exact)
        gap = (fast["cost"] - exact["cost"]) / abs(exact["cost"])
        same.append(s)
        gaps.append(gap)
        same_seq.append(fast["sequence"] == exact["sequence"])
        group = f"L={sc.history} beta={sc.beta:g}"
        b = by_beta.setdefault(group, {"n": 0, "same": 0, "gaps": []})
        b["n"] += 1
        b["same"] += s
        b["gaps"].append(gap)
    gaps = np.array(gaps)
    return {
        "snapshots": len(items),
        "same_first_action": float(np.mean(same)),
        "same_sequence": float(np.mean(same_seq)),
        "mean_gap": float(gaps.mean()),
        "max_gap": float(gaps.max()),
        "fast_better": int(np.sum(gaps < -1e-9)),
        "per_beta": {
            k: {
                "n": v["n"],
                "same_first_action": v["same"] / v["n"],
                "mean_gap": float(np.mean(v["gaps"])),
                "max_gap": float(np.max(v["gaps"])),
            }
            for k, v in by_beta.items()
        },
        "fast_cpu_median_ms": float(np.median([f["cpu"] for f, _ in results]) * 1e3),
        "fast_cpu_p95_ms": float(np.percentile([f["cpu"] for f, _ in results], 95) * 1e3),
        "fast_solves_mean": float(np.mean([f["solves"] for f, _ in results])),
    }


def generated(n_uavs: int, n_targets: int, **overrides):
    """The team scene (nbo_casadi/teams.py) of 3 steps, with ``overrides``."""
    return team_scenario(n_uavs, n_targets, {"steps": 3, **overrides})


def fast_decisions(sc, steps: int) -> list:
    """The fast search's decisions on the snapshots of a ``steps``-step run of ``sc`` (the
    first step's, which build or load the NLP, left out)."""
    return [decide(fast_search, s, v) for s, v in snapshots(sc, steps) if v.step >= 1]


def bench_scaling(sizes, steps: int) -> list:
    set_compile(True)  # small structures compile (cached), large ones stay uncompiled
    rows = []
    for n, m in sizes:
        sc = generated(n, m)
        t = time.perf_counter()
        st = ProblemStructure(n, m, sc.horizon, sc.history, own_sensor_only=True)
        _ = build_problem(sc, st).solver.stats  # force the (lazy) solver: build or load
        build_s = time.perf_counter() - t
        times = fast_decisions(sc, steps)
        solver = build_problem(sc, st).solver
        info = getattr(solver, "info", None)
        rows.append(
            {
                "n_uavs": n,
                "n_targets": m,
                "candidates_exhaustive": (1 + (n - 1) * (sc.history + 1)) ** sc.horizon,
                "build_s": build_s,
                "compiled": bool(info and info.compiled),
                **stats(times),
                "solves_mean": float(np.mean([r["solves"] for r in times])),
                "scored_mean": float(np.mean([r["scored"] for r in times])),
            }
        )
        print(f"  scaling N={n} M={m}: {rows[-1]['median_ms']:.0f} ms", flush=True)
    return rows


def team_row(args: tuple) -> dict:
    """One N = M team of ``generated`` under ``planner.coordination`` (and
    ``planner.neighbours`` K), in this (fresh) process with an empty compile cache: the
    first compile, then every decision of ``steps`` steps of the nbo policy after the first
    (which the compile may slow)."""
    import resource

    coordination, n, k, steps, formulation = args
    from nbo_casadi.policies import make_planner

    with tempfile.TemporaryDirectory() as cache:
        os.environ[cc.CACHE_ENV] = cache
        set_compile(True)
        keys = {"planner.coordination": coordination, "planner.neighbours": k}
        sc = generated(n, n, steps=steps, **keys, **{"solver.formulation": formulation})
        fixed = coordination == "shared" or 0 < k < n - 1  # UAVs left to broadcast plans
        st = ProblemStructure(
            n, n, sc.horizon, sc.history, own_sensor_only=True, shared_plans=fixed,
            neighbours=k if fixed else 0,
        )  # fmt: skip
        t = time.perf_counter()
        problem = build_problem(sc, st)
        build_s = time.perf_counter() - t
        _ = problem.solver.function  # codegen and gcc (NBO_COMPILE=wait), or uncompiled
        compile_s = time.perf_counter() - t
        info = problem.solver.info
        state = sim.start(sc, planner=make_planner(sc))
        runs = []
        for _ in range(steps):
            sim.sense_and_track(state)
            decisions = []
            for view in sim.views(state):
                t, c = time.perf_counter(), time.process_time()
                decisions.append(state.planner.plan(view))
                if view.step >= 1:
                    runs.append(
                        {"seconds": time.perf_counter() - t, "cpu": time.process_time() - c}
                    )
            sim.act(state, decisions)
        mb = 1024.0
        return {
            "coordination": coordination,
            "neighbours": k,
            "formulation": formulation,
            "n_uavs": n,
            "n_targets": n,
            "build_s": build_s,
            "first_compile_s": compile_s,
            "compiled": bool(info and info.compiled),
            "reason": "" if info is None else info.reason,
            **stats(runs),
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / mb,
            "gcc_peak_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / mb,
            "load": [round(x, 2) for x in os.getloadavg()],
        }


def team_mode(row: dict) -> str:
    """A teams row's mode: its coordination, with ``K = k`` for planner.neighbours and the
    solver.formulation where it is not auto."""
    k, form = row.get("neighbours", 0), row.get("formulation", "auto")
    mode = f"{row['coordination']} K={k}" if k else row["coordination"]
    return mode if form == "auto" else f"{mode}, {form}"


def bench_teams(cases, steps: int, formulation: str = "auto") -> list:
    """:func:`team_row` of each (coordination, N, K) in a fresh process of its own, its NLPs
    built with ``formulation`` (solver.formulation)."""
    rows = []
    for case in cases:
        with mp.get_context("spawn").Pool(1) as pool:
            rows.append(pool.apply(team_row, ((*case, steps, formulation),)))
        r = rows[-1]
        print(
            f"  {team_mode(r)} N=M={r['n_uavs']}: compile {r['first_compile_s']:.0f} s, "
            f"{r['median_ms']:.0f} / {r['p95_ms']:.0f} ms, {r['peak_rss_mb']:.0f} MB",
            flush=True,
        )
    return rows


ROBUST_GUST_BOUND = 1.0  # m/s: the separation section's robust rows (wind.gust_bound)


def bench_separation(scenes, steps: int) -> list:
    """The same decisions with ``uav.min_separation`` at the shipped 25 m and at 0, and at
    25 m kept for gusts up to ROBUST_GUST_BOUND (the loiter backups and their margins): the
    snapshots of a run with the separation on, each decided by the fast search every way
    (the robust variant on the snapshots of its own run, step by step beside them),
    uncompiled on every side (each variant is a new structure: the same footing, no
    compile). Reports each side's times, the ratio of the CPU medians (the robust row's to
    the nominal's) and the median and p95 of the per-decision CPU ratios."""
    set_compile(False)
    rows = []

    def row(label, sc, runs, against=None, **extra) -> dict:
        """One variant's times; ``against`` (the same decisions under another variant):
        the median and p95 of the per-decision CPU ratios to it."""
        out = {
            "scene": label,
            "n_uavs": sc.n_uavs,
            "n_targets": sc.n_targets,
            "min_separation": sc.min_separation,
            **extra,
            **stats(runs),
            "iterations_mean": float(np.mean([r["iterations"] for r in runs])),
        }
        if against is not None:
            ratios = np.array([a["cpu"] / b["cpu"] for a, b in zip(runs, against, strict=True)])
            out["paired_ratio_median"] = float(np.median(ratios))
            out["paired_ratio_p95"] = float(np.percentile(ratios, 95))
        return out

    def timed(sc, views) -> list:
        decide(fast_search, sc, views[0])  # builds the variant's solver, untimed
        return [decide(fast_search, sc, v) for v in views]

    for label, sc0, n_steps in scenes:
        on = replace(sc0, **{"uav.min_separation": 25.0})
        off = replace(sc0, **{"uav.min_separation": 0.0})
        # the robust margins for a gust bound, on the same decisions
        robust = replace(on, **{"wind.gust_bound": ROBUST_GUST_BOUND})
        views = [v for _, v in snapshots(on, n_steps or steps) if v.step >= 1]
        nominal = [decide(fast_search, on, v) for v in views]
        free = timed(off, views)
        a, b = row(label, on, nominal, free), row(label, off, free)
        a["cpu_ratio"] = a["cpu_median_ms"] / b["cpu_median_ms"]
        a["cpu_p95_ratio"] = a["cpu_p95_ms"] / b["cpu_p95_ms"]
        # decided on the snapshots of a run with the robust margins (the calm run's states
        # are not certified by the wider disks), paired by step and agent
        robust_views = [v for _, v in snapshots(robust, n_steps or steps) if v.step >= 1]
        r = row(label, robust, timed(robust, robust_views), nominal, gust_bound=ROBUST_GUST_BOUND)
        r["cpu_ratio_to_nominal"] = r["cpu_median_ms"] / a["cpu_median_ms"]
        rows += [a, b, r]
        print(
            f"  separation, {label}: {a['cpu_median_ms']:.0f} ms against "
            f"{b['cpu_median_ms']:.0f} ms CPU ({a['cpu_ratio']:.2f}x); for gusts <= "
            f"{ROBUST_GUST_BOUND:g} m/s {r['cpu_median_ms']:.0f} ms "
            f"({r['cpu_ratio_to_nominal']:.2f}x the nominal)",
            flush=True,
        )
    set_compile(True)
    return rows


def bench_stress(scenes: int, steps: int, workers: int) -> dict:
    """The separation's stress set (tools/stress_separation.py): every policy on ``scenes``
    generated scenes; the summary per policy and start class."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "stress_separation", ROOT / "tools" / "stress_separation.py"
    )
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    out = ROOT / "out" / "stress.json"
    out.parent.mkdir(exist_ok=True)
    argv = ["--scenes", str(scenes), "--steps", str(steps), "--workers", str(workers)]
    code = tool.main([*argv, "--json", str(out)])
    data = json.loads(out.read_text())
    return {
        "scenes": scenes,
        "steps": steps,
        "exit": code,
        "wall_s": data["wall_s"],
        "summary": data["summary"],
    }


def _wait_for_background_compiles(folder: Path, seconds: float = 600.0) -> float:
    """Wait until no build is under way in cache ``folder`` (its ``.build_`` folders gone);
    returns the seconds waited."""
    t = time.perf_counter()
    while any(p.name.startswith(".build_") for p in folder.iterdir()):
        if time.perf_counter() - t > seconds:
            break
        time.sleep(0.5)
    return time.perf_counter() - t


def bench_run(compiled_too: bool) -> dict:
    """Wall time of ``nbo-solve scenarios/two_uav.yaml``: uncompiled, compiled from a warm
    cache and (``fresh``) on an empty cache as on a fresh machine, where the NLPs compile
    in the background while the run solves uncompiled (after it, the time the compiler
    still took)."""
    out = {}
    # (label, NBO_COMPILE, cache, repeats: the warm run's median of 5, it is a target)
    runs = [
        ("uncompiled", "0", None, 1),
        ("compiled", "wait", None, 5),
        ("fresh", "1", "empty", 1),
    ]
    for label, flag, cache, repeats in runs[: 3 if compiled_too else 1]:
        env = {**os.environ, cc.COMPILE_ENV: flag}
        empty = None
        if cache == "empty":
            empty = tempfile.TemporaryDirectory()
            env[cc.CACHE_ENV] = empty.name
        walls = []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                cmd = ["nbo-solve", str(SCENARIOS / "two_uav.yaml"), "--quiet", "--out", tmp]
                t = time.perf_counter()
                proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
                walls.append(time.perf_counter() - t)
                metrics = {}
                if proc.returncode == 0:
                    data = json.loads((Path(tmp) / "results.json").read_text())
                    metrics = {**data["metrics"], **data.get("timing", {})}  # wall clock
            if proc.returncode != 0:
                break
        out[label] = {
            "wall_s": float(np.median(walls)),
            "wall_all_s": walls,
            "returncode": proc.returncode,
            "decision_median_s": metrics.get("decision_time_median"),
            "avg_location_error": metrics.get("avg_location_error"),
            "avg_comm_cost": metrics.get("avg_comm_cost"),
        }
        if empty is not None:
            out[label]["compile_after_run_s"] = _wait_for_background_compiles(Path(empty.name))
            empty.cleanup()
        if proc.returncode != 0:  # say why, not just that it failed
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            out[label]["error"] = tail[0]
            print(f"  nbo-solve ({label}) exited {proc.returncode}: {tail[0]}", flush=True)
    return out


# ----- report ------------------------------------------------------------------------------------
def table(rows, headers) -> str:
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = [" | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    return "\n".join(lines)


def report(res: dict) -> str:
    out = [
        f"machine: {res['machine']['cpus']} cpus, load average at start "
        f"{res['machine']['load_start']}, at end {res['machine'].get('load_end')}"
    ]
    if "build" in res:
        rows = [
            [
                k,
                v["hessian_instructions"],
                f"{v['build_s']:.2f}",
                f"{v['compile_cold_s']:.1f} ({v['compile_cold_source']})"
                if v.get("compile_cold_s") is not None
                else "-",
                f"{v['compile_cached_s']:.3f}",
            ]
            for k, v in res["build"].items()
        ]
        out += [
            "\nbuild (agent-frame NLP, L = 1)",
            table(rows, ["scene", "Hessian instr", "build s", "compile cold s", "cached load s"]),
        ]
    if "timing" in res:
        rows = []
        for k, v in res["timing"].items():
            if not isinstance(v, dict):
                continue
            for label, s in v.items():
                rows.append(
                    [
                        k,
                        label,
                        s["n"],
                        f"{s['median_ms']:.1f}",
                        f"{s['p95_ms']:.1f}",
                        f"{s['cpu_median_ms']:.1f}",
                        f"{s['cpu_p95_ms']:.1f}",
                        f"{s.get('solves_mean', 0):.2f}",
                        " ".join(f"{m:.1f}" for m in s.get("pass_medians_ms", [])),
                    ]
                )
        out += [
            "\ntime per UAV decision, one process (ms; wall, and CPU = time on a free core;"
            " the pass with the least median of its passes)",
            table(
                rows,
                [
                    "scene",
                    "search",
                    "decisions",
                    "wall median",
                    "wall p95",
                    "CPU median",
                    "CPU p95",
                    "NLP solves",
                    "pass medians",
                ],
            ),
        ]
        if "three_uav_exhaustive_estimate_s" in res["timing"]:
            est = res["timing"]["three_uav_exhaustive_estimate_s"]
            out.append(
                f"three_uav exhaustive (not run): ~{est:.0f} s CPU per decision "
                "(15 625 NLPs x two_uav's CPU per exhaustive NLP)"
            )
    if "quality" in res:
        q = res["quality"]
        rows = []
        for budget, v in q["budgets"].items():
            groups = [("all", v)] + list(v["per_beta"].items())
            for name, g in groups:
                rows.append(
                    [
                        budget,
                        name,
                        g["n"] if "n" in g else v["snapshots"],
                        f"{100 * g['same_first_action']:.1f} %",
                        f"{100 * g['mean_gap']:.3f} %",
                        f"{100 * g['max_gap']:.3f} %",
                        f"{v['fast_cpu_median_ms']:.0f}" if name == "all" else "",
                        f"{v['fast_solves_mean']:.2f}" if name == "all" else "",
                    ]
                )
        out += [
            "\nquality of fast vs exhaustive, two_uav (L = 0: 64 candidates, L = 1: 729); "
            f"{q['snapshots']} snapshots, {q['workers']} workers, {q['wall_s']:.0f} s; "
            f"exhaustive CPU median {q['exhaustive_cpu_median_s']:.1f} s",
            table(
                rows,
                [
                    "max_solves",
                    "snapshots",
                    "n",
                    "same first action",
                    "mean gap",
                    "max gap",
                    "fast CPU median ms",
                    "NLP solves",
                ],
            ),
        ]
    if "scaling" in res:
        rows = [
            [
                r["n_uavs"],
                r["n_targets"],
                r["candidates_exhaustive"],
                "yes" if r["compiled"] else "no",
                f"{r['build_s']:.1f}",
                f"{r['median_ms']:.0f}",
                f"{r['p95_ms']:.0f}",
                f"{r['cpu_median_ms']:.0f}",
                f"{r['solves_mean']:.2f}",
                f"{r['scored_mean']:.0f}",
            ]
            for r in res["scaling"]
        ]
        out += [
            "\nscaling, fast search (generated scenes, L = 1, H = 6)",
            table(
                rows,
                [
                    "N",
                    "M",
                    "exhaustive cands",
                    "compiled",
                    "build s",
                    "wall median ms",
                    "wall p95 ms",
                    "CPU median ms",
                    "NLP solves",
                    "scored",
                ],
            ),
        ]
    if "teams" in res:
        rows = [
            [
                team_mode(r),
                r["n_uavs"],
                "yes" if r["compiled"] else "no",
                f"{r['first_compile_s']:.1f}",
                f"{r['median_ms']:.0f}",
                f"{r['p95_ms']:.0f}",
                f"{r['cpu_median_ms']:.0f}",
                f"{r['cpu_p95_ms']:.0f}",
                f"{r['peak_rss_mb']:.0f}",
                f"{r['gcc_peak_rss_mb']:.0f}",
            ]
            for r in res["teams"]
        ]
        out += [
            "\nscaling per coordination (generated N = M scenes, L = 1, H = 6, one core)",
            table(
                rows,
                [
                    "mode",
                    "N = M",
                    "compiled",
                    "first compile s",
                    "wall median ms",
                    "wall p95 ms",
                    "cpu median ms",
                    "cpu p95 ms",
                    "peak MB",
                    "gcc peak MB",
                ],
            ),
        ]
    if "separation" in res:
        rows = [
            [
                r["scene"],
                f"{r['min_separation']:g}"
                + (f", gusts <= {r['gust_bound']:g} m/s" if r.get("gust_bound") else ""),
                f"{r['median_ms']:.0f}",
                f"{r['p95_ms']:.0f}",
                f"{r['cpu_median_ms']:.0f}",
                f"{r['cpu_p95_ms']:.0f}",
                f"{r['iterations_mean']:.1f}",
                f"{r['cpu_ratio']:.2f}"
                if "cpu_ratio" in r
                else (
                    f"{r['cpu_ratio_to_nominal']:.2f} of 25 m"
                    if "cpu_ratio_to_nominal" in r
                    else ""
                ),
                f"{r['paired_ratio_median']:.2f} / {r['paired_ratio_p95']:.2f}"
                if "paired_ratio_median" in r
                else "",
            ]
            for r in res["separation"]
        ]
        out += [
            "\nminimum separation on and off on the same decisions, fast search, uncompiled"
            " (L = 1)",
            table(
                rows,
                [
                    "scene",
                    "separation m",
                    "wall median ms",
                    "wall p95 ms",
                    "CPU median ms",
                    "CPU p95 ms",
                    "IPOPT iterations",
                    "CPU ratio",
                    "per-decision ratio median / p95",
                ],
            ),
        ]
    if "stress" in res:
        st = res["stress"]
        rows = [
            [
                k,
                v["scenes"],
                v["scenes_violated"],
                f"{v['least_distance']:.2f}",
                f"{100 * v['backup_share']:.1f}",
                f"{100 * v.get('blend_share', 0.0):.1f}",
            ]
            for k, v in st["summary"].items()
        ]
        out += [
            f"\nseparation stress set: {st['scenes']} scenes, {st['steps']} steps "
            f"({st['wall_s']:.0f} s wall)",
            table(rows, ["policy/start", "scenes", "violated", "least m", "backup %", "blend %"]),
        ]
    if "run" in res:
        rows = [
            [
                k,
                f"{v['wall_s']:.2f}"
                + (
                    f" (median of {len(v['wall_all_s'])})"
                    if len(v.get("wall_all_s", [])) > 1
                    else ""
                ),
                v["returncode"],
                "-" if v["decision_median_s"] is None else f"{1e3 * v['decision_median_s']:.1f}",
                f"{v['compile_after_run_s']:.0f}" if "compile_after_run_s" in v else "",
            ]
            for k, v in res["run"].items()
        ]
        out += [
            "\nnbo-solve scenarios/two_uav.yaml, end to end (fresh: empty cache, compiling in"
            " the background)",
            table(
                rows,
                ["solver", "wall s", "exit", "decision median ms", "compiler after the run s"],
            ),
        ]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="also write the results to this JSON file")
    ap.add_argument("--quick", action="store_true", help="small counts: a smoke run")
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--skip", nargs="*", default=[], choices=SECTIONS, help="sections to skip")
    which.add_argument("--only", nargs="*", choices=SECTIONS, help="run only these sections")
    ap.add_argument("--cold", action="store_true", help="measure a cold compile (minutes)")
    ap.add_argument("--workers", type=int, default=2, help="processes for the quality part")
    ap.add_argument("--quality-steps", type=int, default=34, help="steps per quality run")
    ap.add_argument(
        "--quality-l1", type=int, default=102, help="snapshots with L = 1 (729 NLPs each)"
    )
    ap.add_argument(
        "--team-sizes",
        type=int,
        nargs="*",
        default=[2, 4, 8, 16, 32, 64],
        help="N = M of the scaling section's per-coordination rows",
    )
    ap.add_argument(
        "--joint-max", type=int, default=8, help="largest N = M run with coordination joint"
    )
    ap.add_argument(
        "--neighbours",
        type=int,
        nargs="*",
        default=[],
        help="planner.neighbours K of extra joint rows in the teams section (each N > K)",
    )
    ap.add_argument(
        "--formulation",
        default="auto",
        choices=["auto", "nested", "lifted", "mapped"],
        help="solver.formulation of the teams section's rows",
    )
    args = ap.parse_args(argv)
    if args.only is not None:
        args.skip = [name for name in SECTIONS if name not in args.only]

    res = {
        "machine": {
            "cpus": os.cpu_count(),
            "load_start": [round(x, 2) for x in os.getloadavg()],
            "python": platform.python_version(),
        }
    }
    res["machine"]["casadi"] = casadi.__version__
    q = args.quick
    print("collecting snapshots ...", flush=True)
    set_compile(True)
    if "build" not in args.skip:
        res["build"] = bench_build(args.cold)
        print(report({"machine": res["machine"], "build": res["build"]}), flush=True)
    if "timing" not in args.skip:
        snaps = {
            "two_uav": snapshots(scenario("two_uav"), 4 if q else 20),
            "three_uav": snapshots(scenario("three_uav"), 2 if q else 10),
        }
        # three_uav exhaustive is 15 625 NLPs (minutes) per decision: estimated, not run
        res["timing"] = bench_timing(
            snaps, {"two_uav": 1 if q else 3, "three_uav": 0}, passes=1 if q else 3
        )
        ex = res["timing"]["two_uav"].get("exhaustive_compiled")
        if ex:
            per_solve = ex["cpu_median_ms"] / ex["solves_mean"]
            res["timing"]["three_uav_exhaustive_estimate_s"] = per_solve * 5**6 / 1e3
        print(report({"machine": res["machine"], "timing": res["timing"]}), flush=True)
    if "quality" not in args.skip:
        steps = 2 if q else args.quality_steps
        items = []
        for beta in (1.0, 50.0, 100.0):  # every snapshot of a run, L = 0 (64 candidates)
            sc = scenario("two_uav", **{"planner.beta": beta, "planner.history": 0})
            items += snapshots(sc, steps)
        for beta in (1.0, 50.0, 100.0):  # a sample of snapshots, L = 1 (729 candidates)
            sc = scenario("two_uav", **{"planner.beta": beta})
            every = max(1, (2 * steps) // max(args.quality_l1 // 3, 1))
            items += snapshots(sc, steps)[1::every][: max(args.quality_l1 // 3, 1)]
        res["quality"] = bench_quality(items, args.workers)
        print(report({"machine": res["machine"], "quality": res["quality"]}), flush=True)
    if "scaling" not in args.skip:
        sizes = [(n, m) for n in (2, 3, 4, 6, 8) for m in (2, 4, 8)]
        if q:
            sizes = [(2, 2), (4, 4)]
        res["scaling"] = bench_scaling(sizes, 2 if q else 3)
    if "teams" not in args.skip:
        sizes = [2, 4] if q else args.team_sizes
        teams = [("shared", n, 0) for n in sizes] + [
            ("joint", n, 0) for n in sizes if n <= args.joint_max
        ]
        teams += [("joint", n, k) for k in args.neighbours for n in sizes if 0 < k < n]
        res["teams"] = bench_teams(teams, 2 if q else 3, args.formulation)
    if "separation" not in args.skip:
        scenes = (
            [("2x2", generated(2, 2), 2)]
            if q
            else [
                ("three_uav", scenario("three_uav"), 12),
                ("3x4", generated(3, 4), 4),
                ("8x8", generated(8, 8), 3),
            ]
        )
        res["separation"] = bench_separation(scenes, 2 if q else 3)
        print(report({"machine": res["machine"], "separation": res["separation"]}), flush=True)
    if "stress" not in args.skip:
        res["stress"] = bench_stress(8 if q else 200, 6 if q else 12, args.workers)
    if "run" not in args.skip:
        res["run"] = bench_run(compiled_too=True)
    res["machine"]["load_end"] = [round(x, 2) for x in os.getloadavg()]
    print("\n" + report(res))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1, default=str))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
