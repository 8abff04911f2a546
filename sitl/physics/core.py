"""The plant's core: its work array (WORK layout) and the compiled calls on it.

`Core` owns one plant's float64 work array, the constants after it, and the compiled entry
points bound to it (`step.tick`, `step.tick_n`, `step.tick_n_tap`, `sample.sample`,
`sample.log_row`); `Plant` is its only user and gives the rest of the simulator typed faces of
it. `NumbaKernel` names the model for the logs (their `kernel` field: "numba").
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from sitl.jitcache import entry_point
from sitl.params import Params
from sitl.physics import sample as sample_mod
from sitl.physics import step
from sitl.physics.airframe import N_ROTORS
from sitl.physics.battery import terminal_voltage_v
from sitl.physics.digest import DIGEST_SEED
from sitl.physics.dynamics import derivative_into, outputs_of
from sitl.physics.layout import (
    N_STATE,
    S_SIZE,
    W_BUS_A,
    W_BUS_V,
    W_CMD_SCALE,
    W_CUTOFF,
    W_CUTOFF_AT_V,
    W_DIGEST,
    W_INTEG,
    W_K1,
    W_LANDED,
    W_LAST_W,
    W_MODE,
    W_MODE_REQ,
    W_PITCH,
    W_ROLL,
    W_SAMPLE,
    W_SCALE,
    W_SENS_AT,
    W_SENS_LEFT,
    W_SENS_WIDTH,
    W_SIDE,
    W_SIZE,
    W_STUCK,
    W_TICK,
    W_TIPPED,
    W_UNDER,
    W_V_DOWN,
    W_VOLTS,
    W_WIND,
    W_X,
    X_QUAT,
)
from sitl.physics.model import Model, Outputs, plant_const
from sitl.physics.sensors.bank import SensorBank
from sitl.physics.sensors.layout import P_DT_US, Z_STARTED


def default_sensor_seed() -> np.random.SeedSequence:
    """The sensors' stream of a plant made without one: child 1 of SeedSequence(0), as a
    vehicle of seed 0 gives its plant (child 0 is the turbulence's)."""
    return np.random.SeedSequence(0).spawn(2)[1]


class Core:
    """A plant's state in one work array (WORK layout, the constants after it), stepped by the
    compiled `step.tick`. `Plant` is its only user; its typed faces are Plant's."""

    def __init__(
        self, params: Params, model: Model, sensor_seed: np.random.SeedSequence | None = None
    ) -> None:
        const = plant_const(params, model)
        seed = sensor_seed if sensor_seed is not None else default_sensor_seed()
        #: the sensor models (their arrays moved into the work array's tail, `sense.py`)
        self.sensors = SensorBank.from_seed(
            params.sensors,
            seed,
            physics_hz=params.rates.physics_hz,
            home_alt_m=params.home.alt_m,
            cg_frd_m=model.cg_offset_m,
        )
        sens_at = W_SIZE + const.size
        # the state, then the constants, then the sensors' arrays
        self.work = np.zeros(sens_at + self.sensors.buffer_size)
        self.work[W_SIZE:sens_at] = const
        self.const = self.work[W_SIZE:sens_at]
        self.sensors.place(self.work[sens_at:])
        self.work[W_SENS_AT] = sens_at
        self.work[W_SENS_WIDTH] = self.sensors.block_width
        self.work[W_X + X_QUAT] = 1.0
        self.work[W_SCALE : W_SCALE + N_ROTORS] = 1.0
        self.work[W_CMD_SCALE : W_CMD_SCALE + N_ROTORS] = 1.0
        self.work[W_LANDED] = 1.0
        b = params.battery
        self.work[W_BUS_V] = terminal_voltage_v(b, b.initial_soc, 0.0)
        self.work.view(np.uint64)[W_DIGEST] = DIGEST_SEED
        self._ki = params.esc.active().ki_v_per_rad
        self.step = functools.partial(entry_point(step.tick), self.work)
        self.step_n = functools.partial(entry_point(step.tick_n), self.work)
        self._sample = functools.partial(entry_point(sample_mod.sample), self.work)
        # (landed, src, n_src, out, k, a, b, c): the kernel function log_row on this plant
        self.log_row = functools.partial(entry_point(sample_mod.log_row), self.work)
        self._sample_row = self.work[W_SAMPLE : W_SAMPLE + S_SIZE]  # a view, made once
        self._x_view = self.work[W_X : W_X + N_STATE]
        self._bits = self.work.view(np.uint64)  # the digest's slot as its bit pattern
        self.refill_sensors()

    def refill_sensors(self) -> None:
        """Top the sensors' random blocks up and count the ticks they cover from the next one
        (the compiled tick returns REFILL on the last of them)."""
        self.sensors.refill()
        next_us = (self.work[W_TICK] + 1.0) * self.sensors.p[P_DT_US]
        self.work[W_SENS_LEFT] = float(self.sensors.ticks_until_refill(next_us))

    def restart_sensors(self) -> None:
        """After a teleport (`reset`): the sensors start again on the new truth (the GNSS's
        history of past positions and the vibration phases are primed from it at the next
        tick); their noise streams and biases go on."""
        self.sensors.z[Z_STARTED] = 0.0

    def attach_tap(self, tap: np.ndarray | None, src: np.ndarray | None = None) -> None:
        """Step with `tick_n_tap` on `tap` and `src` from now on (see T_*); None: without."""
        self.step_n_tap = (
            None
            if tap is None
            else functools.partial(entry_point(step.tick_n_tap), self.work, tap, src)
        )

    step_n_tap: Any = None  # (n, *cmd) -> ticks_done << DONE_SHIFT | TAP_FULL | flags (a tap)

    @property
    def tick_float(self) -> float:
        """The tick the digest counts (the tap's rows are due at its multiples)."""
        return float(self.work[W_TICK])

    def sample(self, landed: float) -> list[float]:
        """PlantState's floats in field order (S_* layout) from one compiled call; `landed`
        is the plant's landed flag as 1.0 / 0.0."""
        self._sample(landed)
        return self._sample_row.tolist()  # type: ignore[no-any-return]

    track_digest = True  # folded in every compiled tick (about 30 ns): never off

    @property
    def digest(self) -> int:
        return int(self._bits[W_DIGEST])

    def digest_reader(self) -> Any:
        """A function of no arguments that returns `digest` (~0.1 us a call)."""
        return functools.partial(self._bits.item, W_DIGEST)

    def restart_digest(self, tick: int) -> None:
        self.work.view(np.uint64)[W_DIGEST] = DIGEST_SEED
        self.work[W_TICK] = float(tick)

    @property
    def x(self) -> list[float]:
        return self.work[W_X : W_X + N_STATE].tolist()  # type: ignore[no-any-return]

    @x.setter
    def x(self, value: list[float]) -> None:
        self.work[W_X : W_X + N_STATE] = value

    @property
    def landed(self) -> bool:
        return bool(self.work[W_LANDED])

    @property
    def bus_v(self) -> float:
        return float(self.work[W_BUS_V])

    @property
    def bus_current_a(self) -> float:
        return float(self.work[W_BUS_A])

    @property
    def last_volts(self) -> list[float]:
        return self.work[W_VOLTS : W_VOLTS + N_ROTORS].tolist()  # type: ignore[no-any-return]

    @property
    def v_down(self) -> float:
        return float(self.work[W_V_DOWN])

    @property
    def cut_off(self) -> bool:
        return bool(self.work[W_CUTOFF])

    @property
    def cutoff_at_v(self) -> float:
        return float(self.work[W_CUTOFF_AT_V])

    @property
    def contact(self) -> tuple[bool, float, float, float]:
        w = self.work
        return bool(w[W_TIPPED]), float(w[W_ROLL]), float(w[W_PITCH]), float(w[W_SIDE])

    def set_failures(
        self,
        modes: tuple[int, ...],
        scales: tuple[float, ...],
        stuck_speed: list[float],
        cmd_scales: tuple[float, ...],
    ) -> None:
        w = self.work
        w[W_MODE_REQ : W_MODE_REQ + N_ROTORS] = modes
        if not w[W_CUTOFF]:  # unpowered: every motor freewheels whatever failed
            w[W_MODE : W_MODE + N_ROTORS] = modes
        w[W_SCALE : W_SCALE + N_ROTORS] = scales
        w[W_STUCK : W_STUCK + N_ROTORS] = stuck_speed
        w[W_CMD_SCALE : W_CMD_SCALE + N_ROTORS] = cmd_scales

    def set_wind(self, wind_ned_m_s: tuple[float, float, float]) -> None:
        self.work[W_WIND : W_WIND + 3] = wind_ned_m_s

    def reset(self, x: list[float], landed: bool, speeds: list[float], volts: list[float]) -> None:
        w = self.work
        w[W_X : W_X + N_STATE] = x
        w[W_LANDED] = 1.0 if landed else 0.0
        w[W_LAST_W : W_LAST_W + N_ROTORS] = speeds
        w[W_INTEG : W_INTEG + N_ROTORS] = [v / self._ki if self._ki > 0 else 0.0 for v in volts]
        w[W_BUS_A] = 0.0
        w[W_UNDER] = 0.0
        if w[W_CUTOFF]:  # a fresh pack (the charge used restarts at 0): connected again
            w[W_CUTOFF] = 0.0
            w[W_MODE : W_MODE + N_ROTORS] = w[W_MODE_REQ : W_MODE_REQ + N_ROTORS]

    def esc_state(self) -> tuple[list[float], list[float]]:
        w = self.work
        return w[W_INTEG : W_INTEG + N_ROTORS].tolist(), w[W_LAST_W : W_LAST_W + N_ROTORS].tolist()

    def outputs(self) -> Outputs:
        """The Outputs at the current state with the inputs held over the last tick."""
        w = self.work
        derivative_into(w, self.const, W_X, W_K1, True)
        return outputs_of(w)

    def state_vector(self) -> np.ndarray:
        """A live view of the state vector x (STATE layout) in the work array (made once)."""
        return self._x_view

    def state_words(self) -> np.ndarray:
        """A live view of the persistent part of the work array (up to W_V_DOWN), without the
        scratch rows that `sample` overwrites."""
        return self.work[: W_V_DOWN + 1]


class NumbaKernel:
    """The plant's model, compiled: `make_core` gives a plant its work array and calls."""

    name = "numba"

    def make_core(
        self, params: Params, model: Model, sensor_seed: np.random.SeedSequence | None = None
    ) -> Core:
        return Core(params, model, sensor_seed)
