"""The vehicle: plant + autopilot on one clock, stepped with explicit typed inputs.

This is the interface that the MAVLink bridge, the scenario API and the log re-simulation drive.
It knows nothing of sockets, files or wall time.

    v = Vehicle(params, seed=0)
    v.handle(SetMode(FlightMode.GUIDED))   # -> CommandResult, applied at the current tick
    v.handle(Arm())
    v.handle(Takeoff(10.0))
    v.set_pilot(PilotInput(throttle=0.5))  # held until replaced; None: no pilot input from now on
    v.step()                               # one physics tick (autopilot when its tick is due)
    v.advance(250)                         # 250 ticks, exactly as 250 step() calls, faster
    t = v.telemetry()                      # VehicleTelemetry snapshot
    x = v.sample()                         # VehicleSample: this tick's typed state
    for e in v.drain_events(): ...         # VehicleEvent: arming, modes, failsafes, missions

Pilot input: `set_pilot(p)` says input p arrived (it stays in effect until the next call);
`set_pilot(None)` says that input has stopped. The input counts as lost (failsafe, sticks
released) once it has stopped and RC_OVERRIDE_TIME of sim time has passed since the last input
arrived; until then the last sticks are held. (The bridge calls `set_pilot(None)` when its own
overrides expire, RC_OVERRIDE_TIME after the last packet: the failsafe then acts at once.) A
vehicle that never had pilot input is a scripted vehicle: no failsafe.

Parameters: `param_table()` lists every tunable as a MAVLink-style `ParamInfo`;
`handle(SetParam(name, value))` validates and applies at the next tick (DENIED with a reason
when out of range or not finite, UNSUPPORTED for an unknown name); `get_param(name)` reads one.

The autopilot is the compiled kernel (`sitl.autopilot.kernel`) behind its typed interface
(`sitl.autopilot.control.Cascade`, its `Truth` and `MotorMonitor`). Everything is deterministic:
timers run in sim time, randomness (turbulence) comes from `numpy.random.SeedSequence(seed)`
streams. `state_digest()` hashes the full state.

Vehicle is the facade: it holds the state and binds its public methods from the modules beside
it (which call each other's functions directly, with the vehicle as their first argument):
sitl.vehicle.commands (the typed commands' table), sitl.vehicle.stepping (the clock: `step`,
`advance`, the autopilot tick), sitl.vehicle.arming (arming, the ground), sitl.vehicle.flightmodes
(modes, GUIDED, missions, the pilot's sticks), sitl.vehicle.failsafes (failsafes, failed motors),
sitl.vehicle.simparams (SIM_*, rotor faults), sitl.vehicle.wind (wind, gusts),
sitl.vehicle.parameters (the parameter interface), sitl.vehicle.events (the event queue),
sitl.vehicle.sample and sitl.vehicle.telemetry (the per-tick sample, the status records) and
sitl.vehicle.digests (the state and control digests).
"""

from __future__ import annotations

import math
import zlib
from typing import Any

import numpy as np

from sitl.autopilot import kernel as ap_kernel
from sitl.autopilot.control import Cascade
from sitl.autopilot.estimator_view import Estimator
from sitl.autopilot.mission import MissionExecutor
from sitl.autopilot.motors import MotorMonitor
from sitl.autopilot.truth import Truth
from sitl.inputs import ACCEPTED, FlightMode, VehicleEvent
from sitl.params import AutopilotParams, Params
from sitl.physics.plant import Kernel, Plant
from sitl.physics.sensors.bank import SensorBank
from sitl.physics.sensors.layout import Sensor
from sitl.physics.trim import hover_trim
from sitl.rotations import euler_to_quat
from sitl.vehicle import (
    arming,
    commands,
    digests,
    events,
    failsafes,
    flightmodes,
    simparams,
    stepping,
    wind,
)
from sitl.vehicle import parameters as vehicle_params
from sitl.vehicle import sample as vehicle_sample
from sitl.vehicle.sample import VehicleSample
from sitl.vehicle.simparams import SIM_PARAMS as SIM_PARAMS  # re-exported: the import path stays
from sitl.vehicle.telemetry import BatteryState as BatteryState
from sitl.vehicle.telemetry import LandedState, SystemStatus, VehicleTelemetry, snapshot


