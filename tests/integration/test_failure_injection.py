"""Rotor failures injected as clients inject them, over loopback UDP (issue 13, item 3).

- ArduPilot's SIM_ENGINE_FAIL (bitmask over ArduPilot's motor numbers) with SIM_ENGINE_MUL, set
  with pymavlink through the real bridge in process, so that the plant's rotors can be read in
  the paper's numbering: ArduPilot motor 1 is paper rotor 7 (ardupilot.md).
- MAV_CMD_INJECT_FAILURE's refusals on the wire.
- MAVSDK's failure plugin (mavsdk-grpc, its bundled mavsdk_server, unmodified) against the
  simulator as a subprocess: it stops ArduPilot motor 1 and restores it, seen in ESC telemetry.
  For an ArduPilot autopilot MAVSDK reads no parameter first (SYS_FAILURE_EN is PX4's): it sends
  COMMAND_LONG 420 (unit, type, instance) and maps the ACK to its result.
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest
from conftest import InProcessRig
from mavsdk_grpc.failure import FailureError, FailureType, FailureUnit
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from test_mavsdk import connected, sim_and_mavsdk_server  # (tests/integration)

pytestmark = pytest.mark.integration
M = mavlink
UNSUPPORTED, DENIED = M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_DENIED


class Rig(InProcessRig):
    """The bridge in process on loopback, one pymavlink-encoding client socket."""

    def __init__(self) -> None:
        super().__init__()
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.rx = mavlink.MAVLink(None)

    def received(self) -> list:
        out = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return out
            out += self.rx.parse_buffer(data) or []

    def ask(self, msg, want) -> object:
        """Send `msg`, step until a message meeting `want` comes back (bounded), return it."""
        self.sock.sendto(msg.pack(self.mav), self.bridge.listen_addr)
        for _ in range(2000):
            self.step()
            for m in self.received():
                if want(m):
                    return m
        raise AssertionError(f"no answer to {msg.get_type()}")

    def set_param(self, name: str, value: float) -> float:
        msg = self.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
        echo = self.ask(msg, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)
        return echo.param_value

    def read_param(self, name: str) -> float:
        msg = self.mav.param_request_read_encode(1, 1, name.encode(), -1)
        echo = self.ask(msg, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)
        return echo.param_value

    def inject(self, unit: float, ftype: float, instance: float) -> tuple[int, list[str]]:
        """MAV_CMD_INJECT_FAILURE -> (COMMAND_ACK result, the STATUSTEXTs that came with it)."""
        msg = self.mav.command_long_encode(
            1, 1, M.MAV_CMD_INJECT_FAILURE, 0, unit, ftype, instance, 0, 0, 0, 0
        )
        self.sock.sendto(msg.pack(self.mav), self.bridge.listen_addr)
        texts: list[str] = []
        ack = None
        for _ in range(2000):
            self.step()
            for m in self.received():
                if m.get_type() == "STATUSTEXT":
                    texts.append(m.text)
                if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_INJECT_FAILURE:
                    ack = m
            if ack is not None:
                self.step(5)  # the STATUSTEXT that gives the reason follows the ACK
                texts += [t.text for t in self.received() if t.get_type() == "STATUSTEXT"]
                return ack.result, texts
        raise AssertionError("no COMMAND_ACK")


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_sim_engine_fail_with_mul_0_stops_ardupilot_motor_1_which_is_paper_rotor_7(rig):
    rig.vehicle.start_hover(10.0)
    rig.step(500)
    assert rig.set_param("SIM_ENGINE_MUL", 0.0) == 0.0
    assert rig.set_param("SIM_ENGINE_FAIL", 1.0) == 1.0  # bit 0: ArduPilot motor 1
    rig.step(1500)
    w = rig.vehicle.plant.state().motor_speed_rad_s  # paper order
    others = [wi for i, wi in enumerate(w) if i != 6]
    assert w[6] < 0.2 * min(others), w  # paper rotor 7 (index 6) has stopped, the rest spin
    assert rig.read_param("SIM_MOT_FAIL") == 0.0  # a command factor, not a stopped rotor
    # MAV_CMD_INJECT_FAILURE OK on ArduPilot motor 1 writes the same state: the last write wins
    result, _ = rig.inject(M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OK, 1)
    assert result == M.MAV_RESULT_ACCEPTED
    assert rig.read_param("SIM_ENGINE_FAIL") == 0.0
    # OFF on motor 1 reads back through SIM_MOT_FAIL, in the paper's numbering (bit 6)
    result, _ = rig.inject(M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 1)
    assert result == M.MAV_RESULT_ACCEPTED
    assert rig.read_param("SIM_MOT_FAIL") == 64.0


@pytest.mark.parametrize(
    ("unit", "ftype", "instance", "result", "text"),
    [
        (101, 3, 1, UNSUPPORTED, "Inject failure: type 3 not simulated"),  # GARBAGE
        (101, 7, 0, UNSUPPORTED, "Inject failure: type 7 not simulated"),  # INTERMITTENT
        (4, 1, 0, UNSUPPORTED, "Inject failure: unit 4 not simulated"),  # SENSOR_GPS
        (101, 1, 13, DENIED, "Inject failure: motor 13 not in 0 (all)..12"),
        (101, 1, 1.5, DENIED, "Inject failure: motor 1.5 not in 0 (all)..12"),
        (101, math.nan, 1, DENIED, "Inject failure: 101.0, nan, 1.0 not numbers"),
    ],
)
def test_inject_failure_refusals_on_the_wire(rig, unit, ftype, instance, result, text):
    got, texts = rig.inject(unit, ftype, instance)
    assert got == result
    assert text in texts
    assert rig.read_param("SIM_MOT_FAIL") == 0.0 and rig.read_param("SIM_ENGINE_FAIL") == 0.0


def _esc_rpm(sim) -> list[int]:
    """The 12 ESC speeds (rpm) in ArduPilot's motor order, from the next three ESC messages."""
    return [
        *sim.recv("ESC_TELEMETRY_1_TO_4").rpm,
        *sim.recv("ESC_TELEMETRY_5_TO_8").rpm,
        *sim.recv("ESC_TELEMETRY_9_TO_12").rpm,
    ]


