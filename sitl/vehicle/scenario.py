"""The in-process scenario API: a vehicle (plant + autopilot), inputs scheduled at sim times, run
for N seconds, the trajectory back as one named object. No sockets, no wall clock.

    from sitl.vehicle.scenario import Scenario, Wind, Failures, NoPilot
    sc = Scenario(load_params(), seed=0)
    sc.at(0.0, SetMode(FlightMode.GUIDED), Arm(), Takeoff(10.0))
    sc.at(15.0, GuidedTarget(pos_ned_m=(20.0, 0.0, -10.0)))
    sc.at(20.0, Failures.stopped(3))            # rotor 3 stops (the autopilot is not told)
    sc.at(25.0, Wind((0.0, 5.0, 0.0)))
    traj = sc.run(40.0)                         # Trajectory: arrays sampled at sample_hz
    traj.pos_ned_m[-1], traj.events, traj.results

Times are seconds from the scenario's start (its first `run`); scheduled items are applied at
the first physics tick at or after their time, in the order given, before that tick's step.
Items: any `sitl.inputs` command (its `CommandResult` goes to `traj.results`), a `PilotInput`
(held until replaced), `NoPilot` (input stops: the failsafe timer starts), `Failures`, `Wind`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sitl.errors import InputError
from sitl.inputs import CommandResult, FlightMode, PilotInput, VehicleEvent
from sitl.params import Params
from sitl.physics.plant import FailureKind, Kernel, RotorFailure
from sitl.vehicle.facade import Vehicle


@dataclass(frozen=True, slots=True)
class Wind:
    """Mean wind in NED (m/s, the direction the air moves to)."""

    ned_m_s: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Failures:
    """The 12 rotor failures (paper order) from this time on: the vehicle's one failure state,
    which SIM_MOT_FAIL, SIM_ENGINE_FAIL and MAV_CMD_INJECT_FAILURE also write (the last write
    wins) and the two parameters read back (`Vehicle.set_failures`)."""

    rotors: tuple[RotorFailure, ...]

    @staticmethod
    def stopped(*rotors: int) -> Failures:
        """Rotors (paper numbers 1..12) stop: no drive, they spin down on their own drag."""
        for r in rotors:
            if not 1 <= r <= 12:
                raise InputError(f"rotor {r!r}: expected 1..12")
        return Failures(
            tuple(
                RotorFailure(FailureKind.STOPPED) if i + 1 in rotors else RotorFailure()
                for i in range(12)
            )
        )


@dataclass(frozen=True, slots=True)
class _NoPilot:
    pass


NoPilot = _NoPilot()  # pilot input stops (the vehicle holds the last sticks for RC_OVERRIDE_TIME)


@dataclass(frozen=True, slots=True)
class Trajectory:
    """A run, sampled at `sample_hz`. Arrays have one row per sample; frames as in PlantState."""

    t_s: np.ndarray  # (N,) s from the scenario start
    pos_ned_m: np.ndarray  # (N, 3)
    vel_ned_m_s: np.ndarray  # (N, 3)
    euler_rad: np.ndarray  # (N, 3) ZYX roll, pitch, yaw
    rates_frd_rad_s: np.ndarray  # (N, 3)
    motor_speed_rad_s: np.ndarray  # (N, 12)
    motor_cmd_rad_s: np.ndarray  # (N, 12)
    attitude_target_rad: np.ndarray  # (N, 3) the shaped roll, pitch, yaw targets
    mode: np.ndarray  # (N,) FlightMode values
    armed: np.ndarray  # (N,) bool
    landed: np.ndarray  # (N,) bool
    events: tuple[VehicleEvent, ...]
    results: tuple[tuple[float, Any, CommandResult], ...]  # (t_s, command, answer)
    touchdowns_m_s: tuple[float, ...] = field(default=())  # vertical speed at each touchdown

    @property
    def altitude_m(self) -> np.ndarray:
        return -self.pos_ned_m[:, 2]

    def at(self, t_s: float) -> int:
        """Index of the first sample at or after t_s."""
        return min(len(self.t_s) - 1, int(np.searchsorted(self.t_s, t_s - 1e-9)))

    def window(self, t0_s: float, t1_s: float) -> slice:
        return slice(self.at(t0_s), self.at(t1_s) + 1)

    def events_of(self, kind: str) -> list[VehicleEvent]:
        return [e for e in self.events if e.kind == kind]


class Scenario:
    """A vehicle and a schedule of inputs."""

    def __init__(
        self,
        params: Params,
        seed: int = 0,
        kernel: Kernel | None = None,
        vehicle: Vehicle | None = None,
    ) -> None:
        self.vehicle = vehicle if vehicle is not None else Vehicle(params, seed=seed, kernel=kernel)
        self._t0_us = self.vehicle.time_us
        self._schedule: list[tuple[int, int, Any]] = []
        self._n = 0

    def hover(self, alt_m: float = 10.0, mode: FlightMode = FlightMode.GUIDED) -> Scenario:
        """Start in trimmed hover at alt_m, armed, in mode (see Vehicle.start_hover)."""
        self.vehicle.start_hover(alt_m, mode)
        self._t0_us = self.vehicle.time_us
        return self

    def at(self, t_s: float, *items: Any) -> Scenario:
        if not (isinstance(t_s, (int, float)) and math.isfinite(t_s) and t_s >= 0.0):
            raise InputError(f"scenario time {t_s!r}: expected a finite time >= 0 s")
        for item in items:
            if (
                item is not None
                and not isinstance(item, (Wind, Failures, _NoPilot, PilotInput))
                and type(item).__module__ != "sitl.inputs"
            ):
                raise InputError(
                    f"scenario item {item!r}: expected a sitl.inputs record, PilotInput, NoPilot, "
                    "Failures or Wind"
                )
            self._schedule.append((self._t0_us + int(round(t_s * 1e6)), self._n, item))
            self._n += 1
        self._schedule.sort(key=lambda s: (s[0], s[1]))
        return self

    def run(self, duration_s: float, sample_hz: float = 50.0) -> Trajectory:
        """Run for duration_s of sim time from the current tick; samples every 1/sample_hz."""
        v = self.vehicle
        hz = v.params.rates.physics_hz
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise InputError(f"duration {duration_s!r}: expected a positive number of seconds")
        if not (math.isfinite(sample_hz) and 0.0 < sample_hz <= hz):
            raise InputError(f"sample rate {sample_hz!r}: expected 0 < rate <= {hz} Hz")
        every = max(1, int(round(hz / sample_hz)))
        n = int(round(duration_s * hz))
        rows: list[list[float]] = []
        events: list[VehicleEvent] = []
        results: list[tuple[float, Any, CommandResult]] = []
        sched = self._schedule
        plant = v.plant
        dt_us = plant.dt_us
        k = 0
        while True:
            now = v.time_us
            while sched and sched[0][0] <= now:
                _, _, item = sched.pop(0)
                res = self._apply(item)
                if res is not None:
                    results.append(((now - self._t0_us) * 1e-6, item, res))
            if k % every == 0:
                x = v.sample()
                rows.append(
                    [
                        (now - self._t0_us) * 1e-6,
                        *x.pos_ned_m,
                        *x.vel_ned_m_s,
                        *x.euler_rad,
                        *x.rates_frd_rad_s,
                        *x.motor_speed_rad_s,
                        *x.motor_cmd_rad_s,
                        *x.attitude_target_rad,
                        float(x.mode.value),
                        float(x.armed),
                        float(x.landed),
                    ]
                )
            if k == n:
                break
            # up to the next sample, scheduled item or the end, in one advance
            step = min(every - k % every, n - k)
            if sched:
                step = min(step, max(1, -(-(sched[0][0] - now) // dt_us)))
            v.advance(step)
            k += step
            if v._events:
                events.extend(v.drain_events())
        a = np.array(rows)
        return Trajectory(
            t_s=a[:, 0],
            pos_ned_m=a[:, 1:4],
            vel_ned_m_s=a[:, 4:7],
            euler_rad=a[:, 7:10],
            rates_frd_rad_s=a[:, 10:13],
            motor_speed_rad_s=a[:, 13:25],
            motor_cmd_rad_s=a[:, 25:37],
            attitude_target_rad=a[:, 37:40],
            mode=a[:, 40].astype(int),
            armed=a[:, 41] > 0.5,
            landed=a[:, 42] > 0.5,
            events=tuple(events),
            results=tuple(results),
            touchdowns_m_s=tuple(e.value for e in events if e.kind == "touchdown"),
        )

    def _apply(self, item: Any) -> CommandResult | None:
        v = self.vehicle
        if item is None or isinstance(item, _NoPilot):
            v.set_pilot(None)
        elif isinstance(item, PilotInput):
            v.set_pilot(item)
        elif isinstance(item, Wind):
            v.set_wind(item.ned_m_s)
        elif isinstance(item, Failures):
            v.set_failures(item.rotors)
        else:
            return v.handle(item)
        return None


def run_scenario(
    params: Params,
    schedule: Sequence[tuple[float, Any]],
    duration_s: float,
    *,
    seed: int = 0,
    hover_alt_m: float | None = None,
    sample_hz: float = 50.0,
) -> Trajectory:
    """One call: schedule is [(t_s, item), ...]; hover_alt_m starts in GUIDED hover there."""
    sc = Scenario(params, seed=seed)
    if hover_alt_m is not None:
        sc.hover(hover_alt_m)
    for t, item in schedule:
        sc.at(t, item)
    return sc.run(duration_s, sample_hz)
