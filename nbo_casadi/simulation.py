"""The receding-horizon simulation (docs/model.md, 8).

    1. every UAV scans: measures every target (truth + noise with R at its own position),
       or with sensing on detects each with Pd and reports false alarms (docs/model.md, 4a);
    2. every agent updates its own tracks with its measurement and the messages that arrived;
    3. every agent plans from its own view (its tracks and the known UAV states);
    4. with a minimum separation, every agent keeps or withdraws its proposal by the
       backup-circle protocol (:mod:`nbo_casadi.backup`);
    5. every agent applies only its own control and sends its own chosen message;
    6. UAVs and targets move to k+1: the UAVs as they fly (:func:`nbo_casadi.kinematics.
       flown_step`: in the wind and gusts of :mod:`nbo_casadi.wind`, with the autopilot's
       lags), the targets by their motion model.

Agents share nothing but messages: each :class:`Agent` owns its tracker, its observations
and its planner memory; the only way tracking data crosses agents is :func:`deliver`. What
every agent knows of every UAV is in :class:`World`: the states and, with a minimum
separation, the committed backup sides and this step's proposals (the free safety
broadcast), and with ``planner.coordination: shared`` or ``planner.neighbours`` K > 0 every
agent's last plan (the same free broadcast, docs/model.md, 9b). A wind-aware planner reads
its view in the air mass of the mean wind (:func:`nbo_casadi.wind.air_view`); the backup
protocol runs in those axes under any mean wind (:func:`protocol_in_air_mass`), whether the
planners know it or not.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import backup, wind
from .budget import CommBudget
from .flight import departures
from .kinematics import flown_step
from .metrics import (
    location_error,
    nearest_uav_distance,
    summarize,
    track_assignment,
    track_metrics,
)
from .network import shortest_path
from .parallel import plan_views
from .policies import AgentView, Decision, Planner, make_planner
from .scenario import Scenario
from .sensor import detection_probability, footprint_points, measure, measurement_covariance
from .targets import cv_model, target_step
from .tracker import JpdaModel, Observation, Tracker

SEPARATION_TOL = 1e-6  # m: a distance this far below min_separation counts as a violation


def min_pair_distance(positions: np.ndarray, after: np.ndarray | None = None) -> float | None:
    """min over UAV pairs a < b of |p_a - p_b| at positions (N, 2), or, given the positions
    ``after`` the step, along the step (each UAV flies straight within it: explicit Euler).
    None for one UAV."""
    positions = np.asarray(positions, float)
    if len(positions) < 2:
        return None
    end = positions if after is None else np.asarray(after, float)
    return float(np.min(departures.pair_tick_distances(np.stack([positions, end], axis=1))))


@dataclass
class Agent:
    """One UAV's onboard state: its tracker, its recent observations, its last plan, and
    its own beta when it keeps a comm budget."""

    index: int
    tracker: Tracker
    observations: deque = field(default_factory=deque)  # own Observations, last L+1 steps
    previous_plan: np.ndarray | None = None
    budget: CommBudget | None = None  # planner.comm_budget: this agent's online beta

    def own_observation(self, step: int) -> Observation:
        for obs in self.observations:
            if obs.step == step:
                return obs
        raise KeyError(f"agent {self.index} has no observation of step {step}")


@dataclass
class World:
    """Ground truth: UAV states and target states, with the UAV position history."""

    uav_states: np.ndarray  # (N, 4)
    target_states: np.ndarray  # (M, 4)
    uav_positions: deque  # (N, 2) arrays of the last L steps before now
    # the committed backup sides (N,), +1 left, -1 right; None with no minimum separation
    backup_sides: np.ndarray | None = None
    # the committed backup disks [(centre, radius)] under a gust bound, in the protocol's
    # axes (protocol_states); None: each is the disk of its UAV's state and side
    backup_disks: list | None = None
    # each UAV's gust velocity (N, 2) [m/s]; None without gusts
    gusts: np.ndarray | None = None
    # the autopilot: flown bank (N,) [rad] and speed reference (N,) [m/s]; None without lags
    banks: np.ndarray | None = None
    speed_refs: np.ndarray | None = None
    # each UAV's flight-dynamics model and autopilot (nbo_casadi.flight.fdm.FlownUAV) with
    # world.dynamics: jsbsim; None: the kinematic world
    flight: list | None = None
    # planner.coordination shared or planner.neighbours K > 0: every agent's last broadcast
    # plan (policies.BroadcastPlan, None where it has none); None in the joint mode
    plans: list | None = None
    # under a gust bound with a bank or speed lag: each UAV's windowed-loiter program (the
    # rest of its window, centre_loiter.loiter_command; None: not loitering), the free
    # broadcast beside its side
    backup_programs: list | None = None


def prior_covariance(scenario: Scenario) -> np.ndarray:
    """diag(position_var, position_var, velocity_var, velocity_var)."""
    s = scenario
    return np.diag([s.prior_position_var] * 2 + [s.prior_velocity_var] * 2)


def scan(
    scenario: Scenario,
    step: int,
    sensor: int,
    uav_state: np.ndarray,
    targets: np.ndarray,
    rng: np.random.Generator,
) -> tuple[Observation, np.ndarray]:
    """Step 1 for one UAV, with what only the world knows: the scan's Observation and the
    origin of each row (its target, -1 a false alarm). Without :attr:`Scenario.sensing`
    every target is measured and labelled, drawing only its noise. With it, target m is
    detected when u < Pd(rho_m) (u uniform, drawn first), then a Poisson(lambda) number of
    false alarms falls uniform over the footprint (docs/model.md, 4a); with clutter the rows
    are shuffled and unlabelled."""
    s = scenario
    uav_xy = np.asarray(uav_state[0:2], float)

    def R(xy):
        return measurement_covariance(xy, uav_xy, s.altitude, s.range_std_frac, s.bearing_std)

    zs, Rs, origin = [], [], []
    for m, chi in enumerate(targets):
        if s.sensing:
            pd = detection_probability(
                chi[0:2], uav_xy, s.detection_probability, s.max_range, s.range_falloff
            )
            if not rng.random() < pd:
                continue
        z = measure(chi, uav_xy, R(chi[0:2]), rng)
        zs.append(z)
        Rs.append(R(z))
        origin.append(m)
    if not s.sensing:
        return Observation(step, sensor, np.array(zs), np.array(Rs), uav_xy.copy()), np.array(
            origin, int
        )
    if s.clutter_rate > 0:
        for z in footprint_points(uav_xy, s.max_range, rng.poisson(s.clutter_rate), rng):
            zs.append(z)
            Rs.append(R(z))
            origin.append(-1)
    z, Rm, origin = np.reshape(zs, (-1, 2)), np.reshape(Rs, (-1, 2, 2)), np.array(origin, int)
    if s.unlabelled:
        order = rng.permutation(len(z))
        z, Rm, origin = z[order], Rm[order], origin[order]
        return Observation(step, sensor, z, Rm, uav_xy.copy(), None, False), origin
    return Observation(step, sensor, z, Rm, uav_xy.copy(), origin.copy()), origin


def agent_view(agent: Agent, step: int, world: World, history: int) -> AgentView:
    """Step 3's input: what ``agent`` may read. Only its own tracker enters here."""
    n_past = len(world.uav_positions)
    uav_hist = np.zeros((history, len(world.uav_states), 2))
    track_hist = np.zeros((history, len(agent.tracker.means), 2))
    for c in range(history):  # column c is step t - L + c
        past = step - history + c
        if past >= 0:
            uav_hist[c] = world.uav_positions[n_past - (step - past)]
            track_hist[c] = agent.tracker.posterior_at(past)[0][:, 0:2]
        else:  # before the run started: never selected (no observation exists), any value
            uav_hist[c] = world.uav_states[:, 0:2]
            track_hist[c] = agent.tracker.means[:, 0:2]
    return AgentView(
        agent.index,
        step,
        world.uav_states.copy(),
        uav_hist,
        agent.tracker.means.copy(),
        agent.tracker.covariances.copy(),
        track_hist,
        agent.previous_plan,
        None if world.backup_sides is None else world.backup_sides.copy(),
        None if agent.budget is None else agent.budget.beta,
        None if world.backup_disks is None else list(world.backup_disks),
        autopilot(world),
        None if world.plans is None else tuple(world.plans),
        None if world.backup_programs is None else tuple(world.backup_programs),
    )


