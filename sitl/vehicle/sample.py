"""The vehicle's per-tick sample: one typed, documented record of its state at a tick.

`Vehicle.sample()` returns a `VehicleSample`: the clock (`tick`, `time_us`), the autopilot's
status (`mode`, `armed`, the 12 motor commands in effect, the shaped attitude targets) and the
plant's state (`plant`, a `sitl.physics.plant.PlantState`), whose attributes the sample also
has under the same names (`sample.pos_ned_m` is `sample.plant.pos_ned_m`). Frames: NED world
(from home), FRD body; Euler angles ZYX. The scenario trajectory is built from these samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sitl.inputs import FlightMode
from sitl.physics.plant import PlantState


@dataclass(frozen=True, slots=True)
class VehicleSample:
    """The vehicle at one physics tick (taken between ticks: what the next tick starts from)."""

    #: physics ticks since the start
    tick: int
    #: the flight mode in effect
    mode: FlightMode
    #: motors armed
    armed: bool
    #: the 12 ESC speed commands in effect (rad/s), paper order
    motor_cmd_rad_s: tuple[float, ...]
    #: the cascade's shaped roll, pitch, yaw targets (rad)
    attitude_target_rad: tuple[float, float, float]
    #: the plant's state (its attributes are repeated below by name)
    plant: PlantState

    @property
    def time_us(self) -> int:
        """sim time (us) of the sample."""
        return self.plant.time_us

    @property
    def pos_ned_m(self) -> tuple[float, float, float]:
        """position of the CG, NED from home (m)."""
        return self.plant.pos_ned_m

    @property
    def vel_ned_m_s(self) -> tuple[float, float, float]:
        """velocity, NED (m/s)."""
        return self.plant.vel_ned_m_s

    @property
    def vel_frd_m_s(self) -> tuple[float, float, float]:
        """velocity in the body frame, FRD (m/s)."""
        return self.plant.vel_frd_m_s

    @property
    def q_body_to_ned(self) -> tuple[float, float, float, float]:
        """attitude quaternion, w first, body to NED."""
        return self.plant.q_body_to_ned

    @property
    def euler_rad(self) -> tuple[float, float, float]:
        """ZYX Euler angles: roll, pitch, yaw (rad)."""
        return self.plant.euler_rad

    @property
    def rates_frd_rad_s(self) -> tuple[float, float, float]:
        """body rates p, q, r, FRD (rad/s)."""
        return self.plant.rates_frd_rad_s

    @property
    def accel_ned_m_s2(self) -> tuple[float, float, float]:
        """kinematic acceleration of the CG, NED (m/s^2)."""
        return self.plant.accel_ned_m_s2

    @property
    def specific_force_frd_m_s2(self) -> tuple[float, float, float]:
        """what an accelerometer reads, FRD (m/s^2)."""
        return self.plant.specific_force_frd_m_s2

    @property
    def motor_speed_rad_s(self) -> tuple[float, ...]:
        """the 12 rotor speeds (rad/s), paper order."""
        return self.plant.motor_speed_rad_s

    @property
    def motor_current_a(self) -> tuple[float, ...]:
        """the 12 motor currents (A)."""
        return self.plant.motor_current_a

    @property
    def motor_voltage_v(self) -> tuple[float, ...]:
        """the 12 motor voltages (V)."""
        return self.plant.motor_voltage_v

    @property
    def rotor_thrust_n(self) -> tuple[float, ...]:
        """the 12 rotor thrusts (N)."""
        return self.plant.rotor_thrust_n

    @property
    def battery_v(self) -> float:
        """battery terminal voltage (V)."""
        return self.plant.battery_v

    @property
    def battery_a(self) -> float:
        """battery current (A, discharge positive)."""
        return self.plant.battery_a

    @property
    def battery_soc(self) -> float:
        """battery state of charge (0..1)."""
        return self.plant.battery_soc

    @property
    def charge_used_ah(self) -> float:
        """charge drawn so far (Ah)."""
        return self.plant.charge_used_ah

    @property
    def landed(self) -> bool:
        """on the ground."""
        return self.plant.landed


def sample(self: Any) -> VehicleSample:
    """This tick's `VehicleSample` (Vehicle binds it as `sample`)."""
    c = self.cascade
    return VehicleSample(
        tick=self.plant.tick,
        mode=self.mode,
        armed=self.armed,
        motor_cmd_rad_s=tuple(self._cmd),
        attitude_target_rad=(c.ref_roll.x, c.ref_pitch.x, c.ref_yaw.x),
        plant=self.plant.state(),
    )


__all__ = ["VehicleSample", "sample"]
