"""Local tangent plane about home: geodetic (lat, lon, alt AMSL) <-> local NED metres.

The one conversion of the project: the vehicle's telemetry (its home after re-homing) and the
MAVLink bridge both use it, so that a position converted one way and back is the same point.

The local NED frame has its origin at home (on the ground, z = 0 at home altitude), north x, east
y, down z. The conversion is the flat-earth (equirectangular) approximation on the WGS-84
ellipsoid's radii of curvature at home's latitude: errors stay below a centimetre within 1 km,
which is all a multicopter SITL needs. MAVLink integer forms: degrees * 1e7, millimetres.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

_A_M = 6378137.0  # WGS-84 semi-major axis
_E2 = 6.69437999014e-3  # WGS-84 first eccentricity squared


@dataclass(frozen=True, slots=True)
class Home:
    """The local frame's origin: latitude, longitude (degrees), altitude above mean sea level (m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def _radii_m(self) -> tuple[float, float]:
        return _radii_m(self.lat_deg)

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """Local NED (m) of a geodetic point; alt_m above mean sea level."""
        r_north, r_east = self._radii_m()
        dlon = (lon_deg - self.lon_deg + 180.0) % 360.0 - 180.0
        return (
            math.radians(lat_deg - self.lat_deg) * r_north,
            math.radians(dlon) * r_east,
            self.alt_m - alt_m,
        )

    def to_geodetic(
        self, north_m: float, east_m: float, down_m: float
    ) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m AMSL) of a local NED point."""
        r_north, r_east = self._radii_m()
        lon = self.lon_deg + math.degrees(east_m / r_east)
        lon = (lon + 180.0) % 360.0 - 180.0
        return self.lat_deg + math.degrees(north_m / r_north), lon, self.alt_m - down_m


@functools.lru_cache(
    maxsize=16
)  # a home latitude's radii, computed once (every stream tick needs them)
def _radii_m(lat_deg: float) -> tuple[float, float]:
    s = math.sin(math.radians(lat_deg))
    w = math.sqrt(1.0 - _E2 * s * s)
    r_north = _A_M * (1.0 - _E2) / (w * w * w)  # meridian radius of curvature
    r_east = _A_M / w * math.cos(math.radians(lat_deg))  # parallel's radius
    return r_north, max(r_east, 1e-3)


def deg_to_e7(deg: float) -> int:
    """Degrees as MAVLink's int32 degrees * 1e7."""
    return int(round(deg * 1e7))


def e7_to_deg(value: int) -> float:
    return value * 1e-7
