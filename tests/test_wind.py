"""The world off the planner's model: mean wind, gusts and autopilot lags (docs/model.md, 2),
against closed forms; the wind-aware planner against the same scene in calm air."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from nbo_casadi import wind
from nbo_casadi.cli import EXIT_BAD_INPUT, solve_main
from nbo_casadi.kinematics import flown_step, uav_step_clipped
from nbo_casadi.scenario import load_scenario, parse_scenario, replace
from nbo_casadi.simulation import run

from .conftest import SCENARIOS


def _strip_seconds(x):
    if isinstance(x, dict):
        return {k: _strip_seconds(v) for k, v in x.items() if k != "seconds"}
    if isinstance(x, list):
        return [_strip_seconds(v) for v in x]
    return x


# the per-step logs (wall-clock seconds left out) of 4-step runs of the shipped scenes by the
# code before the world had wind, gusts or lags (commit 6825061), recorded on an AMD EPYC
# machine of this project; today's code gives these bytes there (cmp), and other processors
# may round transcendental functions differently in the last bit
RECORDED = Path(__file__).parent / "data" / "recorded_runs"
RUNS = [("two_uav", "nbo"), ("two_uav", "greedy"), ("three_uav", "nbo")]


def _leaves(x, path=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, f"{path}.{k}")
    elif isinstance(x, list):
        for n, v in enumerate(x):
            yield from _leaves(v, f"{path}[{n}]")
    else:
        yield path, x


@pytest.mark.parametrize("scene, policy", RUNS)
def test_no_disturbance_is_the_run_recorded_before_the_disturbances_existed(scene, policy):
    """The same log: every non-float entry equal, every float within 1e-9 relative (a
    gust drawn, a lag flown or a planner changed moves them by orders more)."""
    sc = load_scenario(SCENARIOS / f"{scene}.yaml", {"steps": 4})
    text = json.dumps(_strip_seconds(list(run(sc, policy=policy).steps)), allow_nan=False)
    recorded = (RECORDED / f"{scene}_{policy}.json").read_text()
    if text == recorded:
        return
    got, want = list(_leaves(json.loads(text))), list(_leaves(json.loads(recorded)))
    assert [k for k, _ in got] == [k for k, _ in want]
    for (key, a), (_, b) in zip(got, want, strict=True):
        if isinstance(b, float) and isinstance(a, (int, float)):
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9), key
        else:
            assert a == b, key


def test_the_flown_step_without_drift_or_lag_is_the_planner_step_to_the_bit(two_uav):
    rng = np.random.default_rng(3)
    for _ in range(500):
        s = np.array([*rng.normal(0, 300, 2), rng.uniform(5, 35), rng.uniform(-7, 7)])
        a = np.array([rng.uniform(-4, 4), rng.uniform(-0.8, 0.8)])
        nxt, bank, ref = flown_step(s, a, two_uav)
        sc = two_uav
        assert np.array_equal(nxt, uav_step_clipped(s, a, sc.T, sc.g, sc.v_min, sc.v_max))
        assert bank == a[1] and ref == nxt[2]


def _first_order(x0: float, target: float, tau: float, t: np.ndarray) -> np.ndarray:
    return target + (x0 - target) * np.exp(-t / tau)


def test_the_bank_lag_is_the_first_order_response_and_turns_with_its_mean(two_uav):
    """Held command phi_c from flown phi_0: phi(t) = phi_c + (phi_0 - phi_c) e^{-t/tau}; the
    heading step uses the mean of phi(t) over the step, here from a fine quadrature."""
    tau, T = 1.5, two_uav.T
    sc = replace(two_uav, **{"uav.bank_time_constant": tau})
    phi_c, bank = 0.6, -0.2
    s = np.array([0.0, 0.0, 20.0, 0.3])
    for n in range(1, 6):
        t = np.linspace((n - 1) * T, n * T, 20001)
        mean = np.trapezoid(_first_order(-0.2, phi_c, tau, t), t) / T
        nxt, bank, _ = flown_step(s, [0.0, phi_c], sc, bank=bank)
        assert bank == pytest.approx(_first_order(-0.2, phi_c, tau, n * T), abs=1e-12)
        turn = sc.g * T * math.tan(mean) / s[2]
        assert nxt[3] - s[3] == pytest.approx(turn, abs=1e-9)
        # the position moves with the speed and heading at the step's start (explicit Euler)
        assert nxt[0:2] == pytest.approx(
            s[0:2] + s[2] * T * np.array([math.cos(s[3]), math.sin(s[3])])
        )
        s = nxt


def test_the_speed_lag_follows_the_reference_the_acceleration_sets(two_uav):
    tau, T = 2.0, two_uav.T
    sc = replace(two_uav, **{"uav.speed_time_constant": tau})
    s, ref = np.array([0.0, 0.0, 20.0, 0.0]), 20.0
    s, _, ref = flown_step(s, [3.0, 0.0], sc, speed_ref=ref)  # reference to 23 m/s
    assert ref == 23.0 and s[2] == pytest.approx(_first_order(20.0, 23.0, tau, T))
    for n in range(2, 8):
        s, _, ref = flown_step(s, [0.0, 0.0], sc, speed_ref=ref)
        assert ref == 23.0 and s[2] == pytest.approx(_first_order(20.0, 23.0, tau, n * T))
    # the reference is clipped to [Vmin, Vmax]; the flown speed never leaves it
    s, _, ref = flown_step(s, [50.0, 0.0], sc, speed_ref=ref)
    assert ref == sc.v_max and s[2] < sc.v_max


def test_the_gust_is_stationary_gauss_markov_with_its_closed_form_moments():
    """Across 20 000 independent UAVs: E u = 0, var u = sigma^2, corr(u_k, u_k+j) = a^j,
    a = exp(-T / tau); tolerances 5 standard errors."""
    sigma, tau, T, n = 2.0, 4.0, 1.0, 20_000
    rng = np.random.default_rng(11)
    u = wind.gust_start(n, sigma, rng)
    series = [u]
    for _ in range(12):
        series.append(wind.gust_step(series[-1], sigma, tau, T, rng))
    a = math.exp(-T / tau)
    samples = 2 * n
    for k in (0, 6, 12):
        x = series[k].ravel()
        assert abs(x.mean()) < 5 * sigma / math.sqrt(samples)
        assert x.var() == pytest.approx(sigma**2, rel=5 * math.sqrt(2 / samples))
    for j in (1, 3, 6):
        rho = np.corrcoef(series[6].ravel(), series[6 + j].ravel())[0, 1]
        assert rho == pytest.approx(a**j, abs=5 * (1 - a ** (2 * j)) / math.sqrt(samples))


def test_gusts_are_drawn_only_when_on_and_logged(two_uav):
    sc = replace(two_uav, steps=3, **{"wind.gust_std": 1.0, "planner.horizon": 2})
    steps = run(sc, policy="greedy").steps
    assert all(np.shape(s["gusts"]) == (2, 2) for s in steps)
    calm = run(replace(sc, **{"wind.gust_std": 0.0}), policy="greedy").steps
    assert all("gusts" not in s for s in calm)
    lagged = run(replace(sc, **{"uav.bank_time_constant": 1.0}), policy="greedy").steps
    assert lagged[0]["flown_banks"] == [0.0, 0.0]
    assert lagged[1]["flown_banks"] != [0.0, 0.0] and len(lagged[1]["speed_refs"]) == 2


def _calm_twin(windy, w):
    """The windy scene seen from the air mass: calm air, target velocities less w."""
    d = windy.to_dict()
    d["wind"]["velocity"] = [0.0, 0.0]
    for t in d["targets"]:
        t["vx"], t["vy"] = t["vx"] - w[0], t["vy"] - w[1]
    return parse_scenario(d, "calm twin")


@pytest.mark.parametrize("policy", ["nbo", "greedy"])
def test_in_uniform_wind_the_aware_run_is_the_calm_run_of_the_air_mass(two_uav, policy):
    """Galilean invariance: every relative position is the air mass's, so the wind-aware
    team flies the calm twin's controls, sends its messages, keeps its separation and its
    backup disks (they all drift with the wind alike); ground positions differ by w k T."""
    w = (9.0, -6.0)
    windy = replace(two_uav, steps=5, **{"wind.velocity": list(w), "uav.min_separation": 25.0})
    a, b = run(windy, policy=policy).steps, run(_calm_twin(windy, w), policy=policy).steps
    for k, (sa, sb) in enumerate(zip(a, b, strict=True)):
        ua, ub = np.array(sa["uavs"]), np.array(sb["uavs"])
        np.testing.assert_allclose(
            ua[:, 0:2] - ub[:, 0:2], np.tile(np.multiply(w, k), (2, 1)), atol=1e-9
        )
        np.testing.assert_allclose(ua[:, 2:4], ub[:, 2:4], atol=1e-9)
        for da, db in zip(sa["decisions"], sb["decisions"], strict=True):
            np.testing.assert_allclose(da["control"], db["control"], atol=1e-9)
            assert da["message"] == db["message"] and da.get("side") == db.get("side")
            if da["planned_path"] is not None:
                shift = (
                    np.multiply(w, 1)[None]
                    * (k + np.arange(1, len(da["planned_path"]) + 1))[:, None]
                )
                np.testing.assert_allclose(
                    np.array(da["planned_path"]) - db["planned_path"], shift, atol=1e-8
                )
        assert sa["min_uav_distance_to_next"] == pytest.approx(
            sb["min_uav_distance_to_next"], abs=1e-9
        )
        assert sa["uncertified_pairs"] == sb["uncertified_pairs"]
        assert sa["location_error"] == pytest.approx(sb["location_error"], abs=1e-8)


def test_the_unaware_planner_stays_selectable_and_plans_as_if_calm(two_uav):
    windy = replace(two_uav, steps=3, **{"wind.velocity": [9.0, -6.0], "planner.horizon": 3})
    aware = run(windy, policy="greedy").steps
    unaware = run(replace(windy, **{"planner.wind_aware": False}), policy="greedy").steps
    assert aware[0]["decisions"][0]["control"] != unaware[0]["decisions"][0]["control"]
    calm = run(replace(windy, **{"wind.velocity": [0.0, 0.0]}), policy="greedy").steps
    # the same view at step 0 (nothing has drifted yet): the unaware plan is the calm one
    assert unaware[0]["decisions"][0]["control"] == calm[0]["decisions"][0]["control"]


@pytest.mark.parametrize(
    "key, value",
    [
        ("wind.velocity", "[120, 0]"),
        ("wind.velocity", "[1]"),
        ("wind.gust_std", "-1"),
        ("wind.gust_time", "0"),
        ("uav.bank_time_constant", "11"),
    ],
)
def test_a_bad_disturbance_exits_2_naming_the_key(tmp_path, capsys, key, value):
    code = solve_main(
        [
            str(SCENARIOS / "two_uav.yaml"),
            "--quiet",
            "--out",
            str(tmp_path),
            "--set",
            f"{key}={value}",
        ]
    )
    assert code == EXIT_BAD_INPUT
    assert f"'{key}'" in capsys.readouterr().err
