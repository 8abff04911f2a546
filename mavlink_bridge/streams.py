"""Telemetry streams: which messages are sent unasked, at what default rate, and how each is built.

Every stream has a default rate, a MAVLink parameter (`SR_*`, Hz, 0 = off) that a ground station
may change, and a builder that turns one `VehicleTelemetry` snapshot into one message. Each peer
keeps its own schedule (see `handlers.PeerLink`): SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM from
one client do not change what another receives. Intervals run in sim time, in whole physics ticks.

The sensor streams (RAW_IMU, SCALED_IMU2, SCALED_PRESSURE, GPS_RAW_INT, VIBRATION,
DISTANCE_SENSOR, RANGEFINDER) read the sensor models' latest samples (`Vehicle.sensors`, never
`take_imu`: those sums are the autopilot's), EKF_STATUS_REPORT the estimator, SIMSTATE and
SIM_STATE the plant's truth; ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED,
GLOBAL_POSITION_INT and VFR_HUD report the AHRS (`nav_of`: the estimate with AHRS_EKF_TYPE 3,
the truth with 10); SYS_STATUS's sensor bits come from `sensor_status`.

Field limits (MAVLink spec): a 24S pack (79-100.8 V) does not fit the uint16 millivolt fields, so
SYS_STATUS.voltage_battery says "not sent" (UINT16_MAX) and BATTERY_STATUS carries cell 0 = 65534
and cell 1 = the rest; a current that does not fit the int16 centiampere fields is sent as -1
("not measured"): the 12-motor pack draws several hundred amperes. SYS_STATUS errors_comm counts
bad frames and refused inputs, errors_count1 internal handler errors (a bug: expected 0),
errors_count2 messages that could not be encoded.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavlink_bridge import sensor_fields as sf
from mavlink_bridge.handlers import Context
from mavlink_bridge.pilot import rc_channels_pwm
from mavlink_bridge.sensor_status import ekf_type, sensor_bits
from mavlink_bridge.wire import (
    INT16_MAX,
    UINT16_MAX,
    args_packer,
    clamp_int,
    fits_or,
    mavlink,
    payload,
)
from sitl.autopilot.estimator_layout import EkfType
from sitl.inputs import FlightMode
from sitl.physics.airframe import ARDUPILOT_MOTOR_OF_ROTOR
from sitl.vehicle.plant_sample import PlantSample
from sitl.vehicle.telemetry import VehicleTelemetry

# ArduPilot's motor n is paper rotor ROTOR_OF_AP_MOTOR[n-1] (1-based), README's table: the
# inverse of sitl.physics.airframe's ARDUPILOT_MOTOR_OF_ROTOR, (7, 1, 2, 8, 9, 3, 4, 10, 11, 5, 6, 12).
ROTOR_OF_AP_MOTOR = tuple(
    ARDUPILOT_MOTOR_OF_ROTOR.index(n) + 1 for n in range(1, len(ARDUPILOT_MOTOR_OF_ROTOR) + 1)
)

# ArduCopter modes that run the position controller: base_mode GUIDED_ENABLED (8).
_GUIDED_FLAG_MODES = frozenset(
    {FlightMode.AUTO, FlightMode.GUIDED, FlightMode.LOITER, FlightMode.RTL, FlightMode.LAND}
)

Builder = Callable[[Context, "VehicleTelemetry"], Any]


class StreamView:
    """What the stream builders read at one tick: time, mode, arming, home and the vehicle's
    `PlantSample` (position, velocity and attitude read cheaply: most publish ticks carry only
    ATTITUDE, positions and GPS); any other field from the vehicle's full telemetry, built at
    most once per tick. The builders only format: every number comes from the vehicle.
    Every field has the value `Vehicle.telemetry()` gives it (a test compares every stream)."""

    __slots__ = (
        "_bridge", "time_us", "mode", "armed", "home_ned_m", "plant", "_geodetic", "_esc", "_nav",
    )  # fmt: skip

    def __init__(self, bridge: Context) -> None:
        v = bridge.vehicle
        self._bridge = bridge
        self.time_us = v.time_us
        self.mode = v.mode
        self.armed = v.armed
        self.home_ned_m = v.home
        self.plant = PlantSample(v.plant)
        self._geodetic: tuple[float, float, float] | None = None
        self._esc: tuple[list[int], list[int], list[int]] | None = None
        self._nav: Any = None

    def nav(self) -> Any:
        """The vehicle as the streams report it (`nav_of`), once per tick."""
        if self._nav is None:
            self._nav = nav_of(self._bridge.vehicle, self.plant)
        return self._nav

    def geodetic(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m AMSL) of the reported position, once per tick."""
        if self._geodetic is None:
            self._geodetic = self._bridge.origin.to_geodetic(*self.nav().pos_ned_m)
        return self._geodetic

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bridge.telemetry(), name)