def deliver(
    agents: list[Agent],
    sender: int,
    message: tuple[int, int] | None,
    positions: np.ndarray,
    scenario: Scenario,
) -> tuple[dict | None, Observation | None]:
    """Step 4's message: route the sender's observation to the receiver over the shortest
    path at send time. Returns the log entry and the observation to be fused at k+1."""
    if message is None:
        return None, None
    receiver, obs_step = message
    path, length = shortest_path(positions, scenario.comm_range, sender, receiver)
    entry = {
        "sender": sender,
        "receiver": receiver,
        "observation_step": obs_step,
        "path": path,
        "delivered": path is not None,
        "path_cost": scenario.alpha * length if path is not None else 0.0,
    }
    if path is None:
        return entry, None
    return entry, agents[sender].own_observation(obs_step)


def decision_record(agent: int, d: Decision) -> dict:
    plan = d.plan
    shortfall = plan.separation_shortfall  # the chosen plan's miss [m]; None: off or no plan
    return {
        "agent": agent,
        "status": plan.status,
        "fallback": d.fallback,
        "n_candidates": plan.n_candidates,
        "n_failed": plan.n_failed,
        "iterations": plan.iterations,
        "seconds": plan.seconds,
        "cost": plan.cost if plan.success else None,
        "control": d.control.tolist(),
        "sequence": None
        if plan.sequence is None
        else [None if c is None else list(c) for c in plan.sequence],
        "message": None if d.message is None else list(d.message),
        "planned_min_distance": plan.min_distance,
        "planned_path": None if d.planned_path is None else np.asarray(d.planned_path).tolist(),
        "separation_shortfall": shortfall,
        "separation_violated": shortfall is not None and shortfall > SEPARATION_TOL,
        **({} if d.side is None else {"side": d.side, "blend": d.blend, "backup": d.backup}),
    }


