"""Pilot input over real loopback UDP: MANUAL_CONTROL and RC_CHANNELS_OVERRIDE move the vehicle the
way the stick points, in STABILIZE and ALT_HOLD; when the input stops, the vehicle lands.

These stream pilot input as a ground station does (25 Hz), so the simulator runs at --speed 2.
"""

from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

pytestmark = [pytest.mark.integration, pytest.mark.slow]

M = mavutil.mavlink
STREAM_PERIOD_S = 0.04  # QGroundControl's joystick rate, 25 Hz
SPEED = "4"


class Sticks:
    """Sends one pilot-input message every STREAM_PERIOD_S while waiting for a condition."""

    def __init__(self, sim, encode):
        self.sim = sim
        self.encode = encode  # () -> the message to send
        self.next_send = 0.0

    def until(self, mtype, cond, timeout):
        deadline = time.monotonic() + timeout
        conn = self.sim.mav
        while (now := time.monotonic()) < deadline:
            if now >= self.next_send:
                self.sim.send(self.encode())
                self.next_send = now + STREAM_PERIOD_S
            # the socket wait paces the stream: it returns at the next message or the next send
            msg = conn.recv_match(
                type=mtype, blocking=True, timeout=max(0.0, self.next_send - time.monotonic())
            )
            if msg is not None and cond(msg):
                return msg
        raise AssertionError(f"no {mtype} meeting the condition within {timeout} s")


def manual(sim, x=0, y=0, z=500, r=0):
    return sim.mav.mav.manual_control_encode(1, x, y, z, r, 0)


def rc(sim, roll=1500, pitch=1500, throttle=1500, yaw=1500):
    return sim.mav.mav.rc_channels_override_encode(1, 1, roll, pitch, throttle, yaw, *([65535] * 4))


