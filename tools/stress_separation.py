"""Stress set for the minimum separation: generated scenes, every policy, least distances.

    python tools/stress_separation.py                       # 200 scenes x 4 policies
    python tools/stress_separation.py --scenes 20 --steps 8 --workers 2 --json stress.json
    python tools/stress_separation.py --scenes 60 --world calm wind gusts lags mixed adversarial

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

Worlds (``--world``, one or more families; :func:`world_draws`). Every scene is flown in
each family given, under every policy; a family's disturbance is drawn per scene from a
generator seeded by ``--seed`` and the family, so it does not depend on the other families
given, and the first n scenes draw alike whatever ``--scenes``:
- ``calm`` (the default): the planner's own model, as the separation protocol assumes;
- ``wind``: a mean wind ``wind.velocity`` of speed uniform in 0-15 m/s from a uniform
  direction. The wind-aware planner plans, and the protocol settles, in the air mass, and
  every UAV drifts alike, so the guarantee still holds;
- ``gusts``: first-order Gauss-Markov gusts per UAV, ``wind.gust_std`` uniform in 0-3 m/s,
  ``wind.gust_time`` 10 s;
- ``lags``: ``uav.bank_time_constant`` and ``uav.speed_time_constant`` each uniform in 0-2 s;
- ``mixed``: a wind, gusts and lags as above, drawn together;
- ``adversarial``: ``wind.gust_model: toward-nearest`` at ``wind.gust_bound`` b
  (``--gust-bound``, default 1 m/s): every step each UAV is pushed at b toward its nearest
  other UAV. Nothing is drawn;
- ``lagged-adversarial``: the adversary as above through a bank lag ``uav.bank_time_constant``
  uniform in 0-2 s (no speed lag): the windowed centre loiter's world
  (``nbo_casadi.centre_loiter``);
- ``lags-adversarial``: the same through both lags, ``uav.bank_time_constant`` and
  ``uav.speed_time_constant`` each uniform in 0-2 s;
- ``flown``: every UAV flown on JSBSim (``world.dynamics: jsbsim``, the Aerosonde under its
  autopilot, calm air) while the planners keep the kinematic model. The Aerosonde cannot fly
  the model's 10 m/s: the scene flies the speed band of ``scenarios/two_uav_flight.yaml``
  (22-30 m/s), its drawn start speeds mapped linearly from the model's band onto it
  (:func:`flown_spec`: the order of the speeds, an overtaking's faster UAV, is kept). With
  the robust margins the separation is kept for the largest gust bound that band rejects
  (``wind.gust_bound``, ``nbo_casadi.loiter.largest_bound``), below the autopilot's
  measured tracking error (docs/model.md, 16): no world of the proof. Nothing is drawn.
Margins (``--margins``). ``robust`` (the default, as the product ships): the separation
is kept for what is stated, the adversary's bound b, the lags (the protocol flies them),
and for the Gaussian families a bound of ``--bound-sigmas`` k sigma (``wind.gust_bound``,
default 3 sigma rounded up to 0.5 m/s, so that the scenes share a few NLPs, and at most
the largest bound the shipped UAVs reject, 4.63 m/s), so the gusts beyond it are what is
measured; with lags and gusts drawn together (``mixed``) the bound is the largest of it and
the multiples of 0.5 m/s below that the windowed centre loiter rejects through the drawn
lags (:func:`windowed_bound`, some seconds of checks a scene). ``nominal``: the calm,
lag-free backups and margins (``planner.robust_separation: false``) in the same worlds,
what the exact model's protocol does off its model. Each disturbed row carries its family
(``world``) and its drawn keys (``disturbance``); every row with a step closer than s is
followed by the ``nbo-solve`` command (run from the repository root) that flies it again,
also in its row (``rerun``).
Starts (``--starts``). ``recoverable`` (the default): in a disturbed world a start that
the world's own disks do not certify (the robust disks are wider than the calm ones that
drew the scenes) is spread, its UAVs moved away from their centroid by the first factor
of 1.25 to 8 that makes it recoverable (headings, speeds and targets kept; the row's
``spread``), so every scene tests the guarantee; ``drawn``: every start as drawn, the
others counted apart. With the default ``--world calm`` the output is what it was before
worlds existed: no world column, rows, summary and JSON as before.

The summary. Per policy and start class (per world when ``--world`` names another family):
scenes, scenes with a violation, the least distance, the shares of decisions that flew the
backup circle or a blend toward it. Then, with worlds, one line per family: its scenes;
its pair-steps (every UAV pair at every step, over the runs of every policy); the steps
closer than s on recoverable and on other starts; the least distance (every start); and
the rate of recoverable pair-steps closer than s, with for the families that fly
Gauss-Markov gusts (``gusts``, ``mixed``) its 95 % Clopper-Pearson interval (exact, from
``scipy.stats.beta``). The interval takes the pair-steps for independent trials; those of
one run are not (one scene, one gust history), so read it as a lower bound on the
uncertainty. Last, per family, the scene kinds the violations come from. The exit code is 1
when a recoverable start came closer than s in a world where the separation is guaranteed
(``calm``, ``wind``, and with the robust margins ``lags``, ``adversarial``,
``lagged-adversarial`` and ``lags-adversarial``), else 0.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import shlex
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
from nbo_casadi.kinematics import flown_step  # noqa: E402
from nbo_casadi.loiter import largest_bound  # noqa: E402
from nbo_casadi.scenario import (  # noqa: E402
    COORDINATIONS,
    POLICIES,
    ScenarioError,
    load_scenario,
    parse_scenario,
    replace,
)
from nbo_casadi.separation import closest_point  # noqa: E402
from nbo_casadi.simulation import SEPARATION_TOL, SimulationError, run  # noqa: E402

CLOSING_ANGLES = (180, 150, 120, 90, 60, 30)
BETAS = (1.0, 50.0, 100.0)
ECTGS = ("none", "team", "own")
KINDS = ("head_on", "overtake", "converge", "random")
WORLDS = (
    "calm",
    "wind",
    "gusts",
    "lags",
    "mixed",
    "adversarial",
    "flown",
    "lagged-adversarial",
    "lags-adversarial",
)
GAUSSIAN = ("gusts", "mixed")  # the families that fly Gauss-Markov gusts: a rate with its CI
# the families the separation is guaranteed in, with the robust margins (--margins robust)
# and with the calm ones
GUARANTEED = {
    "robust": ("calm", "wind", "lags", "adversarial", "lagged-adversarial", "lags-adversarial"),
    "nominal": ("calm", "wind"),
    # the flown world, for flights within the measured departures (rows' steps_beyond_model)
    "measured": ("calm", "wind", "flown"),
}
MARGINS = ("robust", "nominal", "measured")
STARTS = ("recoverable", "drawn")
BOUND_STEP = 0.5  # m/s: the Gaussian families' gust bounds are k sigma rounded up to this
WIND_MAX = 15.0  # m/s: the largest mean wind drawn
GUST_STD_MAX = 3.0  # m/s: the largest gust std drawn
GUST_TIME = 10.0  # s: the gusts' correlation time
LAG_MAX = 2.0  # s: the largest bank or speed time constant drawn
SCENARIO_FILE = "scenarios/two_uav.yaml"  # the model of every scene, from the repository root
FLOWN_FILE = "scenarios/two_uav_flight.yaml"  # the flown family's speed band is this scene's


def _uav(x, y, speed, heading):
    heading = float(heading) % 360.0
    return {"x": float(x), "y": float(y), "speed": float(speed), "heading_deg": heading}


def _target(x, y, vx=0.0, vy=0.0):
    return {"x": float(x), "y": float(y), "vx": float(vx), "vy": float(vy)}


@functools.cache
def _model():
    """The shipped two_uav model the scenes run on (read once)."""
    return load_scenario(ROOT / SCENARIO_FILE)


@functools.cache
def _flown_model():
    """The shipped flight scene, whose speed band the flown family flies (read once)."""
    return load_scenario(ROOT / FLOWN_FILE)


# the flown aircraft's departures from the lag-aware protocol's model (docs/model.md, 16:
# tools/flight_tracking_error.py's largest, rounded up) and the bank lag it models
MEASURED = {
    "uav.bank_time_constant": 0.4,
    "planner.disk_excess": 5.0,
    "planner.centre_shift": 20.0,
}


def flown_keys(margins: str = "robust") -> dict:
    """The dotted keys of the flown family on the shipped model (module docstring): JSBSim,
    the flight scene's speed band, and with ``robust`` margins the largest gust bound that
    band rejects (less 0.01 m/s: it is known to 1e-3); with ``measured`` the lag-aware
    protocol with the flown aircraft's measured departures (:data:`MEASURED`)."""
    fm = _flown_model()
    keys = {"world.dynamics": "jsbsim", "uav.speed_min": fm.v_min, "uav.speed_max": fm.v_max}
    if margins == "robust":
        keys["wind.gust_bound"] = round(largest_bound(fm) - 0.01, 3)
    elif margins == "measured":
        keys.update(MEASURED)
    else:
        keys["planner.robust_separation"] = False
    return keys


