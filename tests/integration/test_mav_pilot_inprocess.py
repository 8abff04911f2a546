"""Pilot input through the real bridge in process (its socket on loopback), tick by tick:
what reaches the vehicle, and when, is read from the run hooks (what the recorder logs)."""

from __future__ import annotations

import pytest
from conftest import InProcessRig
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.inputs import PilotInput, SetParam

pytestmark = pytest.mark.integration


class Inputs:
    """A RunHooks observer keeping the pilot inputs handed to the vehicle, with their ticks."""

    def __init__(self) -> None:
        self.pilot: list[tuple[int, PilotInput | None, str]] = []

    def on_start(self, vehicle, argv, seed):
        pass

    def on_input(self, tick, item, result=None):
        if item is None or isinstance(item, PilotInput):
            self.pilot.append((tick, item, result))

    def on_mavlink(self, time_us, direction, peer, raw, msg):
        pass

    def on_tick(self, vehicle):
        pass

    def on_close(self):
        pass


class Rig(InProcessRig):
    def __init__(self) -> None:
        self.inputs = Inputs()
        super().__init__(hooks=(self.inputs,))

    def send(self, msg, sysid=255) -> None:
        mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
        before = self.bridge.messages_in
        self.sock.sendto(msg.pack(mav), self.bridge.listen_addr)
        for _ in range(1000):  # bounded: loopback delivers within a poll or two
            self.step()
            if self.bridge.messages_in > before:
                return
        raise AssertionError("the datagram never arrived")


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


MAV = mavlink.MAVLink(None)


def manual(x=0, y=0, z=500, r=0):
    return MAV.manual_control_encode(1, x, y, z, r, 0)


def test_manual_control_reaches_the_vehicle_and_expires_after_rc_override_time(rig):
    rig.send(manual(x=1000, y=-500, z=500, r=250))
    tick, pilot, source = rig.inputs.pilot[-1]
    assert pilot == PilotInput(roll=-0.5, pitch=-1.0, yaw=0.25, throttle=0.5)  # forward = nose down
    assert source == "manual_control"
    assert rig.vehicle.telemetry().pilot == pilot
    last = rig.vehicle.tick
    rig.step(2900)
    assert rig.inputs.pilot[-1][1] is not None  # still held 2.9 s later
    rig.step(200)
    released = [(t, p) for t, p, _ in rig.inputs.pilot if p is None]
    assert released, "the override never expired"
    # RC_OVERRIDE_TIME = 3 s of sim time after the last packet (the bridge polls every 5 ticks)
    assert 3000 <= released[0][0] - last <= 3010


def test_ignored_packets_and_unused_axes(rig):
    rig.send(manual(z=-1))  # z < 0: dropped whole, as ArduCopter
    assert rig.inputs.pilot == []
    rig.send(manual(x=1500))  # out of range: refused, counted
    assert rig.inputs.pilot == [] and rig.bridge.errors_comm >= 1
    rig.send(manual(x=0, y=0, z=300, r=0))
    rig.send(manual(x=32767, y=400, z=32767, r=32767))  # INT16_MAX: that axis is not used
    assert rig.inputs.pilot[-1][1] == PilotInput(roll=0.4, throttle=0.3)


def test_sysid_mygcs_filters_when_set(rig):
    rig.send(manual(z=200), sysid=245)  # MAVSDK's system id: accepted at the default 255
    assert rig.inputs.pilot[-1][1] == PilotInput(throttle=0.2)
    assert rig.vehicle.handle(SetParam("SYSID_MYGCS", 200.0)).ok
    n = len(rig.inputs.pilot)
    rig.send(manual(z=700), sysid=255)
    assert len(rig.inputs.pilot) == n  # not our ground station: ignored
    rig.send(manual(z=700), sysid=200)
    assert rig.inputs.pilot[-1][1] == PilotInput(throttle=0.7)


def test_rc_override_channels_and_release(rig):
    keep = 65535
    rig.send(MAV.rc_channels_override_encode(1, 1, 2000, 1000, 1500, 1250, *([keep] * 4)))
    tick, pilot, source = rig.inputs.pilot[-1]
    assert source == "rc"
    assert pilot == PilotInput(roll=1.0, pitch=-1.0, throttle=0.5, yaw=-0.5)  # ch2 low: nose down
    rig.send(MAV.rc_channels_override_encode(1, 1, keep, keep, 1800, keep, *([keep] * 4)))
    assert rig.inputs.pilot[-1][1] == PilotInput(roll=1.0, pitch=-1.0, throttle=0.8, yaw=-0.5)
    rig.send(MAV.rc_channels_override_encode(1, 1, 0, 0, 0, 0, *([keep] * 4)))  # 0 releases 1-8
    assert rig.inputs.pilot[-1][1] is None