class SimulationError(RuntimeError):
    """A run stopped early; ``partial`` holds every step completed before the failure."""

    def __init__(self, message: str, partial: RunResult):
        super().__init__(message)
        self.partial = partial


@dataclass
class RunResult:
    """One run, as :func:`~nbo_casadi.api.simulate` returns it and ``nbo-solve`` writes it.

    Attributes
    ----------
    scenario
        The scenario as run (resolved).
    seed
        The seed of the run's numpy Generator.
    policy
        The policy's name.
    metrics
        The run's metrics by name (``avg_location_error``, ``avg_comm_cost``,
        ``avg_gospa``, ...), as in ``results.json``.
    steps
        The per-step log, one mapping per step (UAV states, every agent's tracks, every
        message and every decision): a list, or a :class:`~nbo_casadi.results.StepLog`
        streamed to disk.
    wall_time
        The run's wall-clock seconds.
    error
        Why the run stopped early, if it did (else None).
    """

    scenario: Scenario
    seed: int
    policy: str
    metrics: dict
    steps: Sequence[dict]  # a list, or a results.StepLog streamed to disk
    wall_time: float
    error: str | None = None  # why the run stopped early, if it did

    def to_dict(self) -> dict:
        """The ``results.json`` mapping (layout: :mod:`nbo_casadi.results`), wall-clock
        fields in its ``timing`` section."""
        from .results import results_dict

        return results_dict(self)

    def save(self, folder: str | Path) -> Path:
        """Write ``results.json`` into ``folder`` (as ``nbo-solve`` does); returns its path.

        Parameters
        ----------
        folder
            Where ``results.json`` goes (created if missing).

        Returns
        -------
        Path
            The file written.
        """
        from .results import write_results

        return write_results(self, Path(folder) / "results.json")

    @property
    def title(self) -> str:
        """The figures' title (scenario, policy and beta)."""
        return f"{self.scenario.name}: {self.policy}, beta = {self.scenario.beta:g}"

    def plot_trajectories(self, path: str | Path) -> Path:
        """``trajectory.png``: targets and UAV paths (:mod:`nbo_casadi.plots`).

        Parameters
        ----------
        path
            The PNG file to write.

        Returns
        -------
        Path
            The file written.
        """
        from .plots import plot_trajectories

        return plot_trajectories(self.steps, path, title=self.title)

    def plot_report(self, path: str | Path) -> Path:
        """``report.png``: paths with messages, error, covariance and comm per agent.

        Parameters
        ----------
        path
            The PNG file to write.

        Returns
        -------
        Path
            The file written.
        """
        from .plots import plot_report

        sc = self.scenario
        return plot_report(self.steps, path, self.title, sc.min_separation, sc.max_range)

    def animate(self, path: str | Path) -> list[Path]:
        """``trajectory.gif`` (and an mp4 beside it with ffmpeg), one frame per step.

        Parameters
        ----------
        path
            The GIF file to write.

        Returns
        -------
        list of Path
            The files written: the GIF, then the mp4 if ffmpeg made one.
        """
        from .plots import animate

        return animate(self.steps, path, self.title, max_range=self.scenario.max_range)


