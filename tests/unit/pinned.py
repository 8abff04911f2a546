"""Pinning the truth for tests of other issues: AHRS_EKF_TYPE 10 (ArduPilot's SITL truth) flies
the loops on the plant's state and skips the navigation pre-arm checks, as before issue 15.

The modules that use it (each says so): tests whose subject is something else and that arm at
boot, before the estimator is ready (0.21 s), or whose thresholds were set on the truth.
"""

from __future__ import annotations

import dataclasses

from sitl.autopilot.estimator_layout import EkfType
from sitl.params import Params


def on_truth(params: Params) -> Params:
    """`params` with AHRS_EKF_TYPE 10."""
    ap = dataclasses.replace(params.autopilot, ahrs_ekf_type=int(EkfType.SITL))
    return dataclasses.replace(params, autopilot=ap)


def on_estimate(params: Params) -> Params:
    """`params` with AHRS_EKF_TYPE 3 (ArduPilot's EKF3 number: the loops fly on the estimate)."""
    ap = dataclasses.replace(params.autopilot, ahrs_ekf_type=int(EkfType.NAVEKF3))
    return dataclasses.replace(params, autopilot=ap)
