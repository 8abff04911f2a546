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

The autopilot runs compiled (`sitl.autopilot.kernel`, bit for bit the Python cascade) when numba
imports; `Vehicle(params, autopilot="python")` or DODECA_AUTOPILOT=python runs the reference.

Everything is deterministic: timers run in sim time, randomness (turbulence) comes from
`numpy.random.SeedSequence(seed)` streams. `state_digest()` hashes the full state.

Vehicle is the facade: it holds the state, the commands' dispatch and the per-tick path (`step`,
`advance`, `_autopilot`, `_autopilot_compiled`); its other methods are functions it binds from
the modules beside it: sitl.vehicle.arming (arming, the ground), sitl.vehicle.flightmodes (modes, GUIDED,
missions, the pilot's sticks), sitl.vehicle.failsafes (failsafes, failed motors), sitl.vehicle.simparams (SIM_*,
rotor faults), sitl.vehicle.wind (wind, gusts), sitl.vehicle.parameters (the parameter interface),
sitl.vehicle.telemetry (the status records) and sitl.vehicle.digests (the state and control digests).
"""

from __future__ import annotations

import math
import operator
import os
import zlib
from typing import Any

import numpy as np

from sitl.autopilot.control import Cascade
from sitl.autopilot.events import Failsafe, RtlPhase
from sitl.autopilot.mission import MissionExecutor
from sitl.autopilot.motors import MotorMonitor
from sitl.autopilot.truth import Truth, read_truth
from sitl.inputs import (
    ACCEPTED,
    FlightMode,
    PilotInput,
    VehicleEvent,
)
from sitl.params import AutopilotParams, Params
from sitl.physics.dynamics import X_MOTOR
from sitl.physics.plant import Kernel, Plant
from sitl.physics.trim import hover_trim
from sitl.physics.turbulence import DrydenTurbulence
from sitl.rotations import euler_to_quat
from sitl.vehicle import arming, commands, digests, events, failsafes, flightmodes, simparams, wind
from sitl.vehicle import parameters as vehicle_params
from sitl.vehicle.simparams import SIM_PARAMS as SIM_PARAMS  # re-exported: the import path stays
from sitl.vehicle.telemetry import BatteryState as BatteryState
from sitl.vehicle.telemetry import LandedState, SystemStatus, VehicleTelemetry, snapshot
from sitl.vehicle.wind import TURB_TICKS as _TURB_TICKS

_NO_X = np.zeros(1)  # the plant-state argument of a compiled call that does not read it
AUTOPILOTS = ("compiled", "python")


def _autopilot_choice(name: str | None) -> str:
    """The autopilot implementation: `name`, else $DODECA_AUTOPILOT, else the compiled one when
    numba imports (as the plant's `default_kernel`)."""
    if name is None:
        name = os.environ.get("DODECA_AUTOPILOT") or None
    if name is not None:
        if name not in AUTOPILOTS:
            raise ValueError(f"autopilot {name!r}: expected one of {', '.join(AUTOPILOTS)}")
        return name
    try:
        import numba  # noqa: F401
    except ImportError:
        return "python"
    return "compiled"


class Vehicle:
    """Plant + autopilot."""

    def __init__(
        self,
        params: Params,
        seed: int = 0,
        kernel: Kernel | None = None,
        autopilot: str | None = None,
    ) -> None:
        self.params = params
        self.seed = seed
        #: "compiled" (sitl.autopilot.kernel) or "python" (the reference cascade)
        self.autopilot = _autopilot_choice(autopilot)
        if self.autopilot == "compiled":  # a first run compiles both kernels at once (jitcache)
            from sitl.jitcache import load_kernels

            load_kernels(plant=kernel is None)
        self.plant = Plant(params, kernel=kernel)
        # on the ground at home, facing the home heading (--home LAT,LON,ALT,HEADING)
        self.plant.reset((0.0, 0.0, 0.0), (0.0, 0.0, math.radians(params.home.heading_deg)))
        self.ap: AutopilotParams = params.autopilot
        self._ap_digest = repr(self.ap).encode()  # the tunables in effect, for the state digest
        self._ap_crc = zlib.crc32(self._ap_digest)  # ... and for the control digest
        self._fast: Any = None  # sitl.autopilot.kernel when compiled
        self.truth: Any
        if self.autopilot == "compiled":
            from sitl.autopilot import compiled
            from sitl.autopilot import kernel as ap_kernel

            self._fast = ap_kernel
            self.cascade: Cascade = compiled.CompiledCascade(params, self.ap)
            self._ap_s = self.cascade.s  # type: ignore[attr-defined]  # the state array, kept
            self._cmd_view = self._ap_s[ap_kernel.S_CMD : ap_kernel.S_CMD + 12]
            self.truth = compiled.TruthView(self.cascade.s)  # type: ignore[attr-defined]
            self._autopilot = self._autopilot_compiled  # type: ignore[method-assign]
        else:
            self.cascade = Cascade(params, self.ap)
            self.truth = Truth()
        self._xwork: Any = None
        self._xview: Any = None
        self._home_in_s: Any = None  # the home the compiled fence test has
        self._batt_quiet_ap: Any = None
        self._batt_quiet_below = -math.inf
        self.refresh_truth()
        self.cascade.reset_to(self.truth)
        self.monitor: Any = self._new_monitor()
        self._deficit = False  # a thrust-deficit episode is on (said once, until it ends)
        self.mission = MissionExecutor()
        self.mode = FlightMode.STABILIZE
        self.armed = False
        self._ticks_att = params.rates.ticks(params.rates.autopilot_hz)
        self._ticks_pos = params.rates.ticks(params.rates.position_hz)
        self._dt_att = 1.0 / params.rates.autopilot_hz
        self.home = (0.0, 0.0, 0.0)
        self._cmd = [0.0] * 12
        self._events: list[VehicleEvent] = []
        # pilot input
        self._pilot: PilotInput | None = None  # what is in effect
        self._pilot_seen = False
        self._pilot_stopped_us: int | None = None  # set_pilot(None) given (and no input since)
        self._pilot_last_us = 0  # when the last input arrived
        self._sticks_for: tuple[Any, Any] = (None, None)  # (input, parameters) shaped last
        self._sticks_now = (0.0, 0.0, 0.0, 0.5)
        # flight state
        self._takeoff = False  # a takeoff is under way (GUIDED / AUTO)
        self._landed_us: int | None = self.time_us  # since when on the ground
        self._touched_down = False  # on the ground after a flight (not just armed there)
        self._guided_vel_until_us = 0
        self._guided_att_until_us = 0
        self._guided_vel = (0.0, 0.0, 0.0)
        self._yaw_face_target = False
        self._rtl_phase = RtlPhase.CLIMB
        self._rtl_alt = 0.0  # m up: the altitude of the return leg
        self._land_phase = False  # AUTO / RTL: descending to land
        # failsafes
        self._fs: dict[Failsafe, bool] = dict.fromkeys(Failsafe, False)  # in Failsafe's order
        self._gcs_last_us: int | None = None
        # simulation parameters
        self._sim = {
            "SIM_MOT_FAIL": 0.0,  # these three mirror the plant's rotor failures (_sync_failures)
            "SIM_ENGINE_FAIL": 0.0,
            "SIM_ENGINE_MUL": 1.0,
            "SIM_WIND_SPD": 0.0,
            "SIM_WIND_DIR": 0.0,
            "SIM_WIND_TURB": 0.0,
            "SIM_BATT_SOC": -1.0,
        }
        self._pending: dict[str, float] = {}
        ss = np.random.SeedSequence(seed)
        (self._turb_seq,) = ss.spawn(1)
        #: Dryden gusts (sitl.physics.turbulence), on their own stream, updated every _TURB_TICKS ticks
        self._turb = DrydenTurbulence(
            np.random.default_rng(self._turb_seq), _TURB_TICKS / params.rates.physics_hz
        )
        self._gust = [0.0, 0.0, 0.0]  # NED (m/s): the turbulence's latest gust
        self._mean_wind = (0.0, 0.0, 0.0)
        self._wind_axes = (1.0, 0.0)  # north, east of the gusts' u axis: along the mean wind
        #: True: the flight mode does not write the cascade's setpoints; the caller does (the
        #: step-response test stand drives `cascade.roll_cmd`, `alt_cmd`, ... directly).
        self.hold_setpoints = False

    # --- mode and arming -------------------------------------------------------------------

    _ap_s: Any = None  # the compiled autopilot's state array: it mirrors the two below

    @property
    def mode(self) -> FlightMode:
        return self._mode

    @mode.setter
    def mode(self, mode: FlightMode) -> None:
        self._mode = mode
        if self._ap_s is not None:  # for compiled readers (a recorder's log tap)
            self._ap_s[self._fast.S_MODE] = float(mode.value)

    @property
    def armed(self) -> bool:
        return self._armed

    @armed.setter
    def armed(self, armed: bool) -> None:
        self._armed = armed
        if self._ap_s is not None:
            self._ap_s[self._fast.S_ARMED] = 1.0 if armed else 0.0

    def status_slots(self) -> tuple[Any, int] | None:
        """(array, i): the compiled autopilot's state array, which holds the mode's number at
        i and the arming (1.0 / 0.0) at i + 1, kept current by every change; None with the
        Python autopilot."""
        return None if self._ap_s is None else (self._ap_s, self._fast.S_MODE)

    # --- clock -----------------------------------------------------------------------------

    @property
    def tick(self) -> int:
        return self.plant.tick

    @property
    def time_us(self) -> int:
        return self.plant.time_us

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
        self.refresh_truth()
        self.armed = True
        self.mode = mode
        self._landed_us = None
        self.cascade.reset_to(self.truth)
        self._enter_mode(mode)
        self._cmd = list(tr.speed_rad_s)
        self.cascade.cmd = list(self._cmd)
        self.monitor = self._new_monitor()

    def refresh_truth(self) -> Any:
        """Read the true state from the plant now into `self.truth` (the autopilot reads it at its
        own ticks) and return it."""
        fast = self._fast
        if fast is None:
            return read_truth(self.plant.x, self.truth)
        fast.STEP(self.cascade.s, self._x_view(), fast.OP_PRE, False, False)  # type: ignore[attr-defined]
        return self.truth

    def _new_monitor(self) -> Any:
        """A fresh motor-failure monitor (the compiled one keeps its state in the cascade's
        array)."""
        if self._fast is not None:
            from sitl.autopilot.compiled import CompiledMonitor

            return CompiledMonitor(
                self.cascade.s,  # type: ignore[attr-defined]
                self.ap.mot_fail_err,
                self.ap.mot_fail_time,
            )
        return MotorMonitor(self.ap.mot_fail_err, self.ap.mot_fail_time)

    # --- commands --------------------------------------------------------------------------

    handle = commands.handle

    # --- arming and the ground (sitl.vehicle.arming) -----------------------------------------------

    prearm_failure = arming.prearm_failure
    _arm = arming.arm
    _disarm_cmd = arming.disarm_cmd
    _disarm = arming.disarm
    _idle_on_ground = arming.idle_on_ground
    _wants_to_fly = arming.wants_to_fly
    _plant_events = arming.plant_events

    # --- modes, GUIDED, missions, the modes' setpoints (sitl.vehicle.flightmodes) ------------------

    _set_mode = flightmodes.set_mode
    _enter_mode = flightmodes.enter_mode
    _takeoff_cmd = flightmodes.takeoff_cmd
    _start_takeoff = flightmodes.start_takeoff
    _guided_target = flightmodes.guided_target
    _attitude_target = flightmodes.attitude_target
    _set_home = flightmodes.set_home
    _upload = flightmodes.upload
    _mission_start_item = flightmodes.mission_start_item
    _run_mode = flightmodes.run_mode
    _face_target = flightmodes.face_target
    # navigation primitives (the mission executor and RTL use these)
    goto = flightmodes.goto
    arrived = flightmodes.arrived
    land_update = flightmodes.land_update
    rtl_update = flightmodes.rtl_update

    # --- pilot (sitl.vehicle.flightmodes) ----------------------------------------------------------

    set_pilot = flightmodes.set_pilot
    _sticks = flightmodes.sticks

    # --- stepping --------------------------------------------------------------------------

    def step(self) -> None:
        """One physics tick; the autopilot runs first when its tick is due."""
        if self._pending:
            self._apply_pending()
        tick = self.plant.tick
        if tick % self._ticks_att == 0:
            self._autopilot(tick % self._ticks_pos == 0)
        if self._sim["SIM_WIND_TURB"] > 0.0 and tick % _TURB_TICKS == 0:
            self._update_gust()
        self.plant.step_unchecked(self._cmd)
        if self.plant.events:
            self._plant_events()

    def advance(self, n: int, every: tuple[tuple[int, Any], ...] = ()) -> None:
        """n physics ticks, exactly as n `step()` calls (autopilot ticks where due, gusts, events
        with their own times), with the ticks between autopilot ticks in one plant call.

        `every`: (stride, fn) pairs; fn(vehicle) runs after each tick that is a multiple of its
        stride (a run hook's `on_tick`, as the runner would call it there), without leaving."""
        try:
            n = operator.index(n)
        except TypeError:
            raise ValueError(f"{n!r} ticks: expected a whole number >= 0") from None
        if n < 0:
            raise ValueError(f"{n!r} ticks: expected a whole number >= 0")
        plant = self.plant
        step_n = plant.step_n_unchecked
        ta, tp = self._ticks_att, self._ticks_pos
        autopilot = self._autopilot
        turb = self._sim["SIM_WIND_TURB"] > 0.0
        # the next tick at which an `every` function is due (never, without any); one function
        # (a recorder, the usual case) without a generator: this runs at every runner batch
        one = every[0][0] if len(every) == 1 else 0
        if one:
            due = (plant.tick // one + 1) * one
        else:
            due = min((plant.tick // s + 1) * s for s, _ in every) if every else -1
        while n > 0:
            if self._pending:
                self._apply_pending()
                turb = self._sim["SIM_WIND_TURB"] > 0.0
            tick = plant.tick
            phase = tick % ta
            if phase == 0:
                autopilot(tick % tp == 0)
            k = ta - phase
            if turb:
                if tick % _TURB_TICKS == 0:
                    self._update_gust()
                k = min(k, _TURB_TICKS - tick % _TURB_TICKS)
            if k > n:
                k = n
            if tick + k > due >= 0:
                k = due - tick
            step_n(self._cmd, k)
            if plant.events:
                self._plant_events()
            n -= k
            if tick + k == due:
                if one:
                    every[0][1](self)
                    due += one
                    continue
                for stride, fn in every:
                    if due % stride == 0:
                        fn(self)
                due = min((due // s + 1) * s for s, _ in every)

    def run(self, seconds: float) -> None:
        self.advance(int(round(seconds * self.params.rates.physics_hz)))

    def _autopilot(self, pos_due: bool) -> None:
        t = read_truth(self.plant.x, self.truth)
        now = self.time_us
        self._check_failsafes(now, t)
        c = self.cascade
        if not self.armed:
            c.reset_to(t)
            self._cmd = c.stop()
            return
        w = self.plant.x[X_MOTOR : X_MOTOR + 12]
        self._motors_found_failed(
            *self.monitor.update(self._cmd, w, self._dt_att, not self.plant.landed)
        )
        if not self.hold_setpoints:
            self._run_mode(now, t)
        landed = self.plant.landed
        if landed and not self._wants_to_fly():
            self._idle_on_ground(now, t)
            return
        if landed:
            c.reset_integrators()
        if pos_due:
            c.update_position(t)
        self._cmd = c.update_attitude(t)

    def _autopilot_compiled(self, pos_due: bool) -> None:
        """`_autopilot` with the truth read, the monitor and the cascade compiled
        (sitl.autopilot.kernel); the flight modes, failsafes and events stay here."""
        plant = self.plant
        c = self.cascade
        s = self._ap_s
        fast = self._fast
        ap = self.ap
        if self.home is not self._home_in_s:
            s[fast.S_HOME : fast.S_HOME + 3] = self.home
            self._home_in_s = self.home
        if self._batt_quiet_ap is not ap:
            self._batt_quiet_below = s[fast.S_BATT_QUIET] = self._battery_quiet_charge()
            self._batt_quiet_ap = ap
        landed = plant.landed
        if (
            self._mode is FlightMode.GUIDED
            and self._armed
            and not landed
            and self._pilot_stopped_us is None
            and not self._takeoff
            and not self._guided_vel_until_us
            and not self._guided_att_until_us
            and not self.hold_setpoints
            and not (ap.fs_gcs_enable and self._gcs_last_us is not None)
        ):
            # steady GUIDED flight: the whole tick in one call, unless it finds work for us
            # the compiled plant's state view, made once (the Python core's is a fresh copy)
            xv = self._xview if self._xwork is not None else self._x_view()
            r = fast.STEP(s, xv, fast.OP_STEADY, pos_due, self._yaw_face_target)
            if r < fast.NEEDS_PYTHON:
                self._cmd = self._cmd_view.tolist()
                return
            r -= fast.NEEDS_PYTHON  # OP_PRE's part is done: go on from there
            now = plant.tick * plant.dt_us
        else:
            now = plant.tick * plant.dt_us
            if self._pilot_stopped_us is not None:
                self._check_input_failsafe(now)
            r = fast.STEP(s, self._x_view(), fast.OP_PRE, self.armed, not landed)
        armed = self.armed
        t = self.truth
        charge = s.item(fast.S_CHARGE)
        if not self._failsafes_quiet(r >= fast.FENCE_OUT, charge, armed and not landed):
            self._check_other_failsafes(now, t, charge)
            s[fast.S_FENCE_FS] = 1.0 if self._fs[Failsafe.FENCE] else 0.0
        if not self.armed:
            c.reset_to(t)
            self._cmd = c.stop()
            return
        if r & 255:
            self._motors_found_failed(*self.monitor.take_new())
        if not self.hold_setpoints:
            self._run_mode(now, t)
        landed = plant.landed
        if landed and not self._wants_to_fly():
            self._idle_on_ground(now, t)
            return
        fast.STEP(s, _NO_X, fast.OP_POST, pos_due, landed)
        self._cmd = self._cmd_view.tolist()

    def _x_view(self) -> Any:
        """The plant state as a float64 array: a view of the compiled plant's work array, or a
        copy of the reference plant's list."""
        work = getattr(self.plant._core, "work", None)
        if work is None:
            return np.array(self.plant.x)
        if work is not self._xwork:
            from sitl.physics.dynamics import N_STATE
            from sitl.physics.kernel import W_X

            self._xwork = work
            self._xview = work[W_X : W_X + N_STATE]
        return self._xview

    # --- failsafes, failed motors (sitl.vehicle.failsafes) -----------------------------------------

    active_failsafe = failsafes.active_failsafe
    _remaining_mah = failsafes.remaining_mah
    _check_failsafes = failsafes.check_failsafes
    _check_input_failsafe = failsafes.check_input_failsafe
    _check_other_failsafes = failsafes.check_other_failsafes
    _failsafe_action = failsafes.failsafe_action
    _failsafes_quiet = failsafes.failsafes_quiet
    _battery_quiet_charge = failsafes.battery_quiet_charge
    _motors_found_failed = failsafes.motors_found_failed

    # --- simulation inputs (sitl.vehicle.simparams, sitl.vehicle.wind) -------------------------------------

    _apply_sim_pending = simparams.apply_sim_pending
    set_failures = simparams.set_failures
    _sync_failures = simparams.sync_failures
    _set_failure_param = simparams.set_failure_param
    _inject_failure = simparams.inject_failure
    set_wind = wind.set_wind
    _mean_wind_changed = wind.mean_wind_changed
    _push_wind = wind.push_wind
    _update_gust = wind.update_gust
    _sim_wind_changed = wind.sim_wind_changed

    # --- parameters (sitl.vehicle.parameters) --------------------------------------------------

    param_table = vehicle_params.param_table
    _pending_ap = vehicle_params.pending_ap
    _replace_ap = vehicle_params.replace_ap
    get_param = vehicle_params.get_param
    _set_param = vehicle_params.set_param
    _apply_pending = vehicle_params.apply_pending

    # --- outputs (sitl.vehicle.telemetry, sitl.vehicle.digests) --------------------------------------------

    drain_events = events.drain_events
    notify = events.notify
    _event = events.event
    _event_at = events.event_at

    @property
    def motor_cmd_rad_s(self) -> list[float]:
        """The 12 ESC speed commands in effect, paper order (the list itself: do not modify it)."""
        return self._cmd

    telemetry = snapshot
    state_digest = digests.state_digest
    control_digest = digests.control_digest
    _control_values = digests.control_values


def euler_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """q_body_to_ned from ZYX Euler angles (a convenience for attitude targets)."""
    return euler_to_quat(roll, pitch, yaw)


__all__ = ["ACCEPTED", "LandedState", "SystemStatus", "Vehicle", "VehicleTelemetry"]
