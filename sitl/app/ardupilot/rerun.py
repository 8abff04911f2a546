"""`dodeca-sitl rerun` of a JSON backend run: the recorded servo frames fed again, in order, to a
backend without a socket; the vehicle's digests compared at each recorded digest tick and every
reply compared with the recorded one, byte for byte."""

from __future__ import annotations

import json
from typing import Any

from sitl.app.ardupilot.backend import REPLY_TOPIC, SERVO_TOPIC, FailAt, JsonBackend
from sitl.app.ardupilot.motors import PwmCurve
from sitl.errors import SitlError
from sitl.params import Params
from sitl.vehicle.facade import Vehicle


def rerun_frames(run_log: Any, params: Params) -> dict[str, Any]:
    """The comparison's outcome as RerunResult's fields (sitl.app.commands.rerun)."""
    from sitl.log.recorder import TickDigest

    meta = run_log.meta
    try:
        spec = json.loads(meta["ardupilot"])
        curve = PwmCurve(**spec["curve"])
        failures = tuple(FailAt(float(t), tuple(int(r) for r in rs)) for t, rs in spec["failures"])
        sim = tuple((str(n), float(v)) for n, v in spec["sim_params"])
        stride = int(meta["tick_stride"])
    except (KeyError, TypeError, ValueError) as exc:
        raise SitlError(
            f"{run_log.path}: the ArduPilot backend's metadata is broken ({exc})"
        ) from None
    recorded = run_log.digests()
    if not recorded:
        raise SitlError(f"{run_log.path}: no /digest records: nothing to compare")
    seen: dict[str, int | None] = {"first_bad": None, "last_ok": None}
    digest: list[Any] = []

    def check(vehicle: Vehicle) -> None:
        want = recorded.get(vehicle.tick)
        if want is None or seen["first_bad"] is not None:
            return
        if digest[0]() != want:
            seen["first_bad"] = vehicle.tick
        else:
            seen["last_ok"] = vehicle.tick

    be = JsonBackend(
        params,
        seed=int(meta["seed"]),
        curve=curve,
        failures=failures,
        sim_params=sim,
        listen=False,
        on_stride=(stride, check),
    )
    digest.append(
        TickDigest(
            be.vehicle, int(meta.get("full_digest_ticks", "1")), meta.get("tick_digest", "x")
        ).fn
    )
    if 0 in recorded:
        check(be.vehicle)
    replies = [bytes(m.data) for m in run_log.messages(REPLY_TOPIC)]
    frames = run_log.messages(SERVO_TOPIC)
    inputs = [inp for inp in run_log.inputs() if inp.item is not None]
    k = j = 0
    out: dict[str, Any] = {"identical": True, "inputs": len(frames) + len(inputs)}
    for i, m in enumerate(frames):
        while j < len(inputs) and inputs[j].tick <= be.vehicle.tick:  # SIM_* sets, at their tick
            be.vehicle.handle(inputs[j].item)
            j += 1
        mine = be.handle(bytes(m.data))
        if mine is not None:
            if k < len(replies) and mine != replies[k] and seen["first_bad"] is None:
                out.update(
                    identical=False,
                    first_tick=be.vehicle.tick,
                    quantity=f"the reply to servo frame {i}",
                    recorded=replies[k].decode(errors="replace").strip(),
                    rerun=mine.decode().strip(),
                )
                break
            k += 1
        if seen["first_bad"] is not None:
            out.update(
                identical=False,
                first_tick=seen["first_bad"],
                quantity="state digest",
                since_tick=seen["last_ok"],
            )
            break
    out["ticks"] = be.vehicle.tick
    be.close()
    return out
