"""Scenario files: every model parameter the paper does not fix, named, with units, validated.

A scenario is a YAML mapping of sections (see ``scenarios/two_uav.yaml``). Loading checks
every key against :data:`SCHEMA`; any problem raises :class:`ScenarioError` whose message
names the file and the key. :func:`load_scenario` returns a frozen :class:`Scenario`.

Bounds. Every number must be finite, and lie within the sane magnitudes of :data:`SCHEMA`
(its doc column states them), e.g. coordinates ``|x|, |y| <= 1e6`` m, speeds ``<= 1e3``
m/s, ``comm_range <= 1e7`` m, variances in ``[1e-6, 1e12]``, noise standard deviations
``>= 1e-6``. Values beyond them are physically meaningless for this model and only reach
numerical overflow or singular covariances. Initial speeds must lie in ``[Vmin, Vmax]``
and ``Vmin < Vmax``.

Size caps, checked before anything is built (:func:`problem_size`):

- ``search: exhaustive`` (policy ``nbo``) solves ``(1 + (N-1)(L+1))^H`` NLPs per decision;
  more than :data:`MAX_EXHAUSTIVE_CANDIDATES` (1e6: the list of sequences alone takes 0.1-
  0.2 GB, and at ~10 ms per NLP one decision takes ~3 h) is refused;
- the NLP's build memory is estimated from fits of measured builds (2x2 to 32x1 UAVs x
  targets, H up to 300): ``nested`` ~0.1 MB x N M (N+1) H^2 (its exact Hessian is dense in
  every planned position), ``lifted`` ~0.45 MB x N M H (covariance updates) + 0.03 MB x
  N(N-1)/2 H (relay links). Above :data:`MAX_NLP_BYTES` (2 GiB) the scenario is refused:
  a ``nbo`` planner holds two NLPs (world and agent frame) in each process, and a study
  runs one process per core.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml


class ScenarioError(ValueError):
    """A scenario file or override is malformed; the message names the file and the key."""


# key -> (type, default (None = required), check(value, raw) -> error text or None, doc)
Check = Callable[[Any], "str | None"]


def _nonneg(v):
    return None if v >= 0 else "must be >= 0"


def _between_open(lo, hi):
    return lambda v: None if lo < v < hi else f"must be in ({lo}, {hi})"


def _within(lo, hi, lo_open=False, hi_open=False):
    """Check lo <= v <= hi (``lo_open``/``hi_open``: strict)."""

    def check(v):
        ok_lo = v > lo if lo_open else v >= lo
        ok_hi = v < hi if hi_open else v <= hi
        if ok_lo and ok_hi:
            return None
        return f"must be in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"

    return check


def _one_of(*names):
    return lambda v: None if v in names else f"must be one of {', '.join(names)}"


POLICIES = ("nbo", "greedy", "fixed", "centralized")
LIFTED_FROM_SENSOR_PAIRS = 12  # solver.formulation auto: N M from which the NLP is lifted
SEARCHES = ("exhaustive", "fast")
ECTG_MODES = ("none", "own", "team")  # nbo_casadi.cost_to_go
# network.delay_steps up to which late observations are fused exactly (the tracker's buffer
# holds L + 2 + d steps)
MAX_DELAY_STEPS = 10

SCHEMA: dict[str, tuple[type, Any, Check | None, str]] = {
    "name": (str, "scenario", None, "label used in outputs"),
    "description": (str, "", None, "free text"),
    "seed": (int, 0, _within(0, 2**64 - 1), "seed of the run's numpy Generator, [0, 2^64)"),
    "steps": (int, 40, _within(1, 1_000_000), "simulation steps, [1, 1e6]"),
    "time_step": (float, 1.0, _within(1e-3, 100.0), "T [s], [1e-3, 100]"),
    "gravity": (float, 9.81, _within(0.0, 100.0, lo_open=True), "g [m/s^2], (0, 100]"),
    "policy": (str, "nbo", _one_of(*POLICIES), "planner: nbo | greedy | fixed | centralized"),
    "n_uavs": (int, 0, _nonneg, "optional count; must equal len(uavs) when given (> 0)"),
    "n_targets": (int, 0, _nonneg, "optional count; must equal len(targets) when given (> 0)"),
    "planner.horizon": (int, 6, _within(1, 1000), "H [steps], [1, 1000] and the size caps"),
    "planner.history": (
        int,
        1,
        _within(0, 1000),
        "L [steps]: how far back an observation may be sent, [0, 1000]",
    ),
    "planner.beta": (float, 1.0, _within(0.0, 1e9), "beta: weight of comm cost, [0, 1e9]"),
    "planner.search": (str, "fast", _one_of(*SEARCHES), "comm-sequence search"),
    "planner.max_solves": (
        int,
        2,
        _within(1, 1000),
        "NLPs the fast search solves per decision at most, [1, 1000]",
    ),
    "planner.ectg": (
        str,
        "team",
        _one_of(*ECTG_MODES),
        "cost-to-go after the horizon: team (every UAV's travel) | own (booked sensors) | none",
    ),
    "planner.ectg_weight": (
        float,
        0.1,
        _within(0.0, 1e6),
        "w: weight of the cost-to-go term, [0, 1e6] (0.1: docs/reproduction.md)",
    ),
    "planner.delay_aware": (
        bool,
        True,
        None,
        "book a message at its arrival step, (1 - p) of it (false: next step, all of it)",
    ),
    "planner.comm_budget": (
        float,
        0.0,
        _within(0.0, 1e9),
        "C: each agent's mean comm cost per step over the run, met by adapting its beta "
        "(0 = off: fixed beta), [0, 1e9]",
    ),
    "planner.budget_gain": (
        float,
        0.5,
        _within(0.0, 10.0, lo_open=True),
        "eta: the budget's dual step in log beta per overspend of the step's allowance "
        "(relative to C), (0, 10]",
    ),
    "planner.budget_beta_min": (
        float,
        0.01,
        _within(0.0, 1e9, lo_open=True),
        "least beta the budget may set, (0, 1e9]",
    ),
    "planner.budget_beta_max": (
        float,
        1.0e4,
        _within(0.0, 1e9, lo_open=True),
        "largest beta the budget may set, (0, 1e9], >= budget_beta_min",
    ),
    "uav.speed_min": (float, 10.0, _within(0.1, 1e3), "Vmin [m/s], [0.1, 1e3]"),
    "uav.speed_max": (float, 30.0, _within(0.1, 1e3), "Vmax [m/s], [0.1, 1e3], > Vmin"),
    "uav.accel_max": (float, 3.0, _within(0.0, 1e3, lo_open=True), "f_max [m/s^2], (0, 1e3]"),
    "uav.bank_max_deg": (float, 45.0, _between_open(0.0, 90.0), "phi_max [deg], (0, 90)"),
    "uav.altitude": (
        float,
        100.0,
        _within(0.0, 1e5, lo_open=True),
        "h [m], (0, 1e5]: keeps the slant range > 0",
    ),
    "uav.min_separation": (float, 0.0, _within(0.0, 1e4), "s [m], [0, 1e4]: least UAV distance"),
    "metrics.ospa_order": (float, 2.0, _within(1.0, 100.0), "p of GOSPA and OSPA, [1, 100]"),
    "metrics.ospa_cutoff": (
        float,
        100.0,
        _within(0.0, 1e6, lo_open=True),
        "c [m] of GOSPA and OSPA, (0, 1e6]",
    ),
    "sensor.range_std_frac": (float, 0.10, _within(1e-6, 10.0), "sigma_r / r, [1e-6, 10]"),
    "sensor.bearing_std": (
        float,
        0.01 * math.pi,
        _within(1e-6, math.pi),
        "sigma_b [rad], [1e-6, pi]",
    ),
    "target_motion.process_noise": (
        float,
        0.05,
        _within(0.0, 1e6),
        "q_tilde [m^2/s^3], [0, 1e6]",
    ),
    "network.comm_range": (float, 1500.0, _within(0.0, 1e7, lo_open=True), "d_c [m], (0, 1e7]"),
    "network.alpha": (float, 0.01, _within(0.0, 1e3), "alpha [1/m]: cost per metre, [0, 1e3]"),
    "network.no_path_cost": (
        float,
        1.0e4,
        _within(0.0, 1e9, lo_open=True),
        "D when no path exists [m], (0, 1e9]",
    ),
    "network.delay_steps": (
        int,
        0,
        _within(0, MAX_DELAY_STEPS),
        f"d [steps]: a message sent at k is fused at k + 1 + d, [0, {MAX_DELAY_STEPS}] (the"
        " tracker's buffer)",
    ),
    "network.loss_probability": (
        float,
        0.0,
        _within(0.0, 1.0),
        "p: each message is lost with this probability, independently, [0, 1]",
    ),
    "prior.position_var": (
        float,
        100.0,
        _within(1e-6, 1e12),
        "prior variance of x, y [m^2], [1e-6, 1e12]",
    ),
    "prior.velocity_var": (
        float,
        4.0,
        _within(1e-6, 1e12),
        "prior variance of vx, vy [m^2/s^2], [1e-6, 1e12]",
    ),
    "solver.max_iter": (int, 200, _within(1, 1_000_000), "IPOPT max_iter, [1, 1e6]"),
    "solver.tol": (
        float,
        1.0e-5,
        _within(0.0, 1.0, lo_open=True, hi_open=True),
        "IPOPT tol, (0, 1)",
    ),
    "solver.acceptable_tol": (
        float,
        1.0e-4,
        _within(0.0, 1.0, lo_open=True, hi_open=True),
        "IPOPT acceptable_tol, (0, 1), >= tol",
    ),
    "solver.acceptable_iter": (
        int,
        2,
        _within(0, 1_000_000),
        "IPOPT acceptable_iter: stop after this many iterates within acceptable_tol in a row "
        "(0: only at tol), [0, 1e6]",
    ),
    "solver.print_level": (int, 0, _within(0, 12), "IPOPT print_level, [0, 12]"),
    "solver.hessian": (
        str,
        "exact",
        _one_of("exact", "limited-memory"),
        "IPOPT Hessian: exact (CasADi SX) or limited-memory (L-BFGS, pays for many targets)",
    ),
    "solver.formulation": (
        str,
        "auto",
        _one_of("nested", "lifted", "auto"),
        "NLP form: nested, lifted (covariances as variables), auto (lifted from N M >= 12)",
    ),
    "solver.warm_start": (
        bool,
        True,
        None,
        "start a comm candidate from a solved neighbour's primal-dual point (true | false)",
    ),
}
COORDINATE_MAX = 1e6  # m: |x|, |y| of UAVs and targets
SPEED_MAX = 1e3  # m/s: |vx|, |vy| of targets (UAV speeds: uav.speed_min/max)
UAV_KEYS = {
    "x": "p [m], |x| <= 1e6",
    "y": "q [m], |y| <= 1e6",
    "speed": "V [m/s], in [speed_min, speed_max]",
    "heading_deg": "theta [deg, from +x], [-360, 360]",
}
TARGET_KEYS = {
    "x": "[m], |x| <= 1e6",
    "y": "[m], |y| <= 1e6",
    "vx": "[m/s], |vx| <= 1e3",
    "vy": "[m/s], |vy| <= 1e3",
}
STATE_CHECKS: dict[str, Check] = {
    "x": _within(-COORDINATE_MAX, COORDINATE_MAX),
    "y": _within(-COORDINATE_MAX, COORDINATE_MAX),
    "heading_deg": _within(-360.0, 360.0),
    "vx": _within(-SPEED_MAX, SPEED_MAX),
    "vy": _within(-SPEED_MAX, SPEED_MAX),
}
MAX_EXHAUSTIVE_CANDIDATES = 1_000_000
MAX_NLP_BYTES = 2 * 1024**3
SECTIONS = sorted({k.split(".")[0] for k in SCHEMA if "." in k})


@dataclass(frozen=True)
class Scenario:
    """A resolved, validated scenario (SI units, angles in radians)."""

    name: str
    description: str
    seed: int
    steps: int
    T: float
    g: float
    policy: str
    horizon: int
    history: int
    beta: float
    search: str
    v_min: float
    v_max: float
    f_max: float
    phi_max: float
    altitude: float
    range_std_frac: float
    bearing_std: float
    q_tilde: float
    comm_range: float
    alpha: float
    no_path_cost: float
    prior_position_var: float
    prior_velocity_var: float
    uav_states: tuple[tuple[float, float, float, float], ...]  # (p, q, V, theta)
    target_states: tuple[tuple[float, float, float, float], ...]  # (x, y, vx, vy)
    solver: tuple[tuple[str, Any], ...] = ()
    ectg: str = "none"
    ectg_weight: float = 0.1
    min_separation: float = 0.0  # s [m]: least distance of any two UAVs in a plan, 0 = off
    delay_steps: int = 0  # d: a message sent at k is fused at k + 1 + d
    loss_probability: float = 0.0  # p: each message lost independently
    delay_aware: bool = True  # the planner books d and p (else: next step, in full)
    max_solves: int = 2  # the fast search's NLP budget per decision
    comm_budget: float = 0.0  # C: each agent's mean comm cost per step (0 = off)
    budget_gain: float = 0.5  # eta of the budget's dual step (nbo_casadi.budget)
    budget_beta_min: float = 0.01
    budget_beta_max: float = 1.0e4
    ospa_order: float = 2.0  # p of the GOSPA / OSPA metrics (nbo_casadi.metrics)
    ospa_cutoff: float = 100.0  # c [m] of the GOSPA / OSPA metrics
    source: str = field(default="<memory>", compare=False)
    raw: Mapping[str, Any] = field(default_factory=dict, compare=False, hash=False, repr=False)

    @property
    def n_uavs(self) -> int:
        return len(self.uav_states)

    @property
    def booking_delay(self) -> int:
        """Steps after sending plus one at which the planner books a message: d when it is
        delay-aware, else 0 (booked at the next step)."""
        return self.delay_steps if self.delay_aware else 0

    @property
    def booked_share(self) -> float:
        """The share of each message's update the planner books: 1 - p when delay-aware."""
        return 1.0 - self.loss_probability if self.delay_aware else 1.0

    @property
    def n_targets(self) -> int:
        return len(self.target_states)

    def model_key(self) -> tuple:
        """The fields an NLP build depends on (everything but run length, seed, states, beta)."""
        return (
            self.T,
            self.g,
            self.v_min,
            self.v_max,
            self.f_max,
            self.phi_max,
            self.altitude,
            self.range_std_frac,
            self.bearing_std,
            self.q_tilde,
            self.comm_range,
            self.alpha,
            self.no_path_cost,
            self.solver,
            self.ectg,
            self.booking_delay,  # structure: where messages are booked
            self.booked_share < 1.0,  # the NLP has the booked share as a parameter
            self.ectg_weight,
            self.min_separation,
        )

    def to_dict(self) -> dict[str, Any]:
        """The scenario as resolved (every key, defaults filled in), as a plain mapping."""
        return copy.deepcopy(dict(self.raw))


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


