"""Backup circles and the commitment protocol that keeps the minimum separation in closed loop
(docs/model.md, 11).

Backup circle. A UAV at state (p, V, theta) that holds its speed (f = 0) and banks fully to
side sigma (+1 left, -1 right: phi = sigma phi_max) turns by Delta(V) = g T tan(phi_max) / V
every step, so under explicit Euler it flies a regular polygon with sides V T, forever. Its
vertices lie on the circle

    c(s, sigma) = p + rho(V) (cos psi, sin psi),   psi = theta + sigma (pi / 2 - Delta / 2),
    rho(V)      = V T / (2 sin(Delta / 2)),

and every step of it is a chord, inside the closed disk D(s, sigma) = {|y - c| <= rho}. The
step from state s is the chord p -> p + V T (cos theta, sin theta) of both sides' disks,
whatever the control: explicit Euler moves with the current V and theta.

Commitments. Each UAV i holds a committed side sigma_i, broadcast for free to every agent
(beside the UAV states, which every agent knows), so every agent knows every committed disk
D_i = D(s_i, sigma_i). A pair (i, j) is *certified* when its disks are s apart:

    margin_ij = |c_i - c_j| - rho_i - rho_j - s >= 0.

Then the pair's step from k to k + 1 keeps at least s at every instant (each flies a chord of
its own disk), and flying their backups would keep it forever. Every step:

1. Each agent plans and proposes its own control u_i and side sigma_i' (:func:`propose`): the
   disk at the state u_i leads to must be certified against every certified partner's
   *current* disk, or the agent proposes its backup (f = 0, phi = sigma_i phi_max), which
   keeps D_i itself.
2. The proposals are broadcast; every agent runs the same deterministic rule on them
   (:func:`accepted`): in the step's priority order (agent k mod N first) each agent's
   final disk is settled in turn: its proposal, or else a control between it and its
   backup, with either side, whose disk is certified against the final disk of every
   certified partner settled before it and the committed disk of every partner after it;
   otherwise that agent flies its backup.

Every certified pair then ends the step certified: of the two, the one settled later was
checked against the other's final disk, or is its backup, which keeps its committed disk,
against which the earlier one was checked. By induction a pair certified
once never comes closer than s, at the steps or between them, whatever the planners return
and whether or not their solves succeed. A pair that starts uncertified (the start is not
in the recoverable set) is logged each step; its planners minimise its disks' shortfall,
and once certified it stays so.

Off the model by a measured departure. A world whose flight departs from the protocol's model
(the flown aircraft, docs/model.md, 16) by at most e outside the committed disk at any
instant (``planner.disk_excess``) and whose reached disks lie within d of the predicted
ones (``planner.centre_shift``: centre distance plus radius growth) keeps the induction
when every disk is e wider and a control's disk needs d against a committed disk and 2 d
against another control's, as a gust bound's b T does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import numpy as np

from . import centre_loiter, loiter
from .backend import column, ops
from .kinematics import flown_step, uav_step_clipped

# m: a committed pair counts as certified down to this margin (the backup's recomputed disk
# differs from the committed one by rounding only); a proposal needs margin >= 0
MARGIN_TOL = 1e-6
SIDES = (1, -1)  # left, right
MAX_EXHAUSTIVE_SIDES = 10  # UAVs up to which the start's sides are chosen over all 2^N


def robust(scenario) -> bool:
    """Whether the backups are kept for bounded gusts (``wind.gust_bound`` b > 0, with
    ``planner.robust_separation``): the loiter of :mod:`nbo_casadi.loiter`, disks 2 b T
    wider, proposals checked b T apart."""
    return scenario.gust_bound > 0 and scenario.robust_separation


def windowed(scenario) -> bool:
    """Whether the backup is the windowed centre loiter of :mod:`nbo_casadi.centre_loiter`:
    a gust bound with a bank or speed lag, with ``planner.robust_separation``."""
    return robust(scenario) and (
        scenario.bank_time_constant > 0 or scenario.speed_time_constant > 0
    )


def backup_bank(scenario) -> float:
    """The backup's nominal bank: phi_max, or the loiter bank phi_b under a gust bound (the
    windowed loiter's with a bank lag)."""
    if windowed(scenario):
        return centre_loiter.window_loiter(scenario)[0]
    return loiter.loiter_bank(scenario) if robust(scenario) else scenario.phi_max