@dataclass
class RunState:
    """Everything of one run between steps: the world, the agents, messages in flight."""

    scenario: Scenario
    seed: int
    planner: Planner
    rng: np.random.Generator
    F: np.ndarray
    Q: np.ndarray
    world: World
    agents: list[Agent]
    # messages on their way: (arrival step, receiver, observation), fused at arrival
    in_flight: list[tuple[int, int, Observation]] = field(default_factory=list)
    log: list[dict] = field(default_factory=list)  # or a results.StepLog (anything appendable)
    step: int = 0
    dropped: list[dict] = field(default_factory=list)  # this step's messages too old to fuse
    # this step's scans with each row's origin (target, -1 false alarm), with sensing on
    detections: list[dict] | None = None


def jpda_model(s: Scenario) -> JpdaModel | None:
    """The sensor model JPDA associates with (``tracker.association: jpda`` and clutter on):
    Pd as the world's, lambda_c = lambda / (pi R_max^2) the density of the clutter uniform
    over the footprint; None: GNN."""
    if s.association != "jpda" or s.clutter_rate == 0:
        return None
    density = s.clutter_rate / (np.pi * s.max_range**2)
    return JpdaModel(s.detection_probability, s.max_range, s.range_falloff, density)


def start(
    scenario: Scenario,
    seed: int | None = None,
    policy: str | None = None,
    planner: Planner | None = None,
    log=None,
) -> RunState:
    """A run at step 0: truth, a common prior drawn from N(truth, P0), no message on its way.
    Each tracker keeps L + 2 + d steps: an observation sent at its latest, L steps old,
    arrives d + 1 steps after sending and is still fused exactly."""
    s = scenario
    seed = s.seed if seed is None else seed
    rng = np.random.default_rng(seed)
    planner = planner or make_planner(s, policy)
    F, Q = cv_model(s.T, s.q_tilde)
    P0 = prior_covariance(s)
    truth = np.array(s.target_states, float)
    prior_mean = np.array([rng.multivariate_normal(chi, P0) for chi in truth])
    world = World(np.array(s.uav_states, float), truth, deque(maxlen=max(s.history, 1)))
    if s.min_separation > 0 and s.n_uavs > 1:
        world.backup_sides = backup.initial_sides(world.uav_states, s)
        if backup.robust(s) or backup.lagged(s):  # committed disks, kept while in backup
            world.backup_disks = backup.disks_of(world.uav_states, world.backup_sides, s)
        if backup.windowed(s):
            world.backup_programs = [None] * s.n_uavs
    if s.gust_std > 0:  # drawn only then: without gusts the run's draws are as before
        world.gusts = wind.gust_start(s.n_uavs, s.gust_std, rng)
    if s.bank_time_constant > 0 or s.speed_time_constant > 0:  # wings level, holding V0
        world.banks = np.zeros(s.n_uavs)
        world.speed_refs = world.uav_states[:, 2].copy()
    if s.dynamics == "jsbsim":
        world.flight = flight_start(s, world)
    if s.broadcasts_plans:  # nobody has broadcast a plan yet
        world.plans = [None] * s.n_uavs
    agents = [
        Agent(
            i,
            Tracker(
                prior_mean,
                np.repeat(P0[None], s.n_targets, 0),
                F,
                Q,
                window=s.history + 2 + s.delay_steps,
                gate_probability=s.gate_probability,
                jpda=jpda_model(s),
            ),
            deque(maxlen=s.history + 1),
            budget=CommBudget.start(s),
        )
        for i in range(s.n_uavs)
    ]
    state = RunState(s, seed, planner, rng, F, Q, world, agents)
    if log is not None:
        state.log = log
    return state


def flight_start(scenario: Scenario, world: World) -> list:
    """Every UAV's FDM (:class:`nbo_casadi.flight.fdm.FlownUAV`), trimmed level at its start
    state and ``uav.altitude`` in the start's drift (:func:`drift`)."""
    from .flight.fdm import FlownUAV

    drifts = drift(scenario, world)
    return [
        FlownUAV(
            s, scenario.altitude, scenario.aircraft, (0.0, 0.0) if drifts is None else drifts[i]
        )
        for i, s in enumerate(world.uav_states)
    ]


