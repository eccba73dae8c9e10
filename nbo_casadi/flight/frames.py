"""The scenario's local frame and the FDM's geodetic one (docs/model.md, "Flying on JSBSim").

The scenario's x points east, y north, heading theta from +x counter-clockwise; the FDM flies
on the WGS-84 ellipsoid. Flat earth at the origin (phi0, lambda0), with the meridian and
prime-vertical radii of curvature there,

    R_M = a (1 - e^2) / (1 - e^2 sin^2 phi0)^(3/2),   R_N = a / (1 - e^2 sin^2 phi0)^(1/2)
    y = (phi - phi0) (R_M + h),   x = (lambda - lambda0) (R_N + h) cos phi0

inverts exactly (:func:`to_geodetic`, :func:`to_local`); its error against the exact
tangent plane (:func:`enu_exact`, through earth-centred axes) grows as d^2 / R: docs/model.md
states it at the scenarios' sizes. Headings: psi (from north, clockwise) = pi / 2 - theta.
"""

from __future__ import annotations

import math

import numpy as np

WGS84_A = 6378137.0  # m: semi-major axis
WGS84_E2 = 6.69437999014e-3  # first eccentricity squared
ORIGIN = (math.radians(45.0), 0.0)  # (phi0, lambda0) [rad]: where the scenario's (0, 0) is


def radii(lat0: float) -> tuple[float, float]:
    """(R_M, R_N) [m] at geodetic latitude lat0 [rad]."""
    w = 1.0 - WGS84_E2 * math.sin(lat0) ** 2
    return WGS84_A * (1.0 - WGS84_E2) / w**1.5, WGS84_A / math.sqrt(w)


def to_geodetic(
    x: float, y: float, h: float = 0.0, origin: tuple[float, float] = ORIGIN
) -> tuple[float, float]:
    """(lat, lon) [rad] of the local point (x east, y north) [m] at height h [m]."""
    lat0, lon0 = origin
    rm, rn = radii(lat0)
    return lat0 + y / (rm + h), lon0 + x / ((rn + h) * math.cos(lat0))


def to_local(
    lat: float, lon: float, h: float = 0.0, origin: tuple[float, float] = ORIGIN
) -> tuple[float, float]:
    """(x east, y north) [m] of the geodetic point (lat, lon) [rad] at height h [m]."""
    lat0, lon0 = origin
    rm, rn = radii(lat0)
    return (lon - lon0) * (rn + h) * math.cos(lat0), (lat - lat0) * (rm + h)


def ecef(lat: float, lon: float, h: float) -> np.ndarray:
    """Earth-centred earth-fixed position [m] of a geodetic point."""
    rn = WGS84_A / math.sqrt(1.0 - WGS84_E2 * math.sin(lat) ** 2)
    return np.array(
        [
            (rn + h) * math.cos(lat) * math.cos(lon),
            (rn + h) * math.cos(lat) * math.sin(lon),
            (rn * (1.0 - WGS84_E2) + h) * math.sin(lat),
        ]
    )


def enu_exact(
    lat: float, lon: float, h: float, h0: float = 0.0, origin: tuple[float, float] = ORIGIN
) -> np.ndarray:
    """(east, north, up) [m] of a geodetic point in the exact tangent plane at the origin
    (at height h0): the rotation of the earth-centred offset, the independent reference
    of the flat-earth map."""
    lat0, lon0 = origin
    d = ecef(lat, lon, h) - ecef(lat0, lon0, h0)
    sl, cl, so, co = math.sin(lat0), math.cos(lat0), math.sin(lon0), math.cos(lon0)
    east = np.array([-so, co, 0.0])
    north = np.array([-sl * co, -sl * so, cl])
    up = np.array([cl * co, cl * so, sl])
    return np.array([east @ d, north @ d, up @ d])


def heading_to_psi(theta: float) -> float:
    """psi (true heading from north, clockwise) [rad] of the scenario heading theta."""
    return math.pi / 2.0 - theta


def psi_to_heading(psi: float) -> float:
    """theta (from +x = east, counter-clockwise) [rad] of the true heading psi."""
    return math.pi / 2.0 - psi
