"""Frames: the mission's ENU world (x east, y north, z up) and each vehicle's local NED
frame, whose origin is the vehicle's home.  Yaw: ENU counter-clockwise from east,
NED clockwise from north.  Pure functions."""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]


def enu_to_ned(p: Vec3, home: Vec3) -> Vec3:
    return (p[1] - home[1], p[0] - home[0], -(p[2] - home[2]))


def ned_to_enu(n: Vec3, home: Vec3) -> Vec3:
    return (n[1] + home[0], n[0] + home[1], -n[2] + home[2])


def enu_vec_to_ned(v: Vec3) -> Vec3:
    """A velocity or acceleration (no origin shift)."""
    return (v[1], v[0], -v[2])


def ned_vec_to_enu(v: Vec3) -> Vec3:
    return (v[1], v[0], -v[2])


def yaw_enu_to_ned(yaw: float) -> float:
    return wrap(math.pi / 2 - yaw)


def yaw_ned_to_enu(yaw: float) -> float:
    return wrap(math.pi / 2 - yaw)


def wrap(a: float) -> float:
    """Angle into [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * x - s * y, s * x + c * y)
