"""The autopilot's tracking error per guidance step on JSBSim (docs/model.md, "Flying on
JSBSim"): every step of every run, the flown next state against the kinematic prediction
from the same state, command and drift.

    python tools/flight_tracking_error.py                      # 3 scenes x nbo, greedy; calm, gusts
    python tools/flight_tracking_error.py --policies nbo --airs calm --json track.json

For step k of a run with world.dynamics: jsbsim, with s_k the flown state, a_k the command
applied (after the separation protocol) and d_k the step's drift (mean wind plus gust), the
prediction is the world's kinematic step ``flown_step(s_k, a_k, scenario, d_k)`` and the
errors are

    position  |p_{k+1} - p_hat|  [m]   (its / T: the drift speed that would explain it [m/s])
    heading   |wrap(theta_{k+1} - theta_hat)|  [deg]
    speed     |V_{k+1} - V_hat|  [m/s]

With ``--bank-time-constant`` tau_phi > 0 the prediction is the lagged step of
:func:`nbo_casadi.kinematics.flown_step` from the FDM's flown bank (and the planners plan
with that lag); ``--speed-time-constant`` tau_V likewise for the airspeed. ``--step arc``
measures a prediction the planner does not make: the same heading and speed, the position
moved along the arc the step's turn flies instead of the explicit Euler chord,

    omega = (theta' - theta) / T,   Vbar = (V + V') / 2,
    p_hat = p + Vbar T sinc(omega T / 2) (cos, sin)(theta + omega T / 2) + d T,

sinc(x) = sin(x) / x: the chord of a circular arc of length Vbar T that turns by omega T.

The departures the separation protocol keeps margins for (docs/model.md, 11 and 16; the
world logs them, ``nbo_casadi.simulation.flight_departures``): per UAV step, the *excess*,
how far outside its committed disk (as the protocol's model computes it) the flight went at
any FDM tick, and, per step flown on a control, the *shift* of the disk the UAV reached
from the one the protocol predicted. Their largest values over the runs are what
``planner.disk_excess`` and ``planner.centre_shift`` must cover; ``--disk-excess`` and
``--centre-shift`` fly the runs with such margins (``tools/stress_separation.py --margins
measured`` flies the stress set with them).

Reported as p50, p99.9 and max over the steps of each air (calm, or
``--gust-std`` sigma
Gauss-Markov gusts and a ``--wind`` mean wind flown as the FDM's wind). Scenes: the paper's
two- and three-UAV scenes at the Aerosonde's speeds (Vmin 22 m/s, start 25 m/s) and the
two-UAV scene from ``two_uav_far_start.yaml``'s start.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nbo_casadi.kinematics import flown_step  # noqa: E402
from nbo_casadi.scenario import parse_scenario  # noqa: E402
from nbo_casadi.simulation import run  # noqa: E402

SCENES = ("two_uav.yaml", "three_uav.yaml", "two_uav_far_start.yaml")


def prediction_keys(args, air: str) -> dict:
    """The dotted keys of the prediction's lags (the kinematic model's, fed the flown bank
    and speed reference; the planners plan with them) and of the air's wind and gusts."""
    keys = {}
    if args.bank_time_constant > 0:
        keys["uav.bank_time_constant"] = args.bank_time_constant
    if args.speed_time_constant > 0:
        keys["uav.speed_time_constant"] = args.speed_time_constant
    if args.disk_excess > 0 or args.margins == "measured":  # the stress tool's own otherwise
        keys["planner.disk_excess"] = args.disk_excess
    if args.centre_shift > 0 or args.margins == "measured":
        keys["planner.centre_shift"] = args.centre_shift
    if air == "gusts":
        keys.update({"wind.velocity": list(args.wind), "wind.gust_std": args.gust_std})
    return keys


def flown_scene(name: str, args) -> dict:
    """The scene's YAML mapping flown on JSBSim at the Aerosonde's speeds."""
    data = yaml.safe_load((ROOT / "scenarios" / name).read_text())
    data["uav"]["speed_min"], data["uav"]["speed_max"] = 22.0, 30.0
    for u in data["uavs"]:
        u["speed"] = min(max(u["speed"], 25.0), 30.0)
    data["world"] = {"dynamics": "jsbsim", "aircraft": "aerosonde"}
    data["steps"] = args.steps
    return data


def scenarios(args, air: str) -> list:
    """(scenario, seed) of every run of the air: each scene under each policy and seed,
    then the first ``args.stress`` stress scenes under each policy (seed None: the
    scenario's), flown on JSBSim as the stress tool's flown family flies them (nominal
    margins, or with ``--margins measured`` the lag-aware protocol); all with
    :func:`prediction_keys`."""
    keys = prediction_keys(args, air)
    runs = [
        (parse_scenario(flown_scene(name, args), name, {"policy": policy, **keys}), seed)
        for name in args.scenes
        for policy in args.policies
        for seed in range(args.seeds)
    ]
    if args.stress:
        sys.path.insert(0, str(ROOT / "tools"))
        import stress_separation as stress

        flown = {**stress.flown_keys(args.margins), **keys}
        runs += [
            (stress.scene_scenario(name, stress.flown_spec(spec), policy, 12, 4, flown), None)
            for name, spec in stress.stress_scenes(args.stress, max_uavs=4)
            for policy in args.policies
        ]
    return runs


def arc_position(state, pred, T: float, drift) -> np.ndarray:
    """The position after a step along the arc (module docstring) from ``state`` to the
    heading and speed of the Euler prediction ``pred``."""
    turn = pred[3] - state[3]
    half = 0.5 * turn
    chord = 0.5 * (state[2] + pred[2]) * T * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
    mid = state[3] + half
    out = np.asarray(state[:2], float) + chord * np.array([math.cos(mid), math.sin(mid)])
    return out if drift is None else out + np.asarray(drift, float) * T


