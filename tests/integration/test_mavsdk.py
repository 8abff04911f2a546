"""MAVSDK-Python (the gRPC API and its bundled mavsdk_server, PyPI `mavsdk-grpc`) flies the sim.

mavsdk_server is started here as a subprocess (its PID killed in teardown) listening where the
simulator sends (an extra --out); `System.connect()` waits for discovery, so it is bounded by a
timeout. MAVSDK keeps its own wall-clock timers (heartbeats, command retries), so the simulator
runs at --speed 2.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import socket
import subprocess
from collections.abc import Iterator
from pathlib import Path

import mavsdk_grpc as mavsdk
import pytest
from mavsdk_grpc import System
from mavsdk_grpc.mission_raw import MissionItem
from mavsdk_grpc.telemetry import LandedState

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SERVER = Path(mavsdk.__file__).parent / "bin" / "mavsdk_server"
M_PER_DEG_LAT = 111_190.0


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def sim_and_mavsdk_server(start_sim, speed: str) -> Iterator[tuple[object, int]]:
    """(sim, mavsdk_server's gRPC port): the simulator at `speed`, also sending to a
    mavsdk_server of our own (its PID terminated, then killed, on the way out)."""
    udp, grpc_port = free_udp_port(), free_tcp_port()
    sim = start_sim("--out", f"udp:127.0.0.1:{udp}", speed=speed)
    server = subprocess.Popen(
        [str(SERVER), "-p", str(grpc_port), f"udpin://127.0.0.1:{udp}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=dict(os.environ),
    )
    try:
        yield sim, grpc_port
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait(timeout=10)


@pytest.fixture
def mavsdk_sim(start_sim):
    """(sim, mavsdk_server's gRPC port): the simulator at --speed 4, also sending to the server."""
    with sim_and_mavsdk_server(start_sim, "4") as pair:
        yield pair


async def first(stream, cond, timeout):
    """The first item of an async MAVSDK stream that meets `cond`, within `timeout` seconds."""

    async def scan():
        async for item in stream:
            if cond(item):
                return item
        raise AssertionError("stream ended")

    return await asyncio.wait_for(scan(), timeout)


async def connected(grpc_port: int) -> System:
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    await asyncio.wait_for(drone.connect(), 60)
    await first(drone.core.connection_state(), lambda s: s.is_connected, 30)
    return drone


def all_ok(h) -> bool:
    return (
        h.is_gyrometer_calibration_ok
        and h.is_accelerometer_calibration_ok
        and h.is_magnetometer_calibration_ok
        and h.is_local_position_ok
        and h.is_global_position_ok
        and h.is_home_position_ok
        and h.is_armable
    )


def test_mavsdk_health_arm_takeoff_goto_land_then_mission_raw_flown_to_the_end(mavsdk_sim):
    sim, grpc_port = mavsdk_sim

    async def fly():
        drone = await connected(grpc_port)
        await first(drone.telemetry.health(), all_ok, 30)
        home = await first(drone.telemetry.home(), lambda h: True, 30)
        lat_e7, lon_e7 = round(home.latitude_deg * 1e7), round(home.longitude_deg * 1e7)
        north_e7 = round(10.0 / M_PER_DEG_LAT * 1e7)
        items = [  # item 0 = home, as ArduPilot keeps it
            MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, lat_e7, lon_e7, home.absolute_altitude_m, 0),
            MissionItem(1, 6, 22, 0, 1, 0, 0, 0, 0, 0, 0, 5.0, 0),
            MissionItem(2, 6, 16, 0, 1, 0, 0, 0, 0, lat_e7 + north_e7, lon_e7, 5.0, 0),
            MissionItem(3, 6, 21, 0, 1, 0, 0, 0, 0, 0, 0, 0.0, 0),
        ]
        await drone.mission_raw.upload_mission(items)

        # action: arm, takeoff, goto_location (DO_REPOSITION as COMMAND_INT), land
        await drone.action.set_takeoff_altitude(5.0)
        await drone.action.arm()
        await drone.action.takeoff()
        await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 4.5, 60)
        lat = home.latitude_deg + 12.0 / M_PER_DEG_LAT
        await drone.action.goto_location(
            lat, home.longitude_deg, home.absolute_altitude_m + 6.0, 0.0
        )
        there = await first(
            drone.telemetry.position(),
            lambda p: (
                abs(p.latitude_deg - lat) * M_PER_DEG_LAT < 0.7
                and abs(p.relative_altitude_m - 6.0) < 0.5
            ),
            60,
        )
        east_m = (
            (there.longitude_deg - home.longitude_deg) * M_PER_DEG_LAT * math.cos(math.radians(lat))
        )
        assert abs(east_m) < 0.7
        await drone.action.land()
        await first(drone.telemetry.landed_state(), lambda s: s == LandedState.ON_GROUND, 90)
        await first(drone.telemetry.armed(), lambda a: not a, 60)  # disarms itself after landing

        # mission_raw: arm and take off (start_mission only switches to AUTO), fly it to the end
        await drone.action.arm()
        await drone.action.takeoff()
        await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 4.5, 60)
        await drone.mission_raw.start_mission()
        last = await first(drone.mission_raw.mission_progress(), lambda p: p.current == 3, 60)
        assert last.total == 4  # MAVSDK counts the items it uploaded, home included
        landed = await first(drone.telemetry.position(), lambda p: p.relative_altitude_m < 0.3, 90)
        north_m = (landed.latitude_deg - home.latitude_deg) * M_PER_DEG_LAT
        assert north_m == pytest.approx(10.0, abs=1.0)  # NAV_LAND where the waypoint was
        await first(drone.telemetry.armed(), lambda a: not a, 60)

    asyncio.run(fly())
