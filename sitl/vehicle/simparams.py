"""The simulation's own inputs: the SIM_* parameter table (SIM_PARAMS, and VEHICLE_SIM_PARAMS with
the sensor faults of `SENSOR_FAULTS`: ArduPilot SITL's SIM_GPS1_*, SIM_ACC1_*, SIM_GYR1_*,
SIM_BARO_*, SIM_MAG1_FAIL and SIM_VIB_FREQ_* in ArduPilot's units, docs/sensors.md "Faults"),
their part of the changes applied at a tick (`apply_sim_pending`: the battery's charge, wind and
turbulence, the sensor faults into `SensorBank.set_fault`), and the rotor faults, one per-rotor
state written by `set_failures`, SIM_MOT_FAIL, SIM_ENGINE_FAIL / SIM_ENGINE_MUL and
MAV_CMD_INJECT_FAILURE.

Vehicle binds the public functions here as its methods of the same name; the others are called
with the vehicle as their first argument (`self`): they were its methods. Their `self` is the
Vehicle. `apply_sim_pending` is the SIM_* part of what was `_apply_pending`
(sitl.vehicle.parameters), which calls it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sitl.autopilot.events import EventKind
from sitl.inputs import (
    ACCEPTED,
    SLOW_THRUST_LOSS,
    CommandResult,
    InjectMotorFailure,
    MotorFailureType,
    Severity,
)
from sitl.physics.airframe import ARDUPILOT_MOTOR_OF_ROTOR
from sitl.physics.plant import HEALTHY, FailureKind, RotorFailure
from sitl.physics.sensors.bank import Fault
from sitl.physics.sensors.layout import RING
from sitl.vehicle import wind

#: SIM_* parameters: (name, is_int, min, max, description)
SIM_PARAMS: tuple[tuple[str, bool, float, float, str], ...] = (
    (
        "SIM_MOT_FAIL",
        True,
        0.0,
        4095.0,
        "bitmask: bit k-1 stops rotor k (paper numbering); reads back the rotors stopped now",
    ),
    (
        "SIM_ENGINE_FAIL",
        True,
        0.0,
        4095.0,
        "bitmask: bit k-1 scales ArduPilot motor k's command by SIM_ENGINE_MUL; reads back the "
        "motors scaled now",
    ),
    ("SIM_ENGINE_MUL", False, 0.0, 1.0, "command factor of the SIM_ENGINE_FAIL motors (0..1)"),
    ("SIM_WIND_SPD", False, 0.0, 60.0, "mean wind speed (m/s)"),
    (
        "SIM_WIND_DIR",
        False,
        0.0,
        360.0,
        "direction the wind comes from (deg, clockwise from north)",
    ),
    (
        "SIM_WIND_TURB",
        False,
        0.0,
        30.0,
        "Dryden turbulence: W20, the wind at 20 ft setting its intensity (m/s; sigma_w = 0.1 W20;"
        " light 7.7, moderate 15.4, severe 23.2; 0: off)",
    ),
    (
        "SIM_BATT_SOC",
        False,
        -1.0,
        100.0,
        "sets the battery's state of charge now (%); it drains on from there; -1: untouched",
    ),
)

# ArduPilot's LOCATION_SCALING_FACTOR: metres per degree of latitude (1e-7 deg: 0.011131884502 m)
M_PER_DEG_LAT = 111318.84502145034


@dataclass(frozen=True, slots=True)
class SensorFault:
    """A SIM_* parameter of ArduPilot SITL's that sets one sensor fault slot: its name, whether
    it is whole, its range in ArduPilot's unit, what it does, the `Fault` it sets and the factor
    from ArduPilot's unit to the slot's (the glitches' is worked out from home's latitude)."""

    name: str
    is_int: bool
    lo: float
    hi: float
    text: str
    fault: Fault
    scale: float = 1.0


SENSOR_FAULTS: tuple[SensorFault, ...] = (
    SensorFault("SIM_GPS1_ENABLE", True, 0, 1, "GNSS on (1) or lost (0: no fix)", Fault.GNSS_ENABLE),
    SensorFault(
        "SIM_GPS_DISABLE", True, 0, 1, "older name: 1 = GNSS lost (SIM_GPS1_ENABLE 0)",
        Fault.GNSS_ENABLE, -1.0,
    ),
    SensorFault(
        "SIM_GPS1_GLTCH_X", False, -1, 1, "GNSS glitch: latitude offset (deg)",
        Fault.GNSS_GLITCH_N_M, M_PER_DEG_LAT,
    ),
    SensorFault(
        "SIM_GPS1_GLTCH_Y", False, -1, 1, "GNSS glitch: longitude offset (deg)",
        Fault.GNSS_GLITCH_E_M, M_PER_DEG_LAT,
    ),
    SensorFault(
        "SIM_GPS1_GLTCH_Z", False, -1000, 1000, "GNSS glitch: altitude offset (m, up)",
        Fault.GNSS_GLITCH_D_M, -1.0,
    ),
    SensorFault(
        "SIM_GPS1_NOISE", False, 0, 100, "GNSS position wander (m, circle radius)",
        Fault.GNSS_WANDER_M,
    ),
    SensorFault(
        "SIM_GPS1_LAG_MS", True, 0, 500, "GNSS latency (ms)", Fault.GNSS_LAG_MS
    ),
    SensorFault(
        "SIM_GPS1_NUMSATS", True, 0, 64, "GNSS satellites (fewer than 4: no fix)",
        Fault.GNSS_NUMSATS,
    ),
    SensorFault(
        "SIM_GPS1_HZ", True, 1, 100, "GNSS rate (Hz; must divide the physics rate)",
        Fault.GNSS_RATE_HZ,
    ),
    SensorFault(
        "SIM_GPS1_LCKTIME", True, 0, 3600, "GNSS: no fix before this time after boot (s)",
        Fault.GNSS_LOCK_TIME_S,
    ),
    SensorFault("SIM_ACC1_BIAS_X", False, -20, 20, "accel bias x (m/s^2)", Fault.ACCEL_BIAS_X_M_S2),
    SensorFault("SIM_ACC1_BIAS_Y", False, -20, 20, "accel bias y (m/s^2)", Fault.ACCEL_BIAS_Y_M_S2),
    SensorFault("SIM_ACC1_BIAS_Z", False, -20, 20, "accel bias z (m/s^2)", Fault.ACCEL_BIAS_Z_M_S2),
    SensorFault("SIM_GYR1_BIAS_X", False, -1, 1, "gyro bias x (rad/s)", Fault.GYRO_BIAS_X_RAD_S),
    SensorFault("SIM_GYR1_BIAS_Y", False, -1, 1, "gyro bias y (rad/s)", Fault.GYRO_BIAS_Y_RAD_S),
    SensorFault("SIM_GYR1_BIAS_Z", False, -1, 1, "gyro bias z (rad/s)", Fault.GYRO_BIAS_Z_RAD_S),
    SensorFault(
        "SIM_ACC1_RND", False, 0, 100, "accel noise, uniform +-amplitude (m/s^2)",
        Fault.ACCEL_RND_M_S2,
    ),
    SensorFault(
        "SIM_GYR1_RND", False, 0, 100, "gyro noise, uniform +-amplitude (deg/s)",
        Fault.GYRO_RND_RAD_S, math.pi / 180.0,
    ),
    SensorFault(
        "SIM_VIB_FREQ_X", False, 0, 500, "x: the RND noises as a sine of this frequency (Hz)",
        Fault.VIB_FREQ_X_HZ,
    ),
    SensorFault(
        "SIM_VIB_FREQ_Y", False, 0, 500, "y: the RND noises as a sine of this frequency (Hz)",
        Fault.VIB_FREQ_Y_HZ,
    ),
    SensorFault(
        "SIM_VIB_FREQ_Z", False, 0, 500, "z: the RND noises as a sine of this frequency (Hz)",
        Fault.VIB_FREQ_Z_HZ,
    ),
    SensorFault(
        "SIM_BARO_RND", False, 0, 100, "baro altitude noise, uniform +-amplitude (m)",
        Fault.BARO_RND_M,
    ),
    SensorFault("SIM_BARO_DRIFT", False, -10, 10, "baro altitude drift (m/s)", Fault.BARO_DRIFT_M_S),
    SensorFault("SIM_BARO_DISABLE", True, 0, 1, "1: the baro gives no samples", Fault.BARO_DISABLE),
    SensorFault(
        "SIM_MAG1_FAIL", True, 0, 2, "compass: 1 no samples, 2 frozen reading", Fault.MAG_FAIL
    ),
)  # fmt: skip
SENSOR_FAULT_BY_NAME: dict[str, SensorFault] = {f.name: f for f in SENSOR_FAULTS}
#: the vehicle's whole SIM_* table: SIM_PARAMS (the physics' own, which the JSON backend's SIM
#: port serves too) and the sensor faults (our sensor models: ArduCopter has its own there)
VEHICLE_SIM_PARAMS = SIM_PARAMS + tuple(
    (f.name, f.is_int, f.lo, f.hi, f.text) for f in SENSOR_FAULTS
)
_GNSS_ENABLE_NAMES = ("SIM_GPS1_ENABLE", "SIM_GPS_DISABLE")


def sensor_fault_defaults(params: Any) -> dict[str, float]:
    """The sensor fault parameters' values at start: no fault; the GNSS's lag, satellites,
    rate and lock time as the parameter file has them (ArduPilot's own defaults: 100 ms, 10,
    5 Hz, 0 s)."""
    g = params.sensors.gnss
    out = {f.name: 0.0 for f in SENSOR_FAULTS}
    out.update(
        SIM_GPS1_ENABLE=1.0,
        SIM_GPS1_LAG_MS=float(g.lag_ms),
        SIM_GPS1_NUMSATS=float(g.numsats),
        SIM_GPS1_HZ=float(g.rate_hz),
        SIM_GPS1_LCKTIME=float(g.lock_time_s),
    )
    return out


def check_sim_value(self: Any, name: str, value: float) -> str:
    """Why `value` cannot be set for the SIM_* parameter `name` beyond its range ("" if it
    can): a GNSS rate that does not divide the physics rate, a lag beyond the ring buffer."""
    hz = self.params.rates.physics_hz
    if name == "SIM_GPS1_HZ" and hz % int(value):
        return f"{name} {value:g}: must divide {hz} Hz"
    if name == "SIM_GPS1_LAG_MS" and round(value * 1e-3 * hz) >= RING:
        return f"{name} {value:g}: expected under {RING * 1000 // hz} ms"
    return ""


def _fault_value(self: Any, f: SensorFault, value: float) -> float:
    """`value` (ArduPilot's unit) in the unit of `f.fault`'s slot."""
    if f.name == "SIM_GPS_DISABLE":
        return 1.0 - value
    if f.name == "SIM_GPS1_GLTCH_Y":  # degrees of longitude: shorter by cos(latitude)
        return value * f.scale * math.cos(math.radians(self.params.home.lat_deg))
    return value * f.scale


def fault_text(name: str, value: float) -> str:
    """What a STATUSTEXT says when the sensor fault parameter `name` is set to `value`."""
    if name in _GNSS_ENABLE_NAMES:
        lost = (value == 0.0) == (name == "SIM_GPS1_ENABLE")
        return f"{name} {value:g}: GNSS {'lost' if lost else 'restored'}"
    if name == "SIM_BARO_DISABLE":
        return f"{name} {value:g}: baro {'disabled' if value else 'restored'}"
    if name == "SIM_MAG1_FAIL":
        what = ("restored", "failed (no data)", "frozen")[int(value)]
        return f"{name} {value:g}: compass {what}"
    return f"Fault: {name} {value:g}"


def apply_sensor_faults(self: Any, changes: dict[str, float]) -> None:
    """The sensor fault parameters among `changes` into the sensor models (at the next tick),
    SIM_GPS1_ENABLE and SIM_GPS_DISABLE kept each other's inverse."""
    bank = self.plant.sensors
    for name, value in changes.items():
        f = SENSOR_FAULT_BY_NAME.get(name)
        if f is None:
            continue
        if name in _GNSS_ENABLE_NAMES:
            other = _GNSS_ENABLE_NAMES[1 - _GNSS_ENABLE_NAMES.index(name)]
            self._sim[other] = 1.0 - value
        bank.set_fault(f.fault, _fault_value(self, f, value))


def apply_sim_pending(self: Any, pending: dict[str, float]) -> None:
    """The SIM_* changes among `pending` (taken out of it) into effect: the battery's charge
    (SIM_BATT_SOC), the wind and turbulence."""
    sim_changed = False
    soc = pending.get("SIM_BATT_SOC")
    faults: dict[str, float] = {}
    for k in [k for k in pending if k.startswith("SIM_")]:
        self._sim[k] = pending.pop(k)
        if k in SENSOR_FAULT_BY_NAME:
            faults[k] = self._sim[k]
        else:
            sim_changed = True
    if faults:
        apply_sensor_faults(self, faults)
    if soc is not None and soc >= 0.0:
        b = self.params.battery
        if b.unlimited:
            self._event(
                EventKind.FAULT_BATTERY, "SIM_BATT_SOC: unlimited battery", Severity.WARNING
            )
        else:
            self.plant.set_charge_used((b.initial_soc - soc / 100.0) * b.capacity_ah)
            self._event(
                EventKind.FAULT_BATTERY,
                f"SIM_BATT_SOC: battery at {soc:g} %",
                Severity.WARNING,
                soc,
            )
    if sim_changed:
        wind.sim_wind_changed(self)


# Rotor failures: one per-rotor state (the plant's), written four ways (the scenario API's
# `set_failures`, SIM_MOT_FAIL, SIM_ENGINE_FAIL / SIM_ENGINE_MUL, MAV_CMD_INJECT_FAILURE as
# `InjectMotorFailure`); each write replaces the state of the rotors it names, so the last
# write wins, and SIM_MOT_FAIL / SIM_ENGINE_FAIL read back what the state is now.


def set_failures(self: Any, failures: tuple[RotorFailure, ...] | list[RotorFailure]) -> None:
    """Rotor failures in the plant (12, paper order; the autopilot is not told)."""
    self.plant.set_failures(failures)
    sync_failures(self)


def sync_failures(self: Any) -> None:
    """SIM_MOT_FAIL and SIM_ENGINE_FAIL as the rotors are now: the paper rotors stopped, the
    ArduPilot motors whose command is scaled."""
    f = self.plant.failures
    self._sim["SIM_MOT_FAIL"] = float(
        sum(1 << i for i in range(12) if f[i].kind is FailureKind.STOPPED)
    )
    self._sim["SIM_ENGINE_FAIL"] = float(
        sum(
            1 << (ARDUPILOT_MOTOR_OF_ROTOR[i] - 1)
            for i in range(12)
            if f[i].kind is FailureKind.COMMAND_SCALE
        )
    )


def set_failure_param(self: Any, name: str, value: float) -> None:
    """SIM_MOT_FAIL / SIM_ENGINE_FAIL / SIM_ENGINE_MUL (checked), applied now: a set bit
    gives that rotor the parameter's failure, a clear bit heals a rotor that had it (other
    failures stay); SIM_ENGINE_MUL sets the factor of the motors SIM_ENGINE_FAIL scales."""
    old = self.plant.failures
    if name == "SIM_ENGINE_MUL":
        self._sim[name] = value
        fails = tuple(
            RotorFailure(FailureKind.COMMAND_SCALE, value)
            if f.kind is FailureKind.COMMAND_SCALE
            else f
            for f in old
        )
    else:
        mask = int(value)
        if name == "SIM_MOT_FAIL":
            kind, new, bits = FailureKind.STOPPED, RotorFailure(FailureKind.STOPPED), range(12)
        else:
            kind = FailureKind.COMMAND_SCALE
            new = RotorFailure(kind, self._sim["SIM_ENGINE_MUL"])
            bits = (m - 1 for m in ARDUPILOT_MOTOR_OF_ROTOR)  # type: ignore[assignment]
        fails = tuple(
            new if mask >> bit & 1 else (HEALTHY if f.kind is kind else f)
            for bit, f in zip(bits, old, strict=True)
        )
    self.set_failures(fails)


def inject_failure(self: Any, cmd: InjectMotorFailure) -> CommandResult:
    new = {
        MotorFailureType.OK: HEALTHY,
        MotorFailureType.OFF: RotorFailure(FailureKind.STOPPED),
        MotorFailureType.STUCK: RotorFailure(FailureKind.STUCK),
        MotorFailureType.SLOW: RotorFailure(FailureKind.THRUST_LOSS, SLOW_THRUST_LOSS),
    }[cmd.failure]
    fails = list(self.plant.failures)
    for r in cmd.rotors:
        fails[r - 1] = new
    self.set_failures(fails)
    what = {
        MotorFailureType.OK: "healthy",
        MotorFailureType.OFF: "off",
        MotorFailureType.STUCK: "stuck",
        MotorFailureType.SLOW: f"thrust -{SLOW_THRUST_LOSS:.0%}",
    }[cmd.failure]
    rotors = sorted(set(cmd.rotors))
    who = "all rotors" if len(rotors) == 12 else "rotor " + ",".join(map(str, rotors))
    self._event(EventKind.FAULT_MOTOR, f"Fault: {who} {what}", Severity.WARNING, len(rotors))
    return ACCEPTED


def init_state(self: Any) -> None:
    """The SIM_* parameters at their defaults, no parameter change pending."""
    self._sim = {
        "SIM_MOT_FAIL": 0.0,  # these three mirror the plant's rotor failures (_sync_failures)
        "SIM_ENGINE_FAIL": 0.0,
        "SIM_ENGINE_MUL": 1.0,
        "SIM_WIND_SPD": 0.0,
        "SIM_WIND_DIR": 0.0,
        "SIM_WIND_TURB": 0.0,
        "SIM_BATT_SOC": -1.0,
        **sensor_fault_defaults(self.params),
    }
    self._pending = {}
