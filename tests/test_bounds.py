"""Physically impossible values and oversize problems are refused at load (exit 2, the key
named, nothing built); the valid edge cases run."""

from __future__ import annotations

import json
import math
import re

import pytest
import yaml

from nbo_casadi import nbo
from nbo_casadi.cli import EXIT_BAD_INPUT, EXIT_OK, solve_main
from nbo_casadi.scenario import (
    MAX_NLP_BYTES,
    ScenarioError,
    exhaustive_candidates,
    parse_scenario,
    problem_size,
)

from .conftest import SCENARIOS

BASE = yaml.safe_load((SCENARIOS / "two_uav.yaml").read_text())


def scene(tmp_path, changes=(), name="scene.yaml", **top):
    """two_uav.yaml with ``changes`` [(path tuple, value)], written to a file."""
    data = yaml.safe_load(yaml.safe_dump(BASE))
    data.update(top)
    for path, value in changes:
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


BAD = [
    # coordinates and target velocities (the fuzz found these ran into numpy overflow)
    ([("uavs", 0, "x"), 1e300], "uavs[0].x"),
    ([("uavs", 1, "y"), -2e6], "uavs[1].y"),
    ([("targets", 0, "x"), 1e300], "targets[0].x"),
    ([("targets", 1, "vx"), 1e300], "targets[1].vx"),
    ([("targets", 0, "vy"), -5e3], "targets[0].vy"),
    ([("uavs", 0, "heading_deg"), 1e5], "uavs[0].heading_deg"),
    # speeds
    ([("uav", "speed_max"), 5e3], "uav.speed_max"),
    ([("uav", "speed_min"), 0.0], "uav.speed_min"),
    ([("uav", "speed_min"), 30.0], "uav.speed_min"),  # Vmin >= Vmax
    ([("uavs", 0, "speed"), 5.0], "uavs[0].speed"),  # below Vmin
    ([("uavs", 1, "speed"), 31.0], "uavs[1].speed"),  # above Vmax
    ([("uav", "accel_max"), 1e6], "uav.accel_max"),
    # ranges
    ([("network", "comm_range"), 1e8], "network.comm_range"),
    ([("network", "comm_range"), 0.0], "network.comm_range"),
    ([("uav", "altitude"), 1e6], "uav.altitude"),
    ([("network", "no_path_cost"), 1e300], "network.no_path_cost"),
    # variances and noise
    ([("prior", "position_var"), 1e13], "prior.position_var"),
    ([("prior", "velocity_var"), 1e-9], "prior.velocity_var"),
    ([("sensor", "range_std_frac"), 1e-9], "sensor.range_std_frac"),
    ([("sensor", "bearing_std"), 4.0], "sensor.bearing_std"),
    ([("target_motion", "process_noise"), 1e7], "target_motion.process_noise"),
    # NaN / inf anywhere
    ([("time_step",), math.nan], "time_step"),
    ([("network", "alpha"), math.inf], "network.alpha"),
    ([("uavs", 0, "y"), -math.inf], "uavs[0].y"),
    ([("targets", 1, "vy"), math.nan], "targets[1].vy"),
    # other magnitudes
    ([("time_step",), 1e4], "time_step"),
    ([("gravity",), 1e300], "gravity"),
    ([("planner", "beta"), 1e300], "planner.beta"),
    ([("steps",), 10**7], "steps"),
    ([("seed",), 2**64], "seed"),
    ([("solver", "print_level"), 13], "solver.print_level"),
    ([("solver", "tol"), 2.0], "solver.tol"),
    ([("planner", "max_solves"), 0], "planner.max_solves"),
    ([("planner", "comm_budget"), -0.5], "planner.comm_budget"),
    ([("planner", "budget_gain"), 0.0], "planner.budget_gain"),
    ([("planner", "budget_beta_min"), 0.0], "planner.budget_beta_min"),
]


