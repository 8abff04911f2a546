"""The vehicle's clock: physics ticks, the autopilot tick when due, gusts, plant events.

One physics tick (`step`) runs the autopilot first when its tick is due (every
`rates.ticks(autopilot_hz)` ticks; the position loop every `rates.ticks(position_hz)`), the gust
update every TURB_TICKS ticks while SIM_WIND_TURB is on, then the plant with the commands in
effect, then the vehicle's reaction to the plant's events (touchdown, liftoff, ...).
`advance(n)` is n `step()` calls, with the plant ticks between autopilot ticks in one plant call;
in steady GUIDED flight it runs many autopilot periods, plant ticks included, in one compiled
call (`steady_run`, sitl.vehicle.fused) that hands back whenever Python is needed.

An autopilot tick (`autopilot_tick`) is the kernel (sitl.autopilot.kernel) around the vehicle's
Python logic: OP_PRE (truth, fence test, motor monitor), the failsafes, the flight mode's
setpoints, then OP_POST (the cascade and the allocator). In steady GUIDED flight, when the Python
logic has nothing to do (`steady_guided`), OP_STEADY does the whole tick in one kernel call and
hands back to Python only when it finds work (a rotor found failed or healthy, a battery threshold
near, the fence test changed).

Vehicle binds each function here as its method of the same name (with a leading underscore
where the method is private); their `self` is the Vehicle.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from sitl.autopilot import kernel as ap_kernel
from sitl.autopilot.estimator_layout import EkfType
from sitl.autopilot.events import Failsafe
from sitl.inputs import FlightMode
from sitl.vehicle import arming, failsafes, flightmodes, parameters, wind
from sitl.vehicle.wind import TURB_TICKS

if TYPE_CHECKING:
    from sitl.vehicle.fused import SteadyRun

_NO_X, _NO_COV = ap_kernel.NO_ARR, ap_kernel.NO_COV  # the arrays of a call that reads none

#: `advance`'s `every`: (stride in ticks, fn(vehicle)) pairs
Every = tuple[tuple[int, Callable[[Any], None]], ...]

_SITL_TRUTH = float(EkfType.SITL)  # S_EKF_TYPE flying on the truth (no estimator checks)


def step(self: Any) -> None:
    """One physics tick; the autopilot runs first when its tick is due."""
    if self._pending:
        parameters.apply_pending(self)
    tick = self.plant.tick
    if tick % self._ticks_att == 0:
        self._autopilot(tick % self._ticks_pos == 0)
    if self._sim["SIM_WIND_TURB"] > 0.0 and tick % TURB_TICKS == 0:
        wind.update_gust(self)
    self.plant.step_unchecked(self._cmd)
    if self.plant.events:
        arming.plant_events(self)


def _ticks(n: Any) -> int:
    try:
        n = operator.index(n)
    except TypeError:
        raise ValueError(f"{n!r} ticks: expected a whole number >= 0") from None
    if n < 0:
        raise ValueError(f"{n!r} ticks: expected a whole number >= 0")
    return int(n)


def _next_due(tick: int, every: Every) -> int:
    """The first tick after `tick` at which an `every` function is due; -1 without any."""
    return min((tick // stride + 1) * stride for stride, _ in every) if every else -1


def _run_due(self: Any, due: int, every: Every) -> None:
    for stride, fn in every:
        if due % stride == 0:
            fn(self)


def advance(self: Any, n: int, every: Every = ()) -> None:
    """n physics ticks, exactly as n `step()` calls (autopilot ticks where due, gusts, events
    with their own times), with the ticks between autopilot ticks in one plant call, and runs
    of steady GUIDED flight in one compiled call (`steady_run`).

    `every`: (stride, fn) pairs; fn(vehicle) runs after each tick that is a multiple of its
    stride (a run hook's `on_tick`, as the runner would call it there), without leaving."""
    n = _ticks(n)
    plant = self.plant
    ta, tp = self._ticks_att, self._ticks_pos
    autopilot, step_n = self._autopilot, plant.step_n_unchecked
    due = _next_due(plant.tick, every)
    gusts = self._sim["SIM_WIND_TURB"] > 0.0  # only a parameter change turns them on or off
    fused = self._fused  # sitl.vehicle.fused (its loop compiled in the background on a first run)
    while n > 0:
        if self._pending:
            parameters.apply_pending(self)
            gusts = self._sim["SIM_WIND_TURB"] > 0.0
        tick = plant.tick
        phase = tick % ta
        if phase == 0:
            if (
                steady_guided(self)
                and not (gusts and tick % TURB_TICKS == 0)
                and fused.ready()  # until then, step by step: the same state bit for bit
            ):
                stop = steady_run(self, n, due, gusts)
                n -= stop.ticks
                if stop.reason is not fused.Stop.PYTHON:
                    rest = stop.batch_end - plant.tick  # after an event: the batch's rest
                    if rest:
                        step_n(self._cmd, rest)
                        n -= rest
                    if plant.events:
                        arming.plant_events(self)
                    if plant.tick == due:
                        _run_due(self, due, every)
                        due = _next_due(due, every)
                    continue
                # the kernel needs the vehicle's logic at this tick: go on from OP_PRE's part
                tick = plant.tick
                python_tick(self, stop.ap_result - ap_kernel.NEEDS_PYTHON, tick % tp == 0)
            else:
                autopilot(tick % tp == 0)
        k = ta - phase if ta - phase < n else n  # up to the next autopilot tick
        if gusts:
            if tick % TURB_TICKS == 0:
                wind.update_gust(self)
            k = min(k, TURB_TICKS - tick % TURB_TICKS)  # ... or the next gust update
        if due >= 0 and due - tick < k:
            k = due - tick  # ... or the next `every` function
        step_n(self._cmd, k)
        if plant.events:
            arming.plant_events(self)
        n -= k
        if tick + k == due:
            _run_due(self, due, every)
            due = _next_due(due, every)


def advance_commanded(self: Any, cmd: list[float], n: int) -> None:
    """n physics ticks with the 12 speed commands `cmd` (rad/s, paper order, checked by the
    caller) of an outside autopilot (ArduCopter through the JSON backend, sitl.app.ardupilot):
    our autopilot does not run; parameters set (SIM_* faults, wind), gusts at their ticks and
    the plant's events (touchdown, crash) as in `advance`."""
    n = _ticks(n)
    plant = self.plant
    self._cmd = cmd
    while n > 0:
        if self._pending:
            parameters.apply_pending(self)
        k = n
        if self._sim["SIM_WIND_TURB"] > 0.0:
            tick = plant.tick
            if tick % TURB_TICKS == 0:
                self.refresh_truth()  # the gusts' height and airspeed (no autopilot tick reads it)
                wind.update_gust(self)
            k = min(k, TURB_TICKS - tick % TURB_TICKS)
        plant.step_n_unchecked(cmd, k)
        if plant.events:
            arming.plant_events(self)
        n -= k


def steady_run(self: Any, n: int, due: int, gusts: bool) -> SteadyRun:
    """Steady GUIDED flight from this autopilot tick (`steady_guided` holds, no parameter
    pending, no gust update due now) in one compiled call (sitl.vehicle.fused), up to n ticks,
    the next run hook at `due` (-1: none); the plant's ticks accounted and the commands in
    effect. The caller reacts to the reason it stopped (fused.Stop): after PLANT it runs the
    batch's rest and the vehicle's reaction; after PYTHON it runs `python_tick`."""
    if self.home is not self._home_in_s or self._batt_quiet_ap is not self.ap:
        sync_kernel_inputs(self)
    plant = self.plant
    ops = plant.compiled_operands()
    x = self._x
    fused = self._fused
    stop = fused.run_steady(
        ops.work,
        ops.tap,
        ops.src,
        self._ap_s,
        x,
        self._y,
        self._est,
        self._cov,
        ops.tap_period,
        plant.tick,
        n,
        self._ticks_att,
        self._ticks_pos,
        TURB_TICKS if gusts else 0,
        due,
        self._yaw_face_target,
    )
    plant.ran_ticks(stop.ticks, stop.events, stop.tap_full)
    if stop.reason is not fused.Stop.PYTHON:  # (PYTHON: the vehicle's tick writes them)
        self._cmd = self._cmd_view.tolist()  # the commands of the last autopilot tick run
    return stop


def run(self: Any, seconds: float) -> None:
    """`seconds` of sim time (rounded to whole physics ticks)."""
    self.advance(int(round(seconds * self.params.rates.physics_hz)))


def steady_guided(self: Any) -> bool:
    """True when this autopilot tick needs none of the vehicle's Python before the kernel's
    checks: armed GUIDED flight holding its target, and nothing the flight mode or the
    failsafes must time (one expression: it is read at every autopilot tick)."""
    return (
        self._mode is FlightMode.GUIDED
        and self._armed
        and not self.plant.landed
        and not self._takeoff  # a takeoff's climb and its end
        and not self._guided_vel_until_us  # a velocity target's timeout
        and not self._guided_att_until_us  # an attitude target's timeout
        and self._pilot_stopped_us is None  # pilot input stopped: the input failsafe's clock
        and not (self.ap.fs_gcs_enable and self._gcs_last_us is not None)  # the GCS timeout
        and not self.hold_setpoints  # the test stand writes the setpoints itself
    )


def sync_kernel_inputs(self: Any) -> None:
    """Write into the kernel's state what its checks read and the vehicle may have changed: the
    home (fence test) and the charge below which no battery threshold is near."""
    s = self._ap_s
    if self.home is not self._home_in_s:
        s[ap_kernel.S_HOME : ap_kernel.S_HOME + 3] = self.home
        self._home_in_s = self.home
    if self._batt_quiet_ap is not self.ap:
        self._batt_quiet_below = s[ap_kernel.S_BATT_QUIET] = failsafes.battery_quiet_charge(self)
        self._batt_quiet_ap = self.ap


def autopilot_tick(self: Any, pos_due: bool) -> None:
    """One autopilot tick (the position loop too when `pos_due`): the kernel's checks, the
    failsafes, the flight mode, the cascade; the new commands into `self._cmd`."""
    k = ap_kernel
    s, plant = self._ap_s, self.plant
    if self.home is not self._home_in_s or self._batt_quiet_ap is not self.ap:
        sync_kernel_inputs(self)
    if steady_guided(self):
        r = k.STEP(
            s, self._x, self._y, self._est, self._cov, k.OP_STEADY, pos_due,
            self._yaw_face_target,
        )  # fmt: skip
        if r < k.NEEDS_PYTHON:  # the whole tick was done
            self._cmd = self._cmd_view.tolist()
            return
        python_tick(self, r - k.NEEDS_PYTHON, pos_due)  # OP_PRE's part is done: go on
        return
    if self._pilot_stopped_us is not None:
        failsafes.check_input_failsafe(self, plant.tick * plant.dt_us)
    r = k.STEP(s, self._x, self._y, self._est, self._cov, k.OP_PRE, self.armed, not plant.landed)
    python_tick(self, r, pos_due)


def python_tick(self: Any, r: int, pos_due: bool) -> None:
    """The rest of an autopilot tick after the kernel's OP_PRE (its result `r`: rotors found
    failed or healthy, FENCE_OUT): the failsafes, the flight mode, then OP_POST."""
    k = ap_kernel
    s, plant = self._ap_s, self.plant
    now = plant.tick * plant.dt_us
    fence_out = r >= k.FENCE_OUT
    charge = s.item(k.S_CHARGE)
    if not failsafes.failsafes_quiet(self, fence_out, charge, self.armed and not plant.landed):
        failsafes.check_other_failsafes(self, now, fence_out, charge)
        s[k.S_FENCE_FS] = 1.0 if self._fs[Failsafe.FENCE] else 0.0
    if s[k.S_EKF_TYPE] != _SITL_TRUTH:
        failsafes.check_estimator(self, now)
    c = self.cascade
    if not self.armed:
        c.reset_to(self.truth)
        self._cmd = c.stop()
        return
    if r & 255:  # the monitor found rotors failed or healthy again
        failsafes.motors_found_failed(self, *self.monitor.take_new())
    if not self.hold_setpoints:
        flightmodes.run_mode(self, now, self.truth)
    landed = plant.landed
    if landed and not arming.wants_to_fly(self):
        arming.idle_on_ground(self, now, self.truth)
        return
    k.STEP(s, _NO_X, _NO_X, _NO_X, _NO_COV, k.OP_POST, pos_due, landed)
    self._cmd = self._cmd_view.tolist()