class Vehicle:
    """Plant + autopilot."""

    #: the autopilot implementation, as the log's metadata records it: the compiled kernel, the
    #: only one (logs of older builds may name "python", which rerun refuses)
    autopilot = "compiled"

    def __init__(self, params: Params, seed: int = 0, kernel: Kernel | None = None) -> None:
        from sitl.jitcache import load_kernels

        load_kernels(plant=kernel is None)  # a first run compiles both kernels at once
        from sitl.vehicle import fused  # its compiled loop: loaded (or compiling) by now

        self.params = params
        self.seed = seed
        # one random stream per source: child 0 the turbulence (wind.py), child 1 the sensors
        sensor_seed = np.random.SeedSequence(seed).spawn(2)[1]
        self.plant = Plant(params, kernel=kernel, sensor_seed=sensor_seed)
        # on the ground at home, facing the home heading (--home LAT,LON,ALT,HEADING)
        self.plant.reset((0.0, 0.0, 0.0), (0.0, 0.0, math.radians(params.home.heading_deg)))
        self.ap: AutopilotParams = params.autopilot
        self._ap_digest = repr(self.ap).encode()  # the tunables in effect, for the state digest
        self._ap_crc = zlib.crc32(self._ap_digest)  # ... and for the control digest
        self.cascade = Cascade(params, self.ap)
        self._ap_s = self.cascade.s  # the kernel's state array
        self._cmd_view = self._ap_s[ap_kernel.S_CMD : ap_kernel.S_CMD + 12]
        self.truth = Truth(self._ap_s)
        # the plant's state vector: a live view, made once by the plant (read, never written)
        self._x = self.plant.x_view
        self._y = self.plant.sensors.y  # the sensors' outputs (the autopilot's tick reads them)
        self._est, self._cov = self.cascade.estimator.est, self.cascade.estimator.cov
        self._home_in_s: Any = None  # the home the kernel's fence test has
        # steady GUIDED runs in one compiled call (loaded by load_kernels)
        self._fused = fused
        failsafes.init_state(self)
        self.refresh_truth()
        self.cascade.reset_to(self.truth)
        self.monitor = self._new_monitor()
        self.mission = MissionExecutor()
        self._ticks_att = params.rates.ticks(params.rates.autopilot_hz)
        self._ticks_pos = params.rates.ticks(params.rates.position_hz)
        self.home = (0.0, 0.0, 0.0)
        self._cmd = [0.0] * 12
        self._events: list[VehicleEvent] = []
        flightmodes.init_state(self)
        simparams.init_state(self)
        wind.init_state(self, seed)
        #: True: the flight mode does not write the cascade's setpoints; the caller does (the
        #: step-response test stand drives `cascade.roll_cmd`, `alt_cmd`, ... directly).
        self.hold_setpoints = False

    # --- mode and arming -------------------------------------------------------------------

    @property
    def mode(self) -> FlightMode:
        return self._mode

    @mode.setter
    def mode(self, mode: FlightMode) -> None:
        self._mode = mode
        self._ap_s[ap_kernel.S_MODE] = float(mode.value)  # for compiled readers (a log tap)

    @property
    def armed(self) -> bool:
        return self._armed

    @armed.setter
    def armed(self, armed: bool) -> None:
        self._armed = armed
        self._ap_s[ap_kernel.S_ARMED] = 1.0 if armed else 0.0

    def status_slots(self) -> tuple[np.ndarray, int]:
        """(array, i): the autopilot kernel's state array, which holds the mode's number at i
        and the arming (1.0 / 0.0) at i + 1, kept current by every change."""
        return self._ap_s, ap_kernel.S_MODE

    # --- clock -----------------------------------------------------------------------------

    @property
    def tick(self) -> int:
        return self.plant.tick

    @property
    def time_us(self) -> int:
        return self.plant.time_us

    step = stepping.step
    advance = stepping.advance
    advance_commanded = stepping.advance_commanded
    run = stepping.run
    _autopilot = stepping.autopilot_tick

    # --- scenario helpers ------------------------------------------------------------------

    def start_hover(
        self, alt_m: float, mode: FlightMode = FlightMode.GUIDED, yaw_rad: float = 0.0
    ) -> None:
        """Put the vehicle in trimmed hover at `alt_m` above home, armed, in `mode` (GUIDED or
        LOITER / ALT_HOLD), holding that point: the start of the step-response and failure cases."""
        if not (math.isfinite(alt_m) and alt_m > 0.0):
            raise ValueError(f"hover altitude {alt_m!r}: expected a positive number of metres")
        tr = hover_trim(self.params)
        self.plant.reset(
            (0.0, 0.0, -alt_m),
            (0.0, 0.0, yaw_rad),
            motor_speed_rad_s=tr.speed_rad_s,
            motor_voltage_v=tr.voltage_v,
        )
        self.reset_estimator()
        self.refresh_truth()
        self.armed = True
        self.mode = mode
        self._landed_us = None
        self.cascade.reset_to(self.truth)
        flightmodes.enter_mode(self, mode)
        self._cmd = list(tr.speed_rad_s)
        self.cascade.cmd = list(self._cmd)
        self.monitor = self._new_monitor()

    @property
    def sensors(self) -> SensorBank:
        """The sensor models (IMU, GNSS, baro, compass, rangefinder), ticked with the plant:
        their typed samples (`imu()`, `gnss()`, `baro()`, `mag()`, `rangefinder()`), faults."""
        return self.plant.sensors

    @property
    def estimator(self) -> Estimator:
        """The autopilot's error-state EKF (its estimate, flags, EKF_STATUS_REPORT fields)."""
        return self.cascade.estimator

    def reset_estimator(self) -> None:
        """Align the estimator to the plant's true state now, with the IMU's true biases (a
        scenario's teleport: `start_hover`), and drop the sensors' samples not yet read."""
        st = self.plant.state()
        bank = self.plant.sensors
        gyro_bias, accel_bias = bank.imu_bias()
        self.estimator.reset_to(
            st.q_body_to_ned, st.vel_ned_m_s, st.pos_ned_m, bank.earth_field_ned,
            gyro_bias, accel_bias,
        )  # fmt: skip
        bank.take_imu()
        for s in Sensor:
            bank.clear_count(s)

    def refresh_truth(self) -> Truth:
        """Read the true state from the plant now into `self.truth` (the autopilot reads it at its
        own ticks) and return it."""
        k = ap_kernel
        k.STEP(self._ap_s, self._x, self._y, self._est, self._cov, k.OP_TRUTH, False, False)
        return self.truth

    def _new_monitor(self) -> MotorMonitor:
        """A fresh motor-failure monitor (its state is in the kernel's array)."""
        return MotorMonitor(self._ap_s, self.ap.mot_fail_err, self.ap.mot_fail_time)

    # --- commands --------------------------------------------------------------------------

    handle = commands.handle

    # --- arming and the ground (sitl.vehicle.arming) -----------------------------------------------

    prearm_failure = arming.prearm_failure
    _disarm = arming.disarm

    # --- modes, GUIDED, missions, the modes' setpoints (sitl.vehicle.flightmodes) ------------------

    _start_takeoff = flightmodes.start_takeoff
    # navigation primitives (the mission executor and RTL use these)
    goto = flightmodes.goto
    arrived = flightmodes.arrived
    land_update = flightmodes.land_update
    rtl_update = flightmodes.rtl_update

    # --- pilot (sitl.vehicle.flightmodes) ----------------------------------------------------------

    set_pilot = flightmodes.set_pilot

    # --- failsafes, failed motors (sitl.vehicle.failsafes) -----------------------------------------

    active_failsafe = failsafes.active_failsafe
    _remaining_mah = failsafes.remaining_mah

    # --- simulation inputs (sitl.vehicle.simparams, sitl.vehicle.wind) -------------------------------------

    set_failures = simparams.set_failures
    set_wind = wind.set_wind

    # --- parameters (sitl.vehicle.parameters) --------------------------------------------------

    param_table = vehicle_params.param_table
    get_param = vehicle_params.get_param

    # --- events (sitl.vehicle.events) ------------------------------------------------------

    drain_events = events.drain_events
    notify = events.notify
    _event = events.event

    # --- outputs (sitl.vehicle.sample, telemetry, digests) ----------------------------------

    sample = vehicle_sample.sample

    @property
    def motor_cmd_rad_s(self) -> list[float]:
        """The 12 ESC speed commands in effect, paper order (the list itself: do not modify it)."""
        return self._cmd

    telemetry = snapshot
    state_digest = digests.state_digest
    control_digest = digests.control_digest


def euler_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """q_body_to_ned from ZYX Euler angles (a convenience for attitude targets)."""
    return euler_to_quat(roll, pitch, yaw)


__all__ = [
    "ACCEPTED",
    "LandedState",
    "SystemStatus",
    "Vehicle",
    "VehicleSample",
    "VehicleTelemetry",
]