def test_manual_control_stabilize_alt_hold_then_input_loss_lands(start_sim):
    sim = start_sim(speed=SPEED)
    state = {"x": 0, "y": 0, "z": 0, "r": 0}
    s = Sticks(sim, lambda: manual(sim, **state))
    # STABILIZE (the boot mode), throttle down, input flowing: arm
    s.until("HEARTBEAT", lambda m: m.custom_mode == 0, 20)
    assert sim.arm().result == M.MAV_RESULT_ACCEPTED
    # STABILIZE: throttle up climbs; mid throttle and stick right (y +) banks right, flies east
    state["z"] = 750
    s.until("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 3500, 30)
    state.update(z=500, y=600)
    s.until("LOCAL_POSITION_NED", lambda m: m.vy > 1.0, 20)
    assert s.until("ATTITUDE", lambda m: True, 5).roll > 0.05  # right wing down
    # ALT_HOLD: stick forward (x +) noses down and flies north (the nose points north)
    assert sim.command(M.MAV_CMD_DO_SET_MODE, 1, 2).result == M.MAV_RESULT_ACCEPTED
    state.update(y=0, x=600)
    s.until("LOCAL_POSITION_NED", lambda m: m.vx > 1.0, 20)
    assert s.until("ATTITUDE", lambda m: True, 5).pitch < -0.05  # nose down
    # input stops: the overrides expire, the input-loss failsafe switches to LAND (mode 9) and lands
    sim.recv("STATUSTEXT", lambda m: "input lost" in m.text, timeout=30)
    sim.recv("HEARTBEAT", lambda m: m.custom_mode == 9, timeout=30)
    sim.recv(
        "EXTENDED_SYS_STATE", lambda m: m.landed_state == M.MAV_LANDED_STATE_ON_GROUND, timeout=60
    )


def test_rc_override_stabilize_alt_hold_directions_and_release(start_sim):
    sim = start_sim(speed=SPEED)
    ch = {"roll": 1500, "pitch": 1500, "throttle": 1000, "yaw": 1500}
    s = Sticks(sim, lambda: rc(sim, **ch))
    s.until("HEARTBEAT", lambda m: m.custom_mode == 0, 20)
    assert sim.arm().result == M.MAV_RESULT_ACCEPTED
    # STABILIZE: high throttle climbs; mid throttle and roll left (channel 1 low) flies west
    ch["throttle"] = 1800
    s.until("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 3500, 30)
    ch.update(throttle=1500, roll=1200)
    s.until("LOCAL_POSITION_NED", lambda m: m.vy < -1.0, 20)
    # ALT_HOLD: low PWM on channel 2 is stick forward: north
    assert sim.command(M.MAV_CMD_DO_SET_MODE, 1, 2).result == M.MAV_RESULT_ACCEPTED
    ch.update(roll=1500, pitch=1200)
    s.until("LOCAL_POSITION_NED", lambda m: m.vx > 1.0, 20)
    # 0 releases channels 1-8 (MAVLink spec): the pilot input is gone, the failsafe lands it
    sim.send(sim.mav.mav.rc_channels_override_encode(1, 1, *([0] * 8)))
    sim.recv("HEARTBEAT", lambda m: m.custom_mode == 9, timeout=30)


def test_rc_channels_reports_what_is_overridden_on_channels_5_to_18(start_sim):
    sim = start_sim(speed=SPEED)
    # channels 1-4 sticks, 7 at 1800, 12 at 1300 (9-18: 0 means "not overridden", MAVLink spec)
    chans = [1500, 1500, 1000, 1500, 65535, 65535, 1800, 65535, 0, 0, 0, 1300, 0, 0, 0, 0, 0, 0]
    s = Sticks(sim, lambda: sim.mav.mav.rc_channels_override_encode(1, 1, *chans))
    got = s.until("RC_CHANNELS", lambda m: m.chancount == 12, 20)
    assert (got.chan1_raw, got.chan3_raw, got.chan7_raw, got.chan12_raw) == (1500, 1000, 1800, 1300)
    assert got.chan5_raw == got.chan8_raw == got.chan13_raw == 65535  # nothing there
    # releasing channel 12 (UINT16_MAX - 1 on channels 9-18) leaves 7 as the highest
    chans[11] = 65534
    got = s.until("RC_CHANNELS", lambda m: m.chancount == 7, 20)
    assert got.chan7_raw == 1800 and got.chan12_raw == 65535


def _set_param(sim, name, value):
    sim.send(sim.mav.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_INT32))
    return sim.recv("PARAM_VALUE", lambda m: m.param_id == name, timeout=20)


def test_flight_mode_switch_on_channel_5_selects_fltmode_of_its_position(start_sim):
    sim = start_sim(speed=SPEED)
    assert _set_param(sim, "FLTMODE_CH", 5).param_value == 5  # ArduCopter's default channel
    assert _set_param(sim, "FLTMODE2", 2).param_value == 2  # ALT_HOLD
    assert _set_param(sim, "FLTMODE5", 5).param_value == 5  # LOITER
    ch5 = [1300]
    s = Sticks(
        sim,
        lambda: sim.mav.mav.rc_channels_override_encode(
            1, 1, 1500, 1500, 1000, 1500, ch5[0], 65535, 65535, 65535
        ),
    )
    s.until("HEARTBEAT", lambda m: m.custom_mode == 2, 20)  # 1300 us: position 2
    ch5[0] = 1700
    s.until("HEARTBEAT", lambda m: m.custom_mode == 5, 20)  # 1700 us: position 5
    # a mode set another way holds while the switch stays where it is (only a change acts)
    assert sim.command(M.MAV_CMD_DO_SET_MODE, 1, 0).result == M.MAV_RESULT_ACCEPTED
    s.until("RC_CHANNELS", lambda m: m.chan5_raw == 1700, 20)
    assert s.until("HEARTBEAT", lambda m: True, 20).custom_mode == 0
    # a mode number that does not exist is refused, the value stays
    sim.send(sim.mav.mav.param_set_encode(1, 1, b"FLTMODE1", 99, M.MAV_PARAM_TYPE_INT32))
    assert sim.recv("PARAM_VALUE", lambda m: m.param_id == "FLTMODE1", timeout=20).param_value == 0
    text = sim.recv("STATUSTEXT", lambda m: m.text.startswith("FLTMODE1"), timeout=20)
    assert text.text == "FLTMODE1: 99 is not a flight mode"