def flown_spec(spec: dict) -> dict:
    """The scene with its UAVs' start speeds mapped linearly from the model's band
    [Vmin, Vmax] onto the flight scene's, V' = V'min + (V - Vmin) (V'max - V'min) /
    (Vmax - Vmin) (rounded to 1e-3)."""
    m, fm = _model(), _flown_model()
    scale = (fm.v_max - fm.v_min) / (m.v_max - m.v_min)
    uavs = [
        {**u, "speed": round(fm.v_min + (u["speed"] - m.v_min) * scale, 3)} for u in spec["uavs"]
    ]
    return {**spec, "uavs": uavs}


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


def world_draws(
    family: str,
    count: int,
    seed: int = 0,
    gust_bound: float = 1.0,
    margins: str = "robust",
    bound_sigmas: float = 3.0,
) -> list[dict]:
    """The disturbance of each of ``count`` scenes in ``family`` (module docstring): dotted
    scenario keys and their values, drawn from a generator of ``seed`` and the family (values
    rounded to 1e-3, so a re-run's ``--set`` is exact and short). ``margins``: ``robust``
    keeps the separation for the drawn gusts at ``bound_sigmas`` sigma (at most the largest
    bound the UAVs reject), ``nominal`` flies the calm-air margins."""
    if family not in WORLDS:
        raise ValueError(f"unknown world {family!r} (known: {', '.join(WORLDS)})")
    if margins == "measured" and family not in ("calm", "flown"):
        raise ValueError(f"the measured margins are the flown world's, not the {family!r} world's")
    nominal = {"planner.robust_separation": False} if margins == "nominal" else {}
    if family == "calm":
        return [{} for _ in range(count)]
    if family == "flown":
        return [flown_keys(margins) for _ in range(count)]
    if family == "adversarial":
        return [
            {"wind.gust_model": "toward-nearest", "wind.gust_bound": float(gust_bound), **nominal}
            for _ in range(count)
        ]
    if family in ("lagged-adversarial", "lags-adversarial"):  # the bound through drawn lags
        rng = np.random.default_rng([seed, WORLDS.index(family)])
        out = []
        for _ in range(count):
            d = {"wind.gust_model": "toward-nearest", "wind.gust_bound": float(gust_bound)}
            d["uav.bank_time_constant"] = round(float(rng.uniform(0.0, LAG_MAX)), 3)
            if family == "lags-adversarial":
                d["uav.speed_time_constant"] = round(float(rng.uniform(0.0, LAG_MAX)), 3)
            out.append({**d, **nominal})
        return out
    largest = largest_bound(_model())
    rng = np.random.default_rng([seed, WORLDS.index(family)])
    out = []
    for _ in range(count):
        d = {}
        if family in ("wind", "mixed"):
            speed, direction = rng.uniform(0.0, WIND_MAX), rng.uniform(0.0, 2 * np.pi)
            d["wind.velocity"] = [
                round(float(speed * np.cos(direction)), 3),
                round(float(speed * np.sin(direction)), 3),
            ]
        if family in ("gusts", "mixed"):
            d["wind.gust_std"] = round(float(rng.uniform(0.0, GUST_STD_MAX)), 3)
            d["wind.gust_time"] = GUST_TIME
            if margins == "robust":  # k sigma rounded up to BOUND_STEP (a few NLPs to build),
                # and a little below the largest bound (it is known to 1e-3)
                bound = math.ceil(bound_sigmas * d["wind.gust_std"] / BOUND_STEP) * BOUND_STEP
                d["wind.gust_bound"] = round(min(bound, largest - 0.01), 3)
        if family in ("lags", "mixed"):
            d["uav.bank_time_constant"] = round(float(rng.uniform(0.0, LAG_MAX)), 3)
            d["uav.speed_time_constant"] = round(float(rng.uniform(0.0, LAG_MAX)), 3)
        if family == "mixed" and margins == "robust":
            d["wind.gust_bound"] = windowed_bound(
                d["wind.gust_bound"], d["uav.bank_time_constant"], d["uav.speed_time_constant"]
            )
        out.append({**d, **nominal})
    return out


