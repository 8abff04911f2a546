"""The plant: 12 ESC speed loops, motors, rotors, battery, rigid body and ground, on one tick.

`Plant.step()` advances one physics tick (`rates.physics_hz`) with explicit inputs: 12 speed
commands, optionally rotor failures and the wind. It knows nothing of wall time, sockets or
files. The ESC loops and the battery voltage are sampled at the start of each tick and held
over it (zero-order hold); the continuous part is one RK4 step of the dynamics.
When that voltage has been under `battery.cutoff_v` for `battery.cutoff_time_s` the pack
disconnects (`battery.py`; latched until `reset`): a "battery_cutoff" event, the bus at 0 V,
every motor freewheeling. A `FailureKind.COMMAND_SCALE` rotor's ESC sees that share of its
speed command (ArduPilot's SIM_ENGINE_MUL).

Ground contact is a constraint, not a spring, at the landing gear. The NED origin is the CG of
the vehicle standing level on its gear at home, so a landed vehicle reads z = 0 (altitude 0), and
the flat ground is the plane z_ned = `geometry.gear_height_m` below it. The gear is two skids
(`gear_track_m` apart, `gear_length_m` long); it touches when its lowest skid end reaches the
ground, z_cg + d(q) > 0 (z_cg > 0 when level; while z_cg <= 0 only if the CG is moving down,
see ground.contact_drop). On the ground the vehicle is held
(no sinking, bouncing or sliding) until the forces would lift it. A touchdown stops it and reports
the vertical speed (above `vehicle.hard_landing_speed_m_s` also a hard landing); then either
- it settles on both skids: levelled about its heading, z = 0; or
- beyond `vehicle.tipover_bank_deg` of roll, `tipover_pitch_deg` of pitch or
  `tipover_side_speed_m_s` across the skids at contact, it tips over: a "crash" event. The roll
  over itself is not modelled: the vehicle is held where its gear hit, at the attitude it hit with
  (its lowest skid end on the ground).
The rotors see the ground through their ground effect (rotors module docstring).

`Plant.step_n_unchecked(cmd, n)` is n `step_unchecked(cmd)` calls, bit for bit (state, tick,
ESCs, battery, digest, events with their times), with the loop inside the compiled kernel: one
call for the batch, which returns early only at a tick with an event, so that the event is
reported with its own time (tests/unit/test_plant_batch.py).

The state digest (`Plant.digest`, an int in [0, 2^64)) is a running fold of the plant's full
state after every physics tick, for checking that a re-run is bit-exact (`digest.py` states
the fold). It starts at `DIGEST_SEED` and `reset()` restarts it there.

The model itself is compiled (numba) and lives in its own modules (docs/plant.md): `step` (the
tick), `battery`, `motors` (motors and ESCs), `integrator` (RK4 of `dynamics`: `rotors`,
`rigid_body`), `ground`, `sample`, `digest`, over the layouts of `layout.py`; `core.Core` holds a
plant's work array. Under NUMBA_DISABLE_JIT=1 the same functions run as plain Python.
"""

from __future__ import annotations

import enum
import math
import operator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from sitl.errors import InputError
from sitl.params import Params
from sitl.physics.airframe import N_ROTORS
from sitl.physics.digest import DIGEST_SEED
from sitl.physics.layout import (
    CUTOFF,
    DONE_SHIFT,
    DRIVE,
    EVENTS,
    FREEWHEEL,
    LIFTOFF,
    N_STATE,
    REFILL,
    STUCK,
    T_PERIOD,
    TAP_FULL,
    TOUCHDOWN,
    X_CHARGE,
    X_MOTOR,
    X_POS,
    X_QUAT,
    X_RATES,
    X_VEL,
)
from sitl.physics.model import Model, Outputs, StepInputs
from sitl.rotations import euler_to_quat

if TYPE_CHECKING:
    from sitl.physics.core import Core
    from sitl.physics.sensors.bank import SensorBank

__all__ = [
    "DIGEST_SEED",
    "HEALTHY",
    "EscState",
    "FailureKind",
    "Kernel",
    "Plant",
    "PlantEvent",
    "PlantState",
    "RotorFailure",
    "default_kernel",
]


