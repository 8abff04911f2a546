"""The autopilot's and the vehicle's named choices: event kinds, failsafes, RTL and landing phases.

`EventKind` values are the machine names the log records and the tests read ("armed", "mode",
...): a `StrEnum`, so a kind is its own wire text (`EventKind.ARMED == "armed"`, it formats and
serialises as "armed") and the logs and STATUSTEXT are what they were. `Failsafe` names the
failsafes (their values are the names the telemetry and the arming checks show).
"""

from __future__ import annotations

import enum


class _WireText(enum.StrEnum):
    """A StrEnum that also prints (repr) as the bare string it replaces: printed events and
    telemetry (a VehicleEvent's repr, the command line's lists) read as before."""

    def __repr__(self) -> str:
        return str.__repr__(self.value)


class EventKind(_WireText):
    """The kind of a `sitl.inputs.VehicleEvent` (its `kind`)."""

    ARMED = "armed"
    DISARMED = "disarmed"
    MODE = "mode"
    LIFTOFF = "liftoff"
    TOUCHDOWN = "touchdown"
    HARD_LANDING = "hard_landing"
    CRASH = "crash"
    BATTERY_CUTOFF = "battery_cutoff"
    FAILSAFE_INPUT = "failsafe_input"
    FAILSAFE_INPUT_CLEARED = "failsafe_input_cleared"
    FAILSAFE_GCS = "failsafe_gcs"
    FAILSAFE_GCS_CLEARED = "failsafe_gcs_cleared"
    FAILSAFE_BATTERY = "failsafe_battery"
    FAILSAFE_FENCE = "failsafe_fence"
    FAILSAFE_FENCE_CLEARED = "failsafe_fence_cleared"
    FAILSAFE_EKF = "failsafe_ekf"  # ArduCopter's ekf_check: "EKF variance"
    FAILSAFE_EKF_CLEARED = "failsafe_ekf_cleared"
    GPS_GLITCH = "gps_glitch"  # the estimator rejects the GNSS position (gpsglitch_check)
    GPS_GLITCH_CLEARED = "gps_glitch_cleared"
    ESTIMATOR = "estimator"  # the estimator started or stopped using a sensor
    MOTOR_FAILURE_DETECTED = "motor_failure_detected"
    MOTOR_RECOVERED = "motor_recovered"
    THRUST_DEFICIT = "thrust_deficit"
    FAULT_MOTOR = "fault_motor"
    FAULT_BATTERY = "fault_battery"
    FAULT_LINK_LOSS = "fault_link_loss"  # the bridge's SIM_LINK_LOSS (through Vehicle.notify)
    LOG_FAILED = "log_failed"  # the recorder's disk trouble (through Vehicle.notify)
    MISSION_CURRENT = "mission_current"
    MISSION_ITEM_REACHED = "mission_item_reached"
    MISSION_COMPLETE = "mission_complete"


class Failsafe(_WireText):
    """A failsafe the vehicle keeps (on / off); the value is the name telemetry shows."""

    INPUT = "input"  # pilot input lost
    GCS = "gcs"  # ground-station heartbeat lost
    BATTERY_LOW = "battery_low"  # latched
    BATTERY_CRITICAL = "battery_critical"  # latched
    FENCE = "fence"  # geofence breached
    EKF = "ekf"  # the estimate's variances too large, or no position (FS_EKF_THRESH)


class RtlPhase(enum.IntEnum):
    """Return to launch: climb to RTL_ALT, fly home, land (the value goes into the digest)."""

    CLIMB = 0
    RETURN = 1
    LAND = 2


class LandItemPhase(enum.IntEnum):
    """A mission's NAV_LAND item: fly to the landing point, then descend."""

    APPROACH = 0
    DESCEND = 1


__all__ = ["EventKind", "Failsafe", "LandItemPhase", "RtlPhase"]