def sense_and_track(state: RunState) -> list[Observation]:
    """Steps 1-2: every UAV measures; every agent fuses its own observation and the messages
    that arrive now (an observation older than its tracker's window is dropped, and
    logged in the step's ``dropped_messages``; with the window of :func:`start` none is)."""
    s, world, k = state.scenario, state.world, state.step
    scans = [
        scan(s, k, a.index, world.uav_states[a.index], world.target_states, state.rng)
        for a in state.agents
    ]
    observations = [obs for obs, _ in scans]
    if s.sensing:  # the world's record of each scan, for the log and the figures
        state.detections = [
            {"z": obs.z.tolist(), "origin": origin.tolist()} for obs, origin in scans
        ]
    arriving = [m for m in state.in_flight if m[0] == k]
    state.in_flight = [m for m in state.in_flight if m[0] != k]
    state.dropped = []
    for a in state.agents:
        a.observations.append(observations[a.index])
        if state.planner.fuse_all:
            fused = observations
        else:
            fused = [observations[a.index]]
            for _, receiver, obs in arriving:
                if receiver != a.index:
                    continue
                if obs.step < k - a.tracker.window + 1:
                    state.dropped.append(
                        {
                            "sender": obs.sensor,
                            "receiver": receiver,
                            "observation_step": obs.step,
                            "why": f"older than the tracker's {a.tracker.window}-step window",
                        }
                    )
                    continue
                fused.append(obs)
        a.tracker.advance(k, fused)
    return observations


def in_air_mass(scenario: Scenario) -> bool:
    """Whether the planners work in the air mass of the mean wind (they know it)."""
    return scenario.wind_aware and any(scenario.wind)


def protocol_in_air_mass(scenario: Scenario) -> bool:
    """Whether the backup protocol works in the air mass: under any mean wind, whether or
    not the planners know it, since a committed disk drifts with the air."""
    return any(scenario.wind)


def autopilot(world: World) -> tuple[np.ndarray, np.ndarray] | None:
    """Every UAV's (flown bank, speed reference), the free broadcast beside the states;
    None without lags."""
    if world.banks is None:
        return None
    return world.banks.copy(), world.speed_refs.copy()


def protocol_states(scenario: Scenario, states: np.ndarray, step: int) -> np.ndarray:
    """The UAV states at ``step`` in the axes the protocol works in: the air mass of the mean
    wind (:func:`protocol_in_air_mass`), else the ground."""
    if not protocol_in_air_mass(scenario):
        return states
    out = np.array(states, float)
    out[:, 0:2] -= wind.air_offset(scenario.wind, step, scenario.T)
    return out


def views(state: RunState) -> list[AgentView]:
    """Step 3's inputs: each agent's own view (built from its own tracker only), in the air
    mass when the planner knows the mean wind."""
    s = state.scenario
    out = [agent_view(a, state.step, state.world, s.history) for a in state.agents]
    if in_air_mass(s):
        out = [wind.air_view(v, s.wind, s.T) for v in out]
    elif protocol_in_air_mass(s) and state.world.backup_disks is not None:
        # a planner that does not know the wind proposes in ground axes: the committed
        # disks (air mass) where they are now
        disks = wind.ground_disks(state.world.backup_disks, s.wind, state.step, s.T)
        out = [dataclasses.replace(v, backup_disks=disks) for v in out]
    return out


def drift(scenario: Scenario, world: World) -> np.ndarray | None:
    """(N, 2) ground drift of each UAV over the step: mean wind plus its gust (None: calm)."""
    if scenario.gust_model == "toward-nearest" and scenario.gust_bound > 0:
        gusts = wind.toward_nearest(world.uav_states[:, 0:2], scenario.gust_bound)
        return np.asarray(scenario.wind, float) + gusts
    if world.gusts is not None:
        return np.asarray(scenario.wind, float) + world.gusts
    if any(scenario.wind):
        return np.tile(np.asarray(scenario.wind, float), (len(world.uav_states), 1))
    return None


