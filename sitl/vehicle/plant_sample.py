"""PlantSample: one tick's plant state, read lazily, with the field names of `PlantState`.

Most publish ticks carry only ATTITUDE, the positions and GPS, so building the full
`Plant.state()` snapshot (accelerations, specific force, twelve thrusts, ...) each time would
cost more than the messages. A `PlantSample` reads each field only when asked, from the plant's
public attributes (its state vector `Plant.x`, `bus_v`, `bus_current_a`, `last_volts`), computed
by the same functions in the same order as `Plant.state()`, so each field is the same float;
any other field comes from the full `Plant.state()`, made at most once per sample.

Frames and units as in `PlantState`: NED world, FRD body, metres, seconds, radians; the
quaternion is w first and rotates body to NED. A sample is valid for the tick it was made at:
make a new one each tick (the plant moves on, the sample would not).
"""

from __future__ import annotations

from typing import Any

from sitl.physics.airframe import N_ROTORS
from sitl.physics.layout import X_MOTOR, X_POS, X_QUAT, X_RATES, X_VEL
from sitl.physics.plant import Plant, PlantState
from sitl.rotations import body_to_ned, dcm_of, quat_to_euler

Vec3 = tuple[float, float, float]


class PlantSample:
    """The plant at one tick, each field read or computed when first asked for.

    Fields read here (the ones the fast telemetry streams need):
      pos_ned_m: position of the CG, local NED (m);
      q_body_to_ned: attitude quaternion (w, x, y, z), body FRD to NED;
      rates_frd_rad_s: body rates p, q, r (rad/s, FRD: right-hand about forward, right, down);
      euler_rad: ZYX Euler angles roll, pitch, yaw (rad) of q_body_to_ned;
      vel_ned_m_s: velocity of the CG, NED (m/s): the body velocity rotated by q_body_to_ned;
      motor_speed_rad_s: the 12 motor speeds, paper rotor order (rad/s, magnitude);
      motor_voltage_v: the 12 ESC output voltages of the last tick (V);
      battery_v: battery terminal voltage over the last tick (V);
      battery_a: battery current over the last tick (A, positive discharging).
    Every other `PlantState` field (vel_frd_m_s, accel_ned_m_s2, motor_current_a, battery_soc,
    charge_used_ah, landed, ...) comes from `Plant.state()`.
    """

    __slots__ = ("_plant", "_x", "_vel_ned", "_euler", "_full")

    def __init__(self, plant: Plant) -> None:
        self._plant = plant
        self._x = plant.x  # this tick's state vector (a snapshot list: not modified)
        self._vel_ned: Vec3 | None = None
        self._euler: Vec3 | None = None
        self._full: PlantState | None = None

    @property
    def pos_ned_m(self) -> Vec3:
        x = self._x
        return (x[X_POS], x[X_POS + 1], x[X_POS + 2])

    @property
    def q_body_to_ned(self) -> tuple[float, float, float, float]:
        x = self._x
        return (x[X_QUAT], x[X_QUAT + 1], x[X_QUAT + 2], x[X_QUAT + 3])

    @property
    def rates_frd_rad_s(self) -> Vec3:
        x = self._x
        return (x[X_RATES], x[X_RATES + 1], x[X_RATES + 2])

    @property
    def euler_rad(self) -> Vec3:
        e = self._euler
        if e is None:
            e = self._euler = quat_to_euler(self.q_body_to_ned)
        return e

    @property
    def vel_ned_m_s(self) -> Vec3:
        v = self._vel_ned
        if v is None:
            x = self._x
            qw, qx, qy, qz = self.q_body_to_ned
            # R v_body by the functions Plant.state() uses (the same floats)
            v = self._vel_ned = body_to_ned(
                dcm_of(qw, qx, qy, qz), x[X_VEL], x[X_VEL + 1], x[X_VEL + 2]
            )
        return v

    @property
    def motor_speed_rad_s(self) -> tuple[float, ...]:
        return tuple(self._x[X_MOTOR : X_MOTOR + N_ROTORS])

    @property
    def motor_voltage_v(self) -> tuple[float, ...]:
        return tuple(self._plant.last_volts)

    @property
    def battery_v(self) -> float:
        return float(self._plant.bus_v)

    @property
    def battery_a(self) -> float:
        return float(self._plant.bus_current_a)

    def state(self) -> PlantState:
        """The full snapshot of this tick (`Plant.state()`), made once."""
        full = self._full
        if full is None:
            full = self._full = self._plant.state()
        return full

    def __getattr__(self, name: str) -> Any:
        # only reached for names not defined above: the other PlantState fields
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.state(), name)


__all__ = ["PlantSample"]
