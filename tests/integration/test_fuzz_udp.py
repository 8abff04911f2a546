"""10^4 hostile datagrams over loopback UDP to a running simulator (a subprocess at --speed max).

The attacker sends from its own socket in bursts of 250, each closed by a TIMESYNC from a third
socket whose answer says the simulator has read the burst. Afterwards the well-behaved client
still receives its streams at their rates in sim time with finite values, SYS_STATUS counts the
bad packets, parameters are unchanged, and a valid command is answered.
"""

from __future__ import annotations

import math

import pytest
from pymavlink import mavutil

from sitl.app.commands.fuzz import (
    HostilePackets,
    ParamSpec,
    drain,
    measure_streams,
    udp_client,
    wait_timesync,
)

pytestmark = pytest.mark.integration

PACKETS = 10_000
BURST = 250
WATCHED = ("SR_ATTITUDE", "SR_LOCAL_POS", "ANGLE_MAX", "SIM_MOT_FAIL", "SYSID_MYGCS")


def _read_params(sim, names):
    out = {}
    for name in names:
        sim.send(sim.mav.mav.param_request_read_encode(1, 1, name.encode(), -1))
        out[name] = sim.recv(
            "PARAM_VALUE", lambda m, n=name: m.param_id == n, timeout=20
        ).param_value
    return out


def test_ten_thousand_hostile_datagrams_over_udp(sim):
    sim.recv("HEARTBEAT")
    before = _read_params(sim, WATCHED)
    # parameter limits as the fuzzer needs them: wide ones still make NaN, inf and 3.4e38 refused
    specs = [
        ParamSpec(
            n, n in ("SIM_MOT_FAIL", "SYSID_MYGCS"), 0.0, 4095.0 if n == "SIM_MOT_FAIL" else 255.0
        )
        for n in WATCHED
    ]
    gen = HostilePackets(1234, specs, target=1)
    attacker, syncer = udp_client(), udp_client()
    sync = HostilePackets(0).enc2
    parser = HostilePackets(0).d.MAVLink(None, srcSystem=0, srcComponent=0, use_native=False)
    parser.robust_parsing = True
    answered = 0
    try:
        stream = gen.stream(PACKETS)
        for burst in range(PACKETS // BURST):
            for _ in range(BURST):
                attacker.sendto(next(stream), sim.addr)
            syncer.sendto(sync.timesync_encode(0, burst + 1).pack(sync), sim.addr)
            answered += wait_timesync(syncer, parser, burst + 1, 20.0)
    finally:
        attacker.close()
        syncer.close()
    assert answered == PACKETS // BURST
    assert sim.proc.poll() is None  # still running
    drain(sim.mav.port)
    ack = sim.command(
        mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, mavutil.mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    )
    assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    assert (
        sim.recv("AUTOPILOT_VERSION").capabilities
        & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    )
    drain(sim.mav.port)
    rates, finite, errors_comm = measure_streams(sim.mav.port, 4.0, 60.0)
    assert finite
    for name, hz in (
        ("ATTITUDE", 25.0),
        ("LOCAL_POSITION_NED", 10.0),
        ("GLOBAL_POSITION_INT", 10.0),
    ):
        assert rates[name] == pytest.approx(hz, rel=0.1), (name, rates)
    # SYS_STATUS errors_comm: at least the broken frames (a quarter of the campaign) were counted
    assert errors_comm >= PACKETS // 4
    after = _read_params(sim, WATCHED)
    assert after == before
    assert sim.recv("HEARTBEAT").type == mavutil.mavlink.MAV_TYPE_DODECAROTOR
    att = sim.recv("ATTITUDE")
    assert all(math.isfinite(v) for v in (att.roll, att.pitch, att.yaw, att.rollspeed))