@functools.cache
def windowed_bound(bound: float, bank_lag: float, speed_lag: float) -> float:
    """The largest of ``bound`` and the multiples of BOUND_STEP below it that the windowed
    loiter rejects through the lags (the scenario accepts it), by bisection (a bound that
    passes is taken to pass below it too; the one returned is checked)."""

    def accepted(b: float) -> bool:
        keys = {"wind.gust_bound": b, "uav.bank_time_constant": bank_lag}
        try:
            replace(_model(), **keys, **{"uav.speed_time_constant": speed_lag})
        except ScenarioError:
            return False
        return True

    grid = [BOUND_STEP * k for k in range(1, math.ceil(bound / BOUND_STEP))] + [bound]
    lo, hi = -1, len(grid)  # grid[lo] passes (or none did), grid[hi] does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if accepted(grid[mid]) else (lo, mid)
    if lo < 0:
        raise ValueError(f"no gust bound of {BOUND_STEP:g} m/s or more passes these lags")
    return round(grid[lo], 3)


def scene_overrides(spec: dict, horizon: int, disturbance: dict | None = None) -> dict:
    """The dotted keys a scene sets on the shipped model: its UAVs and targets, planner and
    disturbance."""
    return {
        "planner.horizon": horizon,
        "planner.history": 0,
        "planner.search": "fast",
        **{f"planner.{k}": v for k, v in spec["planner"].items()},
        "n_uavs": len(spec["uavs"]),
        "n_targets": len(spec["targets"]),
        "uavs": spec["uavs"],
        "targets": spec["targets"],
        **(disturbance or {}),
    }