def gust_margin(scenario) -> float:
    """2 b T [m]: how far outside its circle a gust may carry a loitering UAV."""
    return 2.0 * scenario.gust_bound * scenario.T


def turn_per_step(V, scenario):
    """Delta(V) = g T tan(phi_b) / V: the heading change of one backup step [rad] (phi_b =
    phi_max in calm air: a full-bank step)."""
    return scenario.g * scenario.T * math.tan(backup_bank(scenario)) / V


def backup_radius(V, scenario):
    """rho(V) = V T / (2 sin(Delta / 2)): the radius of the backup polygon's circle [m]."""
    m = ops(V)
    return V * scenario.T / (2.0 * m.sin(turn_per_step(V, scenario) / 2.0))


def backup_disk(state, side, scenario):
    """(c, r) of the backup disk of ``state`` (p, q, V, theta) turning to ``side`` (+1 left,
    -1 right): c = p + rho (cos psi, sin psi), psi = theta + side (pi/2 - Delta/2), and r =
    rho, or rho + 2 b T under a gust bound; plus ``planner.disk_excess`` e. Works on numpy
    arrays and CasADi symbols."""
    centre, r = model_disk(state, side, scenario)
    return centre, with_excess(r, scenario)


def with_excess(r, scenario):
    """r + e, e = ``planner.disk_excess`` (r itself where e = 0): how far a flight may go
    outside the disk its model holds it to."""
    return r + scenario.disk_excess if scenario.disk_excess > 0 else r


def model_disk(state, side, scenario):
    """:func:`backup_disk` without ``planner.disk_excess``: the disk of the model's flight."""
    m = ops(state, side)
    V, theta = state[2], state[3]
    rho = backup_radius(V, scenario)
    psi = theta + side * (math.pi / 2.0 - turn_per_step(V, scenario) / 2.0)
    centre = column(state[0] + rho * m.cos(psi), state[1] + rho * m.sin(psi))
    if windowed(scenario):  # the plans' rows: the loiter's circle and its widest room
        return centre, rho + centre_loiter.plan_pad(scenario)
    return centre, (rho + gust_margin(scenario) if robust(scenario) else rho)


def disk_margin(disk_a, disk_b, s: float) -> float:
    """|c_a - c_b| - rho_a - rho_b - s [m]: >= 0 when every point of one disk is at least s
    from every point of the other."""
    (ca_, ra), (cb, rb) = disk_a, disk_b
    return float(np.hypot(*(np.asarray(ca_) - np.asarray(cb)))) - ra - rb - s


def backup_control(
    side: int,
    scenario,
    state=None,
    disk=None,
    bank: float = 0.0,
    program=None,
    speed_ref: float | None = None,
) -> np.ndarray:
    """The backup's control: hold the speed and bank fully to ``side``, (0, side phi_max);
    under a gust bound, the loiter's aim law about the committed ``disk`` from ``state``
    (:func:`nbo_casadi.loiter.aim_bank`), and with a bank or speed lag too the windowed loiter's
    command from the flown ``bank``, the UAV's ``program`` and its ``speed_ref``
    (:func:`nbo_casadi.centre_loiter.loiter_command`)."""
    if windowed(scenario):
        control, _ = centre_loiter.loiter_command(
            side, scenario, state, disk, bank, program, speed_ref
        )
        return control
    if not robust(scenario):
        return np.array([0.0, side * scenario.phi_max])
    (centre, radius) = disk
    circle = radius - gust_margin(scenario) - scenario.disk_excess
    return np.array([0.0, loiter.aim_bank(state, np.ravel(centre), circle, side, scenario)])


