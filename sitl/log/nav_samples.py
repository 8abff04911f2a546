"""The estimate and the sensors in the log, beside the truth (/vehicle/state): the /estimator
and /sensors records (issue 15), sampled from the vehicle's typed views (`Vehicle.estimator`,
`Vehicle.sensors`) every `full_digest_ticks` (10 Hz at the default rates: docs/logs.md) and
written in blocks of fixed-size protobuf records, as the state samples are (`FixedBatch`).

A sample is a flat tuple of numbers in its dataclass's field order (`estimate_row`,
`sensors_row`): ~10 us of property reads at 10 Hz, the encoding at the flush with numpy.
"""

from __future__ import annotations

import dataclasses
import enum
import struct
import time
from dataclasses import dataclass
from typing import Any

from sitl.log.codec import DataclassProto
from sitl.log.schema import RecorderError

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class EstimateSample:
    """The /estimator record: the EKF's state and health (docs/estimator.md). `test_ratios`
    are innovation^2 / (gate^2 * S) of the last GNSS position, GNSS velocity, height, compass
    and range fusions (>= 1: rejected)."""

    time_us: int
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    q_body_to_ned: tuple[float, float, float, float]  # w first
    euler_rad: Vec3  # roll, pitch, yaw
    gyro_bias_rad_s: Vec3
    accel_bias_m_s2: Vec3
    baro_offset_m: float
    status_flags: int  # EKF_STATUS_REPORT.flags (EkfStatus)
    health_flags: int  # EstimatorHealth
    test_ratios: tuple[float, float, float, float, float]


@dataclass(frozen=True, slots=True)
class SensorsSample:
    """The /sensors record: each sensor's latest sample with its own time (microseconds since
    boot; a sensor slower than the record's rate repeats its sample)."""

    time_us: int
    imu_time_us: int
    gyro_frd_rad_s: Vec3
    accel_frd_m_s2: Vec3  # specific force
    gnss_time_us: int  # when the fix arrived (it describes the truth of its lag before)
    gnss_fix: int  # GPS_FIX_TYPE
    gnss_numsats: int
    gnss_pos_ned_m: Vec3  # from home
    gnss_vel_ned_m_s: Vec3
    gnss_hdop: float
    gnss_vdop: float
    baro_time_us: int
    baro_pressure_pa: float
    baro_temperature_k: float
    baro_altitude_amsl_m: float
    mag_time_us: int
    mag_field_frd_mgauss: Vec3
    range_time_us: int
    range_distance_m: float
    range_status: int  # RangefinderStatus


@dataclass(frozen=True, slots=True)
class ImuRecord:
    """A /sensors/imu record: one IMU sample (every physics tick, with `run --log-imu`)."""

    time_us: int
    gyro_frd_rad_s: Vec3
    accel_frd_m_s2: Vec3  # specific force


def imu_row(vehicle: Any) -> tuple[float, ...]:
    """An ImuRecord of the vehicle's latest IMU sample, as a flat tuple in field order."""
    imu = vehicle.sensors.imu()
    return (imu.time_us, *imu.gyro_frd_rad_s, *imu.accel_frd_m_s2)


def estimate_row(vehicle: Any) -> tuple[float, ...]:
    """An EstimateSample of the vehicle now, as a flat tuple in field order."""
    e = vehicle.estimator
    r = e.test_ratios
    return (
        vehicle.time_us,
        *e.pos_ned_m,
        *e.vel_ned_m_s,
        *e.q_body_to_ned,
        *e.euler_rad,
        *e.gyro_bias_rad_s,
        *e.accel_bias_m_s2,
        e.baro_offset_m,
        int(e.status),
        int(e.health),
        r["gnss_pos"],
        r["gnss_vel"],
        r["height"],
        r["mag"],
        r["range"],
    )


def sensors_row(vehicle: Any) -> tuple[float, ...]:
    """A SensorsSample of the vehicle now, as a flat tuple in field order."""
    s = vehicle.sensors
    imu, g, b, m, r = s.imu(), s.gnss(), s.baro(), s.mag(), s.rangefinder()
    return (
        vehicle.time_us,
        imu.time_us,
        *imu.gyro_frd_rad_s,
        *imu.accel_frd_m_s2,
        g.time_us,
        int(g.fix),
        g.numsats,
        *g.pos_ned_m,
        *g.vel_ned_m_s,
        g.hdop,
        g.vdop,
        b.time_us,
        b.pressure_pa,
        b.temperature_k,
        b.altitude_amsl_m,
        m.time_us,
        *m.field_frd_mgauss,
        r.time_us,
        r.distance_m,
        int(r.status),
    )


