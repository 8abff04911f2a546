"""Re-simulation from a log, in process: a scripted flight (pilot input, commands, a mission, a
parameter change, a motor failure, seeded gusts) reruns as identical; a changed parameter or a
missing input is reported at the first tick that differs."""

from __future__ import annotations

import json

import pytest

from sitl.app.commands.rerun import rerun_log
from sitl.inputs import (
    Arm,
    FlightMode,
    MissionCommand,
    MissionItem,
    PilotInput,
    SetMode,
    SetParam,
    Takeoff,
    UploadMission,
)
from sitl.log.reader import read_log
from sitl.log.recorder import McapRecorder
from sitl.vehicle.facade import Vehicle

MISSION = UploadMission(
    (
        MissionItem(1, MissionCommand.NAV_WAYPOINT, (8.0, 3.0, -6.0)),
        MissionItem(2, MissionCommand.NAV_WAYPOINT, (0.0, 0.0, -6.0)),
    )
)
SCRIPT = {
    300: [SetMode(FlightMode.GUIDED), Arm(), Takeoff(6.0)],  # the estimator ready at 0.21 s
    1500: [SetParam("SIM_WIND_SPD", 3.0), SetParam("SIM_WIND_TURB", 1.5)],  # seeded gusts from here
    2000: [MISSION],
    2500: [SetMode(FlightMode.AUTO)],
    3500: [SetParam("SIM_MOT_FAIL", 1.0)],  # rotor 1 stops
}
TICKS = 4500


def fly(path, params, seed=11, script=SCRIPT):
    vehicle = Vehicle(params, seed=seed)
    rec = McapRecorder(path)
    rec.on_start(vehicle, ["test"], seed)
    results = []
    for _ in range(TICKS):
        t = vehicle.tick
        if t % 100 == 0:  # a pilot's sticks at 10 Hz, as MANUAL_CONTROL brings them
            p = PilotInput(roll=0.02 * ((t // 100) % 3 - 1), throttle=0.5)
            vehicle.set_pilot(p)
            rec.on_input(t, p, "manual_control")
        for cmd in script.get(t, []):
            r = vehicle.handle(cmd)
            results.append((t, cmd, r))
            rec.on_input(t, cmd, r)
        vehicle.step()
        rec.on_tick(vehicle)
        vehicle.drain_events()
    rec.on_close()
    return vehicle, results


@pytest.fixture(scope="module")
def flight(tmp_path_factory, params):
    path = tmp_path_factory.mktemp("rerun") / "flight.mcap"
    vehicle, results = fly(path, params)
    return path, vehicle, results


def test_the_scripted_flight_really_flies_and_fails_a_motor(flight):
    path, vehicle, results = flight
    assert all(r.ok for _, _, r in results), results
    log = read_log(path)
    alts = [-rec["pos_ned_m"][2] for _, rec in log.decoded("/vehicle/state")]
    assert max(alts) > 4.0
    last = [rec for _, rec in log.decoded("/vehicle/state")][-1]
    assert last["motor_speed_rad_s"][0] < 0.5 * max(last["motor_speed_rad_s"])  # rotor 1 spun down
    assert {rec["name"] for _, rec in log.decoded("/mode")} >= {"GUIDED", "AUTO"}
    assert log.count("/events") >= 1


def test_a_rerun_of_the_log_is_identical(flight):
    path, vehicle, _ = flight
    result = rerun_log(read_log(path))
    assert result.identical, result
    assert (
        result.ticks == TICKS
        and result.inputs == sum(len(v) for v in SCRIPT.values()) + TICKS // 100
    )


def test_a_changed_parameter_is_reported_at_the_first_tick_that_differs(flight):
    path, *_ = flight
    result = rerun_log(read_log(path), [("vehicle.mass_kg", 310.0)])
    assert not result.identical
    # On the ground nothing moves; the heavier vehicle first differs once the motors spin up.
    assert 100 < result.first_tick < 1500
    assert (
        result.quantity.startswith("/vehicle/state")
        or result.quantity.startswith("/autopilot")
        or result.quantity.startswith("state digest")
    )


def test_a_different_seed_shows_where_its_streams_start(flight, tmp_path):
    path, *_ = flight
    log = read_log(path)
    log.meta["seed"] = "12"  # the same run with other gust and sensor streams
    result = rerun_log(log)
    # the sensors' noise (the seed's child 1) differs from the first tick, found at the log's
    # first state row (its 20-tick stride); the gusts start at 1500
    assert not result.identical and 0 < result.first_tick <= 20, result


def test_a_log_of_another_version_is_refused_naming_both(flight, capsys):
    """A log recorded by another version is refused, not compared: its differences would not be
    the run's (issue 14)."""
    from sitl import __version__
    from sitl.errors import SitlError

    path, *_ = flight
    log = read_log(path)
    assert log.meta["version"] == __version__
    log.meta["version"] = "0.1.0"
    with pytest.raises(SitlError) as err:
        rerun_log(log)
    msg = str(err.value)
    assert f"recorded by dodeca-sitl 0.1.0, this is dodeca-sitl {__version__}" in msg, msg


def test_rerun_command_prints_identical_and_exits_0_or_the_difference_and_1(flight, capsys):
    from sitl.app.cli import main

    path, *_ = flight
    assert main(["rerun", str(path)]) == 0
    assert capsys.readouterr().out.startswith("identical")
    assert main(["rerun", str(path), "--set", "vehicle.mass_kg=310"]) == 1
    out = capsys.readouterr().out
    assert out.startswith("first difference at tick ") and "recorded" in out


def test_metadata_holds_everything_the_rerun_needs(flight):
    path, *_ = flight
    meta = read_log(path).meta
    assert json.loads(meta["params"])["rates"]["physics_hz"] == 1000
    assert meta["seed"] == "11"
    full = int(meta["full_digest_ticks"])  # a whole number of autopilot periods, about 100 ms
    assert (
        90 <= full <= 100
        and full % (1000 // json.loads(meta["params"])["rates"]["autopilot_hz"]) == 0
    )


class _WithoutInput:
    """A read log whose inputs lack the one at `tick` (everything else as recorded)."""

    def __init__(self, log, tick):
        self._log, self._tick = log, tick

    def __getattr__(self, name):
        return getattr(self._log, name)

    def inputs(self):
        return [i for i in self._log.inputs() if i.tick != self._tick]


def test_a_difference_between_digest_samples_is_caught_and_placed_within_the_stride(
    tmp_path, params
):
    # A takeoff at tick 333, between two samples of the plant's running digest (every 20 ticks):
    # the motors speed up from the next autopilot tick (336). Rerun without that input must
    # differ at the next sample and say where the difference appeared.
    script = {300: [SetMode(FlightMode.GUIDED), Arm()], 333: [Takeoff(6.0)]}  # (ready: 0.21 s)
    path = tmp_path / "wind.mcap"
    vehicle = Vehicle(params, seed=3)
    rec = McapRecorder(path)
    rec.on_start(vehicle, ["test"], 3)
    for _ in range(600):
        t = vehicle.tick
        for cmd in script.get(t, []):
            rec.on_input(t, cmd, vehicle.handle(cmd))
        vehicle.step()
        rec.on_tick(vehicle)
        vehicle.drain_events()
    rec.on_close()
    log = read_log(path)
    assert log.meta["tick_stride"] == "20" and rerun_log(log).identical  # samples every 20 ticks
    result = rerun_log(_WithoutInput(log, 333))
    assert not result.identical
    assert result.first_tick == 340 and result.since_tick == 320, (
        result
    )  # the tick is in (320, 340]
    assert "between ticks 321 and 340" in result.describe(1000)
