"""`dodeca-sitl joystick` (sitl.app.joystick) with an SDL virtual joystick (SDL_JoystickAttachVirtual)
against a running simulator over loopback UDP: the twist map's buttons put it in ALT_HOLD and arm
it, the slider climbs, the X axis rolls it right and the twist yaws it right (ATTITUDE answers
with those signs); unplugging the device stops the stream and the pilot-input failsafe lands it
after RC_OVERRIDE_TIME; plugged back, the stream resumes.

The link runs in this process (an SDL virtual device exists only in the process that made it),
stepped between the test's reads; the simulator runs at --speed 2, as test_mav_pilot's streams.
"""

from __future__ import annotations

import math
import time
from typing import Any

import pytest
from pymavlink import mavutil

from sitl.app import joystick as js

pytestmark = [pytest.mark.integration, pytest.mark.slow]
M = mavutil.mavlink
ROLL, PITCH, TWIST, SLIDER = 0, 1, 2, 3  # the twist map's axes (Logitech Extreme 3D Pro order)
ARM_BUTTON, ALT_HOLD_BUTTON = 6, 9
FULL, BACK = -32768, 32767  # the slider forward (full throttle) and back (none)


class Rig:
    """The virtual device, the link and the simulator's client, stepped together."""

    def __init__(self, sim: Any) -> None:
        self.sim = sim
        self.sdl = js.init_sdl()
        self.index = self.sdl.SDL_JoystickAttachVirtual(
            self.sdl.SDL_JOYSTICK_TYPE_GAMECONTROLLER, 4, 12, 1
        )
        assert self.index >= 0, self.sdl.SDL_GetError()
        self.dev = self.sdl.SDL_JoystickOpen(self.index)
        self.axis(SLIDER, BACK)
        self.link = js.JoystickLink(self.index, js.MAPS["twist"], sim.addr, 1, self.sdl)

    def axis(self, axis: int, raw: int) -> None:
        assert self.sdl.SDL_JoystickSetVirtualAxis(self.dev, axis, raw) == 0

    def press(self, button: int) -> None:
        """Down for a few link cycles, then up (a press the link sees once)."""
        self.sdl.SDL_JoystickSetVirtualButton(self.dev, button, 1)
        self.pump(0.15)
        self.sdl.SDL_JoystickSetVirtualButton(self.dev, button, 0)
        self.pump(0.15)

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.link.step(time.monotonic())
            time.sleep(0.005)

    def until(self, mtype: str, cond: Any, timeout: float) -> Any:
        """Step the link while waiting for a message of the simulator's meeting `cond`."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.link.step(time.monotonic())
            msg = self.sim.mav.recv_match(type=mtype, blocking=True, timeout=0.01)
            if msg is not None and cond(msg):
                return msg
        raise AssertionError(f"no {mtype} meeting the condition within {timeout} s")

    def close(self) -> None:
        self.link.close()
        if self.sdl.SDL_JoystickIsVirtual(self.index):
            self.sdl.SDL_JoystickDetachVirtual(self.index)


def _yaw_change(a: float, b: float) -> float:
    return math.remainder(b - a, 2.0 * math.pi)


def test_virtual_joystick_flies_alt_hold_and_unplugging_it_lands(start_sim):
    sim = start_sim(speed="2")
    rig = Rig(sim)
    try:
        rig.until("HEARTBEAT", lambda m: m.get_srcSystem() == 1, 20)
        rig.press(ALT_HOLD_BUTTON)
        rig.until("HEARTBEAT", lambda m: m.custom_mode == 2, 10)
        deadline = time.monotonic() + 15  # PreArm until the estimator is ready
        while not rig.link.view.armed and time.monotonic() < deadline:
            rig.press(ARM_BUTTON)
            rig.pump(0.3)
        rig.until("HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 5)
        # the slider forward climbs (ALT_HOLD: full stick is PILOT_SPEED_UP), centred holds
        rig.axis(SLIDER, FULL)
        rig.until("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 4000, 40)
        rig.axis(SLIDER, 0)
        rig.pump(0.1)
        assert rig.link.sticks[2] == 500  # the slider centred: hold the height
        # X to the right: the right side goes down (roll +)
        rig.axis(ROLL, 24000)
        rig.until("ATTITUDE", lambda m: m.roll > 0.05, 10)
        rig.axis(ROLL, 0)
        rig.until("ATTITUDE", lambda m: abs(m.roll) < 0.03, 10)
        # twist to the right: the nose turns right (yaw rate +, yaw growing)
        before = rig.until("ATTITUDE", lambda m: True, 2).yaw
        rig.axis(TWIST, 24000)
        turned = rig.until("ATTITUDE", lambda m: _yaw_change(before, m.yaw) > 0.3, 15)
        assert turned.yawspeed > 0.05
        rig.axis(TWIST, 0)
        # unplugged in ALT_HOLD: no more MANUAL_CONTROL; RC_OVERRIDE_TIME later the failsafe
        sent = rig.link.sent
        rig.sdl.SDL_JoystickDetachVirtual(rig.index)
        rig.until("STATUSTEXT", lambda m: "input lost" in m.text, 15)
        rig.until("HEARTBEAT", lambda m: m.custom_mode == 9, 10)  # LAND (FS_THR_ENABLE 3)
        assert not rig.link.connected and rig.link.sent == sent
        assert rig.link.status_line().startswith("NO JOYSTICK")
        # plugged back: picked up again, the stream resumes
        rig.index = rig.sdl.SDL_JoystickAttachVirtual(
            rig.sdl.SDL_JOYSTICK_TYPE_GAMECONTROLLER, 4, 12, 1
        )
        rig.dev = rig.sdl.SDL_JoystickOpen(rig.index)
        rig.pump(0.5)
        assert rig.link.connected and rig.link.sent > sent
    finally:
        rig.close()