class FailureKind(enum.Enum):
    """How a rotor has failed (a plant input; the autopilot is not told)."""

    NONE = "none"
    STOPPED = "stopped"  # no drive: spins down on its own drag and friction
    STUCK = "stuck"  # keeps the speed it had when it failed (or `value` rad/s)
    THRUST_LOSS = "thrust_loss"  # produces (1 - value) of its thrust, value in 0..1
    # its ESC sees `value` (0..1) times the speed command (ArduPilot's SIM_ENGINE_FAIL with
    # SIM_ENGINE_MUL, which scales a motor's output command above its minimum)
    COMMAND_SCALE = "command_scale"


@dataclass(frozen=True, slots=True)
class RotorFailure:
    kind: FailureKind = FailureKind.NONE
    value: float | None = None

    def __post_init__(self) -> None:
        if self.value is not None and not math.isfinite(self.value):
            raise InputError(f"rotor failure value {self.value!r}: expected a finite number")
        if self.kind is FailureKind.THRUST_LOSS and not (
            self.value is not None and 0.0 <= self.value <= 1.0
        ):
            raise InputError(f"thrust loss {self.value!r}: expected a fraction in [0, 1]")
        if self.kind is FailureKind.STUCK and self.value is not None and self.value < 0.0:
            raise InputError(f"stuck speed {self.value!r}: expected >= 0 rad/s")
        if self.kind is FailureKind.COMMAND_SCALE and not (
            self.value is not None and 0.0 <= self.value <= 1.0
        ):
            raise InputError(f"command scale {self.value!r}: expected a fraction in [0, 1]")


HEALTHY = RotorFailure()


@dataclass(frozen=True, slots=True)
class PlantEvent:
    """Something the plant did that the rest of the simulator should hear about."""

    time_us: int
    kind: str  # "touchdown", "hard_landing", "crash", "liftoff", "battery_cutoff"
    value: float = 0.0  # touchdown, hard_landing: vertical speed at contact (m/s, down positive);
    # crash: the tilt at contact (deg, from level); battery_cutoff: the terminal voltage (V) of
    # the tick the pack disconnected at
    detail: str = ""  # crash: what tipped it ("bank 45.0 deg > 37 deg", ...)


@dataclass(frozen=True, slots=True)
class PlantState:
    """A snapshot of the plant. Frames: NED world, FRD body; q is w-first, body to NED."""

    time_us: int
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    vel_frd_m_s: tuple[float, float, float]
    q_body_to_ned: tuple[float, float, float, float]
    euler_rad: tuple[float, float, float]  # ZYX: roll, pitch, yaw
    rates_frd_rad_s: tuple[float, float, float]
    accel_ned_m_s2: tuple[float, float, float]  # kinematic acceleration of the CG
    specific_force_frd_m_s2: tuple[float, float, float]  # what an accelerometer reads
    motor_speed_rad_s: tuple[float, ...]
    motor_current_a: tuple[float, ...]
    motor_voltage_v: tuple[float, ...]
    rotor_thrust_n: tuple[float, ...]
    battery_v: float
    battery_a: float
    battery_soc: float
    charge_used_ah: float
    landed: bool


# PlantState's slots, set directly: a frozen dataclass's __init__ sets each field through
# object.__setattr__, which is half the cost of a compiled snapshot (4.4 us of 8).
_SLOT = {name: getattr(PlantState, name).__set__ for name in PlantState.__slots__}
_NEW = object.__new__


def _state_from_sample(time_us: int, s: list[float], landed: bool) -> PlantState:
    """The PlantState of a compiled core's sample (SAMPLE layout): the same object
    `PlantState(...)` would make (equal, frozen, hashable), without its per-field setattr."""
    st = _NEW(PlantState)
    _SLOT["time_us"](st, time_us)
    _SLOT["pos_ned_m"](st, (s[0], s[1], s[2]))
    _SLOT["vel_ned_m_s"](st, (s[3], s[4], s[5]))
    _SLOT["vel_frd_m_s"](st, (s[6], s[7], s[8]))
    _SLOT["q_body_to_ned"](st, (s[9], s[10], s[11], s[12]))
    _SLOT["euler_rad"](st, (s[13], s[14], s[15]))
    _SLOT["rates_frd_rad_s"](st, (s[16], s[17], s[18]))
    _SLOT["accel_ned_m_s2"](st, (s[19], s[20], s[21]))
    _SLOT["specific_force_frd_m_s2"](st, (s[22], s[23], s[24]))
    _SLOT["motor_speed_rad_s"](st, tuple(s[25:37]))
    _SLOT["motor_current_a"](st, tuple(s[37:49]))
    _SLOT["motor_voltage_v"](st, tuple(s[49:61]))
    _SLOT["rotor_thrust_n"](st, tuple(s[61:73]))
    _SLOT["battery_v"](st, s[73])
    _SLOT["battery_a"](st, s[74])
    _SLOT["battery_soc"](st, s[75])
    _SLOT["charge_used_ah"](st, s[76])
    _SLOT["landed"](st, landed)
    return st