def _states(source: str, key: str, value: Any, keys: Mapping[str, str]) -> list[dict]:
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
            if k in STATE_CHECKS and (msg := STATE_CHECKS[k](v)):
                _fail(source, f"{where}.{k}", f"{msg}, got {v!r}")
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
    if formulation == "auto":
        formulation = "lifted" if N * M >= LIFTED_FROM_SENSOR_PAIRS else "nested"
    updates = N * M * H
    pairs = N * (N - 1) // 2
    variables = 6 * N * H  # 2 controls + 4 states per UAV and plan step
    mb = 1024**2
    if formulation == "lifted":
        variables += 10 * (updates + M * H) + 2 * H  # lifted covariances, message senders
        memory = 0.45 * mb * updates + 0.03 * mb * pairs * H
    else:
        memory = 0.1 * mb * N * M * (N + 1) * H * H
    return {
        "formulation": formulation,
        "variables": variables,
        "covariance_updates": updates,
        "memory_bytes": int(memory),
    }


def _check_size(source: str, policy: str, search: str, N: int, M: int, H: int, L: int, form):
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
    n_uavs = 1 if policy == "greedy" else N  # a greedy agent plans its own UAV only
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
        if key not in SCHEMA and key not in ("uavs", "targets"):
            near = [k for k in SCHEMA if k.split(".")[-1] == key.split(".")[-1]]
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            _fail(source, key, f"is not a known key{hint}")
    for key, (typ, default, check, _doc) in SCHEMA.items():
        value = _coerce(source, key, flat[key], typ) if key in flat else default
        if check is not None and (msg := check(value)):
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
    )

    raw: dict[str, Any] = {}
    for key, value in resolved.items():
        section, _, sub = key.rpartition(".")
        (raw.setdefault(section, {}) if section else raw)[sub or key] = value
    raw["n_uavs"], raw["n_targets"] = len(uavs), len(targets)
    raw["uavs"], raw["targets"] = uavs, targets
    r = resolved
    return Scenario(
        name=r["name"],
        description=r["description"],
        seed=r["seed"],
        steps=r["steps"],
        T=r["time_step"],
        g=r["gravity"],
        policy=r["policy"],
        horizon=r["planner.horizon"],
        history=r["planner.history"],
        beta=r["planner.beta"],
        search=r["planner.search"],
        v_min=v_min,
        v_max=v_max,
        f_max=r["uav.accel_max"],
        phi_max=math.radians(r["uav.bank_max_deg"]),
        altitude=r["uav.altitude"],
        range_std_frac=r["sensor.range_std_frac"],
        bearing_std=r["sensor.bearing_std"],
        q_tilde=r["target_motion.process_noise"],
        comm_range=r["network.comm_range"],
        alpha=r["network.alpha"],
        no_path_cost=r["network.no_path_cost"],
        prior_position_var=r["prior.position_var"],
        prior_velocity_var=r["prior.velocity_var"],
        uav_states=tuple(
            (u["x"], u["y"], u["speed"], math.radians(u["heading_deg"])) for u in uavs
        ),
        target_states=tuple((t["x"], t["y"], t["vx"], t["vy"]) for t in targets),
        solver=tuple((k.split(".")[1], r[k]) for k in SCHEMA if k.startswith("solver.")),
        ectg=r["planner.ectg"],
        ectg_weight=r["planner.ectg_weight"],
        min_separation=r["uav.min_separation"],
        delay_steps=r["network.delay_steps"],
        loss_probability=r["network.loss_probability"],
        delay_aware=r["planner.delay_aware"],
        max_solves=r["planner.max_solves"],
        comm_budget=r["planner.comm_budget"],
        budget_gain=r["planner.budget_gain"],
        budget_beta_min=r["planner.budget_beta_min"],
        budget_beta_max=r["planner.budget_beta_max"],
        ospa_order=r["metrics.ospa_order"],
        ospa_cutoff=r["metrics.ospa_cutoff"],
        source=source,
        raw=raw,
    )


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
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
    "replace",
    "SCHEMA",
    "POLICIES",
    "SEARCHES",
    "ECTG_MODES",
    "MAX_EXHAUSTIVE_CANDIDATES",
    "MAX_NLP_BYTES",
    "exhaustive_candidates",
    "problem_size",
]