class FixedBatch:
    """Records of one fixed-width dataclass (`DataclassProto.packed_layout`: doubles, ints as
    sfixed64, tuples of doubles) on one channel: rows kept as tuples, written at `emit` as one
    block of MCAP message records made by numpy (log time = the row's time_us)."""

    def __init__(self, writer: Any, codec: DataclassProto, example: Any, channel_id: int) -> None:
        import numpy as np

        self._np = np
        layout = codec.packed_layout(example)
        if layout is None:
            raise RecorderError(f"{type(example).__name__}: not a fixed-width record")
        data, offsets = layout
        head = struct.pack("<BQHI", 5, 22 + len(data), channel_id, 0)  # then log and pub times
        self._template = np.frombuffer(head + bytes(16) + data, dtype=np.uint8)
        base = len(head) + 16
        # (first byte in the record, first column in a row, columns, dtype of the bytes)
        self._fields: list[tuple[int, int, int, str]] = []
        col = 0
        for f in dataclasses.fields(example):
            v = getattr(example, f.name)
            if isinstance(v, tuple):
                n, dtype = len(v), "<f8"
            elif isinstance(v, enum.Enum) or isinstance(v, bool):
                raise RecorderError(f"{f.name}: an enum or bool field (store its number)")
            else:
                n, dtype = 1, "<i8" if isinstance(v, int) else "<f8"
            self._fields.append((base + offsets[f.name], col, n, dtype))
            col += n
        self.columns = col
        self._writer = writer
        self._channel_id = channel_id
        self._rows: list[tuple[float, ...]] = []
        self._pubs: list[int] = []

    def add(self, row: tuple[float, ...]) -> None:
        self._rows.append(row)
        self._pubs.append(time.time_ns())

    def emit(self) -> None:
        """Write the rows kept as records (in their order), then forget them."""
        if not self._rows:
            return
        np = self._np
        rows = np.array(self._rows, dtype=np.float64)
        if rows.shape[1] != self.columns:
            raise RecorderError(f"a row of {rows.shape[1]} numbers: expected {self.columns}")
        n = len(rows)
        block = np.empty((n, len(self._template)), dtype=np.uint8)
        block[:] = self._template
        log_ns = rows[:, 0].astype(np.int64) * 1000
        block[:, 15:23] = log_ns.astype("<i8").view(np.uint8).reshape(n, 8)
        pubs = np.array(self._pubs, dtype="<i8")
        block[:, 23:31] = pubs.view(np.uint8).reshape(n, 8)
        for at, col, k, dtype in self._fields:
            values = rows[:, col : col + k]
            if dtype == "<i8":
                values = values.astype(np.int64)
            block[:, at : at + 8 * k] = (
                np.ascontiguousarray(values, dtype=dtype).view(np.uint8).reshape(n, 8 * k)
            )
        self._rows, self._pubs = [], []
        self._writer.add_record_block(self._channel_id, log_ns, block.reshape(-1))


def sample_from_row(cls: type, row: tuple[float, ...]) -> Any:
    """A `cls` record (EstimateSample, SensorsSample) from a flat row in its field order."""
    values: list[Any] = []
    at = 0
    for f in dataclasses.fields(cls):
        hint = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        if hint.startswith(("tuple", "Vec3")):
            n = 3 if hint == "Vec3" else hint.count("float")
            values.append(tuple(float(v) for v in row[at : at + n]))
            at += n
        else:
            values.append(int(row[at]) if hint == "int" else float(row[at]))
            at += 1
    return cls(*values)


class NavSamples:
    """The /estimator and /sensors channels of a log (registered here, after the state's) and
    their samples: the first now, then one at each `sample` call; with `imu`, /sensors/imu too,
    one record at each `sample_imu` call (every tick)."""

    def __init__(self, sink: Any, vehicle: Any, imu: bool = False) -> None:
        batches = []
        kinds: list[tuple[str, type, Any]] = [
            ("/estimator", EstimateSample, estimate_row),
            ("/sensors", SensorsSample, sensors_row),
        ]
        if imu:
            kinds.append(("/sensors/imu", ImuRecord, imu_row))
        for topic, cls, row in kinds:
            codec = DataclassProto(cls)
            cid = sink.proto_channel(topic, codec.schema_name, codec.schema_data)
            values = row(vehicle)
            batch = FixedBatch(sink.order, codec, sample_from_row(cls, values), cid)
            batch.add(values)
            batches.append(batch)
        self._estimate, self._sensors = batches[0], batches[1]
        self._imu = batches[2] if imu else None
        self._batches = batches

    def sample(self, vehicle: Any) -> None:
        self._estimate.add(estimate_row(vehicle))
        self._sensors.add(sensors_row(vehicle))

    def sample_imu(self, vehicle: Any) -> None:
        if self._imu is not None:
            self._imu.add(imu_row(vehicle))

    def emit(self) -> None:
        for batch in self._batches:
            batch.emit()
