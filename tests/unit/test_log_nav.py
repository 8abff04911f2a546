"""Issue 15, item 4: the log keeps the estimate and the sensors beside the truth: /estimator and
/sensors records at 10 Hz (every full digest stride, docs/logs.md), read back through their
protobuf schemas with the values the vehicle's typed views gave at those ticks."""

from __future__ import annotations

import math

import pytest

from sitl.inputs import FlightMode, GuidedTarget, SetMode
from sitl.log.codec import DataclassProto
from sitl.log.nav_samples import (
    EstimateSample,
    SensorsSample,
    estimate_row,
    sample_from_row,
    sensors_row,
)
from sitl.log.reader import read_log
from sitl.log.recorder import McapRecorder
from sitl.vehicle.facade import Vehicle


@pytest.fixture(scope="module")
def flown(tmp_path_factory, params):
    """2 s from boot, then a hover at 10 m for 2 s, with the views read at each 10 Hz tick."""
    path = tmp_path_factory.mktemp("nav") / "run.mcap"
    v = Vehicle(params, seed=11)
    rec = McapRecorder(path)
    rec.on_start(v, ["dodeca-sitl"], 11)
    seen = {0: (estimate_row(v), sensors_row(v))}
    for k in range(4000):
        if k == 2000:
            v.start_hover(10.0)
            v.handle(SetMode(FlightMode.GUIDED))
            v.handle(GuidedTarget(pos_ned_m=(0.0, 0.0, -10.0)))
        v.step()
        rec.on_tick(v)
        if v.tick % 100 == 0:
            seen[v.tick] = (estimate_row(v), sensors_row(v))
        v.drain_events()
    rec.on_close()
    return read_log(path), seen


def test_estimate_and_sensors_are_logged_at_10_hz_beside_the_state(flown):
    log, seen = flown
    assert log.count("/estimator") == log.count("/sensors") == 4000 // 100 + 1
    assert log.count("/vehicle/state") == 4000 // 20 + 1  # the truth at 50 Hz
    times = [m.log_time_ns // 1000 for m in log.messages("/estimator")]
    assert times == [t * 1000 for t in sorted(seen)]  # 1 ms ticks


def test_the_records_hold_what_the_typed_views_said_at_their_ticks(flown):
    log, seen = flown
    for (m, rec), (_sm, srec) in zip(
        log.decoded("/estimator"), log.decoded("/sensors"), strict=True
    ):
        tick = m.log_time_ns // 1_000_000
        est, sens = seen[tick]
        want = sample_from_row(EstimateSample, est)
        assert rec["time_us"] == want.time_us == tick * 1000
        assert tuple(rec["pos_ned_m"]) == want.pos_ned_m
        assert tuple(rec["q_body_to_ned"]) == want.q_body_to_ned
        assert rec["status_flags"] == want.status_flags
        assert tuple(rec["test_ratios"]) == want.test_ratios
        s = sample_from_row(SensorsSample, sens)
        assert srec["gnss_fix"] == s.gnss_fix and srec["gnss_numsats"] == s.gnss_numsats
        assert tuple(srec["accel_frd_m_s2"]) == s.accel_frd_m_s2
        assert srec["baro_pressure_pa"] == s.baro_pressure_pa
        assert tuple(srec["mag_field_frd_mgauss"]) == s.mag_field_frd_mgauss
    # after the hover began, the estimate is at 10 m and the GNSS has its 3D fix
    _, last = list(log.decoded("/estimator"))[-1]
    assert math.isclose(last["pos_ned_m"][2], -10.0, abs_tol=1.0)
    _, last_s = list(log.decoded("/sensors"))[-1]
    assert last_s["gnss_fix"] == 3 and last_s["gnss_numsats"] >= 6


def test_a_block_of_records_is_byte_for_byte_the_generic_encoders(flown):
    """The numpy block encoding (FixedBatch) against DataclassProto.encode of the same sample."""
    log, seen = flown
    codecs = {"/estimator": (DataclassProto(EstimateSample), EstimateSample, 0),
              "/sensors": (DataclassProto(SensorsSample), SensorsSample, 1)}  # fmt: skip
    for topic, (codec, cls, i) in codecs.items():
        for m in log.messages(topic)[::7]:
            row = seen[m.log_time_ns // 1_000_000][i]
            assert m.data == codec.encode(sample_from_row(cls, row)), topic


def test_every_imu_sample_on_request(tmp_path, params):
    """`run --log-imu`: /sensors/imu holds one record a physics tick, each the IMU's sample."""
    v = Vehicle(params, seed=12)
    rec = McapRecorder(tmp_path / "imu.mcap", log_imu=True)
    rec.on_start(v, ["dodeca-sitl", "run", "--log-imu"], 12)
    assert rec.tick_stride == 1
    seen = {}
    for _ in range(300):
        v.step()
        rec.on_tick(v)
        imu = v.sensors.imu()
        seen[imu.time_us] = (imu.gyro_frd_rad_s, imu.accel_frd_m_s2)
    rec.on_close()
    log = read_log(tmp_path / "imu.mcap")
    recs = list(log.decoded("/sensors/imu"))
    assert len(recs) == 301  # tick 0 and every tick after
    assert log.count("/estimator") == 300 // 100 + 1  # the 10 Hz channels as without it
    for m, r in recs[1:]:
        assert m.log_time_ns == r["time_us"] * 1000
        gyro, accel = seen[r["time_us"]]
        assert tuple(r["gyro_frd_rad_s"]) == gyro and tuple(r["accel_frd_m_s2"]) == accel
    assert not any(t.startswith("/sensors/imu") for t in read_log_topics(tmp_path, params))


def read_log_topics(tmp_path, params) -> list[str]:
    """The topics of a log recorded without --log-imu."""
    v = Vehicle(params, seed=12)
    rec = McapRecorder(tmp_path / "plain.mcap")
    rec.on_start(v, ["dodeca-sitl"], 12)
    for _ in range(200):
        v.step()
        rec.on_tick(v)
    rec.on_close()
    return read_log(tmp_path / "plain.mcap").topics()
