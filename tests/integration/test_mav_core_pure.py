"""The bridge's pure pieces, without a socket (kept with B's MAVLink tests; fast)."""

from __future__ import annotations

import math

import pytest

from mavlink_bridge.ftp import reply
from mavlink_bridge.streams import battery_cells_mv
from mavlink_bridge.wire import clamp_int, fits_or, to_int
from sitl.geo import Home


def test_tangent_plane_round_trip_and_scale():
    home = Home(-35.0, 149.0, 584.0)
    north, east, down = home.to_ned(-35.0 + 1e-3, 149.0 + 1e-3, 600.0)
    # one degree of latitude at 35 deg is 110.95 km on WGS-84; of longitude 91.29 km
    assert north == pytest.approx(110.95, abs=0.05) and east == pytest.approx(91.29, abs=0.05)
    assert down == pytest.approx(-16.0)
    lat, lon, alt = home.to_geodetic(north, east, down)
    assert (lat, lon, alt) == pytest.approx((-35.0 + 1e-3, 149.0 + 1e-3, 600.0), abs=1e-12)
    near_dateline = Home(0.0, 179.9999, 0.0)
    _, e, _ = near_dateline.to_ned(0.0, -179.9999, 0.0)
    assert e == pytest.approx(22.26, abs=0.01)  # across the antimeridian, not round the world


@pytest.mark.parametrize(
    "volts, cells",
    [
        (100.8, [65534, 35266]),
        (79.0, [65534, 13466]),
        (12.6, [12600]),
        (0.0, [0]),
        (200.0, [65534, 65534, 65534, 200_000 - 3 * 65534]),
    ],
)
def test_battery_cells_spread_as_the_mavlink_spec_says(volts, cells):
    got = battery_cells_mv(volts)
    assert (
        got[: len(cells)] == cells and all(c == 65535 for c in got[len(cells) :]) and len(got) == 10
    )


def test_float_to_int_guards():
    assert (
        to_int(math.nan, 0, 255) is None
        and to_int(4.5, 0, 255) is None
        and to_int(1e9, 0, 255) is None
    )
    assert to_int(4.0, 0, 255) == 4
    assert clamp_int(math.inf, 0, 10, -1) == -1 and clamp_int(1e30, 0, 10, -1) == 10
    assert (
        fits_or(100_800.0, 0, 65534, 65535) == 65535
        and fits_or(12_600.0, 0, 65534, 65535) == 12_600
    )


def test_ftp_answers_open_with_file_not_found_and_reset_with_ack():
    open_req = bytes([5, 0, 0, 4, 4, 0, 0, 0, 0, 0, 0, 0]) + b"@PAR"
    r = reply(open_req)
    assert r is not None and len(r) == 251
    assert (
        r[0:2] == (6).to_bytes(2, "little")
        and r[3] == 129
        and r[4] == 1
        and r[5] == 4
        and r[12] == 10
    )
    reset = reply(bytes([9, 0, 0, 2] + [0] * 8))
    assert reset is not None and reset[3] == 128 and reset[5] == 2
    assert reply(bytes([1, 0, 0, 99] + [0] * 8))[12] == 7  # unknown opcode: UnknownCommand
    assert reply(b"\x00\x01") is None and reply(bytes([1, 0, 0, 128] + [0] * 8)) is None
