"""A UAV flown on JSBSim (docs/model.md, "Flying on JSBSim"): the Aerosonde of
``aircraft/aerosonde`` under the autopilot of :mod:`nbo_casadi.flight.autopilot`.

One guidance step of length T from the scenario state s = (x, y, V, theta) and command
a = (f, phi): for every FDM tick (dt, T / dt of them) the autopilot holds bank phi, the
airspeed reference V_r(t) = clip(V_r + f t, Vmin, Vmax) and the altitude h; the wind is the
step's ground drift d (mean wind plus gust, ``nbo_casadi.simulation.drift``) held over
the step. The next scenario state reads the FDM: position by :mod:`nbo_casadi.flight.frames`,
V the true airspeed, theta the heading of the air-relative velocity (unwrapped to the last).
The scenario's bank turns theta counter-clockwise (left) for phi > 0; the FDM's turns right
for phi > 0: the autopilot is commanded -phi, and :meth:`FlownUAV.bank` is minus the FDM's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import aerosonde as ac
from .autopilot import Autopilot, Design, Gains, Measured, design
from .frames import heading_to_psi, to_geodetic, to_local

FT = 0.3048  # m
SLUG_FT3 = 515.378818  # kg/m^3
ROOT = Path(__file__).parent  # holds aircraft/<name>/<name>.xml
AIRCRAFT = ("aerosonde",)
FDM_RATE = 100.0  # Hz


def missing() -> str | None:
    """Why JSBSim cannot be used here (None: it can)."""
    try:
        import jsbsim  # noqa: F401
    except ImportError as exc:
        return f"the jsbsim package is not installed ({exc}): pip install -e '.[flight]'"
    return None


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class FlownUAV:
    """One UAV's FDM and autopilot, started in trimmed level flight at the state ``s``
    (x, y, V, theta) and altitude ``h`` [m] in the ground drift ``wind`` [m/s]."""

    def __init__(
        self,
        s,
        h: float,
        aircraft: str = "aerosonde",
        wind=(0.0, 0.0),
        gains: Gains | None = None,
        rate: float = FDM_RATE,
    ):
        import jsbsim

        self.fdm = jsbsim.FGFDMExec(str(ROOT), None)
        self.fdm.set_debug_level(0)
        self.fdm.set_aircraft_path("aircraft")
        if not self.fdm.load_model(aircraft):
            raise RuntimeError(f"JSBSim cannot load the aircraft {aircraft!r} from {ROOT}")
        self.dt = 1.0 / rate
        self.fdm.set_dt(self.dt)
        self.h = float(h)
        x, y, V, theta = (float(v) for v in s)
        lat, lon = to_geodetic(x, y, self.h)
        f = self.fdm
        f["ic/h-sl-ft"] = self.h / FT
        f["ic/lat-geod-rad"], f["ic/long-gc-rad"] = lat, lon
        f.run_ic()  # the atmosphere at h
        rho = f["atmosphere/rho-slugs_ft3"] * SLUG_FT3
        g = f["accelerations/gravity-ft_sec2"] * FT
        t = ac.trim(V, 0.0, rho, g)
        if t is None:
            raise ValueError(f"the {aircraft} has no level trim at {V:g} m/s")
        f["ic/phi-rad"], f["ic/theta-rad"], f["ic/psi-true-rad"] = (
            0.0,
            t.alpha,
            heading_to_psi(theta),
        )
        w = np.asarray(wind, float)
        f["ic/vn-fps"] = (V * math.sin(theta) + w[1]) / FT
        f["ic/ve-fps"] = (V * math.cos(theta) + w[0]) / FT
        f["ic/vd-fps"] = 0.0
        f["fcs/throttle-norm"] = t.throttle
        f["fcs/elevator-cmd-norm"] = t.elevator / ac.SURFACE_MAX
        f.run_ic()
        # the initial conditions reset the atmosphere's wind: set it, then evaluate every
        # model once without integrating, so that the first tick's derivatives see it
        self.set_wind(wind)
        f.suspend_integration()
        f.run()
        f.resume_integration()
        self.autopilot = Autopilot(gains or design(Design(rho=rho)), self.h, rho, g)
        self.autopilot.command(0.0, V)
        self.theta = theta
        self.speed_ref = V
        self.path = np.array([[x, y]])  # the last step's positions at every tick

    def set_wind(self, wind) -> None:
        """The FDM's steady wind: (east, north) [m/s], from the scenario's (wx, wy)."""
        self.fdm["atmosphere/wind-east-fps"] = float(wind[0]) / FT
        self.fdm["atmosphere/wind-north-fps"] = float(wind[1]) / FT
        self.fdm["atmosphere/wind-down-fps"] = 0.0

    def measured(self) -> Measured:
        """The autopilot's inputs from the FDM's properties."""
        f = self.fdm
        return Measured(
            f["attitude/phi-rad"],
            f["attitude/theta-rad"],
            f["velocities/p-rad_sec"],
            f["velocities/q-rad_sec"],
            f["velocities/vt-fps"] * FT,
            f["position/h-sl-ft"] * FT,
            -f["velocities/v-down-fps"] * FT,
            f["aero/beta-rad"],
        )

    def tick(self) -> None:
        """One autopilot tick and one FDM step."""
        u = self.autopilot.tick(self.measured(), self.dt)
        f = self.fdm
        f["fcs/aileron-cmd-norm"] = u.aileron / ac.SURFACE_MAX
        f["fcs/elevator-cmd-norm"] = u.elevator / ac.SURFACE_MAX
        f["fcs/rudder-cmd-norm"] = u.rudder / ac.SURFACE_MAX
        f["fcs/throttle-norm"] = u.throttle
        f.run()

    def state(self) -> np.ndarray:
        """(x, y, V, theta): the FDM's position, true airspeed and air-relative heading."""
        f = self.fdm
        x, y = self.position()
        north = f["velocities/v-north-fps"] - f["atmosphere/total-wind-north-fps"]
        east = f["velocities/v-east-fps"] - f["atmosphere/total-wind-east-fps"]
        theta = self.theta + _wrap(math.atan2(north, east) - self.theta)
        return np.array([x, y, f["velocities/vt-fps"] * FT, theta])

    def bank(self) -> float:
        """The flown bank in the scenario's sense (> 0 turns left): minus the FDM's phi."""
        return -float(self.fdm["attitude/phi-rad"])

    def position(self) -> tuple[float, float]:
        """(x, y): the FDM's position in the scenario's frame."""
        f = self.fdm
        return to_local(f["position/lat-geod-rad"], f["position/long-gc-rad"], self.h)

    def fly(self, control, T: float, v_min: float, v_max: float, drift=None) -> np.ndarray:
        """One guidance step (module docstring): the next (x, y, V, theta); the step's
        positions at every tick, from its start, in ``path`` (T / dt + 1, 2)."""
        f_cmd, phi = float(control[0]), float(control[1])
        self.set_wind((0.0, 0.0) if drift is None else drift)
        ticks = int(round(T / self.dt))
        end_ref = float(np.clip(self.speed_ref + f_cmd * T, v_min, v_max))
        self.autopilot.command(-phi, end_ref)
        path = [self.position()]
        for n in range(1, ticks + 1):
            self.autopilot.set_speed(float(np.clip(self.speed_ref + f_cmd * n * self.dt,
                                                   v_min, v_max)))  # fmt: skip
            self.tick()
            path.append(self.position())
        self.path = np.array(path)
        self.speed_ref = end_ref
        s = self.state()
        self.theta = float(s[3])
        return s