def lagged(scenario) -> bool:
    """Whether the protocol flies the autopilot's known lags (``uav.bank_time_constant``,
    ``uav.speed_time_constant``) in calm air: next states by
    :func:`nbo_casadi.kinematics.flown_step`, disks by :func:`flown_backup_disk`."""
    lags = scenario.bank_time_constant > 0 or scenario.speed_time_constant > 0
    return lags and scenario.robust_separation and not robust(scenario)


def flies_lags(scenario) -> bool:
    """Whether the protocol's next states are the lagged flown_step's: the known lags in calm
    air (:func:`lagged`) or the windowed loiter's bank lag under a gust bound."""
    return lagged(scenario) or windowed(scenario)


def start_autopilot(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(flown banks, speed references) at the start: wings level, holding each speed."""
    states = np.asarray(states, float)
    return np.zeros(len(states)), states[:, 2].copy()


LAG_SETTLED = 1e-12  # rad and m/s: a lag this close to its command counts as settled
MAX_LAG_STEPS = 5000


def flown_backup_disk(state, side: int, scenario, bank: float, speed_ref: float):
    """(c, r): a disk holding the whole backup flight of a UAV whose autopilot lags, from
    ``state`` with flown ``bank`` and ``speed_ref``. The backup command (0, side phi_max)
    is rolled out by flown_step until bank and speed have settled; from there the UAV flies
    the calm polygon of its state, on the circle of :func:`backup_disk`. c is that circle's
    centre, r the farthest rolled-out position from c (at least its radius), plus 1e-6 m.

    A pure function of its inputs: the disk is computed once per exact (state, side, bank,
    speed_ref, scenario limits) and looked up after (the protocol asks for the same disk
    from every agent's settle round); each call gets its own copy of the centre."""
    sc = scenario
    s = np.asarray(state, float)
    key = (
        s.tobytes(),
        int(side),
        float(bank),
        float(speed_ref),
        sc.T,
        sc.g,
        sc.phi_max,
        sc.v_min,
        sc.v_max,
        sc.bank_time_constant,
        sc.speed_time_constant,
        sc.gust_bound,
        sc.robust_separation,
        sc.disk_excess,
    )
    hit = _FLOWN_DISKS.get(key)
    if hit is None:
        if len(_FLOWN_DISKS) >= FLOWN_DISK_CACHE:
            _FLOWN_DISKS.clear()
        hit = _FLOWN_DISKS[key] = _flown_backup_disk(s, side, sc, float(bank), float(speed_ref))
    return hit[0].copy(), hit[1]


FLOWN_DISK_CACHE = 100_000  # disks held by flown_backup_disk's lookup before it starts over
_FLOWN_DISKS: dict = {}


def _flown_backup_disk(s: np.ndarray, side: int, sc, b: float, ref: float):
    """:func:`flown_backup_disk` computed: the backup command rolled out by flown_step."""
    command = np.array([0.0, side * sc.phi_max])
    positions = [s[0:2]]
    for _ in range(MAX_LAG_STEPS):
        if abs(b - command[1]) <= LAG_SETTLED and abs(s[2] - ref) <= LAG_SETTLED:
            break
        s, b, ref = flown_step(s, command, sc, None, b, ref)
        positions.append(s[0:2])
    else:
        raise ValueError(f"the backup's lags did not settle in {MAX_LAG_STEPS} steps")
    centre, rho = model_disk(s, side, sc)
    far = max(float(np.hypot(*(p - np.ravel(centre)))) for p in positions)
    return centre, with_excess(max(rho, far) + 1e-6, sc)


def protocol_disk(state, side: int, scenario, autopilot=None, i: int = 0):
    """The disk the protocol holds UAV ``i`` to from ``state``: :func:`flown_backup_disk`
    with its flown bank and speed reference (``autopilot``, (banks, speed refs)) when the
    lags are flown, else :func:`backup_disk`."""
    if windowed(scenario):
        if autopilot is None:
            c, r = centre_loiter.loiter_disk(state, side, scenario, 0.0)
        else:
            c, r = centre_loiter.loiter_disk(
                state, side, scenario, autopilot[0][i], autopilot[1][i]
            )
        return c, with_excess(r, scenario)
    if autopilot is None or not lagged(scenario):
        return backup_disk(state, side, scenario)
    return flown_backup_disk(state, side, scenario, autopilot[0][i], autopilot[1][i])


def protocol_step(state, control, scenario, autopilot=None, i: int = 0):
    """(next state, the autopilot after it) of UAV ``i`` under ``control``: the exact
    flown_step where the lags are flown (calm air), else uav_step_clipped."""
    sc = scenario
    if autopilot is None or not flies_lags(sc):
        return uav_step_clipped(state, control, sc.T, sc.g, sc.v_min, sc.v_max), autopilot
    nxt, bank, ref = flown_step(state, control, sc, None, autopilot[0][i], autopilot[1][i])
    banks, refs = np.array(autopilot[0], float), np.array(autopilot[1], float)
    banks[i], refs[i] = bank, ref
    return nxt, (banks, refs)


def disks_of(states: np.ndarray, sides, scenario, autopilot=None) -> list:
    """Every UAV's backup disk from its state and side (and autopilot: protocol_disk)."""
    if autopilot is None and flies_lags(scenario):
        autopilot = start_autopilot(states)
    return [
        protocol_disk(s, side, scenario, autopilot, i)
        for i, (s, side) in enumerate(zip(states, sides, strict=True))
    ]


def outside_guarantee(scenario) -> str | None:
    """Why the world flies outside what the separation is proved for (docs/model.md, 11),
    or None inside it: the exact model, a uniform mean wind, the known lags (with the
    lag-aware protocol), and gusts of at most ``wind.gust_bound`` (with its robust margins),
    with the known lags too (the windowed loiter). A world flown on a flight-dynamics model
    (world.dynamics: jsbsim) is outside it: its step is not the kinematic one."""
    sc = scenario
    if sc.min_separation <= 0 or sc.n_uavs < 2:
        return None
    if sc.dynamics != "kinematic":
        if sc.disk_excess > 0 or sc.centre_shift > 0:
            return (
                f"the UAVs fly on {sc.dynamics} (world.dynamics); the separation is kept for "
                f"flights within planner.disk_excess = {sc.disk_excess:g} m and "
                f"planner.centre_shift = {sc.centre_shift:g} m of the protocol's model, "
                "bounds measured, not proved (each run counts its steps_beyond_model)"
            )
        return (
            f"the UAVs fly on {sc.dynamics} (world.dynamics), whose step departs from the "
            "kinematic model the protocol assumes (docs/model.md, 16: the tracking error)"
        )
    lags = sc.bank_time_constant > 0 or sc.speed_time_constant > 0
    gusts = sc.gust_std > 0 or (sc.gust_model == "toward-nearest" and sc.gust_bound > 0)
    if not sc.robust_separation and (lags or gusts):
        return "the calm-air margins (planner.robust_separation: false) in a disturbed world"
    if sc.gust_std > 0 and sc.gust_bound <= 0:
        return "Gaussian gusts (wind.gust_std) with no wind.gust_bound to keep the margins for"
    if sc.gust_std > 0 and sc.gust_model == "gauss-markov":
        return (
            f"kept for gusts up to wind.gust_bound = {sc.gust_bound:g} m/s; the Gaussian "
            f"gusts (std {sc.gust_std:g} m/s per axis) exceed it at times"
        )
    return None


def centre_uncertainty(scenario) -> float:
    """b T + d [m]: how far a gust (b T, under a gust bound) and the world's departure from
    the model (d = ``planner.centre_shift``) may move the disk of the state a control leads
    to."""
    gust = scenario.gust_bound * scenario.T if robust(scenario) else 0.0
    return gust + scenario.centre_shift if scenario.centre_shift > 0 else gust


def margins(states: np.ndarray, sides, scenario, disks=None) -> np.ndarray:
    """(N, N) pairwise margins of the UAVs' committed disks (``disks``; default: from the
    states and sides), diagonal +inf."""
    disks = disks_of(states, sides, scenario) if disks is None else disks
    n = len(disks)
    out = np.full((n, n), np.inf)
    for a in range(n):
        for b in range(a + 1, n):
            out[a, b] = out[b, a] = disk_margin(disks[a], disks[b], scenario.min_separation)
    return out


def certified(states: np.ndarray, sides, scenario, disks=None) -> np.ndarray:
    """(N, N) bool: the pairs whose committed disks are s apart (diagonal True)."""
    return margins(states, sides, scenario, disks) >= -MARGIN_TOL


def initial_sides(states: np.ndarray, scenario) -> np.ndarray:
    """The sides every agent commits to at the start, from the initial states alone (so each
    agent computes the same): the assignment with the most certified pairs, then the largest
    least margin; over all 2^N up to MAX_EXHAUSTIVE_SIDES UAVs, else coordinate ascent from
    all left. Each UAV's disk on each side is computed once, for every assignment."""
    states = np.asarray(states, float)
    n = len(states)
    by_side = {side: disks_of(states, np.full(n, side), scenario) for side in SIDES}

    def score(sides):
        m = margins(states, sides, scenario, [by_side[s][i] for i, s in enumerate(sides)])
        upper = m[np.triu_indices(n, 1)]
        return (int(np.sum(upper >= -MARGIN_TOL)), float(np.min(upper, initial=np.inf)))

    if n <= MAX_EXHAUSTIVE_SIDES:
        best = max(product(SIDES, repeat=n), key=score)
        return np.array(best, int)
    sides = np.ones(n, int)
    improved = True
    while improved:
        improved = False
        for i in range(n):
            flipped = sides.copy()
            flipped[i] = -flipped[i]
            if score(flipped) > score(sides):
                sides, improved = flipped, True
    return sides


def recoverable(states: np.ndarray, scenario) -> bool:
    """Whether the start is in the recoverable set: some sides make every pair certified."""
    states = np.asarray(states, float)
    return bool(np.all(certified(states, initial_sides(states, scenario), scenario)))


@dataclass(frozen=True)
class Proposal:
    """What agent ``agent`` proposes for its own UAV this step (broadcast for free)."""

    agent: int
    control: np.ndarray  # (2,) the control it would fly
    side: int  # its committed side after the step
    backup: bool  # True: the proposal is its backup (keeps its committed disk)
    reason: str | None = None  # why it proposes its backup, if it does


def propose(
    agent: int,
    control: np.ndarray,
    states: np.ndarray,
    sides: np.ndarray,
    scenario,
    backup_reason: str | None = None,
    disks: list | None = None,
    autopilot=None,
    programs=None,
) -> Proposal:
    """Step 1 of the protocol (module docstring) for ``agent``'s planned ``control``: the
    side whose disk at the next state has the larger least margin against the certified
    partners' committed disks (``disks``; default: from the states and sides; the committed
    side on a tie), if that margin is >= b T (0 in calm air); else the backup.
    ``backup_reason`` set: the planner has no plan, propose the backup. ``autopilot``:
    every UAV's (flown bank, speed reference) where the lags are flown (``flies_lags``);
    ``programs``: every UAV's windowed-loiter program (``centre_loiter.loiter_command``)."""
    sc = scenario
    states = np.asarray(states, float)
    disks = disks_of(states, sides, sc, autopilot) if disks is None else disks
    own_side = int(sides[agent])
    own_backup = backup_control(
        own_side, sc, states[agent], disks[agent], *_loiter_memory(autopilot, programs, agent)
    )
    if backup_reason is not None:
        return Proposal(agent, own_backup, own_side, True, backup_reason)
    nxt, after = protocol_step(states[agent], control, sc, autopilot, agent)
    pairs = certified(states, sides, sc, disks)
    partner_disks = [disks[j] for j in range(len(states)) if j != agent and pairs[agent, j]]
    need = centre_uncertainty(sc)
    best_side, best = own_side, -np.inf
    for side in (own_side, -own_side):
        disk = protocol_disk(nxt, side, sc, after, agent)
        least = min((disk_margin(disk, d, sc.min_separation) for d in partner_disks), default=0.0)
        if partner_disks:
            least -= need
        if least > best:
            best_side, best = side, least
    if best >= 0.0:
        return Proposal(agent, np.asarray(control, float), best_side, False)
    return Proposal(
        agent,
        own_backup,
        own_side,
        True,
        f"no certified disk after the plan's control ({-best:.3g} m short)",
    )


def _loiter_memory(autopilot, programs, i: int) -> tuple:
    """(flown bank, windowed-loiter program, speed reference) of UAV ``i``; (0, None, None)
    where there are none."""
    program = None if programs is None else programs[i]
    if autopilot is None:
        return 0.0, program, None
    return float(autopilot[0][i]), program, float(autopilot[1][i])


def next_programs(decisions, states, sides, scenario, disks, autopilot, programs) -> list:
    """Every UAV's windowed-loiter program after the step: advanced by the command it flew
    where it flew its backup (t = 0), None where it flew a control (it commits anew)."""
    out = []
    for i, d in enumerate(decisions):
        if d.blend != 0.0:
            out.append(None)
            continue
        memory = _loiter_memory(autopilot, programs, i)
        out.append(
            centre_loiter.loiter_command(int(sides[i]), scenario, states[i], disks[i], *memory)[1]
        )
    return out


def priority(n_uavs: int, step: int) -> list[int]:
    """The step's priority order of step 2: agent (step mod N) first, then on cyclically."""
    return [(step + i) % n_uavs for i in range(n_uavs)]


BLENDS = (1.0, 0.75, 0.5, 0.25)  # step 2's candidates: backup + t (proposal - backup)


def accepted(
    agent: int,
    proposals: list[Proposal],
    states: np.ndarray,
    sides: np.ndarray,
    scenario,
    step,
    disks: list | None = None,
    autopilot=None,
    programs=None,
) -> tuple[np.ndarray, int, float, str | None]:
    """Step 2 of the protocol for ``agent`` from every agent's broadcast proposal: (control,
    side, t, why). In the step's :func:`priority` order each agent's final disk is settled
    in turn, from the candidates u_t = b + t (u - b) between its proposal u (t = 1) and its
    backup b, for t in BLENDS and either side: the first whose disk is certified against
    the final disk of every certified partner settled before it and the committed disk of
    every one after it; else its backup (t = 0, its committed disk; ``why`` says which
    partner's disk was in the way). ``disks``: the committed disks (default: from the states
    and sides). Under a gust bound a disk reached by a control is known to b T, so a
    candidate needs a margin of b T against a committed disk and 2 b T against another
    reached one. ``autopilot``, ``programs``: as in :func:`propose`. Every agent computes the same
    answers, from the same broadcast data."""
    sc = scenario
    states = np.asarray(states, float)
    committed = disks_of(states, sides, sc, autopilot) if disks is None else disks
    pairs = certified(states, sides, sc, committed)
    final = list(committed)
    known_to = [0.0] * len(states)  # how well each final disk is known: 0 or b T
    need = centre_uncertainty(sc)
    for i in priority(len(states), step):
        prop, own = proposals[i], int(sides[i])
        base = backup_control(
            own, sc, states[i], committed[i], *_loiter_memory(autopilot, programs, i)
        )
        outcome = (base, own, 0.0, prop.reason)
        if not prop.backup:
            partners = [j for j in range(len(states)) if j != i and pairs[i, j]]
            clash = None
            for t in BLENDS:
                control = base + t * (np.asarray(prop.control, float) - base)
                nxt, after = protocol_step(states[i], control, sc, autopilot, i)
                for side in (prop.side, -prop.side):
                    disk = protocol_disk(nxt, side, sc, after, i)
                    clash = next(
                        (
                            j
                            for j in partners
                            if disk_margin(disk, final[j], sc.min_separation) - need - known_to[j]
                            < 0
                        ),
                        None,
                    )
                    if clash is None:
                        final[i], known_to[i] = disk, need
                        outcome = (control, side, t, None)
                        break
                if clash is None:
                    break
            if clash is not None:
                outcome = (base, own, 0.0, f"its new disk conflicts with agent {clash}'s")
        if i == agent:
            return outcome
    raise ValueError(f"agent {agent} is not among the {len(states)} proposals")
