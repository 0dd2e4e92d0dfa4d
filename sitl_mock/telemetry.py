"""Telemetry messages built from a simulated vehicle's state (pure: vehicle in, message out)."""

from __future__ import annotations

import math

from sitl_mock.frames import vec_ned, yaw_ned

# SYS_STATUS sensor bits
GYRO, ACCEL, MAG, BARO, GPS = 1, 2, 4, 8, 32
RATE_CTRL, ATT_CTRL, YAW_POS, ALT_CTRL, XY_CTRL, MOTORS = 1024, 2048, 4096, 8192, 16384, 32768
AHRS, BATTERY, PREARM = 1 << 21, 1 << 25, 1 << 28
SENSORS = GYRO | ACCEL | MAG | BARO | GPS | RATE_CTRL | ATT_CTRL | YAW_POS | ALT_CTRL | XY_CTRL \
    | MOTORS | AHRS | BATTERY | PREARM

BASE_CUSTOM, BASE_ARMED = 1, 128
STATE_STANDBY, STATE_ACTIVE, STATE_CRITICAL = 3, 4, 5
INT16_MAX, UINT16_MAX = 32767, 65535

CAP_PX4 = (1 | 4 | 8 | 16 | 64 | 128 | 256 | 1024 | 2048 | 8192)      # + bytewise params
CAP_ARDUPILOT = (1 | 2 | 4 | 8 | 64 | 128 | 256 | 1024 | 2048 | 8192 | 131072)  # + c-cast


def time_boot_ms(v) -> int:
    return int((v.clock.now() - getattr(v, "boot_t0", 0.0)) * 1000) & 0xFFFFFFFF


def heartbeat(v, mav):
    base = BASE_CUSTOM | (BASE_ARMED if v.armed else 0)
    status = STATE_CRITICAL if v.battery_pct < v.battery_critical_pct else (
        STATE_ACTIVE if v.armed else STATE_STANDBY)
    return mav.heartbeat_encode(v.mav_type, v.flavour.autopilot, base, v.mode.custom_mode, status, 3)


def sys_status(v, mav):
    health = SENSORS if v.ready() else SENSORS & ~(PREARM | GPS)
    return mav.sys_status_encode(SENSORS, SENSORS, health, 250, int(v.voltage() * 1000),
                                 int(v.current_a() * 100), int(round(v.battery_pct)),
                                 0, 0, 0, 0, 0, 0)


def battery_status(v, mav):
    cells = [UINT16_MAX] * 10
    per_cell = int(v.voltage() / v.cells * 1000)
    for k in range(v.cells):
        cells[k] = per_cell
    return mav.battery_status_encode(0, 1, 1, INT16_MAX, cells, int(v.current_a() * 100),
                                     int(v.consumed_mah()), -1, int(round(v.battery_pct)),
                                     int(v.time_remaining_s()), 1 if v.battery_pct > 20 else 2)


def attitude(v, mav):
    roll, pitch = v.dyn.attitude()
    return mav.attitude_encode(time_boot_ms(v), roll, pitch, yaw_ned(v.dyn.yaw), 0.0, 0.0,
                               -v.dyn.yaw_speed)


def local_position_ned(v, mav):
    n, e, d = v.local.ned(v.reported_position())
    vn, ve, vd = vec_ned(v.reported_velocity())
    return mav.local_position_ned_encode(time_boot_ms(v), n, e, d, vn, ve, vd)


def global_position_int(v, mav):
    x, y, z = v.reported_position()
    lat, lon, alt = v.geo.to_geo(x, y, z)
    vn, ve, vd = vec_ned(v.velocity)
    hdg = int(round(math.degrees(yaw_ned(v.dyn.yaw)) * 100)) % 36000
    return mav.global_position_int_encode(time_boot_ms(v), int(round(lat * 1e7)),
                                          int(round(lon * 1e7)), int(round(alt * 1000)),
                                          int(round((z - v.home[2]) * 1000)), int(vn * 100),
                                          int(ve * 100), int(vd * 100), hdg)


def gps_raw_int(v, mav):
    x, y, z = v.position
    lat, lon, alt = v.geo.to_geo(x, y, z)
    vx, vy, _ = v.velocity
    speed = math.hypot(vx, vy)
    cog = int(round(math.degrees(math.atan2(vx, vy)) * 100)) % 36000 if speed > 0.1 else 65535
    fix = 3 if v.ready() else 0
    return mav.gps_raw_int_encode(int(v.clock.now() * 1e6), fix, int(round(lat * 1e7)),
                                  int(round(lon * 1e7)), int(round(alt * 1000)), 80, 120,
                                  int(speed * 100), cog, 14 if fix else 0)


def extended_sys_state(v, mav):
    return mav.extended_sys_state_encode(0, v.landed_state())


def mission_current(v, mav):
    r = v.runner
    total = len(v.mission.items(0))
    return mav.mission_current_encode(r.current, total, r.state, 0)


def gripper(v, mav):
    return mav.named_value_int_encode(time_boot_ms(v), b"gripper", v.gripper_state)


def home_position(v, mav):
    lat, lon, alt = v.geo.to_geo(*v.home)
    q = [math.cos(v.home_yaw_ned / 2), 0.0, 0.0, math.sin(v.home_yaw_ned / 2)]
    return mav.home_position_encode(int(round(lat * 1e7)), int(round(lon * 1e7)),
                                    int(round(alt * 1000)), 0.0, 0.0, 0.0, q, 0.0, 0.0, 0.0,
                                    int(v.clock.now() * 1e6))


def autopilot_version(v, mav):
    caps = CAP_PX4 if v.flavour.name == "px4" else CAP_ARDUPILOT
    version = (1 << 24) | (14 << 16) | (0 << 8) | 255 if v.flavour.name == "px4" \
        else (4 << 24) | (5 << 16) | (0 << 8) | 255
    return mav.autopilot_version_encode(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                        0, 0, 0x4D4F5254000000 + v.system_id)


ENCODERS = {
    0: heartbeat, 1: sys_status, 24: gps_raw_int, 30: attitude, 32: local_position_ned,
    33: global_position_int, 42: mission_current, 147: battery_status,
    148: autopilot_version, 242: home_position, 245: extended_sys_state, 252: gripper,
}