@pytest.mark.parametrize("changes,key", BAD, ids=[k for _, k in BAD])
def test_impossible_values_exit_2_naming_the_key(tmp_path, capsys, changes, key):
    path = scene(tmp_path, [tuple(changes)])
    assert solve_main([str(path), "--quiet", "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"'{key}'" in err and str(path) in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "o" / "results.json").exists()


def test_every_numeric_key_is_bounded_and_refused_outside():
    """Every numeric key has bounds, and a value just past each finite end (or at an open
    end) is refused naming the key and its admissible range."""
    from nbo_casadi.scenario import KEYS, TARGET_KEYS, UAV_KEYS

    base = yaml.safe_load((SCENARIOS / "two_uav.yaml").read_text())
    for path, k in KEYS.items():
        if k.type not in (int, float):
            continue
        assert k.bounds is not None, path
        lo, hi = k.bounds
        outside = []
        if math.isfinite(lo):
            outside.append(
                lo
                if k.open in ("lo", "both")
                else lo - (1 if k.type is int else 1e-9 * max(1, abs(lo)))
            )
        if math.isfinite(hi):
            outside.append(
                hi
                if k.open in ("hi", "both")
                else hi + (1 if k.type is int else 1e-9 * max(1, abs(hi)))
            )
        for value in outside:
            with pytest.raises(ScenarioError, match=re.escape(f"'{path}' must be")) as err:
                parse_scenario(base, "b.yaml", {path: value})
            assert k.bounds_text() in str(err.value), (path, str(err.value))
    for entries in (UAV_KEYS, TARGET_KEYS):
        for name, entry in entries.items():
            assert entry.bounds is not None or name == "speed", name


@pytest.fixture
def no_build(monkeypatch):
    """Fails the test if any NLP is built."""

    def refuse(*_a, **_k):
        raise AssertionError("an NLP was built for a scenario that should have been refused")

    monkeypatch.setattr(nbo, "_build", refuse)


SIX_TARGETS = [{"x": 60.0 * m, "y": 0.0, "vx": 3.0, "vy": 3.0} for m in range(6)]
SIZE = [
    # exhaustive: (1 + (2-1)(3+1))^9 = 5^9 = 1.95e6 NLPs per decision
    ({"horizon": 9, "history": 3, "search": "exhaustive"}, {}, {}, "NLPs per decision"),
    # the nested NLP grows with H^2: ~4 GiB at H = 60
    ({"horizon": 60}, {}, {}, "GiB to build"),
    # lifted is linear in H but not unbounded: 2 x 6 x 600 covariance updates, ~3 GiB
    (
        {"horizon": 600},
        {"formulation": "lifted"},
        {"targets": SIX_TARGETS, "n_targets": 6},
        "GiB to build",
    ),
]


@pytest.mark.parametrize("planner,solver,top,text", SIZE, ids=["exhaustive", "nested", "lifted"])
def test_oversize_problems_are_refused_before_anything_is_built(
    tmp_path, capsys, no_build, planner, solver, top, text
):
    changes = [(("planner", k), v) for k, v in planner.items()]
    changes += [(("solver", k), v) for k, v in solver.items()]
    path = scene(tmp_path, changes, **top)
    # refused at load: the no_build fixture fails the test if any NLP is built
    assert solve_main([str(path), "--quiet", "--out", str(tmp_path / "o")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "'planner.horizon'" in err and text in err, err


def test_size_estimates_behind_the_caps():
    assert exhaustive_candidates(2, 6, 1) == 3**6 == 729  # two_uav's 729 NLPs
    assert exhaustive_candidates(3, 6, 1) == 5**6
    two = problem_size(2, 2, 6, 1)
    assert two["formulation"] == "nested" and two["variables"] == 72  # the measured NLP
    assert two["memory_bytes"] < 0.1 * MAX_NLP_BYTES
    lifted = problem_size(8, 8, 6, 1)
    assert lifted["formulation"] == "lifted" and lifted["variables"] == 4620
    # the shipped scenarios are far from the caps
    for name in ("two_uav.yaml", "three_uav.yaml"):
        data = yaml.safe_load((SCENARIOS / name).read_text())
        parse_scenario(data, name, {"planner.search": "exhaustive"})
    with pytest.raises(ScenarioError, match="planner.horizon"):
        parse_scenario(BASE, "x", {"planner.horizon": 40, "planner.history": 1,
                                   "planner.search": "exhaustive"})  # fmt: skip
    # other policies never enumerate comm sequences: no exhaustive cap for them
    parse_scenario(
        BASE,
        "x",
        {"policy": "greedy", "planner.horizon": 40, "planner.search": "exhaustive"},
    )


def _single(items):
    return [items[0]]


EDGE = {
    "one_uav": {"uavs": _single, "n_uavs": 1},
    "one_target": {"targets": _single, "n_targets": 1},
    "one_uav_one_target_H1_L0": {
        "uavs": _single,
        "targets": _single,
        "n_uavs": 1,
        "n_targets": 1,
        "planner": {"horizon": 1, "history": 0},
    },
    "H1_exhaustive": {"planner": {"horizon": 1, "search": "exhaustive"}},
    "L0": {"planner": {"history": 0, "horizon": 3}},
    # the UAVs are never within comm range of each other: no message is ever delivered
    "never_in_comm_range": {"network": {"comm_range": 1.0}},
    # the targets start 50 km away and move away from the UAVs
    "targets_far_away": {
        "targets": lambda t: [
            {"x": -5e4, "y": 5e4, "vx": -3.0, "vy": 3.0},
            {"x": 5e4, "y": 5e4, "vx": 3.0, "vy": 3.0},
        ]
    },
    # a UAV right above a (static) target at the first step
    "uav_above_target": {
        "targets": lambda t: [
            {"x": -100.0, "y": -300.0, "vx": 0.0, "vy": 0.0},
            {"x": 60.0, "y": 0.0, "vx": 3.0, "vy": 3.0},
        ]
    },
    # the largest magnitudes the schema accepts
    "largest_accepted": {
        "uavs": lambda u: [
            {"x": 999_000.0, "y": -999_000.0, "speed": 20.0, "heading_deg": 360.0},
            {"x": -999_000.0, "y": 999_000.0, "speed": 20.0, "heading_deg": -360.0},
        ],
        "targets": lambda t: [
            {"x": 1e6, "y": -1e6, "vx": 1e3, "vy": -1e3},
            {"x": -1e6, "y": 1e6, "vx": -1e3, "vy": 1e3},
        ],
        "network": {"comm_range": 1e7, "no_path_cost": 1e9},
        "prior": {"position_var": 1e12, "velocity_var": 1e12},
        "target_motion": {"process_noise": 1e6},
    },
}


def _edge_file(tmp_path, changes):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    for key, change in changes.items():
        if callable(change):
            data[key] = change(data[key])
        elif isinstance(change, dict):
            data[key].update(change)
        else:
            data[key] = change
    path = tmp_path / "edge.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("name", list(EDGE))
def test_valid_edge_cases_run(tmp_path, capsys, name):
    """Each runs to the end (exit 0) with finite results; numpy warnings would fail it
    (the suite turns RuntimeWarning into an error)."""
    path = _edge_file(tmp_path, EDGE[name])
    out = tmp_path / "o"
    code = solve_main([str(path), "--quiet", "--steps", "3", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == EXIT_OK, err
    res = json.loads((out / "results.json").read_text())  # strict JSON: no NaN
    assert res["error"] is None and len(res["steps"]) == 3
    m = res["metrics"]
    assert m["avg_location_error"] is not None and math.isfinite(m["avg_location_error"])
    assert m["fallbacks"] == 0, "a solve failed"
    for step in res["steps"]:
        for track in step["tracks"]:
            assert all(v is not None and v > 0 for v in track["cov_traces"])
        for d in step["decisions"]:
            assert all(v is not None for v in d["control"])
    if name == "never_in_comm_range":
        assert all(m["delivered"] is False for s in res["steps"] for m in s["messages"])