def step_errors(result, step: str = "euler") -> np.ndarray:
    """(steps x UAVs, 3): position [m], heading [deg], speed [m/s] errors of every step."""
    s, out = result.scenario, []
    steps = list(result.steps)
    for k in range(len(steps) - 1):
        rec, nxt = steps[k], np.array(steps[k + 1]["uavs"])
        gusts = rec.get("gusts")
        for i, state in enumerate(rec["uavs"]):
            drift = np.asarray(s.wind, float) + (0.0 if gusts is None else np.asarray(gusts[i]))
            control = rec["decisions"][i]["control"]
            bank = rec["flown_banks"][i] if "flown_banks" in rec else 0.0
            ref = rec["speed_refs"][i] if "speed_refs" in rec else None
            drift = drift if any(drift) else None
            pred, _, _ = flown_step(state, control, s, drift, bank, ref)
            if step == "arc":
                pred[:2] = arc_position(state, pred, s.T, drift)
            dh = (nxt[i, 3] - pred[3] + math.pi) % (2 * math.pi) - math.pi
            out.append(
                [
                    math.hypot(*(nxt[i, :2] - pred[:2])),
                    math.degrees(abs(dh)),
                    abs(nxt[i, 2] - pred[2]),
                ]
            )
    return np.array(out)


def departures(result) -> tuple[np.ndarray, np.ndarray]:
    """(excess of every UAV step, shift of every step flown on a control) [m] from a flown
    run's log (module docstring); empty without a minimum separation."""
    excess, shift = [], []
    for rec in result.steps:
        if "flown_excess" not in rec:
            continue
        excess += rec["flown_excess"]
        shift += [d for d, dec in zip(rec["flown_shift"], rec["decisions"], strict=True)
                  if dec.get("blend", 1.0) != 0.0]  # fmt: skip
    return np.array(excess), np.array(shift)


def spread(x: np.ndarray) -> dict:
    """p50, p99.9 and max of x (None where x is empty)."""
    if not len(x):
        return {"p50": None, "p99.9": None, "max": None}
    return {q: float(np.percentile(x, v)) for q, v in (("p50", 50), ("p99.9", 99.9), ("max", 100))}


def quantiles(e: np.ndarray) -> dict:
    """:func:`spread` of each column of the step errors (position, heading, speed)."""
    return {
        name: spread(e[:, j]) for j, name in enumerate(("position_m", "heading_deg", "speed_m_s"))
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="*", default=list(SCENES), help="none: --stress alone")
    p.add_argument("--policies", nargs="+", default=["nbo", "greedy"])
    p.add_argument("--airs", nargs="+", default=["calm", "gusts"], choices=["calm", "gusts"])
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--seeds", type=int, default=2, help="runs per scene, policy and air")
    p.add_argument("--gust-std", type=float, default=1.0, help="wind.gust_std [m/s]")
    p.add_argument("--wind", type=float, nargs=2, default=(3.0, 0.0), help="wind.velocity")
    p.add_argument(
        "--bank-time-constant",
        type=float,
        default=0.0,
        help="uav.bank_time_constant tau_phi [s] of the prediction (and the planners)",
    )
    p.add_argument(
        "--speed-time-constant",
        type=float,
        default=0.0,
        help="uav.speed_time_constant tau_V [s] of the prediction (and the planners)",
    )
    p.add_argument("--step", default="euler", choices=["euler", "arc"], help="the prediction")
    p.add_argument(
        "--stress",
        type=int,
        default=0,
        help="also the first K scenes of tools/stress_separation.py's stress set (2-4 UAVs, "
        "flown as its flown family with the nominal margins, 12 steps, H = 4), one run each",
    )
    p.add_argument(
        "--margins",
        default="nominal",
        choices=["nominal", "measured"],
        help="the stress scenes' protocol: the calm, lag-free margins, or the lag-aware one "
        "with --disk-excess and --centre-shift (tools/stress_separation.py's)",
    )
    p.add_argument("--disk-excess", type=float, default=0.0, help="planner.disk_excess [m]")
    p.add_argument("--centre-shift", type=float, default=0.0, help="planner.centre_shift [m]")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    report = {"args": {k: v for k, v in vars(args).items() if k != "json"}, "airs": {}}
    for air in args.airs:
        errors, excess, shift, closer, wall = [], [], [], 0, 0.0
        for sc, seed in scenarios(args, air):
            t0 = time.perf_counter()
            r = run(sc, seed=seed)
            wall += time.perf_counter() - t0
            errors.append(step_errors(r, args.step))
            x, d = departures(r)
            excess.append(x)
            shift.append(d)
            closer += r.metrics["separation_violations"]
        e = np.concatenate(errors)
        T = 1.0
        q = quantiles(e)
        q["steps"] = int(len(e))
        q["drift_speed_bound_m_s"] = q["position_m"]["max"] / T
        q["wall_time_s"] = wall
        q["disk_excess_m"] = spread(np.concatenate(excess))
        q["centre_shift_m"] = spread(np.concatenate(shift))
        q["steps_closer_than_s"] = int(closer)
        report["airs"][air] = q
        print(f"{air}: {len(e)} UAV steps, run time {wall:.1f} s, {closer} steps closer than s")
        for k in ("position_m", "heading_deg", "speed_m_s", "disk_excess_m", "centre_shift_m"):
            v = q[k]
            if v["max"] is not None:
                print(f"  {k:14s} p50 {v['p50']:.3f}  p99.9 {v['p99.9']:.3f}  max {v['max']:.3f}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
