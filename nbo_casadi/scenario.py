"""Scenario files: every model parameter the paper does not fix, named, with units, validated.

A scenario is a YAML mapping of sections (see ``scenarios/two_uav.yaml``). Each key is
declared once, as a field of :class:`Scenario` made by :func:`key`: its place in the file, its
type, default, bounds, meaning and whether it shapes the NLP. From those declarations come the
validation, the resolved dataclass, the model key of an NLP build (:meth:`Scenario.model_key`)
and the documented table of keys (:func:`keys_markdown`, ``docs/scenario_keys.md``).
Loading checks every key; any problem raises :class:`ScenarioError` whose message names the
file and the key. :func:`load_scenario` returns a frozen :class:`Scenario`.

Bounds. Every number must be finite and lie within its key's bounds, the sane magnitudes
of the model, e.g. coordinates ``|x|, |y| <= 1e6`` m, speeds ``<= 1e3`` m/s, ``comm_range <=
1e7`` m, variances in ``[1e-6, 1e12]``, noise standard deviations ``>= 1e-6``. Values beyond
them are physically meaningless for this model and only reach numerical overflow or singular
covariances. Initial speeds must lie in ``[Vmin, Vmax]`` and ``Vmin < Vmax``.

Size caps, checked before anything is built (:func:`problem_size`):

- ``search: exhaustive`` (policy ``nbo``) solves ``(1 + (N-1)(L+1))^H`` NLPs per decision;
  more than :data:`MAX_EXHAUSTIVE_CANDIDATES` (1e6: the list of sequences alone takes 0.1-
  0.2 GB, and at ~10 ms per NLP one decision takes ~3 h) is refused;
- the NLP's build memory is estimated from fits of measured builds (2x2 to 32x1 UAVs x
  targets, H up to 300): ``nested`` ~0.1 MB x N M (N+1) H^2 (its exact Hessian is dense in
  every planned position), ``lifted`` ~0.45 MB x N M H (covariance updates) + 0.03 MB x
  N(N-1)/2 H (relay links). Above :data:`MAX_NLP_BYTES` (2 GiB) the scenario is refused:
  a ``nbo`` planner holds two NLPs (world and agent frame) in each process, and a study
  runs one process per core. A ``greedy`` plan, and an ``nbo`` plan with
  ``planner.coordination: shared``, plans one UAV and is sized as N = 1; one with
  ``planner.neighbours: K`` plans K + 1 and is sized so.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml


class ScenarioError(ValueError):
    """A scenario file or override is malformed; the message names the file and the key."""


@dataclass(frozen=True)
class Key:
    """One scenario key as the file has it: ``path`` (dotted: ``section.name``), its type,
    its default in the file's units, its meaning (``doc``, with the unit) and its bounds:
    ``bounds = (lo, hi)`` with ``open`` naming the strict ends ("lo", "hi", "both"), or
    ``choices``. ``model``: the value shapes the NLP build (it is in the model key).
    ``to_field``: the conversion from the file's units to the field's (degrees to radians).
    A ``tuple`` key is a plane vector ``[x, y]``, each component within the bounds."""

    path: str
    type: type
    default: Any
    doc: str
    bounds: tuple[float, float] | None = None
    open: str = ""
    choices: tuple[str, ...] | None = None
    model: bool = False
    to_field: Callable[[Any], Any] | None = None

    @property
    def section(self) -> str:
        return self.path.rpartition(".")[0]

    def bounds_text(self) -> str:
        """The admissible values as the docs and error messages state them."""
        if self.choices is not None:
            return " | ".join(self.choices)
        if self.bounds is None:
            return ""
        lo, hi = (_number(b) for b in self.bounds)
        if self.bounds[1] == math.inf:
            return f"> {lo}" if self.open in ("lo", "both") else f">= {lo}"
        left = "(" if self.open in ("lo", "both") else "["
        right = ")" if self.open in ("hi", "both") else "]"
        return f"{left}{lo}, {hi}{right}"

    def check(self, value: Any) -> str | None:
        """Why ``value`` (already of :attr:`type`) is refused, or None."""
        if self.choices is not None:
            return None if value in self.choices else f"must be one of {', '.join(self.choices)}"
        if self.bounds is None:
            return None
        if self.type is tuple:
            return next(filter(None, (self.check_number(v) for v in value)), None)
        return self.check_number(value)

    def check_number(self, value: float) -> str | None:
        lo, hi = self.bounds
        ok_lo = value > lo if self.open in ("lo", "both") else value >= lo
        ok_hi = value < hi if self.open in ("hi", "both") else value <= hi
        if ok_lo and ok_hi:
            return None
        text = self.bounds_text()
        return f"must be {text}" if hi == math.inf else f"must be in {text}"


def _number(value: float) -> str:
    """A bound as the docs write it: integers in full up to 1e6, 2^64 - 1 by name."""
    if value == 2**64 - 1:
        return "2^64 - 1"
    if float(value).is_integer() and abs(value) <= 1e6:
        return str(int(value))
    return f"{value:g}"


def key(path: str, type_: type, default: Any, doc: str, **spec: Any) -> Any:
    """A :class:`Scenario` field declared by its scenario key (:class:`Key`'s arguments)."""
    k = Key(path, type_, default, doc, **spec)
    value = k.to_field(default) if k.to_field else default
    return field(default=value, metadata={"key": k})


#: the policy names, the choices of the ``policy`` key (nbo_casadi.policies.PLANNERS)
POLICIES = ("nbo", "greedy", "fixed", "centralized")
SEARCHES = ("exhaustive", "fast")  # nbo_casadi.search.SEARCHES
ECTG_MODES = ("none", "own", "team")  # nbo_casadi.cost_to_go
ASSOCIATIONS = ("gnn", "jpda")  # nbo_casadi.tracker: gnn_associate | jpda_fuse
COORDINATIONS = ("joint", "shared")  # nbo_casadi.policies: what an nbo or fixed agent plans
PLAN_ROUNDS = ("one", "two", "sequential")  # nbo_casadi.simulation: how broadcast plans meet
GUST_MODELS = ("gauss-markov", "toward-nearest")  # nbo_casadi.wind
DYNAMICS = ("kinematic", "jsbsim")  # nbo_casadi.simulation.fly
AIRCRAFT = ("aerosonde",)  # nbo_casadi.flight.fdm.AIRCRAFT
LIFTED_FROM_SENSOR_PAIRS = 12  # solver.formulation auto: N M from which the NLP is lifted
# network.delay_steps up to which late observations are fused exactly (the tracker's buffer
# holds L + 2 + d steps)
MAX_DELAY_STEPS = 10
COORDINATE_MAX = 1e6  # m: |x|, |y| of UAVs and targets
SPEED_MAX = 1e3  # m/s: |vx|, |vy| of targets (UAV speeds: uav.speed_min/max)
MAX_EXHAUSTIVE_CANDIDATES = 1_000_000
MAX_NLP_BYTES = 2 * 1024**3


@dataclass(frozen=True)
class Scenario:
    """A resolved, validated scenario (SI units, angles in radians). Every field but the
    UAV and target states is one scenario key (:func:`key`); the field names are the model's
    symbols (``T``, ``q_tilde``), the keys the file's words (``time_step``)."""

    name: str = key("name", str, "scenario", "label used in outputs")
    description: str = key("description", str, "", "free text")
    seed: int = key("seed", int, 0, "seed of the run's numpy Generator", bounds=(0, 2**64 - 1))
    steps: int = key("steps", int, 40, "simulation steps", bounds=(1, 1_000_000))
    T: float = key("time_step", float, 1.0, "T [s]: step length", bounds=(1e-3, 100.0), model=True)
    g: float = key("gravity", float, 9.81, "g [m/s^2]", bounds=(0.0, 100.0), open="lo", model=True)
    policy: str = key("policy", str, "nbo", "planner", choices=POLICIES)
    declared_n_uavs: int = key(
        "n_uavs", int, 0, "optional count; must equal len(uavs) when given (> 0)",
        bounds=(0, math.inf),
    )  # fmt: skip
    declared_n_targets: int = key(
        "n_targets", int, 0, "optional count; must equal len(targets) when given (> 0)",
        bounds=(0, math.inf),
    )  # fmt: skip
    horizon: int = key(
        "planner.horizon", int, 6, "H [steps]: plan length (and the size caps)", bounds=(1, 1000)
    )
    history: int = key(
        "planner.history", int, 1, "L [steps]: how far back an observation may be sent",
        bounds=(0, 1000),
    )  # fmt: skip
    beta: float = key("planner.beta", float, 1.0, "beta: weight of comm cost", bounds=(0.0, 1e9))
    search: str = key("planner.search", str, "fast", "comm-sequence search", choices=SEARCHES)
    max_solves: int = key(
        "planner.max_solves", int, 2, "NLPs the fast search solves per decision at most",
        bounds=(1, 1000),
    )  # fmt: skip
    coordination: str = key(
        "planner.coordination", str, "joint",
        "what an nbo or fixed agent plans: joint (every UAV's controls), shared (its own, "
        "against the others' broadcast plans)",
        choices=COORDINATIONS, model=True,
    )  # fmt: skip
    neighbours: int = key(
        "planner.neighbours", int, 0,
        "K: with coordination joint, an nbo agent plans its own UAV jointly with its K nearest "
        "(current distance, ties to the lower index) and the others from their broadcast plans; "
        "0 every UAV jointly; K < N (docs/model.md, 9b)",
        bounds=(0, math.inf), model=True,
    )  # fmt: skip
    plan_rounds: str = key(
        "planner.plan_rounds", str, "one",
        "with broadcast plans: one (every agent plans against the plans of the step before), "
        "two (then each plans again against the first round's), sequential (in the priority "
        "order, each against the plans made before it this step) (docs/model.md, 9b)",
        choices=PLAN_ROUNDS,
    )  # fmt: skip
    ectg: str = key(
        "planner.ectg", str, "team",
        "cost-to-go after the horizon: team (every UAV's travel), own (booked sensors), none",
        choices=ECTG_MODES, model=True,
    )  # fmt: skip
    ectg_weight: float = key(
        "planner.ectg_weight", float, 0.1,
        "w: weight of the cost-to-go term (0.1: docs/reproduction.md)",
        bounds=(0.0, 1e6), model=True,
    )  # fmt: skip
    delay_aware: bool = key(
        "planner.delay_aware", bool, True,
        "book a message at its arrival step, (1 - p) of it (false: next step, all of it)",
    )  # fmt: skip
    wind_aware: bool = key(
        "planner.wind_aware", bool, True,
        "plan in the air mass of the mean wind (false: as if the air were calm)",
    )  # fmt: skip
    sensing_aware: bool = key(
        "planner.sensing_aware", bool, True,
        "book each update at its expected detection probability Pd at the planned geometry, "
        "with clutter the PDA information reduction q2 (false: as if every target were "
        "always detected)",
        model=True,
    )  # fmt: skip
    robust_separation: bool = key(
        "planner.robust_separation", bool, True,
        "keep the separation for gusts up to wind.gust_bound, or for the autopilot's lags "
        "(false: the calm, lag-free backups and margins, to measure what the robust ones buy)",
        model=True,
    )  # fmt: skip
    disk_excess: float = key(
        "planner.disk_excess", float, 0.0,
        "e [m]: how far outside its model's backup disk a UAV's flight may go (the flown "
        "aircraft's, measured by tools/flight_tracking_error.py): every disk is e wider",
        bounds=(0.0, 200.0), model=True,
    )  # fmt: skip
    centre_shift: float = key(
        "planner.centre_shift", float, 0.0,
        "d [m]: how far the disk of the state a control reaches may lie from the model's "
        "(centre distance plus radius growth; measured like planner.disk_excess): proposals "
        "keep d more margin",
        bounds=(0.0, 200.0), model=True,
    )  # fmt: skip
    comm_budget: float = key(
        "planner.comm_budget", float, 0.0,
        "C: each agent's mean comm cost per step over the run, met by adapting its beta "
        "(0 = off: fixed beta)",
        bounds=(0.0, 1e9),
    )  # fmt: skip
    budget_gain: float = key(
        "planner.budget_gain", float, 0.5,
        "eta: the budget's dual step in log beta per overspend of the step's allowance "
        "(relative to C)",
        bounds=(0.0, 10.0), open="lo",
    )  # fmt: skip
    budget_beta_min: float = key(
        "planner.budget_beta_min", float, 0.01, "least beta the budget may set",
        bounds=(0.0, 1e9), open="lo",
    )  # fmt: skip
    budget_beta_max: float = key(
        "planner.budget_beta_max", float, 1.0e4,
        "largest beta the budget may set, >= budget_beta_min", bounds=(0.0, 1e9), open="lo",
    )  # fmt: skip
    v_min: float = key("uav.speed_min", float, 10.0, "Vmin [m/s]", bounds=(0.1, 1e3), model=True)
    v_max: float = key(
        "uav.speed_max", float, 30.0, "Vmax [m/s], > Vmin", bounds=(0.1, 1e3), model=True
    )
    f_max: float = key(
        "uav.accel_max", float, 3.0, "f_max [m/s^2]", bounds=(0.0, 1e3), open="lo", model=True
    )
    phi_max: float = key(
        "uav.bank_max_deg", float, 45.0, "phi_max [deg] (the field: radians)",
        bounds=(0.0, 90.0), open="both", model=True, to_field=math.radians,
    )  # fmt: skip
    altitude: float = key(
        "uav.altitude", float, 100.0, "h [m]: keeps the slant range > 0",
        bounds=(0.0, 1e5), open="lo", model=True,
    )  # fmt: skip
    min_separation: float = key(
        "uav.min_separation", float, 0.0, "s [m]: least UAV distance (0 = off)",
        bounds=(0.0, 1e4), model=True,
    )  # fmt: skip
    bank_time_constant: float = key(
        "uav.bank_time_constant", float, 0.0,
        "tau_phi [s]: first-order lag of the flown bank behind the commanded (0 = none)",
        bounds=(0.0, 10.0),
    )  # fmt: skip
    speed_time_constant: float = key(
        "uav.speed_time_constant", float, 0.0,
        "tau_V [s]: first-order lag of the flown airspeed behind the commanded (0 = none)",
        bounds=(0.0, 100.0),
    )  # fmt: skip
    ospa_order: float = key(
        "metrics.ospa_order", float, 2.0, "p of GOSPA and OSPA", bounds=(1.0, 100.0)
    )
    ospa_cutoff: float = key(
        "metrics.ospa_cutoff", float, 100.0, "c [m] of GOSPA and OSPA",
        bounds=(0.0, 1e6), open="lo",
    )  # fmt: skip
    range_std_frac: float = key(
        "sensor.range_std_frac", float, 0.10, "sigma_r / r", bounds=(1e-6, 10.0), model=True
    )
    bearing_std: float = key(
        "sensor.bearing_std", float, 0.01 * math.pi, "sigma_b [rad]",
        bounds=(1e-6, math.pi), model=True,
    )  # fmt: skip
    max_range: float = key(
        "sensor.max_range", float, 0.0,
        "R_max [m]: ground range beyond which nothing is detected (0 = no limit)",
        bounds=(0.0, 1e7), model=True,
    )  # fmt: skip
    range_falloff: float = key(
        "sensor.range_falloff", float, 100.0,
        "w [m]: Pd falls smoothly from pd0 at R_max - w to 0 at R_max (docs/model.md, 4a)",
        bounds=(0.0, 1e7), open="lo", model=True,
    )  # fmt: skip
    detection_probability: float = key(
        "sensor.detection_probability", float, 1.0,
        "pd0: probability of detecting a target in range", bounds=(0.0, 1.0), model=True,
    )  # fmt: skip
    clutter_rate: float = key(
        "sensor.clutter_rate", float, 0.0,
        "lambda: mean false alarms per scan (Poisson), uniform over the footprint (the disk "
        "of sensor.max_range, which it needs); > 0 makes detections unlabelled",
        bounds=(0.0, 1000.0), model=True,
    )  # fmt: skip
    gate_probability: float = key(
        "tracker.gate_probability", float, 0.99,
        "P_G: the chi-square gate (2 dof) holds a detection of the target with this "
        "probability; used when detections are unlabelled",
        bounds=(0.0, 1.0), open="both", model=True,
    )  # fmt: skip
    association: str = key(
        "tracker.association", str, "gnn",
        "how an unlabelled scan meets the tracks: gnn (global nearest neighbour, one "
        "hypothesis) | jpda (joint probabilistic data association, every joint event "
        "enumerated; docs/model.md, 7a)",
        choices=ASSOCIATIONS,
    )  # fmt: skip
    q_tilde: float = key(
        "target_motion.process_noise", float, 0.05, "q_tilde [m^2/s^3]",
        bounds=(0.0, 1e6), model=True,
    )  # fmt: skip
    comm_range: float = key(
        "network.comm_range", float, 1500.0, "d_c [m]", bounds=(0.0, 1e7), open="lo", model=True
    )
    alpha: float = key(
        "network.alpha", float, 0.01, "alpha [1/m]: cost per metre", bounds=(0.0, 1e3),
        model=True,
    )  # fmt: skip
    no_path_cost: float = key(
        "network.no_path_cost", float, 1.0e4, "D when no path exists [m]",
        bounds=(0.0, 1e9), open="lo", model=True,
    )  # fmt: skip
    delay_steps: int = key(
        "network.delay_steps", int, 0,
        "d [steps]: a message sent at k is fused at k + 1 + d (the tracker's buffer)",
        bounds=(0, MAX_DELAY_STEPS),
    )  # fmt: skip
    loss_probability: float = key(
        "network.loss_probability", float, 0.0,
        "p: each message is lost with this probability, independently", bounds=(0.0, 1.0),
    )  # fmt: skip
    prior_position_var: float = key(
        "prior.position_var", float, 100.0, "prior variance of x, y [m^2]",
        bounds=(1e-6, 1e12),
    )  # fmt: skip
    prior_velocity_var: float = key(
        "prior.velocity_var", float, 4.0, "prior variance of vx, vy [m^2/s^2]",
        bounds=(1e-6, 1e12),
    )  # fmt: skip
    wind: tuple[float, float] = key(
        "wind.velocity", tuple, (0.0, 0.0),
        "[wx, wy] [m/s]: the mean wind; ground velocity = air velocity + wind",
        bounds=(-100.0, 100.0), to_field=tuple,
    )  # fmt: skip
    gust_std: float = key(
        "wind.gust_std", float, 0.0,
        "sigma_g [m/s]: std of each UAV's gust velocity per axis (0 = no gusts)",
        bounds=(0.0, 20.0),
    )  # fmt: skip
    gust_time: float = key(
        "wind.gust_time", float, 10.0,
        "tau_g [s]: correlation time of the first-order Gauss-Markov gust",
        bounds=(0.0, 1e4), open="lo",
    )  # fmt: skip
    gust_model: str = key(
        "wind.gust_model", str, "gauss-markov",
        "gauss-markov (wind.gust_std, wind.gust_time) | toward-nearest: every step each UAV's "
        "gust is wind.gust_bound toward its nearest other UAV (the worst case of the bound)",
        choices=GUST_MODELS,
    )  # fmt: skip
    gust_bound: float = key(
        "wind.gust_bound", float, 0.0,
        "b [m/s]: the largest gust speed the separation is kept for (0 = calm air only)",
        bounds=(0.0, 20.0), model=True,
    )  # fmt: skip
    dynamics: str = key(
        "world.dynamics", str, "kinematic",
        "how the world flies the UAVs: kinematic (the model's step with wind and lags) | "
        "jsbsim (world.aircraft on the JSBSim flight-dynamics model under its autopilot; "
        "pip install -e '.[flight]'); the planners plan with the kinematic model either way",
        choices=DYNAMICS,
    )  # fmt: skip
    aircraft: str = key(
        "world.aircraft", str, "aerosonde",
        "the aircraft world.dynamics: jsbsim flies (nbo_casadi/flight/aircraft)",
        choices=AIRCRAFT,
    )  # fmt: skip
    solver_max_iter: int = key(
        "solver.max_iter", int, 200, "IPOPT max_iter", bounds=(1, 1_000_000), model=True
    )
    solver_tol: float = key(
        "solver.tol", float, 1.0e-5, "IPOPT tol", bounds=(0.0, 1.0), open="both", model=True
    )
    solver_acceptable_tol: float = key(
        "solver.acceptable_tol", float, 1.0e-4, "IPOPT acceptable_tol, >= tol",
        bounds=(0.0, 1.0), open="both", model=True,
    )  # fmt: skip
    solver_acceptable_iter: int = key(
        "solver.acceptable_iter", int, 2,
        "IPOPT acceptable_iter: stop after this many iterates within acceptable_tol in a row "
        "(0: only at tol)",
        bounds=(0, 1_000_000), model=True,
    )  # fmt: skip
    solver_print_level: int = key(
        "solver.print_level", int, 0, "IPOPT print_level", bounds=(0, 12), model=True
    )
    solver_hessian: str = key(
        "solver.hessian", str, "exact",
        "IPOPT Hessian: exact (CasADi SX) or limited-memory (L-BFGS, pays for many targets)",
        choices=("exact", "limited-memory"), model=True,
    )  # fmt: skip
    solver_formulation: str = key(
        "solver.formulation", str, "auto",
        f"NLP form: nested, lifted (covariances as variables), mapped (one target's "
        "recursion a function mapped over the targets, in every plan that books one sensor; "
        "the centralized reference as auto), auto (from N M >= "
        f"{LIFTED_FROM_SENSOR_PAIRS}: an agent's joint plan and a one-UAV plan mapped, the "
        "centralized reference lifted)",
        choices=("nested", "lifted", "mapped", "auto"), model=True,
    )  # fmt: skip
    solver_warm_start: bool = key(
        "solver.warm_start", bool, True,
        "start a comm candidate from a solved neighbour's primal-dual point", model=True,
    )  # fmt: skip
    uav_states: tuple[tuple[float, float, float, float], ...] = ()  # (p, q, V, theta)
    target_states: tuple[tuple[float, float, float, float], ...] = ()  # (x, y, vx, vy)
    source: str = field(default="<memory>", compare=False)
    raw: Mapping[str, Any] = field(default_factory=dict, compare=False, hash=False, repr=False)

    @property
    def n_uavs(self) -> int:
        return len(self.uav_states)

    @property
    def n_targets(self) -> int:
        return len(self.target_states)

    @property
    def solver(self) -> tuple[tuple[str, Any], ...]:
        """The ``solver`` section as (name, value) pairs, in declaration order."""
        return tuple(
            (k.path.partition(".")[2], getattr(self, f)) for f, k in FIELDS.items()
            if k.section == "solver"
        )  # fmt: skip

    @property
    def sensing(self) -> bool:
        """Whether the sensor misses or sees false alarms: a range limit, pd0 < 1 or clutter
        (else every target is detected at every step, labelled)."""
        return self.max_range > 0 or self.detection_probability < 1.0 or self.clutter_rate > 0

    @property
    def unlabelled(self) -> bool:
        """Whether detections come without their target (with clutter): the tracker
        associates them."""
        return self.clutter_rate > 0

    @property
    def booking_delay(self) -> int:
        """Steps after sending plus one at which the planner books a message: d when it is
        delay-aware, else 0 (booked at the next step)."""
        return self.delay_steps if self.delay_aware else 0

    @property
    def booked_share(self) -> float:
        """The share of each message's update the planner books (1 - p when delay-aware)."""
        return 1.0 - self.loss_probability if self.delay_aware else 1.0

    @property
    def broadcasts_plans(self) -> bool:
        """Whether nbo agents broadcast their plans beside their proposals (docs/model.md,
        9b): with ``planner.coordination: shared``, or ``planner.neighbours`` K > 0."""
        return self.coordination == "shared" or self.neighbours > 0

    def model_key(self) -> tuple:
        """What an NLP build depends on: every key declared ``model=True``, and the network's
        delay and loss as the plan books them (where messages are booked is structure; whether
        the booked share is a parameter)."""
        return (
            *(getattr(self, f) for f, k in FIELDS.items() if k.model),
            self.booking_delay,
            self.booked_share < 1.0,
        )

    def to_dict(self) -> dict[str, Any]:
        """The scenario as resolved (every key, defaults filled in), as a plain mapping."""
        return copy.deepcopy(dict(self.raw))


# field name -> its key, in declaration order; path -> key
FIELDS: dict[str, Key] = {
    f.name: f.metadata["key"] for f in dataclasses.fields(Scenario) if "key" in f.metadata
}
KEYS: dict[str, Key] = {k.path: k for k in FIELDS.values()}
SECTIONS = tuple(dict.fromkeys(k.section for k in KEYS.values() if k.section))


@dataclass(frozen=True)
class StateKey:
    """One entry of a UAV's or target's start state: meaning with unit, and bounds."""

    doc: str
    bounds: tuple[float, float] | None = None

    def bounds_text(self) -> str:
        return "" if self.bounds is None else f"[{self.bounds[0]:g}, {self.bounds[1]:g}]"


UAV_KEYS = {
    "x": StateKey("p [m]", (-COORDINATE_MAX, COORDINATE_MAX)),
    "y": StateKey("q [m]", (-COORDINATE_MAX, COORDINATE_MAX)),
    "speed": StateKey("V [m/s], in [speed_min, speed_max]"),
    "heading_deg": StateKey("theta [deg, from +x]", (-360.0, 360.0)),
}
TARGET_KEYS = {
    "x": StateKey("[m]", (-COORDINATE_MAX, COORDINATE_MAX)),
    "y": StateKey("[m]", (-COORDINATE_MAX, COORDINATE_MAX)),
    "vx": StateKey("[m/s]", (-SPEED_MAX, SPEED_MAX)),
    "vy": StateKey("[m/s]", (-SPEED_MAX, SPEED_MAX)),
}


def keys_markdown() -> str:
    """The table of every scenario key (``docs/scenario_keys.md``), from the declarations."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    lines = [
        "# Scenario keys",
        "",
        "Generated from the declarations in `nbo_casadi/scenario.py` by",
        "`python -m nbo_casadi.scenario > docs/scenario_keys.md`; a test keeps it current.",
        "A key `section.name` stands as `name:` under `section:` in the YAML file; `--set`",
        "takes the dotted form. *NLP*: the value shapes the NLP build (a new value builds,",
        "and compiles, a new NLP). The horizon, the history and the numbers of UAVs and",
        "targets shape it too, as its structure; the network's delay and loss as the plan",
        "books them (`planner.delay_aware`); the other keys are parameters or outside the plan.",
        "",
        "| key | type | default | admissible | NLP | meaning |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for k in KEYS.values():
        if k.type is str:
            default = repr(k.default)
        elif k.type is tuple:
            default = str(list(k.default))
        else:
            default = yaml.safe_dump(k.default).split("\n")[0]
        typ = "[float, float]" if k.type is tuple else k.type.__name__
        lines.append(
            f"| `{k.path}` | {typ} | `{default}` | {cell(k.bounds_text())} | "
            f"{'yes' if k.model else ''} | {cell(k.doc)} |"
        )
    for name, entries in (("uavs", UAV_KEYS), ("targets", TARGET_KEYS)):
        lines += ["", f"`{name}`: a non-empty list of mappings, each with every key below.", ""]
        lines += ["| key | admissible | meaning |", "| --- | --- | --- |"]
        lines += [f"| `{s}` | {e.bounds_text()} | {cell(e.doc)} |" for s, e in entries.items()]
    return "\n".join(lines) + "\n"


class YamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's numbers: ``1e6`` and ``1.0e6`` are floats (YAML
    1.1, which PyYAML follows, reads an exponent without a dot and a sign as a string)."""


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def yaml_load(text: str) -> Any:
    """A YAML document as our files and ``--set`` values are read (:class:`YamlLoader`)."""
    return yaml.load(text, Loader=YamlLoader)  # noqa: S506 (a SafeLoader)


def _fail(source: str, key: str, msg: str):
    raise ScenarioError(f"{source}: '{key}' {msg}")


def _coerce(source: str, key: str, value: Any, typ: type) -> Any:
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            _fail(source, key, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            _fail(source, key, f"must be finite, got {value!r}")
        return float(value)
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(source, key, f"must be an integer, got {value!r}")
        return value
    if typ is tuple:  # a plane vector [x, y]
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            _fail(source, key, f"must be a list of two numbers [x, y], got {value!r}")
        return [_coerce(source, f"{key}[{n}]", v, float) for n, v in enumerate(value)]
    if not isinstance(value, typ):
        _fail(source, key, f"must be a {typ.__name__}, got {value!r}")
    return value


def _flatten(data: Mapping[str, Any], source: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in data.items():
        if not isinstance(key, str):
            _fail(source, str(key), "is not a valid key (keys are strings)")
        if key in SECTIONS:
            if not isinstance(value, Mapping):
                _fail(source, key, "must be a mapping of keys")
            for sub, v in value.items():
                flat[f"{key}.{sub}"] = v
        else:
            flat[key] = value
    return flat


def _states(source: str, key: str, value: Any, keys: Mapping[str, StateKey]) -> list[dict]:
    if not isinstance(value, list) or not value:
        _fail(source, key, "must be a non-empty list of mappings")
    out = []
    for n, item in enumerate(value):
        where = f"{key}[{n}]"
        if not isinstance(item, Mapping):
            _fail(source, where, "must be a mapping")
        unknown = sorted(set(item) - set(keys))
        if unknown:
            _fail(source, f"{where}.{unknown[0]}", f"is not a known key (known: {', '.join(keys)})")
        missing = [k for k in keys if k not in item]
        if missing:
            _fail(source, f"{where}.{missing[0]}", "is missing")
        state = {k: _coerce(source, f"{where}.{k}", item[k], float) for k in keys}
        for k, v in state.items():
            bounds = keys[k].bounds
            if bounds is not None and not bounds[0] <= v <= bounds[1]:
                _fail(source, f"{where}.{k}", f"must be in {keys[k].bounds_text()}, got {v!r}")
        out.append(state)
    return out


def exhaustive_candidates(n_uavs: int, horizon: int, history: int) -> int:
    """Comm sequences an exhaustive search solves per decision: (1 + (N-1)(L+1))^H."""
    return (1 + (n_uavs - 1) * (history + 1)) ** horizon


def problem_size(
    n_uavs: int, n_targets: int, horizon: int, history: int, formulation: str = "auto"
) -> dict[str, Any]:
    """Size of one NBO NLP, estimated before it is built (module docstring, "Size caps").

    Returns the formulation used (``auto`` resolved as :mod:`nbo_casadi.nbo` does), the
    number of decision variables (controls and states, plus the lifted covariance entries),
    the covariance updates of the recursion and the estimated build memory in bytes."""
    N, M, H = n_uavs, n_targets, horizon
    auto = "lifted" if N * M >= LIFTED_FROM_SENSOR_PAIRS else "nested"
    if formulation == "auto":
        formulation = auto
    # mapped: the plan itself holds one target's block, but a planner also builds the NLP in
    # world numbering, which books every sensor and is built as auto builds it
    sized = auto if formulation == "mapped" else formulation
    updates = N * M * H
    pairs = N * (N - 1) // 2
    variables = 6 * N * H  # 2 controls + 4 states per UAV and plan step
    mb = 1024**2
    if formulation == "lifted":
        variables += 10 * (updates + M * H) + 2 * H  # lifted covariances, message senders
    if sized == "lifted":
        memory = 0.45 * mb * updates + 0.03 * mb * pairs * H
    else:
        memory = 0.1 * mb * N * M * (N + 1) * H * H
    return {
        "formulation": formulation,
        "variables": variables,
        "covariance_updates": updates,
        "memory_bytes": int(memory),
    }


def _check_size(
    source: str,
    policy: str,
    search: str,
    N: int,
    M: int,
    H: int,
    L: int,
    form,
    coordination: str = "joint",
    neighbours: int = 0,
):
    """Refuse a problem whose candidate count or NLP would not fit (module docstring)."""
    if policy == "nbo" and search == "exhaustive":
        count = exhaustive_candidates(N, H, L)
        if count > MAX_EXHAUSTIVE_CANDIDATES:
            _fail(
                source,
                "planner.horizon",
                f"H = {H} with planner.history L = {L} and N = {N} UAVs makes exhaustive "
                f"search solve (1 + (N-1)(L+1))^H = {1 + (N - 1) * (L + 1)}^{H} = {count:.3g} "
                f"NLPs per decision (cap {MAX_EXHAUSTIVE_CANDIDATES:.0e}): use "
                "planner.search: fast, or a smaller H or L",
            )
    # a greedy agent plans its own UAV only, and so does a shared-plan one (the others' plans
    # are parameters; its sensor alone is booked); with planner.neighbours K, K + 1
    own_only = policy == "greedy" or (policy in ("nbo", "fixed") and coordination == "shared")
    n_uavs = 1 if own_only else N
    if policy == "nbo" and neighbours:
        n_uavs = min(neighbours + 1, N)
    size = problem_size(n_uavs, M, H, L, form)
    if size["memory_bytes"] > MAX_NLP_BYTES:
        gib = 1024**3
        hint = " or solver.formulation: lifted" if size["formulation"] == "nested" else ""
        _fail(
            source,
            "planner.horizon",
            f"H = {H} with {n_uavs} UAV(s) and {M} target(s) makes a {size['formulation']} NLP "
            f"of {size['variables']} variables and {size['covariance_updates']} covariance "
            f"updates, ~{size['memory_bytes'] / gib:.1f} GiB to build (cap "
            f"{MAX_NLP_BYTES / gib:.0f} GiB): use a smaller H, fewer UAVs or targets{hint}",
        )


def _check_flight(source: str, resolved: Mapping[str, Any]) -> None:
    """A world flown on JSBSim: the package is there, the step is whole FDM ticks, and the
    aircraft flies the speed bounds level at the bank limit (nbo_casadi.flight.aerosonde.
    flyable, in the standard atmosphere at uav.altitude)."""
    from .flight import aerosonde, fdm

    if why := fdm.missing():
        _fail(source, "world.dynamics", f"is jsbsim, but {why}")
    ticks = resolved["time_step"] * fdm.FDM_RATE
    if abs(ticks - round(ticks)) > 1e-9:
        _fail(source, "time_step", f"must be a whole number of {1 / fdm.FDM_RATE:g} s FDM ticks")
    bank = math.radians(resolved["uav.bank_max_deg"])
    rho = aerosonde.standard_density(resolved["uav.altitude"])
    for key in ("uav.speed_min", "uav.speed_max"):
        if why := aerosonde.flyable(resolved[key], bank, rho, resolved["gravity"]):
            _fail(
                source,
                key,
                f"the {resolved['world.aircraft']} (world.dynamics: jsbsim) cannot fly it: {why}",
            )


def parse_scenario(
    data: Any, source: str = "<memory>", overrides: Mapping[str, Any] | None = None
) -> Scenario:
    """Validate a scenario mapping (plus dotted-key ``overrides``) into a :class:`Scenario`."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{source}: the file must hold a YAML mapping of keys")
    flat = _flatten(data, source)
    for key, value in (overrides or {}).items():
        if value is not None:
            flat[key] = value
    resolved: dict[str, Any] = {}
    for key in flat:
        if key not in KEYS and key not in ("uavs", "targets"):
            near = [k for k in KEYS if k.split(".")[-1] == key.split(".")[-1]]
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            _fail(source, key, f"is not a known key{hint}")
    for key, spec in KEYS.items():
        value = _coerce(source, key, flat[key], spec.type) if key in flat else spec.default
        if msg := spec.check(value):
            _fail(source, key, f"{msg}, got {value!r}")
        resolved[key] = value
    for key in ("uavs", "targets"):
        if key not in flat:
            _fail(source, key, "is missing")
    uavs = _states(source, "uavs", flat["uavs"], UAV_KEYS)
    targets = _states(source, "targets", flat["targets"], TARGET_KEYS)

    v_min, v_max = resolved["uav.speed_min"], resolved["uav.speed_max"]
    if v_min >= v_max:
        _fail(source, "uav.speed_min", f"must be < uav.speed_max ({v_min} >= {v_max})")
    for n, u in enumerate(uavs):
        if not v_min <= u["speed"] <= v_max:
            _fail(
                source,
                f"uavs[{n}].speed",
                f"must lie in [speed_min, speed_max] = [{v_min}, {v_max}], got {u['speed']}",
            )
    for key, items in (("n_uavs", uavs), ("n_targets", targets)):
        if resolved[key] and resolved[key] != len(items):
            _fail(
                source,
                key,
                f"is {resolved[key]} but {len(items)} {key[2:]} are listed under '{key[2:]}'",
            )
    turn = (
        resolved["gravity"]
        * resolved["time_step"]
        * math.tan(math.radians(resolved["uav.bank_max_deg"]))
        / v_min
    )
    if resolved["uav.min_separation"] > 0 and turn >= math.pi:
        _fail(
            source,
            "uav.speed_min",
            f"with uav.min_separation > 0, a full-bank step at Vmin must turn less than 180 deg "
            f"(g T tan(phi_max) / Vmin = {math.degrees(turn):.0f} deg): the backup circle "
            "(docs/model.md, 11) needs it; raise Vmin or lower time_step or bank_max_deg",
        )
    if resolved["world.dynamics"] == "jsbsim":
        _check_flight(source, resolved)
    if resolved["sensor.clutter_rate"] > 0 and resolved["sensor.max_range"] == 0:
        _fail(
            source,
            "sensor.clutter_rate",
            "needs sensor.max_range > 0: false alarms fall uniformly over the footprint, the "
            "disk of that radius",
        )
    if resolved["planner.neighbours"] >= max(len(uavs), 1):
        _fail(
            source,
            "planner.neighbours",
            f"must be < N = {len(uavs)} UAVs (K = N - 1 plans every UAV jointly), got "
            f"{resolved['planner.neighbours']}",
        )
    if resolved["planner.neighbours"] and resolved["planner.coordination"] != "joint":
        _fail(
            source,
            "planner.neighbours",
            "plans K UAVs jointly: it needs planner.coordination joint, got "
            f"{resolved['planner.coordination']}",
        )
    if resolved["solver.acceptable_tol"] < resolved["solver.tol"]:
        _fail(source, "solver.acceptable_tol", "must be >= solver.tol")
    if resolved["planner.budget_beta_max"] < resolved["planner.budget_beta_min"]:
        _fail(source, "planner.budget_beta_max", "must be >= planner.budget_beta_min")
    _check_size(
        source,
        resolved["policy"],
        resolved["planner.search"],
        len(uavs),
        len(targets),
        resolved["planner.horizon"],
        resolved["planner.history"],
        resolved["solver.formulation"],
        resolved["planner.coordination"],
        resolved["planner.neighbours"],
    )

    raw: dict[str, Any] = {}
    for key, value in resolved.items():
        section, _, sub = key.rpartition(".")
        value = list(value) if isinstance(value, tuple) else value
        (raw.setdefault(section, {}) if section else raw)[sub or key] = value
    raw["n_uavs"], raw["n_targets"] = len(uavs), len(targets)
    raw["uavs"], raw["targets"] = uavs, targets
    fields = {f: resolved[k.path] for f, k in FIELDS.items()}
    for f, k in FIELDS.items():
        if k.to_field is not None:
            fields[f] = k.to_field(fields[f])
    scenario = Scenario(
        **fields,
        uav_states=tuple(
            (u["x"], u["y"], u["speed"], math.radians(u["heading_deg"])) for u in uavs
        ),
        target_states=tuple((t["x"], t["y"], t["vx"], t["vy"]) for t in targets),
        source=source,
        raw=raw,
    )
    if scenario.plan_rounds != "one" and not (
        scenario.broadcasts_plans and scenario.policy == "nbo"
    ):
        _fail(
            source,
            "planner.plan_rounds",
            f"{scenario.plan_rounds} plans against broadcast plans: it needs the nbo policy "
            "with planner.coordination shared or planner.neighbours K > 0",
        )
    if scenario.min_separation > 0 and scenario.gust_bound > 0 and scenario.robust_separation:
        from .backup import backup_bank
        from .loiter import LoiterError

        try:
            backup_bank(scenario)  # the gust loiter's bank, or the windowed loiter's with a lag
        except LoiterError as exc:
            _fail(source, "wind.gust_bound", f"is {scenario.gust_bound:g} m/s, but {exc}")
    return scenario


def parse_set(items: list[str], prog: str = "--set") -> dict[str, Any]:
    """``KEY=VALUE`` overrides as the commands' ``--set`` takes them: a dotted scenario key
    and a YAML value (``uav.min_separation=0``, ``planner.ectg=none``). Raises
    :class:`ScenarioError` naming the item that is not of that form."""
    out: dict[str, Any] = {}
    for item in items:
        key, eq, text = item.partition("=")
        if not eq or not key.strip():
            raise ScenarioError(f"{prog} expects KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = yaml_load(text)
        except yaml.YAMLError as exc:
            raise ScenarioError(f"{prog} {item!r}: the value is not valid YAML") from exc
    return out


def load_scenario(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario YAML file; raise :class:`ScenarioError` naming the problem."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(f"{source}: cannot read the file ({exc.strerror})") from None
    try:
        data = yaml_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ScenarioError(
            f"{source}: not valid YAML{where}: {getattr(exc, 'problem', exc)}"
        ) from None
    return parse_scenario(data, source, overrides)


def replace(scenario: Scenario, **overrides: Any) -> Scenario:
    """A copy with dotted-key overrides (``{"planner.beta": 50}``), validated again."""
    data = scenario.to_dict()
    return parse_scenario(
        data, scenario.source, {k.replace("__", "."): v for k, v in overrides.items()}
    )


__all__ = [
    "COORDINATIONS",
    "ECTG_MODES",
    "KEYS",
    "MAX_EXHAUSTIVE_CANDIDATES",
    "MAX_NLP_BYTES",
    "POLICIES",
    "SEARCHES",
    "Key",
    "Scenario",
    "ScenarioError",
    "exhaustive_candidates",
    "key",
    "keys_markdown",
    "load_scenario",
    "parse_scenario",
    "problem_size",
    "replace",
]


if __name__ == "__main__":
    print(keys_markdown(), end="")
