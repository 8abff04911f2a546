"""The vehicle's parameters as a ground station sees them: the table of every tunable (the
autopilot's and the SIM_* ones), reads, checked writes, and the changes held until the next tick
applies them (`apply_pending`).

Vehicle binds the public functions here as its methods of the same name; the others are called
with the vehicle as their first argument (`self`): they were its methods. Their `self` is the
Vehicle.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from typing import Any

from sitl.autopilot.paramtable import autopilot_param_infos, numeric_fields
from sitl.inputs import ACCEPTED, CommandResult, ParamInfo, Result
from sitl.params import AutopilotParams
from sitl.vehicle import simparams
from sitl.vehicle.simparams import VEHICLE_SIM_PARAMS


def param_table(self: Any) -> list[ParamInfo]:
    ap = pending_ap(self)
    infos = autopilot_param_infos(ap)
    for name, is_int, lo, hi, desc in VEHICLE_SIM_PARAMS:
        infos.append(
            ParamInfo(name, self._pending.get(name, self._sim[name]), is_int, lo, hi, desc)
        )
    return infos


def pending_ap(self: Any) -> AutopilotParams:
    changes = {k.lower(): v for k, v in self._pending.items() if not k.startswith("SIM_")}
    if not changes:
        return self.ap
    return replace_ap(self, changes)


def replace_ap(self: Any, changes: dict[str, float]) -> AutopilotParams:
    kinds = {name: is_int for name, is_int, _, _ in numeric_fields(self.ap)}
    conv: dict[str, Any] = {
        k: (int(round(v)) if kinds[k] else float(v)) for k, v in changes.items()
    }
    return dataclasses.replace(self.ap, **conv)


def get_param(self: Any, name: str) -> float | None:
    if name in self._pending:
        return self._pending[name]
    if name in self._sim:
        return self._sim[name]
    low = name.lower()
    if (
        name == name.upper()
        and hasattr(self.ap, low)
        and isinstance(getattr(self.ap, low), (int, float))
        and low != "gain_set"
    ):
        return float(getattr(self.ap, low))
    return None


def set_param(self: Any, name: str, value: float) -> CommandResult:
    limits = {n.upper(): (is_int, lo, hi) for n, is_int, lo, hi in numeric_fields(self.ap)}
    for n, is_int, lo, hi, _ in VEHICLE_SIM_PARAMS:
        limits[n] = (is_int, lo, hi)
    if not isinstance(name, str) or name not in limits:
        return CommandResult(Result.UNSUPPORTED, f"unknown parameter {name}"[:50])
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return CommandResult(Result.DENIED, f"{name}: not a finite number")
    is_int, lo, hi = limits[name]
    if not lo <= value <= hi:
        return CommandResult(Result.DENIED, f"{name} {value:g}: expected {lo:g}..{hi:g}"[:50])
    if is_int and value != int(value):
        return CommandResult(Result.DENIED, f"{name} {value:g}: expected an integer")
    reason = simparams.check_sim_value(self, name, float(value))
    if reason:
        return CommandResult(Result.DENIED, reason[:50])
    if name in ("SIM_MOT_FAIL", "SIM_ENGINE_FAIL", "SIM_ENGINE_MUL"):
        # now, not at the next tick: the writes to the rotors' one state keep their order
        simparams.set_failure_param(self, name, float(value))
        return ACCEPTED
    self._pending[name] = float(value)
    return ACCEPTED


def apply_pending(self: Any) -> None:
    pending, self._pending = self._pending, {}
    simparams.apply_sim_pending(self, pending)  # takes the SIM_* changes out of `pending`
    if pending:
        self.ap = replace_ap(self, {k.lower(): v for k, v in pending.items()})
        self.cascade.configure(self.ap)
        self._ap_digest = repr(self.ap).encode()
        self._ap_crc = zlib.crc32(self._ap_digest)
        self.monitor.err_frac, self.monitor.hold_s = self.ap.mot_fail_err, self.ap.mot_fail_time