def fly(
    scenario: Scenario, world: World, controls: list[np.ndarray], drifts: np.ndarray | None
) -> np.ndarray:
    """Step 6 for the UAVs: every UAV's next state as it flies its command with its ground
    ``drifts`` (:func:`drift`), and the autopilot's flown banks and speed references (in
    place). With world.dynamics: jsbsim each UAV's FDM flies the step under its autopilot
    (:meth:`nbo_casadi.flight.fdm.FlownUAV.fly`), the drift its wind; the flown bank and the
    autopilot's speed reference are then the FDM's."""
    lags = world.banks is not None
    if world.flight is not None:
        out = []
        for i, (uav, control) in enumerate(zip(world.flight, controls, strict=True)):
            d = None if drifts is None else drifts[i]
            out.append(uav.fly(control, scenario.T, scenario.v_min, scenario.v_max, d))
            if lags:
                world.banks[i], world.speed_refs[i] = uav.bank(), uav.speed_ref
        return np.array(out)
    out = []
    for i, control in enumerate(controls):
        nxt, bank, ref = flown_step(
            world.uav_states[i],
            control,
            scenario,
            None if drifts is None else drifts[i],
            world.banks[i] if lags else 0.0,
            world.speed_refs[i] if lags else None,
        )
        if lags:
            world.banks[i], world.speed_refs[i] = bank, ref
        out.append(nxt)
    return np.array(out)


def protocol_paths(scenario: Scenario, step: int, paths: np.ndarray) -> np.ndarray:
    """The flown UAVs' tick positions of ``step`` (N, n + 1, 2) in the protocol's axes: the
    air mass of the mean wind (:func:`protocol_in_air_mass`, at each tick's time), else the
    ground."""
    pts = np.asarray(paths, float)
    if not protocol_in_air_mass(scenario):
        return pts
    ticks = np.arange(pts.shape[1]) / (pts.shape[1] - 1)
    return pts - np.asarray(scenario.wind, float) * ((step + ticks[:, None]) * scenario.T)


