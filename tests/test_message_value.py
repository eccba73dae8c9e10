"""tools/message_value.py: the booked value and the receiver's gain of a message by hand."""

import numpy as np
import pytest

from nbo_casadi.scenario import load_scenario
from nbo_casadi.sensor import measurement_covariance

from .conftest import ROOT, load_tool


def test_the_value_of_one_measurement_by_hand():
    tool = load_tool("message_value")
    # P = a I, R = r I: P+ = a r / (a + r) I, so the trace drops by 2 a^2 / (a + r)
    a, r = 30.0, 10.0
    assert tool.message_value(a * np.eye(2), r * np.eye(2)) == pytest.approx(2 * a**2 / (a + r))
    # a measurement of no noise leaves nothing: the whole trace
    P = np.array([[4.0, 1.0], [1.0, 3.0]])
    assert tool.message_value(P, np.zeros((2, 2))) == pytest.approx(7.0)


def test_booked_is_the_senders_tracks_seen_from_the_receiver_and_received_the_reverse():
    tool = load_tool("message_value")
    sc = load_scenario(ROOT / "scenarios" / "two_uav.yaml")
    # UAV 0 tracks its target well, UAV 1 badly; each estimates it somewhere else
    step = {
        "uavs": [[0.0, 0.0, 20.0, 0.0], [400.0, 0.0, 20.0, 0.0]],
        "tracks": [
            {"means": [[50.0, 10.0, 0, 0]], "position_covs": [[[5.0, 0.0], [0.0, 6.0]]]},
            {"means": [[60.0, -5.0, 0, 0]], "position_covs": [[[90.0, 10.0], [10.0, 80.0]]]},
        ],
    }
    booked, received = tool.value_matrices(step, sc)

    def R(x, s):
        return np.array(
            measurement_covariance(x, s, sc.altitude, sc.range_std_frac, sc.bearing_std), float
        )

    P0, P1 = np.diag([5.0, 6.0]), np.array([[90.0, 10.0], [10.0, 80.0]])
    x0, x1, s0, s1 = np.array([50.0, 10.0]), np.array([60.0, -5.0]), np.zeros(2), [400.0, 0.0]

    def drop(P, Rm):
        return np.trace(P) - np.trace(P - P @ np.linalg.inv(P + Rm) @ P)

    assert booked[0, 1] == pytest.approx(drop(P0, R(x0, s1)))  # 0's tracks from UAV 1
    assert received[0, 1] == pytest.approx(drop(P1, R(x1, s0)))  # 1's tracks from UAV 0
    assert booked[1, 0] == pytest.approx(received[0, 1])
    assert booked[0, 1] < received[0, 1]  # the well-tracked sender books little
    assert booked[0, 0] == received[1, 1] == 0.0


def test_received_counts_per_uav_and_step():
    tool = load_tool("message_value")
    steps = [
        {"messages": [{"receiver": 1}, {"receiver": 1}, {"receiver": 0}]},
        {"messages": []},
    ]
    # step 0: UAV 0 one, UAV 1 two, UAV 2 none; step 1: all three none
    assert tool.received_counts(steps, 3).tolist() == [4, 1, 1]
