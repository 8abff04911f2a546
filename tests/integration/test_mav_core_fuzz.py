"""Nothing on the wire stops the loop: every handled message and command, with hostile field values.

Each message type the bridge handles (its own and helper C's) and each registered MAV_CMD is sent
many times with NaN, infinities, extreme integers and junk strings (a seeded random choice per
field); the simulator must keep running, keep answering, and report no internal handler error
(SYS_STATUS errors_count1 = 0) while counting what it refused (errors_comm).
"""

from __future__ import annotations

import math
import random

import pytest
from pymavlink import mavutil

import mavlink_bridge.bridge  # noqa: F401  (imports every protocol module, so the registries are complete)
from mavlink_bridge.handlers import COMMAND_HANDLERS, MESSAGE_HANDLERS

pytestmark = pytest.mark.integration
M = mavutil.mavlink
_INT_RANGE = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}
_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 1.0, -1.0, 1e-38, 4.0, 1000.0)


def _value(rng: random.Random, ftype: str, name: str):
    if name == "target_system":
        return rng.choice((0, 1, 1, 1, 2))
    if name == "target_component":
        return rng.choice((0, 1, 1, 190))
    if ftype in ("float", "double"):
        return rng.choice(_FLOATS)
    if ftype == "char":
        return rng.choice(("", "SR_ATTITUDE", "X" * 16, "\xff\xfe", "NO_SUCH", "ATC_RAT_RLL_P"))
    lo, hi = _INT_RANGE[ftype]
    return rng.choice((lo, hi, 0, 1, 2, 3, rng.randint(lo, hi)))


def _random_message(rng: random.Random, cls):
    args = []
    lengths = dict(
        zip(cls.ordered_fieldnames, cls.array_lengths, strict=True)
    )  # pymavlink keeps these in wire order
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if n and ftype == "char":
            args.append(_value(rng, "char", name).encode("latin-1")[:n])
        elif n:
            args.append([_value(rng, ftype, name) for _ in range(n)])
        else:
            v = _value(rng, ftype, name)
            args.append(v.encode("latin-1") if isinstance(v, str) else v)
    return cls(*args)


def test_hostile_messages_and_commands_never_stop_the_loop(sim):
    rng = random.Random(4)
    classes = {c.msgname: c for c in M.mavlink_map.values()}
    names = sorted(n for n in MESSAGE_HANDLERS if n in classes) + ["HEARTBEAT"]
    sent = 0
    for _ in range(25):
        for name in names:
            msg = _random_message(rng, classes[name])
            try:
                sim.send(msg)
            except Exception:  # a value the client's own encoder cannot pack: not sent
                continue
            sent += 1
        for command in sorted(COMMAND_HANDLERS) + [0, 65535]:
            p = [rng.choice(_FLOATS) for _ in range(7)]
            sim.send(sim.mav.mav.command_long_encode(1, 1, command, rng.choice((0, 1, 255)), *p))
            x, y = (
                rng.choice((0, 2**31 - 1, -(2**31), 473977420)),
                rng.choice((0, 2**31 - 1, -(2**31))),
            )
            sim.send(
                sim.mav.mav.command_int_encode(
                    1, 1, rng.randint(0, 255), command, 0, 0, *p[:4], x, y, p[6]
                )
            )
            sent += 2
        sim.mav.port.sendto(bytes(rng.randrange(256) for _ in range(rng.randint(1, 300))), sim.addr)
    assert sent > 500
    assert sim.proc.poll() is None  # still running
    # the fuzz may legitimately have stopped this client's streams: look through a new one
    fresh = sim.with_new_client()
    try:
        first = fresh.recv("SYSTEM_TIME").time_boot_ms
        fresh.recv("SYSTEM_TIME", lambda m: m.time_boot_ms > first + 1000)  # still stepping
        st = fresh.recv("SYS_STATUS")
        assert st.errors_comm > 0  # the refusals were counted
        assert st.errors_count1 == 0, "a handler raised on hostile input (see the simulator's log)"
        ack = fresh.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack.result == M.MAV_RESULT_ACCEPTED
    finally:
        fresh.close()