@dataclass(frozen=True, slots=True)
class NavSample:
    """The estimate at one tick, with the field names of `PlantSample` that the streams read
    (frames and units as there: NED, FRD, w-first quaternion body to NED)."""

    q_body_to_ned: tuple[float, float, float, float]
    euler_rad: tuple[float, float, float]
    rates_frd_rad_s: tuple[float, float, float]  # gyro minus the estimated bias
    pos_ned_m: tuple[float, float, float]  # from home
    vel_ned_m_s: tuple[float, float, float]


def nav_of(vehicle: Any, plant: Any) -> Any:
    """What ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, GLOBAL_POSITION_INT and VFR_HUD
    report: the estimate with AHRS_EKF_TYPE 3 (what the loops fly on, as ArduCopter reports its
    AHRS), the plant's truth `plant` with 10 (ArduPilot's SITL AHRS). The truth is always in
    SIMSTATE and SIM_STATE."""
    if ekf_type(vehicle) is not EkfType.NAVEKF3:
        return plant
    e = vehicle.estimator
    return NavSample(e.q_body_to_ned, e.euler_rad, e.rates_frd_rad_s, e.pos_ned_m, e.vel_ned_m_s)


def _nav(b: Context, t: Any) -> Any:
    if isinstance(t, StreamView):
        return t.nav()
    return nav_of(b.vehicle, t.plant)


def _geodetic(b: Context, t: Any) -> tuple[float, float, float]:
    if isinstance(t, StreamView):
        return t.geodetic()
    x, y, z = _nav(b, t).pos_ned_m
    return b.origin.to_geodetic(x, y, z)  # type: ignore[no-any-return]


Fields = Callable[[Context, "VehicleTelemetry"], tuple[Any, ...]]


@dataclass(frozen=True, slots=True)
class Stream:
    """One telemetry stream. `fields(bridge, telemetry)` gives the message's fields in its
    `*_encode` order; the bridge packs them straight into the payload (`wire.args_packer`, the
    bytes pymavlink would pack) and `build` makes the pymavlink message of the same fields (for
    replies, tests). A stream with no `fields` (MISSION_CURRENT: missions.py builds it) goes
    through `build` and `wire.payload`."""

    name: str  # MAVLink message name
    msg_id: int
    default_hz: float
    param: str  # the SR_* parameter holding the default rate (Hz)
    group: int  # MAV_DATA_STREAM group for REQUEST_DATA_STREAM
    build: Builder
    fields: Fields | None = None
    packer: Callable[..., bytes] | None = None  # wire.args_packer of the message class
    crc_extra: int = 0

    def payload(self, b: Context, t: Any) -> bytes | None:
        """The payload this stream sends at `t` (for `wire.frame_v2`; None: pymavlink packs it)."""
        if self.packer is not None:
            return self.packer(*self.fields(b, t))  # type: ignore[misc]
        p = payload(self.build(b, t))
        return None if p is None else p[2]


def _stream(name: str, hz: float, param: str, group: int, fields: Fields) -> Stream:
    """A stream packed straight from `fields`; its `build` encodes the same fields with pymavlink."""
    msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
    cls = mavlink.mavlink_map[msg_id]
    encode = f"{name.lower()}_encode"

    def build(b: Context, t: Any) -> Any:
        return getattr(b.mav, encode)(*fields(b, t))

    return Stream(name, msg_id, hz, param, group, build, fields, args_packer(cls), cls.crc_extra)


