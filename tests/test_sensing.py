"""Sensing as real sensors do (docs/model.md, 4a and 7a): detection probability and range,
clutter, chi-square gating and global-nearest-neighbour association, against brute force
and Stone Soup."""

import datetime
import itertools

import casadi as ca
import numpy as np
import pytest

from nbo_casadi.scenario import ScenarioError, load_scenario
from nbo_casadi.sensor import (
    PDA_Q2_FIT,
    detection_probability,
    footprint_points,
    information_reduction,
    smoothstep,
)
from nbo_casadi.simulation import run, scan, sense_and_track, start
from nbo_casadi.targets import cv_model
from nbo_casadi.tracker import (
    Observation,
    Tracker,
    gate_threshold,
    gnn_associate,
    kalman_update,
    mahalanobis2,
)

from .conftest import SCENARIOS, load_tool, stone_soup


def scene(name="two_uav", **keys):
    return load_scenario(SCENARIOS / f"{name}.yaml", {"steps": 4, **keys})


# ----- the detection probability ---------------------------------------------------------------
def test_pd_is_pd0_inside_zero_beyond_and_the_smoothstep_between():
    pd0, R, w = 0.8, 500.0, 100.0
    uav = np.zeros(2)

    def pd(rho):
        return detection_probability(np.array([rho, 0.0]), uav, pd0, R, w)

    assert pd(0.0) == pytest.approx(pd0) and pd(399.0) == pytest.approx(pd0)
    assert pd(500.0) == 0.0 and pd(5e4) == 0.0
    t = (R - 430.0) / w  # hand value of the quintic smoothstep at t = 0.7
    assert pd(430.0) == pytest.approx(pd0 * t**3 * (10 - 15 * t + 6 * t * t), rel=1e-9)
    assert smoothstep(0.5) == pytest.approx(0.5)
    assert detection_probability(np.array([1e5, 0.0]), uav, 0.3, 0.0, 100.0) == 0.3  # no limit


def test_pd_is_the_same_on_numbers_and_casadi_and_twice_smooth():
    xy = ca.SX.sym("xy", 2)
    pd = detection_probability(xy, ca.DM([10.0, -20.0]), 0.9, 500.0, 150.0)
    d1 = ca.gradient(pd, xy)
    f = ca.Function("f", [xy], [pd, d1, ca.hessian(pd, xy)[0]])
    rng = np.random.default_rng(0)
    for _ in range(50):
        p = rng.uniform(-600, 600, 2)
        value = detection_probability(p, np.array([10.0, -20.0]), 0.9, 500.0, 150.0)
        assert float(f(p)[0]) == pytest.approx(value, rel=1e-12, abs=1e-15)
    # across both knots (rho = R - w and rho = R) the gradient and Hessian are continuous
    for rho in (350.0, 500.0):
        a, b = f([10.0 + rho - 1e-6, -20.0]), f([10.0 + rho + 1e-6, -20.0])
        assert np.allclose(np.array(a[1]), np.array(b[1]), atol=1e-8)
        assert np.allclose(np.array(a[2]), np.array(b[2]), atol=1e-6)


def test_footprint_points_fill_the_disk_uniformly():
    pts = footprint_points(np.array([100.0, -50.0]), 300.0, 20000, np.random.default_rng(1))
    rho = np.hypot(pts[:, 0] - 100.0, pts[:, 1] + 50.0)
    assert rho.max() <= 300.0
    # area-uniform: P(rho < r) = (r / R)^2
    assert np.mean(rho < 150.0) == pytest.approx(0.25, abs=0.01)
    assert np.mean(pts[:, 0] > 100.0) == pytest.approx(0.5, abs=0.01)


# ----- the keys --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "key, value",
    [
        ("sensor.detection_probability", 1.5),
        ("sensor.detection_probability", -0.1),
        ("sensor.max_range", -1.0),
        ("sensor.range_falloff", 0.0),
        ("sensor.clutter_rate", -1.0),
        ("tracker.gate_probability", 1.0),
        ("tracker.association", "pda"),
    ],
)
def test_a_bad_sensing_value_is_refused_naming_its_key(key, value):
    with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
        scene(**{key: value})


def test_clutter_needs_a_footprint():
    with pytest.raises(ScenarioError, match=r"sensor\.clutter_rate.*sensor\.max_range"):
        scene(**{"sensor.clutter_rate": 1.0})


def test_the_cli_exits_2_on_a_bad_detection_probability(tmp_path, capsys):
    from nbo_casadi.cli import solve_main

    argv = [str(SCENARIOS / "two_uav.yaml"), "--set", "sensor.detection_probability=2"]
    assert solve_main([*argv, "--out", str(tmp_path)]) == 2
    assert "sensor.detection_probability" in capsys.readouterr().err
    argv = [str(SCENARIOS / "two_uav.yaml"), "--set", "tracker.association=nearest"]
    assert solve_main([*argv, "--out", str(tmp_path)]) == 2
    assert "tracker.association" in capsys.readouterr().err


