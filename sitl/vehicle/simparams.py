"""The simulation's own inputs: the SIM_* parameter table (SIM_PARAMS), their part of the changes
applied at a tick (`apply_sim_pending`: the battery's charge, wind and turbulence), and the rotor
faults, one per-rotor state written by `set_failures`, SIM_MOT_FAIL, SIM_ENGINE_FAIL /
SIM_ENGINE_MUL and MAV_CMD_INJECT_FAILURE.

Vehicle binds the public functions here as its methods of the same name; the others are called
with the vehicle as their first argument (`self`): they were its methods. Their `self` is the
Vehicle. `apply_sim_pending` is the SIM_* part of what was `_apply_pending`
(sitl.vehicle.parameters), which calls it.
"""

from __future__ import annotations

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


def apply_sim_pending(self: Any, pending: dict[str, float]) -> None:
    """The SIM_* changes among `pending` (taken out of it) into effect: the battery's charge
    (SIM_BATT_SOC), the wind and turbulence."""
    sim_changed = False
    soc = pending.get("SIM_BATT_SOC")
    for k in [k for k in pending if k.startswith("SIM_")]:
        self._sim[k] = pending.pop(k)
        sim_changed = True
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
    }
    self._pending = {}