def base_mode(t: VehicleTelemetry) -> int:
    """ArduCopter's base_mode: 89 disarmed / 217 armed in a position-controlled mode, 81 / 209 otherwise."""
    bm = (
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    )
    if t.mode in _GUIDED_FLAG_MODES:
        bm |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    if t.armed:
        bm |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    return bm


def _ms(t: VehicleTelemetry) -> int:
    return (t.time_us // 1000) & 0xFFFFFFFF


def _heartbeat(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    return (
        b.mav_type,
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode(t),
        int(t.mode),
        int(t.system_status),
    )


def _attitude(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    p = _nav(b, t)
    return (_ms(t), *p.euler_rad, *p.rates_frd_rad_s)


def _attitude_quaternion(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    p = _nav(b, t)
    return (_ms(t), *p.q_body_to_ned, *p.rates_frd_rad_s)


def _local_position(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    p = _nav(b, t)
    return (_ms(t), *p.pos_ned_m, *p.vel_ned_m_s)


def _cdeg_heading(yaw_rad: float) -> int:
    return clamp_int(
        math.degrees(yaw_rad) % 360.0 * 100.0, 0, 35999, UINT16_MAX
    )  # NaN: UINT16_MAX, unknown


def _cm_s(v: float) -> int:
    return clamp_int(v * 100.0, -INT16_MAX, INT16_MAX, 0)


def _global_position(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    nav = _nav(b, t)
    z = nav.pos_ned_m[2]
    lat, lon, alt = _geodetic(b, t)
    vx, vy, vz = nav.vel_ned_m_s
    home_ned = getattr(t, "home_ned_m", None)
    rel_mm = (home_ned[2] - z if home_ned is not None else alt - t.home_alt_m) * 1000.0
    return (
        _ms(t),
        round(lat * 1e7),
        round(lon * 1e7),
        clamp_int(alt * 1000.0, -(2**31), 2**31 - 1, 0),
        clamp_int(rel_mm, -(2**31), 2**31 - 1, 0),
        _cm_s(vx),
        _cm_s(vy),
        _cm_s(vz),
        _cdeg_heading(nav.euler_rad[2]),
    )


def _gps_raw(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    """GPS_RAW_INT from the GNSS model's last sample (fix, noise, dilutions, accuracies)."""
    return sf.gps_raw_int(t.time_us, b.vehicle.sensors.gnss(), b.origin)


def _throttle_pct(t: VehicleTelemetry) -> float:
    vbus = t.plant.battery_v
    if not vbus > 0:
        return 0.0
    volts = t.plant.motor_voltage_v
    return 100.0 * sum(volts) / (len(volts) * vbus)


def _vfr_hud(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    nav = _nav(b, t)
    vx, vy, vz = nav.vel_ned_m_s
    gs = math.hypot(vx, vy)
    heading = clamp_int(math.degrees(nav.euler_rad[2]) % 360.0, 0, 359, 0) % 360
    alt = b.origin.alt_m - nav.pos_ned_m[2]
    return (gs, gs, heading, clamp_int(_throttle_pct(t), 0, 100, 0), alt, -vz)


def _current_ca(amps: float) -> int:
    return fits_or(amps * 100.0, -INT16_MAX, INT16_MAX, -1)


def _sys_status(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    present, enabled, health = sensor_bits(b.vehicle, t.armable)
    return (
        present,
        enabled,
        health,
        0,
        fits_or(t.plant.battery_v * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX),
        _current_ca(t.plant.battery_a),
        clamp_int(t.battery_remaining_pct, 0, 100, -1),
        0,
        min(b.errors_comm, UINT16_MAX),
        min(b.handler_errors, UINT16_MAX),
        min(b.encode_errors, UINT16_MAX),
        0,
        0,
    )


def battery_cells_mv(volts: float) -> list[int]:
    """BATTERY_STATUS.voltages: the pack voltage spread over cells of at most 65534 mV (MAVLink spec)."""
    cells = [UINT16_MAX] * 10
    mv = clamp_int(volts * 1000.0, 0, 10 * (UINT16_MAX - 1), 0)
    i = 0
    while i < 10:
        cells[i] = min(mv, UINT16_MAX - 1)
        mv -= cells[i]
        i += 1
        if mv <= 0:
            break
    return cells


def _battery_status(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    consumed_mah = clamp_int(t.plant.charge_used_ah * 1000.0, -1, 2**31 - 1, -1)
    return (
        0,
        mavlink.MAV_BATTERY_FUNCTION_ALL,
        mavlink.MAV_BATTERY_TYPE_LIPO,
        INT16_MAX,
        battery_cells_mv(t.plant.battery_v),
        _current_ca(t.plant.battery_a),
        consumed_mah,
        -1,
        clamp_int(t.battery_remaining_pct, 0, 100, -1),
        0,
        int(getattr(t, "battery_state", mavlink.MAV_BATTERY_CHARGE_STATE_OK)),
    )


def home_geodetic(
    b: Context, t: VehicleTelemetry
) -> tuple[float, float, float, tuple[float, float, float]]:
    """Home as (lat_deg, lon_deg, alt_m AMSL, local NED m), through the same tangent plane as every position."""
    ned = getattr(t, "home_ned_m", None)
    if ned is None:
        ned = b.origin.to_ned(t.home_lat_deg, t.home_lon_deg, t.home_alt_m)
    lat, lon, alt = b.origin.to_geodetic(*ned)
    return lat, lon, alt, tuple(ned)  # type: ignore[return-value]


def _home_position(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    lat, lon, alt, (hx, hy, hz) = home_geodetic(b, t)
    return (
        round(lat * 1e7),
        round(lon * 1e7),
        clamp_int(alt * 1000.0, -(2**31), 2**31 - 1, 0),
        hx,
        hy,
        hz,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        t.time_us,
    )


def _extended_sys_state(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    return (mavlink.MAV_VTOL_STATE_UNDEFINED, int(t.landed_state))


_AP_MOTOR_INDEX = tuple(r - 1 for r in ROTOR_OF_AP_MOTOR)


def _pwm(t: VehicleTelemetry) -> list[int]:
    """The 12 outputs in ArduPilot's motor order: 1000 + 1000 * duty (ESC volts / bus volts), as
    clamp_int(..., 1000, 2000, 1000) gives it (inline: twelve calls a message); 1000 disarmed."""
    vbus = t.plant.battery_v
    if not t.armed or not vbus > 0:
        return [1000] * len(_AP_MOTOR_INDEX)
    volts = t.plant.motor_voltage_v
    out = []
    for i in _AP_MOTOR_INDEX:
        v = 1000.0 + 1000.0 * (volts[i] / vbus)
        p = round(v) if math.isfinite(v) else 1000
        out.append(1000 if p < 1000 else 2000 if p > 2000 else p)
    return out


def _servo_output(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    pwm = _pwm(t)
    return (t.time_us & 0xFFFFFFFF, 0, *pwm[:8], *pwm[8:12], 0, 0, 0, 0)


def _rc_channels(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    """The 18 channels as the overrides hold them now (MANUAL_CONTROL's sticks as PWM on 1-4,
    RC_CHANNELS_OVERRIDE's values; UINT16_MAX where nothing does); chancount: the highest channel
    with a value. A pilot input set on the vehicle directly shows on 1-4."""
    chans = [v or UINT16_MAX for v in rc_channels_pwm(b)]  # type: ignore[arg-type]
    p = t.pilot
    if p is not None and chans[:4] == [UINT16_MAX] * 4:
        chans[:4] = [
            clamp_int(1500 + 500 * p.roll, 1000, 2000, 1500),
            clamp_int(1500 + 500 * p.pitch, 1000, 2000, 1500),
            clamp_int(1000 + 1000 * p.throttle, 1000, 2000, 1000),
            clamp_int(1500 + 500 * p.yaw, 1000, 2000, 1500),
        ]
    count = max((i + 1 for i, v in enumerate(chans) if v != UINT16_MAX), default=0)
    return (_ms(t), count, *chans, 254 if count else 255)


def _esc_values(t: Any) -> tuple[list[int], list[int], list[int]]:
    """(rpm, cV, cA) of the 12 motors in ArduPilot's order, once per tick for the three ESC streams."""
    if isinstance(t, StreamView):
        if t._esc is None:
            t._esc = _esc_compute(t)
        return t._esc
    return _esc_compute(t)


def _esc_compute(t: Any) -> tuple[list[int], list[int], list[int]]:
    p = t.plant
    speeds, volts, amps = p.motor_speed_rad_s, p.motor_voltage_v, p.motor_current_a
    rpm, volt, cur = [], [], []
    for rotor in ROTOR_OF_AP_MOTOR:
        i = rotor - 1
        rpm.append(clamp_int(abs(speeds[i]) * 60.0 / (2 * math.pi), 0, UINT16_MAX, 0))
        volt.append(clamp_int(volts[i] * 100.0, 0, UINT16_MAX, 0))
        cur.append(clamp_int(abs(amps[i]) * 100.0, 0, UINT16_MAX, 0))
    return rpm, volt, cur


_ZEROS = (0, 0, 0, 0)


def _esc(b: Context, t: VehicleTelemetry, first: int) -> tuple[Any, ...]:
    rpm, volt, cur = _esc_values(t)
    k = slice(first, first + 4)
    return (_ZEROS, volt[k], cur[k], _ZEROS, rpm[k], _ZEROS)


def _system_time(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    return (b.epoch_us + t.time_us, _ms(t))


def _mission_current(b: Context, t: VehicleTelemetry) -> Any:
    from mavlink_bridge.missions import (
        mission_current_message,
    )  # one builder for the stream and the on-change sends

    return mission_current_message(b, t)


def _current_mode(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    from mavlink_bridge.identity import standard_mode_of

    return (standard_mode_of(t.mode), int(t.mode), int(t.mode))


def _modes_monitor(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    return (0,)


def _raw_imu(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    bank = b.vehicle.sensors  # the latest samples (never take_imu: the autopilot's sums)
    return sf.raw_imu(t.time_us, bank.imu(), bank.mag(), bank.baro().temperature_k)


def _scaled_imu2(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    bank = b.vehicle.sensors
    return sf.scaled_imu2(t.time_us, bank.imu(), bank.mag(), bank.baro().temperature_k)


def _scaled_pressure(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    return sf.scaled_pressure(t.time_us, b.vehicle.sensors.baro())


def _ekf_status(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    return sf.ekf_status_report(b.vehicle.estimator.status_report())


def _vibration(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    v = b.vehicle.sensors.vibration()
    return sf.vibration(t.time_us, v.vibe_frd_m_s2, (v.clips, 0, 0))  # one accelerometer


def _distance_sensor(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    v = b.vehicle
    r = v.params.sensors.rangefinder
    return sf.distance_sensor(t.time_us, v.sensors.rangefinder(), r.min_m, r.max_m)


def _rangefinder(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    return sf.rangefinder(b.vehicle.sensors.rangefinder())


def _simstate(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    return sf.simstate(t.plant, b.origin)


def _sim_state(b: Context, t: VehicleTelemetry) -> tuple[Any, ...]:
    return sf.sim_state(t.plant, b.origin)


_m = mavlink
_G_RAW, _G_EXT, _G_RC, _G_POS = (
    _m.MAV_DATA_STREAM_RAW_SENSORS,
    _m.MAV_DATA_STREAM_EXTENDED_STATUS,
    _m.MAV_DATA_STREAM_RC_CHANNELS,
    _m.MAV_DATA_STREAM_POSITION,
)
_G_X1, _G_X2, _G_X3 = (
    _m.MAV_DATA_STREAM_EXTRA1,
    _m.MAV_DATA_STREAM_EXTRA2,
    _m.MAV_DATA_STREAM_EXTRA3,
)
_NONE = -1  # not in any REQUEST_DATA_STREAM group

STREAMS: tuple[Stream, ...] = (
    _stream("HEARTBEAT", 1.0, "SR_HEARTBEAT", _NONE, _heartbeat),
    _stream("ATTITUDE", 25.0, "SR_ATTITUDE", _G_X1, _attitude),
    _stream("ATTITUDE_QUATERNION", 25.0, "SR_ATT_QUAT", _G_X1, _attitude_quaternion),
    _stream("LOCAL_POSITION_NED", 10.0, "SR_LOCAL_POS", _G_POS, _local_position),
    _stream("GLOBAL_POSITION_INT", 10.0, "SR_GLOBAL_POS", _G_POS, _global_position),
    _stream("GPS_RAW_INT", 5.0, "SR_GPS_RAW", _G_EXT, _gps_raw),
    _stream("VFR_HUD", 4.0, "SR_VFR_HUD", _G_X2, _vfr_hud),
    _stream("SYS_STATUS", 2.0, "SR_SYS_STATUS", _G_EXT, _sys_status),
    _stream("BATTERY_STATUS", 1.0, "SR_BATTERY", _G_X3, _battery_status),
    _stream("HOME_POSITION", 1.0, "SR_HOME", _G_EXT, _home_position),
    _stream("EXTENDED_SYS_STATE", 1.0, "SR_EXT_SYS_STATE", _G_EXT, _extended_sys_state),
    _stream("SERVO_OUTPUT_RAW", 4.0, "SR_SERVO_OUT", _G_RC, _servo_output),
    _stream("RC_CHANNELS", 2.0, "SR_RC_CHANNELS", _G_RC, _rc_channels),
    _stream("ESC_TELEMETRY_1_TO_4", 2.0, "SR_ESC_TELEM", _G_X1, lambda b, t: _esc(b, t, 0)),
    _stream("ESC_TELEMETRY_5_TO_8", 2.0, "SR_ESC_TELEM", _G_X1, lambda b, t: _esc(b, t, 4)),
    _stream("ESC_TELEMETRY_9_TO_12", 2.0, "SR_ESC_TELEM", _G_X1, lambda b, t: _esc(b, t, 8)),
    _stream("SYSTEM_TIME", 1.0, "SR_SYSTEM_TIME", _G_X3, _system_time),
    Stream(
        "MISSION_CURRENT",
        _m.MAVLINK_MSG_ID_MISSION_CURRENT,
        1.0,
        "SR_MISSION_CUR",
        _G_EXT,
        _mission_current,
    ),
    _stream("CURRENT_MODE", 1.0, "SR_CURRENT_MODE", _NONE, _current_mode),
    _stream("AVAILABLE_MODES_MONITOR", 0.2, "SR_MODES_MON", _NONE, _modes_monitor),
    # the sensors, the estimator and the truth (docs/mavlink.md, "Sensor streams")
    _stream("RAW_IMU", 2.0, "SR_RAW_SENS", _G_RAW, _raw_imu),
    _stream("SCALED_IMU2", 2.0, "SR_RAW_SENS", _G_RAW, _scaled_imu2),
    _stream("SCALED_PRESSURE", 2.0, "SR_RAW_SENS", _G_RAW, _scaled_pressure),
    _stream("EKF_STATUS_REPORT", 3.0, "SR_EKF_STATUS", _G_X3, _ekf_status),
    _stream("VIBRATION", 3.0, "SR_VIBRATION", _G_X3, _vibration),
    _stream("DISTANCE_SENSOR", 3.0, "SR_DIST_SENSOR", _G_X3, _distance_sensor),
    _stream("RANGEFINDER", 3.0, "SR_DIST_SENSOR", _G_X3, _rangefinder),
    _stream("SIMSTATE", 10.0, "SR_SIMSTATE", _G_X1, _simstate),
    _stream("SIM_STATE", 10.0, "SR_SIMSTATE", _G_X1, _sim_state),
)

STREAM_BY_ID: dict[int, Stream] = {s.msg_id: s for s in STREAMS}
STREAM_PARAMS: tuple[str, ...] = tuple(dict.fromkeys(s.param for s in STREAMS))
DEFAULT_HZ: dict[str, float] = {s.param: s.default_hz for s in STREAMS}
MAX_STREAM_HZ = 250.0  # the autopilot rate: SET_MESSAGE_INTERVAL below 4 ms is DENIED