def act(state: RunState, decisions: list[Decision]) -> dict:
    """Steps 4-6: settle the proposals (:func:`settle`), apply own controls, send own
    messages, log the step, move the world."""
    settle(state, decisions)
    s, world, agents, k = state.scenario, state.world, state.agents, state.step
    programs = None
    if world.backup_programs is not None:  # from the step's states, before they fly
        programs = backup.next_programs(
            decisions,
            protocol_states(s, world.uav_states, k),
            world.backup_sides,
            s,
            world.backup_disks,
            autopilot(world),
            world.backup_programs,
        )
    positions = world.uav_states[:, 0:2].copy()
    means = np.array([a.tracker.means for a in agents])  # (A, M, 4) every agent's estimates
    messages, budgets = [], []
    for a, d in zip(agents, decisions, strict=True):
        a.previous_plan = d.memory
        entry, obs = deliver(agents, a.index, d.message, positions, s)
        if entry is not None:
            messages.append(entry)
        if a.budget is not None:  # the agent's own cost this step moves its own beta
            planned_with, allowance = a.budget.beta, a.budget.allowance
            a.budget.update(0.0 if entry is None else entry["path_cost"])
            budgets.append(
                {
                    "agent": a.index,
                    "beta": planned_with,
                    "allowance": allowance,
                    "mean_comm_cost": a.budget.mean_cost,
                    "next_beta": a.budget.beta,
                }
            )
        if obs is None:
            continue
        if s.loss_probability > 0:  # drawn only then: without loss the run's draws are as before
            entry["lost"] = bool(state.rng.random() < s.loss_probability)
            if entry["lost"]:  # sent and paid for, never received
                entry["delivered"] = False
                continue
        arrival = k + 1 + s.delay_steps
        if s.delay_steps:
            entry["arrival_step"] = arrival
        state.in_flight.append((arrival, entry["receiver"], obs))
    record = {
        "step": k,
        "uavs": world.uav_states.tolist(),
        "targets": world.target_states.tolist(),
        "tracks": [
            {
                "means": a.tracker.means.tolist(),
                "cov_traces": [float(np.trace(P)) for P in a.tracker.covariances],
                "position_covs": [P[0:2, 0:2].tolist() for P in a.tracker.covariances],
            }
            for a in agents
        ],
        "messages": messages,
        **({"dropped_messages": state.dropped} if state.dropped else {}),
        **(
            {}
            if state.detections is None
            else {
                "detections": state.detections,
                "track_assignment": [track_assignment(world.target_states, m) for m in means],
            }
        ),
        **({"comm_budget": budgets} if budgets else {}),
        "decisions": [decision_record(a.index, d) for a, d in zip(agents, decisions, strict=True)],
        "location_error": location_error(world.target_states, means),
        "comm_cost": float(sum(m["path_cost"] for m in messages)),
        **dict(
            zip(
                ("gospa", "ospa", "position_cov_trace"),
                track_metrics(
                    world.target_states,
                    means,
                    np.array([a.tracker.covariances for a in agents]),
                    s.ospa_order,
                    s.ospa_cutoff,
                ),
                strict=True,
            )
        ),
        "target_uav_distance": nearest_uav_distance(world.target_states, world.uav_states),
        "min_uav_distance": min_pair_distance(positions),
    }
    drifts = drift(s, world)
    if drifts is not None and (world.gusts is not None or s.gust_model == "toward-nearest"):
        record["gusts"] = (drifts - np.asarray(s.wind, float)).tolist()
    if world.banks is not None:  # flown at k, before this step's command
        record["flown_banks"] = world.banks.tolist()
        record["speed_refs"] = world.speed_refs.tolist()
    monitored = world.flight is not None and world.backup_sides is not None
    if monitored:  # the protocol's committed disks at k and its predictions for the controls
        here, pilot = protocol_states(s, world.uav_states, k), autopilot(world)
        committed = world.backup_disks or backup.disks_of(here, world.backup_sides, s, pilot)
        predicted = [
            None
            if d.blend == 0.0
            else departures.predicted_disk(here[i], d.control, d.side, s, pilot, i)
            for i, d in enumerate(decisions)
        ]
    next_states = fly(s, world, [d.control for d in decisions], drifts)
    # the least distance during the step to k+1 (the flown world's along its FDM ticks); a
    # step closer than the separation, at k or on the way, is marked (never silent)
    flown_paths = None if world.flight is None else np.array([uav.path for uav in world.flight])
    if flown_paths is not None:  # and each pair's, which the straight lines cannot give
        pairs = departures.pair_tick_distances(flown_paths)
        record["pair_distances_to_next"] = pairs.tolist()
        along = float(np.min(pairs)) if len(pairs) else None
    else:
        along = min_pair_distance(positions, next_states[:, 0:2])
    record["min_uav_distance_to_next"] = along
    record["separation_violated"] = bool(
        s.min_separation > 0 and along is not None and along < s.min_separation - SEPARATION_TOL
    )
    if world.backup_sides is not None:
        record["backup_sides"] = world.backup_sides.tolist()
        record["uncertified_pairs"] = uncertified_pairs(
            world.uav_states, world.backup_sides, s, world.backup_disks
        )
        world.backup_sides = np.array([d.side for d in decisions], int)
        if world.backup_disks is not None:  # a backup keeps its disk; a control's is new
            reached = protocol_states(s, next_states, k + 1)
            pilot = autopilot(world)  # as flown into k + 1 (fly has moved it)
            world.backup_disks = [
                disk if d.blend == 0.0 else backup.protocol_disk(reached[i], d.side, s, pilot, i)
                for i, (disk, d) in enumerate(zip(world.backup_disks, decisions, strict=True))
            ]
            record["backup_disks"] = [[*np.ravel(c).tolist(), r] for c, r in world.backup_disks]
        if programs is not None:
            world.backup_programs = programs
        if monitored:
            reached = world.backup_disks or backup.disks_of(
                protocol_states(s, next_states, k + 1), world.backup_sides, s, autopilot(world)
            )
            paths = protocol_paths(s, k, flown_paths)
            excess, shift = departures.departures(s, paths, committed, predicted, reached)
            record["flown_excess"], record["flown_shift"] = excess, shift
            record["beyond_model"] = departures.beyond(s, excess, shift)
    if world.plans is not None:  # broadcast beside the proposals, read at the next step
        world.plans = [d.broadcast for d in decisions]
    state.log.append(record)
    world.uav_positions.append(positions)
    world.uav_states = next_states
    world.target_states = np.array(
        [target_step(chi, state.F, state.Q, state.rng) for chi in world.target_states]
    )
    if world.gusts is not None:
        world.gusts = wind.gust_step(world.gusts, s.gust_std, s.gust_time, s.T, state.rng)
    state.step += 1
    return record


def uncertified_pairs(
    states: np.ndarray, sides: np.ndarray, scenario: Scenario, disks: list | None = None
) -> list:
    """The UAV pairs [a, b] whose committed backup disks are not s apart (outside the
    guarantee: a start outside the recoverable set, until its planners part them)."""
    ok = backup.certified(states, sides, scenario, disks)
    a, b = np.triu_indices(len(states), 1)
    return [[int(i), int(j)] for i, j in zip(a, b, strict=True) if not ok[i, j]]