def scene_scenario(
    name: str, spec: dict, policy: str, steps: int, horizon: int, disturbance: dict | None = None
):
    """The shipped two_uav model (25 m separation) with the scene's UAVs and targets, in the
    world of ``disturbance`` (dotted keys; None: calm)."""
    data = _model().to_dict()
    data.update(name=name, steps=steps, policy=policy, uavs=spec["uavs"], targets=spec["targets"])
    data["planner"].update(spec["planner"], horizon=horizon, history=0, search="fast")
    del data["n_uavs"], data["n_targets"]
    return parse_scenario(data, f"stress scene {name}", disturbance)


def rerun_command(
    name: str, spec: dict, policy: str, steps: int, horizon: int, family: str, disturbance: dict
) -> str:
    """The ``nbo-solve`` command (from the repository root) that flies one row again."""
    sets = {
        "name": f"stress_{name}_{family}_{policy}",
        **scene_overrides(spec, horizon, disturbance),
    }
    words = ["NBO_COMPILE=0", "nbo-solve", SCENARIO_FILE, "--policy", policy, "--steps", str(steps)]
    for key, value in sets.items():
        text = value if isinstance(value, str) else json.dumps(value, separators=(", ", ": "))
        words += ["--set", shlex.quote(f"{key}={text}")]
    return " ".join(words)