# ----- the world -------------------------------------------------------------------------------
def test_pd_zero_never_fuses_a_measurement():
    sc = scene(**{"sensor.detection_probability": 0.0})
    state = start(sc, policy="greedy")
    F, Q = state.F, state.Q
    x = state.agents[0].tracker._x0.copy()
    P = state.agents[0].tracker._P0.copy()
    from nbo_casadi.simulation import act, plan_all

    for k in range(4):
        if k:
            x = np.einsum("ij,mj->mi", F, x)
            P = np.einsum("ij,mjk,lk->mil", F, P, F) + Q
            P = 0.5 * (P + np.transpose(P, (0, 2, 1)))
        observations = sense_and_track(state)
        assert all(len(o.z) == 0 for o in observations)
        for a in state.agents:  # prediction only, whatever the messages
            np.testing.assert_allclose(a.tracker.means, x, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(a.tracker.covariances, P, rtol=1e-12, atol=1e-9)
        act(state, plan_all(state))


def test_a_target_beyond_max_range_is_never_detected_one_inside_always():
    sc = scene(**{"sensor.max_range": 400.0, "sensor.range_falloff": 100.0})
    uav = np.array([0.0, 0.0, 20.0, 0.0])
    targets = np.array([[400.5, 0.0, 0.0, 0.0], [0.0, 299.0, 0.0, 0.0], [-900.0, 0, 0, 0]])
    rng = np.random.default_rng(5)
    for k in range(500):
        obs, origin = scan(sc, k, 0, uav, targets, rng)
        assert list(origin) == [1] and obs.labelled and list(obs.targets) == [1]


def test_detections_in_the_falloff_come_at_the_rate_pd():
    sc = scene(**{"sensor.max_range": 400.0, "sensor.detection_probability": 0.9})
    uav = np.array([0.0, 0.0, 20.0, 0.0])
    targets = np.array([[350.0, 0.0, 0.0, 0.0]])
    rng = np.random.default_rng(6)
    n = sum(len(scan(sc, k, 0, uav, targets, rng)[1]) for k in range(4000))
    pd = detection_probability(targets[0, :2], uav[:2], 0.9, 400.0, 100.0)
    assert n / 4000 == pytest.approx(pd, abs=3 * np.sqrt(pd * (1 - pd) / 4000))


def test_clutter_is_poisson_in_the_footprint_and_unlabelled():
    sc = scene(**{"sensor.max_range": 300.0, "sensor.clutter_rate": 3.0})
    uav = np.array([50.0, 0.0, 20.0, 0.0])
    targets = np.array([[50.0, 100.0, 0.0, 0.0]])
    rng = np.random.default_rng(7)
    counts = []
    for k in range(3000):
        obs, origin = scan(sc, k, 0, uav, targets, rng)
        assert not obs.labelled and obs.targets is None and len(obs.z) == len(origin)
        false = obs.z[origin < 0]
        assert np.all(np.hypot(false[:, 0] - 50.0, false[:, 1]) <= 300.0)
        assert np.sum(origin == 0) == 1  # pd0 = 1 well inside the range
        counts.append(np.sum(origin < 0))
    assert np.mean(counts) == pytest.approx(3.0, abs=0.1)
    assert np.var(counts) == pytest.approx(3.0, abs=0.3)  # Poisson: variance = mean


def test_pd_one_with_no_range_and_no_clutter_is_todays_observation():
    sc = scene()
    assert not sc.sensing
    obs, origin = scan(
        sc, 0, 0, np.array([0.0, 0.0, 20.0, 0.0]), np.ones((3, 4)), np.random.default_rng(0)
    )
    assert obs.targets is None and obs.labelled and list(origin) == [0, 1, 2]
    r = run(sc, policy="greedy")
    assert "detections" not in r.steps[0] and "track_swaps" not in r.metrics


def test_a_cluttered_run_logs_its_scans_and_counts_swaps():
    sc = scene(**{"sensor.max_range": 600.0, "sensor.clutter_rate": 2.0, "steps": 6})
    r = run(sc, policy="greedy")
    for step in r.steps:
        assert len(step["detections"]) == sc.n_uavs
        assert len(step["track_assignment"]) == sc.n_uavs
    assert r.metrics["false_alarms"] == sum(
        o < 0 for s in r.steps for d in s["detections"] for o in d["origin"]
    )
    assert r.metrics["track_swaps"] >= 0


def test_track_swaps_by_hand():
    from nbo_casadi.metrics import track_assignment, track_swaps

    truth = np.array([[0.0, 0, 0, 0], [100.0, 0, 0, 0]])
    assert track_assignment(truth, truth[::-1]) == [1, 0]
    # one agent: identity, swapped (2 tracks change), swapped again (2), kept
    steps = [[[0, 1]], [[1, 0]], [[0, 1]], [[0, 1]]]
    assert track_swaps(steps) == 4
    assert track_swaps([[[0, 1], [1, 0]]]) == 2  # the second agent starts swapped


def crossing_tracker(prior_vx):
    """Two tracks at x = 0 and x = 20 m (position variance 100 m^2, velocity known to 1e-6
    m^2/s^2 as ``prior_vx``), targets that pass each other at 15 m/s, exact detections."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = 1.0
    Q = 1e-12 * np.eye(4)
    x0 = np.array([[0.0, 0.0, prior_vx[0], 0.0], [20.0, 0.0, prior_vx[1], 0.0]])
    P0 = np.repeat(np.diag([100.0, 100.0, 1e-6, 1e-6])[None], 2, 0)
    tr = Tracker(x0, P0, F, Q, window=3, gate_probability=0.99)
    tr.advance(0, [])
    return tr


def crossing_steps(tr, steps=2):
    """Targets from x = 0 and 20 m at +15 and -15 m/s; each step one unlabelled scan of
    both (rows in target order, R = 0.01 I); the per-step track assignment of the one
    agent."""
    from nbo_casadi.metrics import track_assignment

    out = []
    for k in range(1, steps + 1):
        truth = np.array([[15.0 * k, 0.0, 15.0, 0.0], [20.0 - 15.0 * k, 0.0, -15.0, 0.0]])
        R = np.repeat(0.01 * np.eye(2)[None], 2, 0)
        tr.advance(k, [Observation(k, 0, truth[:, 0:2].copy(), R, np.zeros(2), None, False)])
        out.append([track_assignment(truth, tr.means)])
    return out


def test_a_tracker_that_thinks_the_targets_still_takes_the_swapped_detections():
    """Priors at rest: at step 1 the detections are at 15 (target 0) and 5 (target 1); track
    0 (predicted at 0) is 5 m from target 1's detection and 15 m from its own, so
    d2 = 25 / 100.01 against 225 / 100.01 (both gated, gamma = 9.21), and GNN's least total
    pairs each track with the other target: track 0 lands at 5 p / (p + 0.01) = 4.9995 m.
    Both tracks change target (2 swaps); at step 2 they stay swapped (no more)."""
    from nbo_casadi.metrics import track_swaps

    tr = crossing_tracker((0.0, 0.0))
    steps = crossing_steps(tr, 1)
    assert tr.associations[1][0] == [(0, 1), (1, 0)]
    p = 100.0 + 1e-6 + 1e-12  # the predicted position variance: P0 + T^2 P_v + Q
    assert tr.means[0, 0] == pytest.approx(5.0 * p / (p + 0.01), rel=1e-12)
    assert tr.means[1, 0] == pytest.approx(20.0 - 5.0 * p / (p + 0.01), rel=1e-12)
    assert steps == [[[1, 0]]] and track_swaps(steps) == 2
    tr = crossing_tracker((0.0, 0.0))
    assert track_swaps(crossing_steps(tr, 2)) == 2


def test_a_tracker_that_knows_the_velocities_keeps_its_targets_through_the_crossing():
    """Priors with the true velocities: each track predicts onto its own target's exact
    detection (d2 = 0), so GNN keeps the identity at both steps: no swap."""
    from nbo_casadi.metrics import track_swaps

    tr = crossing_tracker((15.0, -15.0))
    steps = crossing_steps(tr, 2)
    assert tr.associations[1][0] == tr.associations[2][0] == [(0, 0), (1, 1)]
    assert tr.means[0, 0] == pytest.approx(30.0, abs=1e-9)
    assert steps == [[[0, 1]], [[0, 1]]] and track_swaps(steps) == 0


def test_the_crossing_scene_is_two_uav_with_crossing_paths_and_a_cluttered_sensor():
    base = load_scenario(SCENARIOS / "two_uav.yaml")
    sc = load_scenario(SCENARIOS / "crossing_targets.yaml")
    assert sc.sensing and sc.clutter_rate > 0  # unlabelled: the tracker associates
    (a, b) = np.array(sc.target_states)
    # the nominal paths a + v_a t and b + v_b t meet within the run: where and when
    t = (b[0] - a[0]) / (a[2] - b[2])
    assert 0 < t < sc.steps * sc.T
    np.testing.assert_allclose(a[0:2] + t * a[2:4], b[0:2] + t * b[2:4])
    assert sc.uav_states == base.uav_states and sc.steps == base.steps
    r = run(load_scenario(SCENARIOS / "crossing_targets.yaml", {"steps": 3}), policy="greedy")
    assert "track_swaps" in r.metrics


# ----- association -----------------------------------------------------------------------------
def brute_force_gnn(d2, gamma):
    """Every one-to-one partial map of tracks to gated detections; the least total cost."""
    n_t, n_d = d2.shape
    best, best_pairs = np.inf, None
    options = [[None] + [i for i in range(n_d) if d2[m, i] < gamma] for m in range(n_t)]
    for choice in itertools.product(*options):
        used = [i for i in choice if i is not None]
        if len(used) != len(set(used)):
            continue
        cost = sum(gamma if i is None else d2[m, i] for m, i in enumerate(choice))
        if cost < best:
            best = cost
            best_pairs = [(m, i) for m, i in enumerate(choice) if i is not None]
    return best, best_pairs


@pytest.mark.parametrize("seed", range(200))
def test_gnn_equals_brute_force_on_small_cases(seed):
    rng = np.random.default_rng(seed)
    n_t, n_d = rng.integers(1, 4), rng.integers(0, 5)
    gamma = gate_threshold(rng.uniform(0.5, 0.999))
    d2 = rng.exponential(gamma / 2, (n_t, n_d))
    pairs = gnn_associate(d2, gamma)
    best, best_pairs = brute_force_gnn(d2, gamma)
    cost = sum(d2[m, i] for m, i in pairs) + gamma * (n_t - len(pairs))
    assert cost == pytest.approx(best, rel=1e-12)
    assert pairs == best_pairs  # the optimum is unique with continuous costs


def test_gate_threshold_is_the_chi2_quantile():
    from scipy.stats import chi2

    for pg in (0.5, 0.9, 0.99, 0.9999):
        assert gate_threshold(pg) == pytest.approx(chi2.ppf(pg, 2), rel=1e-12)


def test_mahalanobis_by_hand():
    x = np.array([[0.0, 0.0, 1.0, 1.0]])
    P = np.diag([3.0, 8.0, 1.0, 1.0])[None]
    z, R = np.array([[2.0, 3.0]]), np.diag([1.0, 1.0])[None]
    assert mahalanobis2(x, P, z, R)[0, 0] == pytest.approx(4 / 4 + 9 / 9)


def unlabelled_scan(rng, step, sensor, truth, n_clutter=3):
    A = rng.normal(size=(len(truth) + n_clutter, 2, 2))
    R = np.einsum("kij,klj->kil", A, A) + 4 * np.eye(2)
    z = np.vstack(
        [truth[:, 0:2] + rng.normal(0, 3, (len(truth), 2)), rng.uniform(-60, 60, (n_clutter, 2))]
    )
    keep = rng.random(len(z)) < 0.8  # some targets missed
    order = rng.permutation(int(keep.sum()))
    return Observation(
        step, sensor, z[keep][order], R[keep][order], rng.normal(size=2), None, False
    )


def test_unlabelled_fusion_equals_association_then_kalman_updates():
    rng = np.random.default_rng(11)
    F, Q = cv_model(1.0, 0.05)
    truth = np.array([[0.0, 0.0, 1.0, 0.0], [30.0, 10.0, 0.0, -1.0], [-20.0, 25.0, 0.5, 0.5]])
    P0 = np.repeat(np.diag([50.0, 50.0, 4.0, 4.0])[None], 3, 0)
    x0 = truth + rng.normal(0, 3, truth.shape) * [1, 1, 0, 0]
    tr = Tracker(x0, P0, F, Q, window=3, gate_probability=0.99)
    obs = [unlabelled_scan(rng, 0, j, truth) for j in range(2)]
    tr.advance(0, obs)
    x, P, gamma = x0.copy(), P0.copy(), gate_threshold(0.99)
    for o in obs:
        for m, i in brute_force_gnn(mahalanobis2(x, P, o.z, o.R), gamma)[1]:
            x[m], P[m] = kalman_update(x[m], P[m], o.z[i], o.R[i])
    np.testing.assert_allclose(tr.means, x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tr.covariances, P, rtol=1e-12, atol=1e-12)


def test_out_of_sequence_unlabelled_fusion_equals_time_ordered():
    rng = np.random.default_rng(12)
    F, Q = cv_model(1.0, 0.05)
    truth = np.array([[0.0, 0.0, 1.0, 0.0], [30.0, 10.0, 0.0, -1.0]])
    P0 = np.repeat(np.diag([50.0, 50.0, 4.0, 4.0])[None], 2, 0)
    scans = [
        [
            unlabelled_scan(rng, k, j, truth + k * np.c_[truth[:, 2:], 0 * truth[:, 2:]])
            for j in range(2)
        ]
        for k in range(4)
    ]
    late = Tracker(truth, P0, F, Q, window=4)
    ordered = Tracker(truth, P0, F, Q, window=4)
    for k in range(4):
        ordered.advance(k, scans[k])
        late.advance(k, [scans[k][0]] + ([scans[k - 2][1]] if k >= 2 else []))
    late.fuse([scans[2][1], scans[3][1]])
    np.testing.assert_allclose(late.means, ordered.means, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(late.covariances, ordered.covariances, rtol=1e-12, atol=1e-9)


# ----- Stone Soup ------------------------------------------------------------------------------
def _stone_soup():
    """Stone Soup imports, or the test skips (conftest.stone_soup)."""
    stone_soup()


SS_ORDER = [0, 2, 1, 3]  # Stone Soup's (x, vx, y, vy) from ours (x, y, vx, vy)


def _stone_soup_start(x0, P0, q: float, T: float):
    """(predictor, tracks at t0, t1 = t0 + T): Stone Soup's CV predictor (q per axis) and one
    track per prior mean and covariance of ours, reordered to its state."""
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        ConstantVelocity,
    )
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.types.state import GaussianState
    from stonesoup.types.track import Track

    transition = CombinedLinearGaussianTransitionModel([ConstantVelocity(q), ConstantVelocity(q)])
    t0 = datetime.datetime(2026, 1, 1)
    tracks = [
        Track([GaussianState(x[SS_ORDER][:, None], P[np.ix_(SS_ORDER, SS_ORDER)], t0)])
        for x, P in zip(x0, P0, strict=True)
    ]
    return KalmanPredictor(transition), tracks, t0 + datetime.timedelta(seconds=T)


@pytest.mark.parametrize("seed", range(10))
def test_against_stone_soup_gnn_kalman_chi2_gate(seed):
    _stone_soup()
    from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
    from stonesoup.gater.distance import DistanceGater
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.measures import SquaredMahalanobis
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.types.detection import Detection
    from stonesoup.updater.kalman import KalmanUpdater

    rng = np.random.default_rng(100 + seed)
    T, q, pg = 1.0, 0.05, 0.99
    F, Q = cv_model(T, q)
    truth = np.array([[0.0, 0.0, 1.0, 0.0], [25.0, 5.0, 0.0, -1.0], [-15.0, 20.0, 0.5, 0.5]])
    P0 = np.repeat(np.diag([40.0, 40.0, 2.0, 2.0])[None], 3, 0)
    x0 = truth + rng.normal(0, 2, truth.shape) * [1, 1, 0, 0]
    tracker = Tracker(x0, P0, F, Q, window=3, gate_probability=pg)
    tracker.advance(0, [])
    scans = [
        unlabelled_scan(rng, 1, j, truth + [[T * v[2], T * v[3], 0, 0] for v in truth])
        for j in range(2)
    ]
    tracker.advance(1, scans)

    gamma = gate_threshold(pg)
    predictor, tracks, t1 = _stone_soup_start(x0, P0, q, T)
    updater = KalmanUpdater(measurement_model=None)
    hypothesiser = DistanceHypothesiser(
        predictor, updater, measure=SquaredMahalanobis(), missed_distance=gamma
    )
    gnn = GNNWith2DAssignment(DistanceGater(hypothesiser, SquaredMahalanobis(), gamma))
    for o in scans:  # one scan after the other at the same time, in sensor order
        dets = [
            Detection(
                o.z[i][:, None],
                timestamp=t1,
                measurement_model=LinearGaussian(4, [0, 2], o.R[i]),
                metadata={"row": i},
            )
            for i in range(len(o.z))
        ]
        hyps = gnn.associate(set(tracks), set(dets), t1)
        ss_pairs = sorted(
            (tracks.index(t), h.measurement.metadata["row"]) for t, h in hyps.items() if h
        )
        ours = tracker.associations[1][o.sensor]
        assert ss_pairs == sorted(ours)
        for t, h in hyps.items():
            t.append(updater.update(h) if h else h.prediction)
    for m, t in enumerate(tracks):
        back = np.argsort(SS_ORDER)
        np.testing.assert_allclose(
            np.ravel(t.state_vector)[back], tracker.means[m], rtol=0, atol=1e-9
        )
        np.testing.assert_allclose(
            np.asarray(t.covar)[np.ix_(back, back)], tracker.covariances[m], rtol=0, atol=1e-9
        )


# ----- JPDA ------------------------------------------------------------------------------------
def brute_force_jpda(lik, d2, pd, gamma, pg, lam):
    """beta by the definition: every map of tracks to gated detections or none, no detection
    twice, each weighted prod Pd N / lambda_c (assigned) prod (1 - Pd P_G) (missed)."""
    n_t, n_d = d2.shape
    beta, total = np.zeros((n_t, n_d + 1)), 0.0
    for event in itertools.product(range(-1, n_d), repeat=n_t):
        used = [i for i in event if i >= 0]
        if len(used) != len(set(used)) or any(
            i >= 0 and d2[m, i] > gamma for m, i in enumerate(event)
        ):
            continue
        w = np.prod(
            [1 - pd[m] * pg if i < 0 else pd[m] * lik[m, i] / lam for m, i in enumerate(event)]
        )
        total += w
        for m, i in enumerate(event):
            beta[m, i + 1] += w
    return beta / total


def test_jpda_one_track_one_detection_by_hand():
    from nbo_casadi.tracker import jpda_weights

    pd, pg, lam, lik = 0.9, 0.99, 1e-4, 3e-3
    beta = jpda_weights(np.log([[lik]]), np.array([[1.0]]), np.array([pd]), 9.21, pg, lam)
    hit = pd * lik / lam
    np.testing.assert_allclose(
        beta, [[(1 - pd * pg) / (hit + 1 - pd * pg), hit / (hit + 1 - pd * pg)]]
    )
    # outside the gate, or Pd = 0: missed for sure
    assert (
        jpda_weights(np.log([[lik]]), np.array([[10.0]]), np.array([pd]), 9.21, pg, lam)[0, 0] == 1
    )
    assert (
        jpda_weights(np.log([[lik]]), np.array([[1.0]]), np.array([0.0]), 9.21, pg, lam)[0, 0] == 1
    )


@pytest.mark.parametrize("seed", range(100))
def test_jpda_weights_equal_the_definition_on_small_cases(seed):
    from nbo_casadi.tracker import jpda_weights

    rng = np.random.default_rng(seed)
    n_t, n_d = rng.integers(1, 4), rng.integers(0, 5)
    gamma, pg = gate_threshold(0.99), 0.99
    d2 = rng.exponential(gamma / 2, (n_t, n_d))
    lik = np.exp(-d2 / 2) / (2 * np.pi * rng.uniform(5, 50, (n_t, 1)))
    pd = rng.uniform(0.0, 1.0, n_t)
    lam = 10 ** rng.uniform(-5, -2)
    beta = jpda_weights(np.log(lik), d2, pd, gamma, pg, lam)
    np.testing.assert_allclose(
        beta, brute_force_jpda(lik, d2, pd, gamma, pg, lam), rtol=1e-12, atol=1e-15
    )
    np.testing.assert_allclose(beta.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(beta[:, 1:].sum(axis=0) <= 1 + 1e-12)  # a detection is at most one target's


def test_jpda_update_is_the_mixture_reduced_by_its_moments():
    from nbo_casadi.tracker import jpda_update

    x, P = np.array([0.0, 0.0, 1.0, 0.0]), np.diag([10.0, 20.0, 1.0, 1.0])
    z, R = np.array([[3.0, 0.0], [0.0, -4.0]]), np.repeat(np.eye(2)[None], 2, 0)
    beta = np.array([0.2, 0.5, 0.3])
    mean, cov = jpda_update(x, P, z, R, beta)
    parts = [(x, P), kalman_update(x, P, z[0], R[0]), kalman_update(x, P, z[1], R[1])]
    want = sum(b * xi for b, (xi, _) in zip(beta, parts, strict=True))
    np.testing.assert_allclose(mean, want, rtol=1e-14)
    spread = sum(
        b * (Pi + np.outer(xi - want, xi - want)) for b, (xi, Pi) in zip(beta, parts, strict=True)
    )
    np.testing.assert_allclose(cov, spread, rtol=1e-13)
    # a certain detection is its Kalman update
    one = jpda_update(x, P, z, R, np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(one[0], parts[1][0], rtol=1e-14)


@pytest.mark.parametrize("seed", range(10))
def test_against_stone_soup_jpda(seed):
    """The same scans through Stone Soup's JPDA (PDAHypothesiser with the clutter density,
    Pd and P_G; PDAUpdater): the same posteriors to 1e-9."""
    _stone_soup()
    from stonesoup.dataassociator.probability import JPDA
    from stonesoup.hypothesiser.probability import PDAHypothesiser
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.types.detection import Detection
    from stonesoup.updater.probability import PDAUpdater

    from nbo_casadi.tracker import JpdaModel

    rng = np.random.default_rng(200 + seed)
    T, q, pg, pd, lam = 1.0, 0.05, 0.99, 0.85, 2e-4
    F, Q = cv_model(T, q)
    truth = np.array([[0.0, 0.0, 1.0, 0.0], [12.0, 5.0, 0.0, -1.0], [-10.0, 10.0, 0.5, 0.5]])
    P0 = np.repeat(np.diag([40.0, 40.0, 2.0, 2.0])[None], 3, 0)
    x0 = truth + rng.normal(0, 2, truth.shape) * [1, 1, 0, 0]
    tracker = Tracker(
        x0, P0, F, Q, window=3, gate_probability=pg, jpda=JpdaModel(pd, 0.0, 100.0, lam)
    )
    tracker.advance(0, [])
    scans = [
        unlabelled_scan(rng, 1, j, truth + [[T * v[2], T * v[3], 0, 0] for v in truth])
        for j in range(2)
    ]
    tracker.advance(1, scans)

    predictor, tracks, t1 = _stone_soup_start(x0, P0, q, T)
    updater = PDAUpdater(measurement_model=None, gm_method=True)  # the mixture reduced
    hypothesiser = PDAHypothesiser(
        predictor, updater, clutter_spatial_density=lam, prob_detect=pd, prob_gate=pg
    )
    jpda = JPDA(hypothesiser)
    for o in scans:  # one scan after the other at the same time, in sensor order
        dets = [
            Detection(
                o.z[i][:, None], timestamp=t1, measurement_model=LinearGaussian(4, [0, 2], o.R[i])
            )
            for i in range(len(o.z))
        ]
        hyps = jpda.associate(set(tracks), set(dets), t1)
        for t in tracks:
            t.append(updater.update(hyps[t]))
    back = np.argsort(SS_ORDER)
    for m, t in enumerate(tracks):
        np.testing.assert_allclose(
            np.ravel(t.state_vector)[back], tracker.means[m], rtol=0, atol=1e-9
        )
        np.testing.assert_allclose(
            np.asarray(t.covar)[np.ix_(back, back)], tracker.covariances[m], rtol=0, atol=1e-9
        )
    # JPDA spreads a track over its candidates: the posteriors differ from GNN's
    gnn = Tracker(x0, P0, F, Q, window=3, gate_probability=pg)
    gnn.advance(0, [])
    gnn.advance(1, scans)
    assert not np.allclose(gnn.covariances, tracker.covariances, rtol=0, atol=1e-6)


def test_jpda_is_off_by_default_and_needs_clutter():
    from nbo_casadi.simulation import jpda_model

    assert scene().association == "gnn" and jpda_model(scene()) is None
    clutter = {"sensor.max_range": 400.0, "sensor.clutter_rate": 2.0}
    assert jpda_model(scene(**clutter)) is None  # GNN unless asked
    assert jpda_model(scene(**{"tracker.association": "jpda"})) is None  # labelled: no association
    m = jpda_model(scene(**clutter, **{"tracker.association": "jpda"}))
    assert m.clutter_density == pytest.approx(2.0 / (np.pi * 400.0**2))
    assert m.pd(np.array([0.0, 0.0]), np.array([450.0, 0.0])) == 0.0  # beyond R_max
    with pytest.raises(ScenarioError, match="tracker.association"):
        scene(**{"tracker.association": "pda"})


def test_a_cluttered_jpda_run_fuses_and_differs_from_gnn():
    keys = {"sensor.max_range": 600.0, "sensor.clutter_rate": 2.0, "steps": 4}
    gnn = run(scene(**keys), policy="greedy", seed=3)
    jpda = run(scene(**keys, **{"tracker.association": "jpda"}), policy="greedy", seed=3)
    assert gnn.metrics["false_alarms"] == jpda.metrics["false_alarms"] > 0  # the same world
    assert gnn.metrics["avg_location_error"] != jpda.metrics["avg_location_error"]
    assert np.isfinite(jpda.metrics["avg_location_error"])


# ----- the plan's booking ----------------------------------------------------------------------
def _one_step_trace(sc, target, covariance):
    """The NLP's trace term of one target after one plan step of UAV 0 flying straight from
    the origin at 20 m/s (UAV 1 far away and not booked)."""
    from nbo_casadi.comm import CommParams
    from nbo_casadi.kinematics import uav_step
    from nbo_casadi.nbo import PlanInputs, ProblemStructure, build_problem

    structure = ProblemStructure(2, 1, 1, 0)
    problem = build_problem(sc, structure)
    s0 = np.array([[0.0, 0.0, 20.0, 0.0], [5000.0, 5000.0, 20.0, 0.0]])
    controls = np.zeros((2, 1, 2))
    states = np.array([[uav_step(s, [0.0, 0.0], sc.T, sc.g)] for s in s0])
    inputs = PlanInputs(
        s0,
        np.array([target]),
        np.array([covariance]),
        np.zeros((0, 2, 2)),
        np.zeros((0, 1, 2)),
        np.array([1.0, 0.0]),
        0.0,
    )
    x = problem.pack_x(controls, states)
    p = problem.pack_params(inputs, CommParams.none(structure))
    return float(problem.terms(x, p).trace[0, 0])


@pytest.mark.parametrize("aware, clutter", [(True, 0.0), (False, 0.0), (True, 3.0), (False, 3.0)])
def test_the_expected_update_is_booked_as_computed_by_hand(aware, clutter):
    sc = scene(
        **{
            "sensor.max_range": 500.0,
            "sensor.range_falloff": 200.0,
            "sensor.detection_probability": 0.9,
            "sensor.clutter_rate": clutter,
            "planner.ectg": "none",
            "planner.sensing_aware": aware,
        }
    )
    target = np.array([380.0, 0.0, 0.0, 0.0])  # the UAV reaches (20, 0): rho = 360 m
    P0 = np.diag([150.0, 90.0, 4.0, 2.0])
    T, q = sc.T, sc.q_tilde
    F = np.array([[1, 0, T, 0], [0, 1, 0, T], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    Q = q * np.array(
        [
            [T**3 / 3, 0, T**2 / 2, 0],
            [0, T**3 / 3, 0, T**2 / 2],
            [T**2 / 2, 0, T, 0],
            [0, T**2 / 2, 0, T],
        ]
    )
    Pm = F @ P0 @ F.T + Q
    dx, h = 360.0, sc.altitude
    r2 = dx * dx + h * h
    kr, b = sc.range_std_frac, sc.bearing_std
    R = np.diag([b * b * r2 + (kr * kr - b * b) * dx * dx, b * b * r2])
    t = (500.0 - np.sqrt(dx * dx + 1e-6)) / 200.0
    pd = 0.9 * (10 * t**3 - 15 * t**4 + 6 * t**5) if aware else 1.0
    S = Pm[0:2, 0:2] + R
    K = Pm[:, 0:2] @ np.linalg.inv(S)
    if aware and clutter:  # q2 = Pd P_G / (1 + a n Pd^-b), n the false alarms in the gate
        a, b = PDA_Q2_FIT
        gamma = -2 * np.log(1 - 0.99)
        n = clutter / (np.pi * 500.0**2) * np.pi * gamma * np.sqrt(np.linalg.det(S))
        assert 0.05 < n < 1.0
        pd = pd * 0.99 / (1 + a * n * pd ** (-b))
    expected = np.trace(Pm - pd * K @ S @ K.T)
    assert 0.3 < pd < 0.9 or not aware
    assert _one_step_trace(sc, target, P0) == pytest.approx(expected, rel=1e-10)


def test_a_target_planned_beyond_range_books_no_update():
    sc = scene(**{"sensor.max_range": 300.0, "planner.ectg": "none"})
    P0 = np.diag([150.0, 90.0, 4.0, 2.0])
    F = np.array([[1, 0, 1.0, 0], [0, 1, 0, 1.0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    predicted = np.trace(F @ P0 @ F.T) + 2 * sc.q_tilde / 3 + 2 * sc.q_tilde  # Tr(F P F^T + Q)
    assert _one_step_trace(sc, np.array([900.0, 0.0, 0.0, 0.0]), P0) == pytest.approx(
        predicted, rel=1e-12
    )


# ----- figures ---------------------------------------------------------------------------------
def test_the_figures_draw_every_false_alarm_and_missed_target(tmp_path):
    import matplotlib.pyplot as plt

    from nbo_casadi.plots import _draw_scans

    sc = scene(
        **{
            "sensor.max_range": 350.0,
            "sensor.detection_probability": 0.7,
            "sensor.clutter_rate": 2.0,
            "steps": 5,
        }
    )
    r = run(sc, policy="greedy")
    fig, ax = plt.subplots()
    _draw_scans(ax, r.steps, ["C0", "C1"])
    drawn = {"x": 0, "+": 0}
    for line in ax.get_lines():
        drawn[line.get_marker()] += len(line.get_xdata())
    plt.close(fig)
    assert drawn["x"] == r.metrics["false_alarms"] > 0
    assert drawn["+"] == r.metrics["missed_detections"] > 0
    assert r.plot_report(tmp_path / "report.png").stat().st_size > 10_000
    assert r.animate(tmp_path / "a.gif")[0].stat().st_size > 10_000


def test_the_q2_closed_form_follows_its_definition():
    """The fitted closed form against the Monte Carlo of the PDA definition (tools/
    fit_pda_q2.py); and its limits: Pd P_G without clutter, falling with clutter."""
    mc = load_tool("fit_pda_q2").q2_monte_carlo
    for pd, n in [(1.0, 0.0), (0.9, 0.1), (0.7, 0.5), (0.9, 1.0), (0.5, 2.0), (1.0, 4.0)]:
        exact = mc(pd, 0.99, max(n, 1e-9), 40_000, seed=7)
        assert information_reduction(pd, 0.99, n) == pytest.approx(exact, abs=0.05)
    assert mc(0.8, 0.99, 1e-9, 20_000) == pytest.approx(0.8 * 0.99, abs=0.01)
    q = [information_reduction(0.8, 0.99, n) for n in (0.0, 0.5, 1.0, 2.0)]
    assert q[0] == pytest.approx(0.8 * 0.99) and all(np.diff(q) < 0)


def test_the_reference_carries_the_same_q2_constants():
    from nbo_casadi import reference

    assert reference.PDA_Q2_FIT == PDA_Q2_FIT