class Kernel(Protocol):
    """The plant's model, as `Plant(params, kernel=...)` takes it: `core.NumbaKernel`, the one
    (compiled) model; its `name` goes into the logs."""

    name: str

    def make_core(
        self, params: Params, model: Model, sensor_seed: np.random.SeedSequence | None = None
    ) -> Core: ...


def default_kernel() -> Kernel:
    """The plant's model: the compiled kernel (numba is a hard requirement). Imported here, at
    the first plant, not with this module: `sitl.jitcache.load_kernels` decides when the
    compiled modules load (on a cold cache, in parallel with the autopilot's)."""
    from sitl.physics.core import NumbaKernel

    return NumbaKernel()


_NO_TAP = np.zeros(1)  # compiled_operands' tap and source without a tap (period 0)


class CompiledOperands(NamedTuple):
    """What a compiled caller needs to run the plant's tick loop itself (`compiled_operands`):
    the work array (WORK layout, then the constants); the log tap and its source (1-element
    arrays without a tap) and the tap's row period in ticks (0: no tap)."""

    work: np.ndarray
    tap: np.ndarray
    src: np.ndarray
    tap_period: int


_MAX_BATCH = 1 << 56  # ticks per core call (the compiled one counts them in an int64, << 5)


@dataclass(frozen=True, slots=True)
class EscState:
    """The 12 ESC speed loops' state (motors.esc_loops): integrators (rad) and last measured
    speeds (rad/s), paper order."""

    integ: tuple[float, ...]
    last_w: tuple[float, ...]

    def state(self) -> tuple[float, ...]:
        return (*self.integ, *self.last_w)


@dataclass(slots=True)
class _Held:
    failures: tuple[RotorFailure, ...] = (HEALTHY,) * N_ROTORS
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    stuck_speed: list[float] = field(default_factory=lambda: [0.0] * N_ROTORS)