def pair_steps(log: list[dict], sc) -> tuple[int, int]:
    """(UAV pairs x steps, those closer than s at the step or on the way to the next): the
    simulator's ``separation_violated`` per pair instead of per step. Each UAV flies straight
    to the next logged position; after the last step, to where its logged state and drift
    (the mean wind plus its logged gust) take it. In a flown world (world.dynamics: jsbsim)
    the log has each pair's least distance along the FDM's ticks (``pair_distances_to_next``),
    every step the last included. Raises when a step's least distance is not the simulator's
    ``min_uav_distance_to_next``."""
    if not log:
        return 0, 0
    if sc.dynamics != "kinematic":
        close = 0
        for k, r in enumerate(log):
            pairs = np.asarray(r["pair_distances_to_next"], float)
            if abs(float(np.min(pairs)) - r["min_uav_distance_to_next"]) > 1e-9:
                raise RuntimeError(f"step {k}: the pairs' least distance is not the simulator's")
            close += int(np.sum(pairs < sc.min_separation - SEPARATION_TOL))
        return len(log) * len(log[0]["pair_distances_to_next"]), close
    last = np.asarray(log[-1]["uavs"], float)
    drift = np.asarray(sc.wind, float) + np.asarray(log[-1].get("gusts", 0.0), float)
    drift = np.broadcast_to(drift, last[:, 0:2].shape)
    # explicit Euler: where a step ends does not depend on its command
    after = np.array(
        [flown_step(u, (0.0, 0.0), sc, d)[0][0:2] for u, d in zip(last, drift, strict=True)]
    )
    positions = [np.asarray(r["uavs"], float)[:, 0:2] for r in log] + [after]
    return _pair_counts(log, positions, sc)


def _pair_counts(log: list[dict], positions: list, sc) -> tuple[int, int]:
    """(pairs x intervals, those closer than s) over the straight flights between
    consecutive ``positions``, each checked against the step's logged least distance."""
    a, b = np.triu_indices(len(positions[0]), 1)
    close = 0
    for k, (p0, p1) in enumerate(zip(positions[:-1], positions[1:], strict=True)):
        along = np.linalg.norm(closest_point(p0[a] - p0[b], p1[a] - p1[b]), axis=-1)
        logged = log[k]["min_uav_distance_to_next"]
        if logged is not None and abs(float(np.min(along)) - logged) > 1e-6:
            raise RuntimeError(
                f"step {k}: the pairs' least distance {np.min(along)} m is not the "
                f"simulator's {logged} m"
            )
        close += int(np.sum(along < sc.min_separation - SEPARATION_TOL))
    return (len(positions) - 1) * len(a), close


SPREADS = (1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)  # --starts recoverable: the factors tried


def spread(spec: dict, factor: float) -> dict:
    """The scene with its UAVs' start positions ``factor`` times as far from their centroid
    (headings, speeds and targets kept)."""
    xy = np.array([(u["x"], u["y"]) for u in spec["uavs"]])
    centre = xy.mean(axis=0)
    uavs = [
        {
            **u,
            "x": float(centre[0] + factor * (u["x"] - centre[0])),
            "y": float(centre[1] + factor * (u["y"] - centre[1])),
        }
        for u in spec["uavs"]
    ]
    return {**spec, "uavs": uavs}


def recoverable_start(name, spec, policy, steps, horizon, disturbance):
    """(spec, factor, scenario): the scene as drawn when its start is recoverable in its
    world (factor 1), else spread by the first of SPREADS that makes it so (the last one
    tried when none does)."""
    sc = scene_scenario(name, spec, policy, steps, horizon, disturbance)
    if recoverable(np.array(sc.uav_states), sc):
        return spec, 1.0, sc
    for factor in SPREADS:
        wider = spread(spec, factor)
        sc = scene_scenario(name, wider, policy, steps, horizon, disturbance)
        if recoverable(np.array(sc.uav_states), sc):
            break
    return wider, factor, sc