def _wait_rpm(sim, cond, timeout: float = 60.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rpm = _esc_rpm(sim)
        if cond(rpm):
            return rpm
    raise AssertionError("the ESC speeds never met the condition")


@pytest.fixture
def mavsdk_sim_fast(start_sim):
    """(sim, mavsdk_server's gRPC port): the simulator at --speed 4, also sending to the server."""
    with sim_and_mavsdk_server(start_sim, "4") as pair:
        yield pair


def test_mavsdk_failure_plugin_stops_and_restores_a_motor(mavsdk_sim_fast):
    sim, grpc_port = mavsdk_sim_fast

    def set_param(name: str, value: float) -> None:
        sim.send(sim.mav.mav.param_set_encode(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32))
        echo = sim.recv("PARAM_VALUE", lambda m: m.param_id == name, timeout=20)
        assert echo.param_value == pytest.approx(value)

    async def fly() -> None:
        drone = await connected(grpc_port)
        # hover at 10 m (pymavlink); the autopilot's motor monitor given 10 s, so that what is
        # seen here is the plant's rotor only (detection and recovery have their own tests)
        set_param("MOT_FAIL_TIME", 10.0)
        guided = sim.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
        assert guided.result == 0
        assert sim.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert sim.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == 0
        sim.recv("GLOBAL_POSITION_INT", lambda m: m.relative_alt > 9_500, timeout=60)
        _wait_rpm(sim, lambda r: min(r) > 1000)  # every rotor near its hover speed

        await drone.failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 1)
        stopped = _wait_rpm(sim, lambda r: r[0] < 0.3 * min(r[1:]))  # slot 0 = AP motor 1
        assert min(stopped[1:]) > 700, stopped  # the others spin on
        sim.send(sim.mav.mav.param_request_read_encode(1, 1, b"SIM_MOT_FAIL", -1))
        assert sim.recv("PARAM_VALUE", lambda m: m.param_id == "SIM_MOT_FAIL").param_value == 64.0

        await drone.failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OK, 1)
        _wait_rpm(sim, lambda r: r[0] > 0.8 * min(r[1:]))  # it spins again
        # a type the simulator does not model: MAVSDK reports the UNSUPPORTED answer
        with pytest.raises(FailureError) as err:
            await drone.failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.GARBAGE, 1)
        assert "UNSUPPORTED" in str(err.value._result.result)

    asyncio.run(fly())


def test_battery_status_charge_state_follows_the_failsafes_and_the_cutoff():
    """BATTERY_STATUS.charge_state: OK, LOW below BATT_LOW_MAH, CRITICAL below BATT_CRT_MAH,
    FAILED once the pack has cut off (SIM_BATT_SOC 0 in flight: 0.5 s under 72 V)."""
    rig = Rig()
    try:
        rig.vehicle.start_hover(10.0)

        def charge_state() -> int:
            battery_status = M.MAVLINK_MSG_ID_BATTERY_STATUS
            msg = rig.mav.command_long_encode(
                1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, battery_status, 0, 0, 0, 0, 0, 0
            )
            return rig.ask(msg, lambda m: m.get_type() == "BATTERY_STATUS").charge_state

        assert charge_state() == M.MAV_BATTERY_CHARGE_STATE_OK
        assert rig.set_param("SIM_BATT_SOC", 30.0) == 30.0  # 48.6 Ah left < BATT_LOW_MAH 55 Ah
        rig.step(20)
        assert charge_state() == M.MAV_BATTERY_CHARGE_STATE_LOW
        assert rig.set_param("SIM_BATT_SOC", 20.0) == 20.0  # 32.4 Ah left < BATT_CRT_MAH 40 Ah
        rig.step(20)
        assert charge_state() == M.MAV_BATTERY_CHARGE_STATE_CRITICAL
        assert rig.set_param("SIM_BATT_SOC", 0.0) == 0.0
        rig.step(600)  # the cutoff takes 0.5 s under the cutoff voltage
        assert rig.vehicle.plant.battery_cut_off
        assert charge_state() == M.MAV_BATTERY_CHARGE_STATE_FAILED
    finally:
        rig.close()
