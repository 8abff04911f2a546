"""Hostile packets through the bridge's parser and validators, in process (the bridge's own socket
only sends; nothing is read from the network): 10^5 datagrams of `sitl.app.commands.fuzz.HostilePackets`
over hypothesis-chosen seeds, and hypothesis-built COMMAND_LONG / COMMAND_INT / MANUAL_CONTROL /
SET_POSITION_TARGET_LOCAL_NED with arbitrary floats.

After every batch: no handler raised, no encoding failed, the vehicle's state is finite, every
input that reached the vehicle is a sane typed record, no parameter changed (every PARAM_SET of
the campaign must be refused), every command addressed to us got exactly one COMMAND_ACK,
STATUSTEXT stayed within its rate limit, bad packets were counted, and a well-behaved peer still
receives ATTITUDE at 25 Hz of sim time.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import socket
from collections import Counter
from typing import Any

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from mavlink_bridge.bridge import Bridge
from mavlink_bridge.handlers import COMMAND_HANDLERS
from sitl.app.commands.fuzz import HostilePackets, param_specs
from sitl.inputs import AttitudeTarget, FlightMode, SetMode, SetParam, Takeoff
from sitl.params import load_params
from sitl.vehicle.facade import Vehicle

PACKETS_PER_SEED = 5000
SEEDS = 20  # 10^5 datagrams in all
_NO_SHRINK = (
    Phase.explicit,
    Phase.generate,
)  # a failure prints its seed; shrinking 5000 packets takes minutes
MAX_POS_M = 2.1e7  # half the Earth's circumference: the farthest a valid global target can be
# the hostile peer: a bound socket that is never read (sending to a closed port would fail after an ICMP)
_HOSTILE = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
_HOSTILE.bind(("127.0.0.1", 0))
ME: tuple[str, int] = _HOSTILE.getsockname()[:2]


class Observer:
    """Run hooks that keep what reached the vehicle and what went out, per peer."""

    def __init__(self) -> None:
        self.inputs: list[Any] = []
        self.out: Counter[tuple[tuple[str, int], str]] = Counter()
        self.texts_per_s: Counter[int] = Counter()
        self.commands_for_us = 0

    def on_start(self, vehicle: Any, argv: list[str], seed: int) -> None:
        pass

    def on_input(self, tick: int, item: Any, result: Any = None) -> None:
        self.inputs.append(item)

    def on_mavlink(
        self, time_us: int, direction: str, peer: tuple[str, int], raw: bytes, msg: Any
    ) -> None:
        t = msg.get_type()
        if direction == "out":
            self.out[(peer, t)] += 1
            if t == "STATUSTEXT" and peer == ME:
                self.texts_per_s[time_us // 1_000_000] += 1
        elif (
            t in ("COMMAND_LONG", "COMMAND_INT")
            and msg.target_system in (0, 1)
            and msg.target_component in (0, 1)
        ):
            self.commands_for_us += 1
        elif t == "SET_MODE" and msg.target_system in (0, 1):
            self.commands_for_us += 1  # answered with a COMMAND_ACK too, as ArduCopter does

    def on_tick(self, vehicle: Any) -> None:
        pass

    def on_close(self) -> None:
        pass


def _insane(item: Any) -> str:
    """Why a typed input is absurd ("" if it is sane)."""
    if item is None:
        return ""
    if isinstance(item, SetMode) and not isinstance(item.mode, FlightMode):
        return f"mode {item.mode!r}"
    if isinstance(item, Takeoff) and not 0.0 < item.alt_m <= 1000.0:
        return f"takeoff to {item.alt_m}"
    if isinstance(item, SetParam):
        return f"parameter {item.name} = {item.value} reached the vehicle"
    if isinstance(item, AttitudeTarget):
        if not 0.0 <= item.thrust <= 1.0:
            return f"thrust {item.thrust}"
        if item.q_body_to_ned is not None and abs(math.hypot(*item.q_body_to_ned) - 1.0) > 1e-3:
            return f"quaternion {item.q_body_to_ned}"
    if not dataclasses.is_dataclass(item):
        return ""
    for f in dataclasses.fields(item):
        v = getattr(item, f.name)
        values = v if isinstance(v, tuple) else (v,)
        for x in values:
            if dataclasses.is_dataclass(x):
                why = _insane(x)
                if why:
                    return why
            elif (
                isinstance(x, float)
                and not isinstance(x, enum.Enum)
                and (not math.isfinite(x) or abs(x) > MAX_POS_M)
            ):
                return f"{type(item).__name__}.{f.name} = {v!r}"
    return ""


def _finite_state(v: Vehicle) -> bool:
    s = v.plant.state()
    vals = (
        *s.pos_ned_m,
        *s.vel_ned_m_s,
        *s.q_body_to_ned,
        *s.rates_frd_rad_s,
        *s.motor_speed_rad_s,
        s.battery_v,
    )
    return all(math.isfinite(x) for x in vals)


@pytest.fixture(scope="module")
def rig() -> Any:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the well-behaved peer: never read
    sink.bind(("127.0.0.1", 0))
    obs = Observer()
    vehicle = Vehicle(load_params(None), seed=0)
    bridge = Bridge(vehicle, listen=("127.0.0.1", 0), outs=[sink.getsockname()[:2]], hooks=[obs])
    specs = param_specs(bridge.params.info.values())
    before = {n: bridge.params.value(n) for n in bridge.params.names}
    yield bridge, obs, specs, before, sink.getsockname()[:2]
    bridge.close()
    sink.close()


def _feed(bridge: Bridge, datagrams: Any) -> None:
    v = bridge.vehicle
    for i, d in enumerate(datagrams):
        bridge._receive(d, ME)
        if i % 25 == 24:  # an autopilot tick's worth of physics between every 25 datagrams
            for _ in range(4):
                v.step()
                if v.tick >= bridge.next_due_min:
                    bridge.publish()
            bridge.poll()


def _check(
    bridge: Bridge, obs: Observer, before: dict[str, float], good: tuple[str, int], first: int = 0
) -> None:
    assert bridge.handler_errors == 0
    assert bridge.encode_errors == 0
    assert _finite_state(bridge.vehicle)
    bad = [why for why in map(_insane, obs.inputs[first:]) if why]
    assert not bad, bad[:5]
    after = {n: bridge.params.value(n) for n in bridge.params.names}
    assert after == before
    assert obs.out[(ME, "COMMAND_ACK")] == obs.commands_for_us
    assert max(obs.texts_per_s.values(), default=0) <= 20
    # the well-behaved peer still gets its streams: 0.2 sim seconds of ATTITUDE at 25 Hz
    n0 = obs.out[(good, "ATTITUDE")]
    v = bridge.vehicle
    for _ in range(200):
        v.step()
        if v.tick >= bridge.next_due_min:
            bridge.publish()
    assert obs.out[(good, "ATTITUDE")] - n0 == 5


@settings(
    max_examples=SEEDS,
    deadline=None,
    phases=_NO_SHRINK,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(seed=st.integers(min_value=0, max_value=2**32 - 1))
def test_hostile_campaign_in_process(rig: Any, seed: int) -> None:
    bridge, obs, specs, before, good = rig
    errors0, first = bridge.errors_comm, len(obs.inputs)
    gen = HostilePackets(seed, specs, target=1)
    _feed(bridge, gen.stream(PACKETS_PER_SEED))
    # the broken frames alone (bad CRC, length, unknown id, noise) are at least a quarter of them
    assert bridge.errors_comm - errors0 >= PACKETS_PER_SEED // 4
    _check(bridge, obs, before, good, first)


_floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(
    max_examples=400,
    deadline=None,
    phases=_NO_SHRINK,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    command=st.sampled_from(sorted(COMMAND_HANDLERS)) | st.integers(0, 65535),
    params=st.lists(_floats, min_size=7, max_size=7),
    as_int=st.booleans(),
    xy=st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(-(2**31), 2**31 - 1)),
    frame=st.integers(0, 255),
    stick=st.tuples(*[st.integers(-32768, 32767)] * 4),
    target=st.tuples(*[_floats] * 6),
    type_mask=st.integers(0, 65535),
)
def test_hypothesis_commands_and_setpoints(
    rig: Any,
    command: int,
    params: list[float],
    as_int: bool,
    xy: tuple[int, int],
    frame: int,
    stick: tuple[int, ...],
    target: tuple[float, ...],
    type_mask: int,
) -> None:
    """Any command with any floats gets one ACK; any sticks and setpoints are refused or sane."""
    bridge, obs, _, before, good = rig
    mav = HostilePackets(0).enc2
    acks0, first = obs.out[(ME, "COMMAND_ACK")], len(obs.inputs)
    if as_int:
        msg = mav.command_int_encode(
            1, 1, frame, command, 0, 0, *params[:4], xy[0], xy[1], params[6]
        )
    else:
        msg = mav.command_long_encode(1, 1, command, 0, *params)
    manual = mav.manual_control_encode(1, *stick, 0)
    setpoint = mav.set_position_target_local_ned_encode(
        0, 1, 1, frame % 22, type_mask, *target[:3], *target[3:], *target[:3], params[0], params[1]
    )
    _feed(bridge, [bytes(m.pack(mav)) for m in (msg, manual, setpoint)])
    assert obs.out[(ME, "COMMAND_ACK")] == acks0 + 1
    assert bridge.handler_errors == 0 and bridge.encode_errors == 0
    assert _finite_state(bridge.vehicle)
    bad = [why for why in map(_insane, obs.inputs[first:]) if why]
    assert not bad, bad[:5]


def test_after_hypothesis_the_vehicle_still_streams(rig: Any) -> None:
    bridge, obs, _, before, good = rig
    _check(bridge, obs, before, good)


def test_a_cut_frame_does_not_swallow_the_next_datagram(rig: Any) -> None:
    """UDP: every datagram stands alone. The rest of a truncated frame must not eat the next command."""
    bridge, obs, _, _, _ = rig
    mav = HostilePackets(0).enc2
    acks0, errors0 = obs.out[(ME, "COMMAND_ACK")], bridge.errors_comm
    whole = bytes(mav.command_long_encode(1, 1, 520, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav))
    for cut in (1, 3, 10, len(whole) - 1):
        bridge._receive(whole[:cut], ME)
        bridge._receive(whole, ME)
    assert obs.out[(ME, "COMMAND_ACK")] == acks0 + 4
    assert bridge.errors_comm >= errors0 + 4