def run_scene(args: tuple) -> dict:
    """One scene under one policy: its least distances, violations and backups. ``args``:
    (name, spec, policy, steps, horizon), and optionally (family, disturbance, starts) of
    its world; given those, the row carries them and its pair-step counts, and with starts
    ``recoverable`` a start the world's disks do not certify is spread until they do
    (:func:`recoverable_start`; the row's ``spread``)."""
    name, spec, policy, steps, horizon, *world = args
    family, disturbance, starts = (*world, "drawn")[:3] if world else (None, None, "drawn")
    factor = 1.0
    if family == "flown":
        spec = flown_spec(spec)
    if family is not None and starts == "recoverable":
        spec, factor, sc = recoverable_start(name, spec, policy, steps, horizon, disturbance)
    else:
        sc = scene_scenario(name, spec, policy, steps, horizon, disturbance)
    t = time.perf_counter()
    try:
        result, error = run(sc), None
    except SimulationError as exc:
        result, error = exc.partial, str(exc)
    steps_log = result.steps
    m = result.metrics
    row = {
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
    if family is not None:
        row["world"], row["disturbance"], row["spread"] = family, disturbance, factor
        row["pair_steps"], row["pair_violations"] = pair_steps(steps_log, sc)
        if "steps_beyond_model" in m:  # a flown world's departures from the protocol's model
            for key in ("max_flown_excess", "max_flown_shift", "steps_beyond_model"):
                row[key] = m[key]
        if row["violations"]:
            row["rerun"] = rerun_command(name, spec, policy, steps, horizon, family, disturbance)
    return row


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


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) ``level`` interval of a binomial rate, k in n trials."""
    from scipy.stats import beta

    if n == 0:
        return 0.0, 1.0
    tail = (1.0 - level) / 2
    low = 0.0 if k == 0 else float(beta.ppf(tail, k, n - k + 1))
    high = 1.0 if k == n else float(beta.ppf(1.0 - tail, k + 1, n - k))
    return low, high


def scene_kind(name: str) -> str:
    """``007_random_3`` -> ``random_3``."""
    return name.split("_", 1)[1]


def world_summary(rows: list[dict]) -> dict:
    """Per world family: scenes, pair-steps, steps closer than s per start class, the least
    distance, the rate of recoverable pair-steps closer than s (with its 95 % Clopper-Pearson
    interval for the Gaussian families) and the scene kinds the violations come from."""
    out = {}
    for family in dict.fromkeys(r["world"] for r in rows):
        sel = [r for r in rows if r["world"] == family]
        rec = [r for r in sel if r["recoverable"]]
        other = [r for r in sel if not r["recoverable"]]
        k = sum(r["pair_violations"] for r in rec)
        n = sum(r["pair_steps"] for r in rec)
        kinds: dict[str, dict] = {}
        for r in sel:
            if r["violations"]:
                entry = kinds.setdefault(scene_kind(r["scene"]), {"runs": 0, "steps": 0})
                entry["runs"] += 1
                entry["steps"] += r["violations"]
        spread = {r["scene"]: r.get("spread", 1.0) for r in sel}
        out[family] = {
            "scenes": len({r["scene"] for r in sel}),
            "spread_starts": sum(f > 1.0 for f in spread.values()),
            "largest_spread": max(spread.values()),
            "runs": len(sel),
            "pair_steps": sum(r["pair_steps"] for r in sel),
            "violation_steps_recoverable": sum(r["violations"] for r in rec),
            "violation_steps_not_recoverable": sum(r["violations"] for r in other),
            "runs_violated": sum(r["violations"] > 0 for r in sel),
            "least_distance": min(r["min_distance"] for r in sel),
            "least_distance_recoverable": min((r["min_distance"] for r in rec), default=None),
            "pair_steps_recoverable": n,
            "pair_violations_recoverable": k,
            "pair_violations_not_recoverable": sum(r["pair_violations"] for r in other),
            "rate_recoverable": k / n if n else None,
            "ci95_recoverable": list(clopper_pearson(k, n)) if family in GAUSSIAN else None,
            "violations_by_kind": dict(sorted(kinds.items())),
            "errors": sum(r["error"] is not None for r in sel),
        }
        if any("steps_beyond_model" in r for r in sel):
            out[family]["max_flown_excess"] = max(r["max_flown_excess"] for r in sel)
            out[family]["max_flown_shift"] = max(r["max_flown_shift"] for r in sel)
            out[family]["steps_beyond_model"] = sum(r["steps_beyond_model"] for r in sel)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument(
        "--skip",
        type=int,
        default=0,
        help="leave out the first K of the --scenes scenes (a long set run in parts)",
    )
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--horizon", type=int, default=4, help="H of every plan (default 4)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-uavs", type=int, default=8)
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=POLICIES)
    ap.add_argument(
        "--world",
        nargs="+",
        default=["calm"],
        choices=WORLDS,
        help="world families to fly every scene in (default calm: the planner's model)",
    )
    ap.add_argument(
        "--gust-bound",
        type=float,
        default=1.0,
        help="b [m/s] of the adversarial world (default 1)",
    )
    ap.add_argument(
        "--margins",
        choices=MARGINS,
        default="robust",
        help="robust (the default): the separation kept for the drawn gusts at --bound-sigmas "
        "sigma, for the adversary's bound and for the lags; nominal: the calm-air margins; "
        "measured (flown world): the lag-aware protocol with the flown aircraft's measured "
        "departures",
    )
    ap.add_argument(
        "--bound-sigmas",
        type=float,
        default=3.0,
        help="the gust bound of the Gaussian families, in gust sigmas (default 3)",
    )
    ap.add_argument(
        "--starts",
        choices=STARTS,
        default="recoverable",
        help="recoverable (the default): a disturbed world's start that its disks do not "
        "certify is spread until they do; drawn: every start as drawn",
    )
    ap.add_argument(
        "--coordination",
        choices=COORDINATIONS,
        default="joint",
        help="planner.coordination of every nbo plan (default joint)",
    )
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", type=Path, help="write every row and the summary here")
    a = ap.parse_args(argv)
    a.world = list(dict.fromkeys(a.world))
    worlds = a.world != ["calm"]  # else the output is the calm tool's, as it ever was
    scenes = stress_scenes(a.scenes, a.seed, a.max_uavs)
    if a.coordination != "joint":
        scenes = [
            (n, {**spec, "planner": {**spec["planner"], "coordination": a.coordination}})
            for n, spec in scenes
        ]
    if worlds:
        tasks = [
            (n, spec, p, a.steps, a.horizon, family, d, a.starts)
            for family in a.world
            for (n, spec), d in list(
                zip(
                    scenes,
                    world_draws(family, a.scenes, a.seed, a.gust_bound, a.margins, a.bound_sigmas),
                    strict=True,
                )
            )[a.skip :]
            for p in a.policies
        ]
    else:
        tasks = [
            (n, spec, p, a.steps, a.horizon) for n, spec in scenes[a.skip :] for p in a.policies
        ]
    scenes = scenes[a.skip :]
    # the largest scenes first, so the pool ends evenly
    tasks.sort(key=lambda t: -len(t[1]["uavs"]))
    t0 = time.perf_counter()
    rows = []
    if a.workers > 1:
        with ProcessPoolExecutor(a.workers) as pool:
            for row in pool.map(run_scene, tasks):
                rows.append(row)
                _print_row(row)
    else:
        for task in tasks:
            rows.append(run_scene(task))
            _print_row(rows[-1])
    s = _model().min_separation
    if worlds:
        summary = {
            "worlds": world_summary(rows),
            "policies": {f: summarize([r for r in rows if r["world"] == f], s) for f in a.world},
        }
        by_policy = {f"{f}: {k}": v for f, v in summary["policies"].items() for k, v in v.items()}
    else:
        summary = by_policy = summarize(rows, s)
    wall = time.perf_counter() - t0
    print(
        f"\n{len(scenes)} scenes x {len(a.policies)} policies"
        + (f" x {len(a.world)} worlds" if worlds else "")
        + f", {a.steps} steps, H = {a.horizon}, s = {s:g} m, {wall:.0f} s wall"
    )
    width = 32 if not worlds else max(32, *(len(k) for k in by_policy))
    print(
        f"{'policy/start':{width}} {'scenes':>6} {'violated':>8} {'least m':>8} {'backup %':>8} "
        f"{'blend %':>8}"
    )
    for key, v in by_policy.items():
        print(
            f"{key:{width}} {v['scenes']:6d} {v['scenes_violated']:8d} "
            f"{v['least_distance']:8.2f} {100 * v['backup_share']:8.1f} "
            f"{100 * v['blend_share']:8.1f}"
        )
    if worlds:
        _print_worlds(summary["worlds"], a.gust_bound)
    if a.json:
        args = {k: str(v) for k, v in vars(a).items()}
        if not worlds:  # the calm tool's record, as it ever was
            for k in ("world", "gust_bound", "margins", "bound_sigmas", "starts", "skip"):
                del args[k]
            if a.skip:
                args["skip"] = str(a.skip)
        a.json.write_text(
            json.dumps(
                {
                    "rows": rows,
                    "summary": summary,
                    "wall_s": wall,
                    "args": args,
                },
                indent=1,
            )
        )
    if worlds:
        bad = sum(
            r["violations"] > 0
            for r in rows
            if r["recoverable"] and r["world"] in GUARANTEED[a.margins]
        )
    else:
        bad = sum(v["scenes_violated"] for k, v in summary.items() if k.endswith("/recoverable"))
    return 1 if bad else 0


def _print_worlds(worlds: dict, gust_bound: float) -> None:
    """The per-family table of the summary (module docstring), then the violations' kinds."""
    print(
        f"\n{'world':16} {'scenes':>6} {'pair-steps':>10} {'<s rec':>7} {'<s other':>8} "
        f"{'least m':>8}  rate of recoverable pair-steps < s [95 % Clopper-Pearson]"
    )
    for family, v in worlds.items():
        k, n = v["pair_violations_recoverable"], v["pair_steps_recoverable"]
        rate = "-" if not n else f"{k}/{n} = {100 * k / n:.3f} %"
        if v["ci95_recoverable"] is not None and n:
            low, high = v["ci95_recoverable"]
            rate += f" [{100 * low:.3f}, {100 * high:.3f}] %"
        label = f"{family} b={gust_bound:g}" if family == "adversarial" else family
        print(
            f"{label:16} {v['scenes']:6d} {v['pair_steps']:10d} "
            f"{v['violation_steps_recoverable']:7d} {v['violation_steps_not_recoverable']:8d} "
            f"{v['least_distance']:8.2f}  {rate}"
        )
    for family, v in worlds.items():
        if "steps_beyond_model" in v:
            print(
                f"{family}: departures from the protocol's model: excess up to "
                f"{v['max_flown_excess']:.2f} m, shift up to {v['max_flown_shift']:.2f} m; "
                f"{v['steps_beyond_model']} steps beyond the margins kept for them"
            )
    for family, v in worlds.items():
        if v["spread_starts"]:
            print(
                f"{family}: {v['spread_starts']} of {v['scenes']} starts spread to be "
                f"recoverable (at most {v['largest_spread']:g}x)"
            )
    for family, v in worlds.items():
        if v["violations_by_kind"]:
            kinds = ", ".join(
                f"{kind} {e['runs']} runs / {e['steps']} steps"
                for kind, e in v["violations_by_kind"].items()
            )
            print(f"{family}: steps < s from {kinds}")


def _print_row(r: dict) -> None:
    """A row's line as it finishes (with its world, and the command that flies it again
    when it came closer than s)."""
    if "world" not in r:
        print(_line(r), flush=True)
        return
    wider = f"  (start spread {r['spread']:g}x)" if r.get("spread", 1.0) > 1.0 else ""
    print(f"{r['world']:11} {_line(r)}{wider}", flush=True)
    if "rerun" in r:
        print(f"    rerun: {r['rerun']}", flush=True)


def _line(r: dict) -> str:
    flag = "" if r["recoverable"] else "  (start not recoverable)"
    return (
        f"{r['scene']:24} {r['policy']:12} least {r['min_distance']:7.2f} m  violations "
        f"{r['violations']}  backups {r['backups']}/{r['decisions']}  "
        f"{r['seconds']:.1f} s{flag}"
    )


if __name__ == "__main__":
    sys.exit(main())
