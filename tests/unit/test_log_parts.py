"""The recorder's parts (issue 14): the tick digest is the plant's running one only (older logs'
CRC-32 kinds are refused by name), and the /autopilot targets of a batch of rows are
`telemetry_targets` of each row."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pinned import on_truth

from sitl.inputs import Arm, FlightMode, SetMode, Takeoff
from sitl.log.digest import TickDigest
from sitl.log.schema import RecorderError
from sitl.vehicle.facade import Vehicle


@pytest.fixture(scope="module")
def params(params):
    """AHRS_EKF_TYPE 10: these tests are about something else and fly from boot (pinned.py)."""
    return on_truth(params)


@pytest.mark.parametrize("kind", ["x", "work"])
def test_an_older_logs_crc_digest_kind_is_refused_by_name(params, kind):
    vehicle = Vehicle(params, seed=1)
    with pytest.raises(RecorderError, match=repr(kind)):
        TickDigest(vehicle, 100, kind)
    assert TickDigest(vehicle, 100).kind == "fold"


def test_the_rows_targets_are_telemetry_targets_of_each_row(params):
    vehicle = Vehicle(params, seed=2)
    c = vehicle.cascade
    rows, armed, expected = [], [], []
    script = {50: [SetMode(FlightMode.GUIDED), Arm(), Takeoff(5.0)]}
    for tick in range(0, 3000, 25):
        for cmd in script.get(tick, []):
            assert vehicle.handle(cmd).ok
        vehicle.advance(25)
        rows.append(c.s[: c.TELEMETRY_FLOATS].copy())
        armed.append(vehicle.armed)
        expected.append(c.telemetry_targets())
    target, att, cmd = c.telemetry_rows(np.array(rows), np.array(armed))
    assert target.shape == att.shape == (len(rows), 3) and cmd.shape == (len(rows), 12)
    assert any(armed) and not all(armed) and any(t is not None for t, _ in expected)
    for i, ((t, a), on) in enumerate(zip(expected, armed, strict=True)):
        assert tuple(att[i]) == a
        if t is None or not on:
            assert all(math.isnan(v) for v in target[i])
        else:
            assert tuple(target[i]) == t
    np.testing.assert_array_equal(cmd[-1], vehicle.motor_cmd_rad_s)
