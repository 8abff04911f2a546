#!/usr/bin/env python3
"""Fly a mission on dodeca-sitl with pymavlink: connect, upload, arm, fly it in AUTO, land.

Start the simulator first (it sends to 127.0.0.1:14550, where this script listens):

    dodeca-sitl --speed 5
    python3 examples/mission.py                      # a 30 m square at 15 m, then land
    python3 examples/mission.py --size 50 --alt 20 --connect udpin:127.0.0.1:14550

The mission is the one ArduCopter expects: item 0 is home (the vehicle ignores what is uploaded
there and sends its own home back on download), then NAV_TAKEOFF, the corners of a square as
NAV_WAYPOINTs in GLOBAL_RELATIVE_ALT_INT (altitude above home), and NAV_LAND at the last corner.
The script switches to GUIDED, arms and sends MAV_CMD_MISSION_START, which puts the vehicle in
AUTO; it prints each MISSION_ITEM_REACHED and ends when the vehicle has landed and disarmed.
Exit code 0 on success, 1 with a message on a refusal or a timeout.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from pymavlink import mavutil

M = mavutil.mavlink
EARTH_RADIUS_M = 6_378_137.0


def offset(lat_deg: float, lon_deg: float, north_m: float, east_m: float) -> tuple[int, int]:
    """The point north_m / east_m from (lat, lon) as MAVLink degE7 integers (flat earth)."""
    lat = lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat_deg))))
    return round(lat * 1e7), round(lon * 1e7)


def build_mission(home: tuple[float, float, float], size_m: float, alt_m: float) -> list[tuple]:
    """(frame, command, p1, p2, p3, p4, x, y, z) for items 0..N; item 0 = home."""
    lat, lon, amsl = home
    rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    items = [
        (
            M.MAV_FRAME_GLOBAL,
            M.MAV_CMD_NAV_WAYPOINT,
            0,
            0,
            0,
            0,
            round(lat * 1e7),
            round(lon * 1e7),
            amsl,
        ),
        (rel, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m),
    ]
    for north, east in ((size_m, 0.0), (size_m, size_m), (0.0, size_m)):
        x, y = offset(lat, lon, north, east)
        items.append(
            (rel, M.MAV_CMD_NAV_WAYPOINT, 0, 2.0, 0, 0, x, y, alt_m)
        )  # p2: acceptance radius m
    items.append((rel, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0.0))  # lat/lon 0: land where it is
    return items


class Timeout(Exception):
    pass


def recv(conn, mtype, timeout: float, cond=None):
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type=mtype, blocking=True, timeout=min(left, 1.0))
        if msg is not None and (cond is None or cond(msg)):
            return msg
    raise Timeout(f"no {mtype} within {timeout:.0f} s")


def command(conn, cmd: int, *params: float) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, 0, *p)
    ack = recv(conn, "COMMAND_ACK", 10, lambda m: m.command == cmd)
    if ack.result != M.MAV_RESULT_ACCEPTED:
        text = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=1)
        reason = f": {text.text}" if text is not None else ""
        raise RuntimeError(f"command {cmd} refused ({ack.result}){reason}")


def upload(conn, items: list[tuple]) -> None:
    conn.mav.mission_count_send(
        conn.target_system, conn.target_component, len(items), M.MAV_MISSION_TYPE_MISSION
    )
    while True:
        msg = recv(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 10)
        if msg.get_type() == "MISSION_ACK":
            if msg.type != M.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"mission refused: MISSION_ACK type {msg.type}")
            return
        frame, cmd, p1, p2, p3, p4, x, y, z = items[msg.seq]
        conn.mav.mission_item_int_send(
            conn.target_system,
            conn.target_component,
            msg.seq,
            frame,
            cmd,
            0,
            1,
            p1,
            p2,
            p3,
            p4,
            x,
            y,
            z,
            M.MAV_MISSION_TYPE_MISSION,
        )


def fly(connect: str, size_m: float, alt_m: float, timeout_s: float) -> None:
    conn = mavutil.mavlink_connection(connect, source_system=255, dialect="ardupilotmega")
    hb = recv(conn, "HEARTBEAT", 30, lambda m: m.type != M.MAV_TYPE_GCS)
    conn.target_system, conn.target_component = hb.get_srcSystem(), hb.get_srcComponent()
    print(f"connected to system {conn.target_system}")
    h = recv(conn, "HOME_POSITION", 30)
    home = (h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1000.0)
    print(f"home {home[0]:.7f} {home[1]:.7f} {home[2]:.1f} m")
    items = build_mission(home, size_m, alt_m)
    upload(conn, items)
    print(f"uploaded {len(items) - 1} items (+ home)")
    command(conn, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)  # GUIDED
    command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    command(conn, M.MAV_CMD_MISSION_START, 0, 0)
    print("armed, mission started")
    deadline = time.monotonic() + timeout_s
    last = len(items) - 1
    while True:
        msg = recv(
            conn, ["MISSION_ITEM_REACHED", "STATUSTEXT"], max(1.0, deadline - time.monotonic())
        )
        if msg.get_type() == "STATUSTEXT":
            print(f"  vehicle: {msg.text}")
            continue
        print(f"reached item {msg.seq}")
        if msg.seq == last:
            break
    recv(
        conn,
        "HEARTBEAT",
        max(1.0, deadline - time.monotonic()),
        lambda m: (
            m.get_srcSystem() == conn.target_system
            and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        ),
    )
    print("landed and disarmed")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--connect", default="udpin:127.0.0.1:14550", help="pymavlink connection string"
    )
    ap.add_argument("--size", type=float, default=30.0, help="side of the square (m)")
    ap.add_argument("--alt", type=float, default=15.0, help="altitude above home (m)")
    ap.add_argument("--timeout", type=float, default=600.0, help="wall seconds for the flight")
    args = ap.parse_args()
    try:
        fly(args.connect, args.size, args.alt, args.timeout)
    except (Timeout, RuntimeError) as exc:
        print(f"mission.py: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
