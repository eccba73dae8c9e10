"""The expected cost-to-go (ECTG) after a truncated NBO horizon (docs/model.md, "ECTG").

The NBO objective sums H stage costs. What the plan leaves behind at the end of the horizon
(targets far from every UAV, covariances that will grow until someone gets there) is
invisible to that sum. The travel ECTG books it: for each target m, the nearest UAV at
the end of the horizon needs n_m steps to reach it at full speed,

    n_m = softmin_j d(p_j,H, xi_m,H) / (Vmax T),   d(a, b) = sqrt(|a - b|^2 + eps^2),
    softmin_j n_j = (sum_j n_j^-k)^(-1/k)                     (k = SOFTMIN_POWER),

and until then the target is not measured: its covariance is only predicted,

    Tr P(j) = Tr(F^j P F^jT + Q(jT))
            = Tr A + Tr C + 2 j T Tr B + j^2 T^2 Tr C + 2 q (j^3 T^3 / 3 + j T)

with P = P+_{m,H} = [[A, B], [B^T, C]] (position / velocity blocks) and Q(t) the CV
process noise accumulated over a time t. The ECTG sums those traces over the n_m travel
steps, in closed form so that n_m may be fractional (Faulhaber's sums):

    ECTG_m = w (a0 n + a1 S1(n) + a2 S2(n) + a3 S3(n)),
    a0 = Tr A + Tr C,  a1 = 2 T (Tr B + q),  a2 = T^2 Tr C,  a3 = 2 q T^3 / 3,
    S1 = n (n + 1) / 2,  S2 = n (n + 1) (2 n + 1) / 6,  S3 = S1^2.

It is smooth in the end-of-horizon UAV positions (the soft minimum and eps keep it so),
zero for a target with a UAV on top of it, and grows with the square of the travel for a
well-tracked target and faster for an uncertain one. The weight w is ``planner.ectg_weight``.

Which UAVs count (``planner.ectg``): ``team``, every UAV of the joint plan; ``own``, only the
sensors the plan books (``sense``: the agent's own UAV in a decentralized plan, every UAV in
the centralized one), since only their measurements reach the agent's belief without paid
messages. ``none`` leaves the term out (the truncated objective exactly).
"""

from __future__ import annotations

from .backend import ops

DISTANCE_EPS = 1.0  # m: keeps the target-to-UAV distance smooth at 0
SOFTMIN_POWER = 8  # k of the soft minimum over UAVs: within 2^(-1/k) = 0.917 of the min for N = 2


def travel_inverse_sum(target_xy, uav_xys, speed_max: float, T: float, counted=None, start=0):
    """start + sum_j n_j^-k over the UAVs (n_j = d(p_j, xi_m) / (Vmax T)): the soft
    minimum's inner sum. Numbers (numpy arrays: many targets at once) or symbols."""
    m = ops(target_xy, *uav_xys)
    inv = start
    for j, u in enumerate(uav_xys):
        dx, dy = target_xy[0] - u[0], target_xy[1] - u[1]
        n_j = m.sqrt(dx * dx + dy * dy + DISTANCE_EPS**2) / (speed_max * T)
        inv = inv + (1 if counted is None else counted[j]) * n_j ** (-SOFTMIN_POWER)
    return inv


def travel_steps(target_xy, uav_xys, speed_max: float, T: float, counted=None, fixed_inverse=0):
    """n_m: soft-minimum over UAVs of the distance to the target, in steps of Vmax T.

    ``counted`` (one 0/1 weight per UAV, numbers or symbols) restricts the minimum to some
    UAVs (the ``own`` mode: the sensors the plan books); default every UAV.
    ``fixed_inverse``: the inner sum of UAVs counted elsewhere (:func:`travel_inverse_sum`
    of UAVs whose positions are parameters, computed once per solve)."""
    inv = travel_inverse_sum(target_xy, uav_xys, speed_max, T, counted, start=fixed_inverse)
    return inv ** (-1.0 / SOFTMIN_POWER)


def predicted_trace_sum(P, n, T: float, q_tilde: float):
    """sum_{j=1}^{n} Tr(F^j P F^jT + Q(jT)) for a 4x4 covariance P, n >= 0 (real)."""
    tr_a = P[0, 0] + P[1, 1]
    tr_b = P[0, 2] + P[1, 3]
    tr_c = P[2, 2] + P[3, 3]
    a0 = tr_a + tr_c
    a1 = 2 * T * (tr_b + q_tilde)
    a2 = T**2 * tr_c
    a3 = 2 * q_tilde * T**3 / 3
    s1 = n * (n + 1) / 2
    s2 = n * (n + 1) * (2 * n + 1) / 6
    return a0 * n + a1 * s1 + a2 * s2 + a3 * s1 * s1


def travel_ectg(
    P,
    target_xy,
    uav_xys,
    speed_max: float,
    T: float,
    q_tilde: float,
    weight,
    counted=None,
    fixed_inverse=0,
):
    """ECTG_m of one target (module docstring): numbers or CasADi symbols;
    ``fixed_inverse`` as in :func:`travel_steps`."""
    n = travel_steps(target_xy, uav_xys, speed_max, T, counted, fixed_inverse)
    return weight * predicted_trace_sum(P, n, T, q_tilde)