class Plant:
    """The vehicle's physics. Create with `Plant(params)`; it starts landed at home, motors still.

    `kernel`: None or `NumbaKernel()`, the one (compiled) model. `track_digest` (see
    `digest`): None or True to report it (it is folded in every tick, ~30 ns), False for None.
    `sensor_seed`: the sensor models' random stream (a vehicle gives child 1 of its
    SeedSequence; None: `core.default_sensor_seed()`); they tick with the plant (`sensors`).
    """

    def __init__(
        self,
        params: Params,
        kernel: Kernel | None = None,
        track_digest: bool | None = None,
        sensor_seed: np.random.SeedSequence | None = None,
    ) -> None:
        self.params = params
        self.model = Model.from_params(params)
        self.kernel: Kernel = kernel if kernel is not None else default_kernel()
        self.dt_us = params.rates.dt_us
        self.dt_s = self.dt_us * 1e-6
        self.max_speed = params.rotor.max_speed_rad_s
        self._core: Core = self.kernel.make_core(params, self.model, sensor_seed)
        #: the sensor models, ticked inside every compiled plant tick (docs/sensors.md)
        self.sensors: SensorBank = self._core.sensors
        self._core_step = self._core.step
        self._core_step_n = self._core.step_n
        self._core_log_row = self._core.log_row
        self._tap_full: Any = None  # with a log tap attached: called when it is full
        self._tap: np.ndarray = _NO_TAP  # ... the tap and its source (compiled_operands)
        self._tap_src: np.ndarray = _NO_TAP
        self._tap_period = 0  # ... and its rows' period (ticks); 0 without one
        self._core_step_n_tap: Any = None  # ... and the core call that writes them
        if track_digest is not None:
            self._core.track_digest = bool(track_digest)
        self.tick = 0
        self.landed = True  # mirrored from the core's events (read every tick by the autopilot)
        self._cache_tick = -1  # x, esc and state() are cached for the tick they were read at
        self._x: list[float] | None = None
        self._esc: EscState | None = None
        self._state: PlantState | None = None
        self.events: list[PlantEvent] = []
        self._held = _Held()
        self._modes = [DRIVE] * N_ROTORS
        self._scales = [1.0] * N_ROTORS
        self._cmd_scales = [1.0] * N_ROTORS

    # --- the state the core keeps --------------------------------------------------------------

    def _fresh(self) -> None:
        if self._cache_tick != self.tick:
            self._cache_tick = self.tick
            self._x = None  # read from the core when asked (`x`)
            self._esc = None
            self._state = None

    @property
    def x(self) -> list[float]:
        """The state vector (a list in the STATE layout, `layout.py`): a snapshot, do not modify it."""
        if self._cache_tick != self.tick:
            self._fresh()
        x = self._x
        if x is None:
            x = self._x = self._core.x
        return x

    @property
    def bus_v(self) -> float:
        """Battery terminal voltage held over the last tick (V)."""
        return self._core.bus_v

    @property
    def bus_current_a(self) -> float:
        """Battery current drawn over the last tick (A)."""
        return self._core.bus_current_a

    @property
    def battery_cut_off(self) -> bool:
        """True once the pack has disconnected under its cutoff voltage (`battery.py`): the bus
        is at 0 V and every motor freewheels. Latched until `reset` (which also refills it)."""
        return self._core.cut_off

    @property
    def last_volts(self) -> list[float]:
        """The 12 ESC output voltages of the last tick (V)."""
        return self._core.last_volts

    @property
    def esc(self) -> EscState:
        """The 12 ESC speed loops' state (a snapshot)."""
        self._fresh()
        if self._esc is None:
            integ, last_w = self._core.esc_state()
            self._esc = EscState(tuple(integ), tuple(last_w))
        return self._esc

    @property
    def x_view(self) -> np.ndarray:
        """A live float64 view of the state vector (STATE layout, `layout.py`): it changes as
        the plant steps; read it, never write it (`reset`, `set_charge_used` do)."""
        return self._core.state_vector()

    def state_words(self) -> np.ndarray:
        """A live float64 view of everything the plant carries from tick to tick (state, ESCs,
        held inputs, battery, ground contact: the WORK layout up to `v_down`), for a digest of
        the full state (sitl/log/digest.py); read it, never write it."""
        return self._core.state_words()

    # --- inputs ----------------------------------------------------------------------------

    def set_failures(self, failures: tuple[RotorFailure, ...] | list[RotorFailure]) -> None:
        """Set the failure of each rotor (12 entries, paper order); takes effect next tick."""
        if len(failures) != N_ROTORS:
            raise InputError(f"{len(failures)} rotor failures: expected {N_ROTORS}")
        x = self.x
        for i, f in enumerate(failures):
            if not isinstance(f, RotorFailure):
                raise InputError(f"rotor failure {i + 1} = {f!r}: expected a RotorFailure")
            old = self._held.failures[i]
            if f.kind is FailureKind.STUCK and (
                old.kind is not FailureKind.STUCK or old.value != f.value
            ):
                self._held.stuck_speed[i] = (
                    x[X_MOTOR + i] if f.value is None else min(f.value, self.max_speed)
                )
            self._modes[i] = {
                FailureKind.STOPPED: FREEWHEEL,
                FailureKind.STUCK: STUCK,
            }.get(f.kind, DRIVE)
            self._scales[i] = (
                1.0 - f.value if f.kind is FailureKind.THRUST_LOSS and f.value is not None else 1.0
            )
            self._cmd_scales[i] = (
                f.value if f.kind is FailureKind.COMMAND_SCALE and f.value is not None else 1.0
            )
        self._held.failures = tuple(failures)
        self._core.set_failures(
            tuple(self._modes),
            tuple(self._scales),
            list(self._held.stuck_speed),
            tuple(self._cmd_scales),
        )
        self._cache_tick = -1

    @property
    def failures(self) -> tuple[RotorFailure, ...]:
        return self._held.failures

    def set_wind(self, wind_ned_m_s: tuple[float, float, float]) -> None:
        """Set the air's velocity in NED (m/s; the direction the air moves to)."""
        if len(wind_ned_m_s) != 3 or not all(math.isfinite(v) for v in wind_ned_m_s):
            raise InputError(f"wind {wind_ned_m_s!r}: expected 3 finite NED components in m/s")
        self._held.wind_ned_m_s = (
            float(wind_ned_m_s[0]),
            float(wind_ned_m_s[1]),
            float(wind_ned_m_s[2]),
        )
        self._core.set_wind(self._held.wind_ned_m_s)
        self._cache_tick = -1

    def set_charge_used(self, charge_used_ah: float) -> None:
        """Set the charge drawn from the battery so far (Ah): a fault injection (SIM_BATT_SOC).
        The state of charge, the open-circuit voltage and so the thrust available follow from the
        next tick; the battery goes on draining from there."""
        if (
            isinstance(charge_used_ah, bool)
            or not isinstance(charge_used_ah, (int, float))
            or not math.isfinite(charge_used_ah)
        ):
            raise InputError(f"charge used {charge_used_ah!r}: expected a finite number of Ah")
        x = list(self._core.x)
        x[X_CHARGE] = float(charge_used_ah)
        self._core.x = x
        self._cache_tick = -1

    # --- stepping --------------------------------------------------------------------------

    def step(self, speed_cmd_rad_s: list[float] | tuple[float, ...]) -> None:
        """Advance one physics tick with the 12 ESC speed commands (rad/s, clipped to 0..max)."""
        if len(speed_cmd_rad_s) != N_ROTORS:
            raise InputError(f"{len(speed_cmd_rad_s)} speed commands: expected {N_ROTORS}")
        wmax = self.max_speed
        cmd = [0.0] * N_ROTORS
        for i, c in enumerate(speed_cmd_rad_s):
            if not (c == c) or c in (math.inf, -math.inf):
                raise InputError(f"speed command {i + 1} = {c!r}: expected a finite number")
            cmd[i] = 0.0 if c < 0.0 else (wmax if c > wmax else float(c))
        self.step_unchecked(cmd)

    def step_unchecked(self, cmd: list[float]) -> None:
        """`step` for commands already known to be 12 finite values in 0..max (the fast path)."""
        tap = self._tap_period
        if tap and (self.tick + 1) % tap == 0:
            self.step_n_unchecked(cmd, 1)  # a tap row is due
            return
        events = self._core_step(*cmd)
        if events:
            self._report(events)
        self.tick += 1
        if events & REFILL:
            self._core.refill_sensors()

    def step_n_unchecked(self, cmd: list[float], n: int) -> None:
        """n ticks of `step_unchecked(cmd)`, bit for bit (state, tick, ESCs, battery, digest,
        events with their times), in one compiled call for the numba kernel (a batch stops
        early only to report an event at its own tick). n = 0 does nothing."""
        if type(n) is not int:
            try:
                n = operator.index(n)
            except TypeError:
                raise InputError(f"{n!r} ticks: expected a whole number >= 0") from None
        if n < 0:
            raise InputError(f"{n!r} ticks: expected a whole number >= 0")
        tap = self._tap_period
        step_n = (
            self._core_step_n_tap  # a row is due in these ticks
            if tap and (self.tick + n) // tap != self.tick // tap
            else self._core_step_n  # (the tap's call unboxes two more arrays)
        )
        while n > 0:
            r = step_n(n if n < _MAX_BATCH else _MAX_BATCH, *cmd)
            done = r >> DONE_SHIFT
            events = r & EVENTS
            if events:
                self.tick += done - 1
                self._report(events)
                self.tick += 1
            else:
                self.tick += done
            if r & REFILL:
                self._core.refill_sensors()
            n -= done
            if r & TAP_FULL:  # the tap's owner empties it before the next tick
                self._tap_full()
                if self._tap_full is None:  # it let go of the tap: the rest without
                    step_n = self._core_step_n

    def compiled_operands(self) -> CompiledOperands:
        """The arrays a compiled caller in the vehicle layer passes to the core's own tick loop
        (`sitl.physics.step.tick_n` / `tick_n_tap`) to run plant ticks inside its own loop
        (sitl.vehicle.fused); it then reports each call's result with `ran_ticks`."""
        work = self._core.work
        if self._tap_period:
            return CompiledOperands(work, self._tap, self._tap_src, self._tap_period)
        return CompiledOperands(work, _NO_TAP, _NO_TAP, 0)

    def ran_ticks(self, ticks: int, events: int, tap_full: bool) -> None:
        """Account `ticks` plant ticks that a compiled caller ran on `compiled_operands()`,
        `events` the core's event flags of the last one and `tap_full` whether it filled the
        log tap: the tick, the events at their own tick and the tap emptied, exactly as
        `step_n_unchecked` does after its core call."""
        if events & EVENTS:
            self.tick += ticks - 1
            self._report(events)
            self.tick += 1
        else:
            self.tick += ticks
        if events & REFILL:
            self._core.refill_sensors()
        if tap_full:
            self._tap_full()

    # --- the log tap -----------------------------------------------------------------------

    def attach_tap(self, tap: Any, src: Any, on_full: Any) -> bool:
        """Have the compiled core write a recorder's state rows itself, in its tick loop (see
        the TAP layout of `layout.py`: the SAMPLE floats, src[:n] and the vehicle's mode and arming
        from `src`, time, landed flag and digest, at every tick that is a multiple of the
        tap's period); `on_full()` is called once a row fills it, and must empty it. False
        (nothing attached) while the digest does not count the plant's ticks (track_digest
        off)."""
        core = self._core
        if not self.track_digest or core.tick_float != float(self.tick):
            return False
        core.attach_tap(tap, src)
        self._tap, self._tap_src = tap, (_NO_TAP if src is None else src)
        self._tap_full = on_full
        self._tap_period = int(tap[T_PERIOD])
        self._core_step_n_tap = core.step_n_tap
        return True

    def detach_tap(self) -> None:
        if self._tap_full is None:
            return
        self._core.attach_tap(None)
        self._tap_full = None
        self._tap_period = 0

    @property
    def track_digest(self) -> bool:
        """Whether `digest` is kept. Turning it on restarts the digest (as `reset` does)."""
        return self._core.track_digest

    @track_digest.setter
    def track_digest(self, on: bool) -> None:
        if on and not self._core.track_digest:
            self._core.restart_digest(self.tick)
        self._core.track_digest = bool(on)

    @property
    def digest(self) -> int | None:
        """The running 64-bit digest of the plant's state after every tick since the last
        `reset` (module docstring); None while `track_digest` is off."""
        return self._core.digest if self._core.track_digest else None

    def digest_reader(self) -> Any:
        """A function of no arguments that returns `digest`, cheaper to call than the property
        (~0.1 us a call); valid while `track_digest` stays as it is."""
        if self._core.track_digest:
            return self._core.digest_reader()
        return lambda: self.digest

    def _report(self, events: int) -> None:
        self.landed = self._core.landed
        if events & LIFTOFF:
            self.events.append(PlantEvent(self.time_us, "liftoff"))
        if events & TOUCHDOWN:
            t = self.time_us + self.dt_us
            v_down = self._core.v_down
            self.events.append(PlantEvent(t, "touchdown", v_down))
            if v_down > self.params.vehicle.hard_landing_speed_m_s:
                self.events.append(PlantEvent(t, "hard_landing", v_down))
            tipped, roll, pitch, side = self._core.contact
            if tipped:
                tilt = self._tilt_deg(roll, pitch)
                detail = self._tip_detail(roll, pitch, side)
                self.events.append(PlantEvent(t, "crash", tilt, detail))

        if events & CUTOFF:  # decided at the start of its tick, from the voltage held over it
            self.events.append(PlantEvent(self.time_us, "battery_cutoff", self._core.cutoff_at_v))

    @staticmethod
    def _tilt_deg(roll_rad: float, pitch_rad: float) -> float:
        """The angle between the body z axis and the vertical (deg), from ZYX roll and pitch."""
        c = math.cos(roll_rad) * math.cos(pitch_rad)
        return math.degrees(math.acos(max(-1.0, min(1.0, c))))

    def _tip_detail(self, roll_rad: float, pitch_rad: float, side_m_s: float) -> str:
        v = self.params.vehicle
        roll, pitch = math.degrees(roll_rad), math.degrees(pitch_rad)
        why = []
        # (the kernels' tests, on radians)
        if abs(roll_rad) > math.radians(v.tipover_bank_deg):
            why.append(f"bank {roll:.1f} deg > {v.tipover_bank_deg:g}")
        if abs(pitch_rad) > math.radians(v.tipover_pitch_deg):
            why.append(f"pitch {pitch:.1f} deg > {v.tipover_pitch_deg:g}")
        if abs(side_m_s) > v.tipover_side_speed_m_s:
            why.append(f"sideways {side_m_s:.2f} m/s > {v.tipover_side_speed_m_s:g}")
        return "tipped over: " + ", ".join(why)

    def drain_events(self) -> list[PlantEvent]:
        out, self.events = self.events, []
        return out

    # --- state -----------------------------------------------------------------------------

    @property
    def time_us(self) -> int:
        return self.tick * self.dt_us

    def reset(
        self,
        pos_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.0),
        vel_frd_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
        rates_frd_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
        motor_speed_rad_s: tuple[float, ...] | None = None,
        motor_voltage_v: tuple[float, ...] | None = None,
    ) -> None:
        """Put the plant in a given state: landed (held on its gear, at z = 0 and the given
        attitude) if pos_ned_m's z is at or below 0, the CG's landed height."""
        vals = [*pos_ned_m, *euler_rad, *vel_frd_m_s, *rates_frd_rad_s]
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"reset state {vals!r}: expected finite values")
        x = [0.0] * N_STATE
        x[X_POS : X_POS + 3] = [float(v) for v in pos_ned_m]
        x[X_VEL : X_VEL + 3] = [float(v) for v in vel_frd_m_s]
        x[X_QUAT : X_QUAT + 4] = list(euler_to_quat(*euler_rad))
        x[X_RATES : X_RATES + 3] = [float(v) for v in rates_frd_rad_s]
        speeds = (
            [0.0] * N_ROTORS if motor_speed_rad_s is None else [float(w) for w in motor_speed_rad_s]
        )
        x[X_MOTOR : X_MOTOR + N_ROTORS] = speeds
        landed = pos_ned_m[2] >= 0.0
        if landed:
            x[X_POS + 2] = 0.0
        volts = [0.0] * N_ROTORS if motor_voltage_v is None else [float(v) for v in motor_voltage_v]
        if (
            len(speeds) != N_ROTORS
            or len(volts) != N_ROTORS
            or not all(map(math.isfinite, speeds + volts))
        ):
            raise InputError(
                f"reset motors {speeds!r} / {volts!r}: expected 12 finite speeds and voltages"
            )
        self._core.reset(x, landed, speeds, volts)
        self._core.restart_digest(self.tick)
        self._core.restart_sensors()
        self.landed = landed
        self._cache_tick = -1
        self.events = []

    def state(self) -> PlantState:
        """The full snapshot (one derivative evaluation, cached for the tick)."""
        self._fresh()
        if self._state is None:
            self._state = self._snapshot()
        return self._state

    def sample_into(
        self,
        out: Any,
        k: int,
        src: Any = None,
        n_src: int = 0,
        a: float = 0.0,
        b: float = 0.0,
        c: float = 0.0,
    ) -> bool:
        """PlantState's float fields in field order (the SAMPLE layout: every field
        but `time_us` and `landed`, the floats `state()` holds, bit for bit) into row k of `out`
        (a C-contiguous float64 array of rows), then src[:n_src] (another float64 array), a, b,
        c and the landed flag (1.0 / 0.0) after it, in one compiled call. Returns True (it
        always writes)."""
        fn = self._core_log_row
        fn(1.0 if self.landed else 0.0, out[0] if src is None else src, n_src, out, k, a, b, c)
        return True

    def _snapshot(self) -> PlantState:
        """The snapshot, from the core's compiled `sample` (every float in one call)."""
        landed = self.landed
        return _state_from_sample(self.time_us, self._core.sample(1.0 if landed else 0.0), landed)

    def outputs(self) -> Outputs:
        """Thrusts, drag torques, currents, forces and accelerations at the current state with the
        inputs held over the last tick (computed by this plant's own kernel)."""
        return self._core.outputs()

    def rotor_heights_m(self) -> tuple[float, ...]:
        """Each rotor hub's height above the ground (m, paper order): its ground effect's z."""
        from sitl.physics.dynamics import rotor_heights_m

        return rotor_heights_m(self.x, self.model)

    def step_inputs_now(self) -> StepInputs:
        """The inputs the dynamics would see for the current held state (for analysis)."""
        return StepInputs(
            tuple(self.last_volts),
            tuple(self._modes),
            tuple(self._scales),
            self._held.wind_ned_m_s,
            self.bus_v,
        )
