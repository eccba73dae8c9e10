"""Stress set for the minimum separation: generated scenes, every policy, least distances.

    python tools/stress_separation.py                       # 200 scenes x 4 policies
    python tools/stress_separation.py --scenes 20 --steps 8 --workers 2 --json stress.json

Scenes (:func:`stress_scenes`, deterministic in ``--seed``), cycling through the kinds:
- ``head_on_<angle>``: two UAVs aimed at one meeting point, arriving together, at closing
  angles 180 (head-on) down to 30 degrees, a target at the meeting point;
- ``overtake``: two UAVs on one line, the one behind faster, a target ahead;
- ``converge_<N>``: N = 2..8 UAVs on a circle around one target, every one heading for it;
- ``random_<N>``: N = 2..8 UAVs at random positions, headings and speeds in a square (drawn
  again until the start is recoverable), one to three random targets.
Every scene cycles beta through 1, 50, 100 and the objective through ``planner.ectg`` none,
team and own, so the guarantee is exercised under each. A start is *recoverable* when some
committed sides make every pair's backup disks s apart (``nbo_casadi.backup.recoverable``);
only there is the separation guaranteed, and the summary counts violations apart for the
recoverable and the other starts. A violation is a step whose UAVs come closer than s, at
the step or on the straight flight to the next (the simulator's ``separation_violated``).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# the scenes have many structures (N, M, policy): compiling each would cost more gcc time than
# the runs; uncompiled unless NBO_COMPILE says otherwise
os.environ.setdefault("NBO_COMPILE", "0")

from nbo_casadi.backup import recoverable  # noqa: E402
from nbo_casadi.scenario import POLICIES, load_scenario, parse_scenario  # noqa: E402
from nbo_casadi.simulation import SimulationError, run  # noqa: E402

CLOSING_ANGLES = (180, 150, 120, 90, 60, 30)
BETAS = (1.0, 50.0, 100.0)
ECTGS = ("none", "team", "own")
KINDS = ("head_on", "overtake", "converge", "random")


def _uav(x, y, speed, heading):
    heading = float(heading) % 360.0
    return {"x": float(x), "y": float(y), "speed": float(speed), "heading_deg": heading}


def _target(x, y, vx=0.0, vy=0.0):
    return {"x": float(x), "y": float(y), "vx": float(vx), "vy": float(vy)}


@functools.cache
def _model():
    """The shipped two_uav model the scenes run on (read once)."""
    return load_scenario(ROOT / "scenarios" / "two_uav.yaml")


def _recoverable(uavs: list[dict]) -> bool:
    sc = _model()
    states = [(u["x"], u["y"], u["speed"], math.radians(u["heading_deg"])) for u in uavs]
    return recoverable(np.array(states), sc)


def stress_scenes(count: int, seed: int = 0, max_uavs: int = 8) -> list[tuple[str, dict]]:
    """``count`` scenes (name, {uavs, targets, planner overrides}), the kinds in turn."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        kind = KINDS[i % len(KINDS)]
        n = 2 + (i // len(KINDS)) % (max_uavs - 1)  # 2..max_uavs in turn
        if kind == "head_on":
            angle = CLOSING_ANGLES[(i // len(KINDS)) % len(CLOSING_ANGLES)]
            speed = rng.uniform(15.0, 30.0)
            dist = rng.uniform(100.0, 250.0)
            heading = rng.uniform(0.0, 360.0)
            uavs, meet = [], np.zeros(2)
            for h in (heading, heading + angle):  # the two courses meet at `angle`
                d = np.radians(h)
                uavs.append(_uav(*(meet - dist * np.array([np.cos(d), np.sin(d)])), speed, h))
            targets = [_target(0.0, 0.0)]
            name = f"head_on_{angle}"
        elif kind == "overtake":
            slow, fast = rng.uniform(10.0, 18.0), rng.uniform(24.0, 30.0)
            lateral = rng.uniform(0.0, 20.0)
            uavs = [
                _uav(0.0, 0.0, fast, 90.0),
                _uav(lateral, rng.uniform(150.0, 250.0), slow, 90.0),
            ]
            targets = [_target(lateral / 2, 600.0, 0.0, 3.0)]
            name = "overtake"
        elif kind == "converge":
            radius = rng.uniform(120.0, 300.0) * max(1.0, n / 4)
            phase = rng.uniform(0.0, 2 * np.pi)
            uavs = []
            for j in range(n):
                a = phase + 2 * np.pi * j / n
                uavs.append(
                    _uav(
                        radius * np.cos(a),
                        radius * np.sin(a),
                        rng.uniform(15.0, 30.0),
                        math.degrees(a) + 180.0,
                    )
                )
            targets = [_target(0.0, 0.0, *rng.uniform(-3.0, 3.0, 2))]
            name = f"converge_{n}"
        else:  # redrawn (up to 100 times) until the start is recoverable
            side = 200.0 * math.sqrt(n)
            for _ in range(100):
                uavs = [
                    _uav(*rng.uniform(-side / 2, side / 2, 2), rng.uniform(10.0, 30.0), h)
                    for h in rng.uniform(0.0, 360.0, n)
                ]
                if _recoverable(uavs):
                    break
            targets = [
                _target(*rng.uniform(-side / 2, side / 2, 2), *rng.uniform(-3.0, 3.0, 2))
                for _ in range(int(rng.integers(1, 4)))
            ]
            name = f"random_{n}"
        planner = {"beta": BETAS[i % len(BETAS)], "ectg": ECTGS[(i // len(BETAS)) % len(ECTGS)]}
        out.append((f"{i:03d}_{name}", {"uavs": uavs, "targets": targets, "planner": planner}))
    return out


def scene_scenario(name: str, spec: dict, policy: str, steps: int, horizon: int):
    """The shipped two_uav model (25 m separation) with the scene's UAVs and targets."""
    data = _model().to_dict()
    data.update(name=name, steps=steps, policy=policy, uavs=spec["uavs"], targets=spec["targets"])
    data["planner"].update(spec["planner"], horizon=horizon, history=0, search="fast")
    del data["n_uavs"], data["n_targets"]
    return parse_scenario(data, f"stress scene {name}")


def run_scene(args: tuple) -> dict:
    """One scene under one policy: its least distances, violations and backups."""
    name, spec, policy, steps, horizon = args
    sc = scene_scenario(name, spec, policy, steps, horizon)
    t = time.perf_counter()
    try:
        result, error = run(sc), None
    except SimulationError as exc:
        result, error = exc.partial, str(exc)
    steps_log = result.steps
    m = result.metrics
    return {
        "scene": name,
        "policy": policy,
        "n_uavs": sc.n_uavs,
        "beta": sc.beta,
        "ectg": sc.ectg,
        "recoverable": recoverable(np.array(sc.uav_states), sc),
        "steps": len(steps_log),
        "min_distance": m["min_uav_distance_between_steps"],
        "violations": m["separation_violations"],
        "uncertified_steps": sum(bool(s.get("uncertified_pairs")) for s in steps_log),
        "backups": sum(d.get("backup") is not None for s in steps_log for d in s["decisions"]),
        "blends": m["blended_decisions"],
        "decisions": m["decisions"],
        "error": error,
        "seconds": time.perf_counter() - t,
    }


def summarize(rows: list[dict], s: float) -> dict:
    """Per policy and start class: scenes, violations, the least distance, backups."""
    out = {}
    for policy in dict.fromkeys(r["policy"] for r in rows):
        for rec in (True, False):
            sel = [r for r in rows if r["policy"] == policy and r["recoverable"] == rec]
            if not sel:
                continue
            out[f"{policy}/{'recoverable' if rec else 'not recoverable'}"] = {
                "scenes": len(sel),
                "scenes_violated": sum(r["violations"] > 0 for r in sel),
                "violation_steps": sum(r["violations"] for r in sel),
                "least_distance": min(r["min_distance"] for r in sel),
                "least_distance_over_s": min(r["min_distance"] for r in sel) / s,
                "backup_share": sum(r["backups"] for r in sel)
                / max(1, sum(r["decisions"] for r in sel)),
                "blend_share": sum(r.get("blends", 0) for r in sel)
                / max(1, sum(r["decisions"] for r in sel)),
                "errors": sum(r["error"] is not None for r in sel),
            }
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--horizon", type=int, default=4, help="H of every plan (default 4)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-uavs", type=int, default=8)
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=POLICIES)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path, help="write every row and the summary here")
    a = ap.parse_args(argv)
    scenes = stress_scenes(a.scenes, a.seed, a.max_uavs)
    tasks = [(n, spec, p, a.steps, a.horizon) for n, spec in scenes for p in a.policies]
    # the largest scenes first, so the pool ends evenly
    tasks.sort(key=lambda t: -len(t[1]["uavs"]))
    t0 = time.perf_counter()
    rows = []
    if a.workers > 1:
        with ProcessPoolExecutor(a.workers) as pool:
            for row in pool.map(run_scene, tasks):
                rows.append(row)
                print(_line(row), flush=True)
    else:
        for task in tasks:
            rows.append(run_scene(task))
            print(_line(rows[-1]), flush=True)
    s = _model().min_separation
    summary = summarize(rows, s)
    wall = time.perf_counter() - t0
    print(
        f"\n{len(scenes)} scenes x {len(a.policies)} policies, {a.steps} steps, H = "
        f"{a.horizon}, s = {s:g} m, {wall:.0f} s wall"
    )
    print(
        f"{'policy/start':32} {'scenes':>6} {'violated':>8} {'least m':>8} {'backup %':>8} "
        f"{'blend %':>8}"
    )
    for key, v in summary.items():
        print(
            f"{key:32} {v['scenes']:6d} {v['scenes_violated']:8d} "
            f"{v['least_distance']:8.2f} {100 * v['backup_share']:8.1f} "
            f"{100 * v['blend_share']:8.1f}"
        )
    if a.json:
        a.json.write_text(
            json.dumps(
                {
                    "rows": rows,
                    "summary": summary,
                    "wall_s": wall,
                    "args": {k: str(v) for k, v in vars(a).items()},
                },
                indent=1,
            )
        )
    bad = sum(v["scenes_violated"] for k, v in summary.items() if k.endswith("/recoverable"))
    return 1 if bad else 0


def _line(r: dict) -> str:
    flag = "" if r["recoverable"] else "  (start not recoverable)"
    return (
        f"{r['scene']:24} {r['policy']:12} least {r['min_distance']:7.2f} m  violations "
        f"{r['violations']}  backups {r['backups']}/{r['decisions']}  "
        f"{r['seconds']:.1f} s{flag}"
    )


if __name__ == "__main__":
    sys.exit(main())
