"""Frame conversions: mission ENU <-> each vehicle's LOCAL_NED (origin at its home) <-> WGS84
by flat earth around the mission's geodetic origin."""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS = 6378137.0
DEFAULT_ORIGIN = (24.42, 54.44, 0.0)

GLOBAL_FRAMES = {0, 3, 5, 6, 10, 11}     # x/y are latitude/longitude
RELATIVE_ALT_FRAMES = {3, 6, 10, 11}     # altitude above home (terrain treated as home)
LOCAL_FRAMES = {1, 4, 7, 8, 9, 20, 21}   # x/y are metres


@dataclass(frozen=True)
class Geo:
    lat: float
    lon: float
    alt: float  # AMSL of ENU z = 0

    def to_geo(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        lat = self.lat + math.degrees(y / EARTH_RADIUS)
        lon = self.lon + math.degrees(x / (EARTH_RADIUS * math.cos(math.radians(self.lat))))
        return lat, lon, self.alt + z

    def to_enu(self, lat: float, lon: float) -> tuple[float, float]:
        y = math.radians(lat - self.lat) * EARTH_RADIUS
        x = math.radians(lon - self.lon) * EARTH_RADIUS * math.cos(math.radians(self.lat))
        return x, y


@dataclass(frozen=True)
class LocalFrame:
    """A vehicle's LOCAL_NED frame: origin at its home (ENU), axes north-east-down."""

    home: tuple[float, float, float]

    def ned(self, p: tuple[float, float, float]) -> tuple[float, float, float]:
        return (p[1] - self.home[1], p[0] - self.home[0], -(p[2] - self.home[2]))

    def enu(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        return (self.home[0] + e, self.home[1] + n, self.home[2] - d)


def vec_ned(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """An ENU vector in NED axes (and back: the map is its own inverse)."""
    return (v[1], v[0], -v[2])


def yaw_ned(yaw_enu: float) -> float:
    """ENU yaw (CCW from east) <-> NED yaw (CW from north); its own inverse."""
    return (math.pi / 2 - yaw_enu + math.pi) % (2 * math.pi) - math.pi