def settle(state: RunState, decisions: list[Decision]) -> None:
    """Step 4: with a minimum separation, each agent keeps its proposal or flies its backup
    by the protocol's rule (:func:`nbo_casadi.backup.accepted`), computed by each agent from
    the broadcast proposals alone (in place)."""
    world, s = state.world, state.scenario
    if world.backup_sides is None:
        return
    proposals = [
        backup.Proposal(i, d.control, d.side, d.backup is not None, d.backup)
        for i, d in enumerate(decisions)
    ]
    states = protocol_states(s, world.uav_states, state.step)
    for i, d in enumerate(decisions):
        control, side, t, why = backup.accepted(
            i,
            proposals,
            states,
            world.backup_sides,
            s,
            state.step,
            world.backup_disks,
            autopilot(world),
            world.backup_programs,
        )
        d.control, d.side, d.blend, d.backup = control, side, t, why


def plan_all(state: RunState) -> list[Decision]:
    """Step 3: every agent plans from its own view (in processes with NBO_WORKERS > 1), in
    the rounds of ``planner.plan_rounds`` (:func:`plan_in_rounds`). A plan made in the air
    mass is logged in ground axes (its node j at step k + 1 + j)."""
    s = state.scenario
    decisions = plan_in_rounds(state, views(state))
    if in_air_mass(s):
        for d in decisions:
            if d.planned_path is not None:
                nodes = np.arange(1, len(d.planned_path) + 1)[:, None]
                d.planned_path = d.planned_path + np.asarray(s.wind) * (state.step + nodes) * s.T
    return decisions


def plan_in_rounds(state: RunState, first: list[AgentView]) -> list[Decision]:
    """Every agent's decision from its view ``first`` (docs/model.md, 9b, "Rounds"):

    - ``one``: each plans against the plans broadcast at the step before;
    - ``two``: then each plans again against the plans of that first round (a UAV whose
      first solve failed keeps its plan of the step before); the second round's decision
      is flown and its time is both rounds';
    - ``sequential``: in the step's priority order (agent k mod N first), each plans against
      the plans made before it in this step and the older plans of the rest.

    A plan broadcast in this step is read unshifted (its step is this one)."""
    s = state.scenario
    if s.plan_rounds == "one" or state.planner.name != "nbo" or not s.broadcasts_plans:
        return plan_views(state.planner, first, s)
    plans = list(first[0].plans)
    if s.plan_rounds == "two":
        earlier = plan_views(state.planner, first, s)
        plans = [d.broadcast or p for d, p in zip(earlier, plans, strict=True)]
        again = [dataclasses.replace(v, plans=tuple(plans)) for v in first]
        decisions = plan_views(state.planner, again, s)
        for d, e in zip(decisions, earlier, strict=True):
            d.plan.seconds += e.plan.seconds
        return decisions
    decisions: list[Decision | None] = [None] * len(first)
    for i in backup.priority(len(first), state.step):
        d = state.planner.plan(dataclasses.replace(first[i], plans=tuple(plans)))
        plans[i] = d.broadcast or plans[i]
        decisions[i] = d
    return decisions


def advance(state: RunState) -> dict:
    """One full simulation step k (docs/model.md, 8); returns its log record."""
    sense_and_track(state)
    return act(state, plan_all(state))


def run(
    scenario: Scenario,
    seed: int | None = None,
    policy: str | None = None,
    progress: Callable | None = None,
    planner: Planner | None = None,
    log=None,
) -> RunResult:
    """Simulate ``scenario`` for ``scenario.steps`` steps with one numpy Generator from seed.

    ``progress`` (e.g. a tqdm-style wrapper) is applied to the step range if given. ``log``
    receives the per-step records: a list in memory by default, or a
    :class:`~nbo_casadi.results.StepLog` that streams them to disk (memory stays flat over
    long runs; the result's ``steps`` is then that log). A failure mid-run raises
    :class:`SimulationError` carrying every completed step.
    """
    t0 = time.perf_counter()
    state = start(scenario, seed, policy, planner, log)

    def result(error: str | None = None) -> RunResult:
        return RunResult(
            scenario,
            state.seed,
            state.planner.name,
            summarize(state.log),
            state.log,
            time.perf_counter() - t0,
            error,
        )

    steps = range(scenario.steps)
    try:
        for _ in steps if progress is None else progress(steps):
            advance(state)
    except Exception as exc:
        partial = result(f"{type(exc).__name__}: {exc}")
        raise SimulationError(f"run stopped at step {state.step}: {exc}", partial) from exc
    return result()
