"""The model's constants: `Model` (derived once from `Params`, SI units), the inputs of one
step (`StepInputs`), the outputs of one evaluation (`Outputs`), and the constant array the
compiled functions read (`plant_const`, CONST layout in `layout.py`).

Equation numbers are the paper's; airframe.md is ../shared/reference/airframe.md. Where each
constant enters: motors (eq. 25) `motor_*`, `current_limit_a`; rotors (eqs. 6, 9 corrected)
`k_t`, `k_d`, `k_h`, `k_z`; coaxial pairs (airframe.md 4.2) `eta_t`, `eta_q`, `wake_ratio`;
ground effect (airframe.md 4.3) `rotor_quarter_radius_m`, `ge_knee_m`, `ge_low`; rigid body
(eq. 2) `mass_kg`, `inertia`, `inertia_inv`; body drag `half_rho_cda`; the battery
(airframe.md 4.5) and the ESC gains (eq. 26) come from `Params` in `plant_const`.

The CG offset d (`geometry.cg_offset_frd_m`, from the geometric centre the airframe file gives
the hubs, the gear and the sensors about): every position here is from the true CG, so the hubs
are at r_i - d, the ground plane at gear_h - d_z and the skids centred at -d (`ground`), the
inertia about the CG (`inertia_about_cg`). The autopilot's geometry stays the nominal one
(`airframe.rotor_layout`). d = 0 gives the nominal vehicle bit for bit (x - 0.0 is x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.params import Params
from sitl.physics import battery
from sitl.physics.airframe import N_ARMS, N_ROTORS, rotor_layout
from sitl.physics.layout import (
    C_ARMS,
    C_CDA,
    C_CG,
    C_DIAG,
    C_DT,
    C_ESC_EFF,
    C_ETA_Q,
    C_ETA_T,
    C_G,
    C_GE_KNEE,
    C_GE_LOW,
    C_GEAR_A,
    C_GEAR_B,
    C_GEAR_H,
    C_I,
    C_IINV,
    C_ILIM,
    C_JR,
    C_KD,
    C_KD_DT,
    C_KH,
    C_KI,
    C_KP,
    C_KT,
    C_KZ,
    C_MASS,
    C_MB,
    C_MK,
    C_MR,
    C_OCV,
    C_R2,
    C_R4,
    C_TIP_BANK,
    C_TIP_PITCH,
    C_TIP_SIDE,
    C_WAKE,
    C_ZL,
    C_ZU,
)


@dataclass(frozen=True, slots=True)
class Model:
    """Constants of the dynamics, derived once from `Params` (SI units)."""

    mass_kg: float
    gravity_m_s2: float
    rho_kg_m3: float
    half_rho_cda: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]
    inertia_inv: tuple[tuple[float, float, float], ...]
    inertia_diagonal: bool
    cg_offset_m: tuple[float, float, float]  # d: the CG from the geometric centre (m, FRD)
    rx: tuple[float, ...]  # hubs from the CG (m, FRD): the layout's less d
    ry: tuple[float, ...]
    rz: tuple[float, ...]
    spin: tuple[float, ...]
    rotors: tuple[tuple[int, float, float, float, float], ...]  # (index, x, y, z, spin)
    arms: tuple[tuple[int, int, float, float], ...]  # (upper index, lower index, x, y)
    hub_radius_sq: float  # R^2 - (d_x^2 + d_y^2), R the arm length (m^2): see rotors.h_drag
    z_upper: float  # every upper rotor's hub z from the CG (m, FRD)
    z_lower: float
    k_t: float
    k_d: float
    eta_t: float
    eta_q: float
    wake_ratio: float
    k_h: float
    k_z: float
    motor_k: float
    motor_r: float
    motor_b: float
    rotor_j: float
    current_limit_a: float
    unlimited_battery: bool
    esc_efficiency: float
    gear_height_m: float  # the ground is at z_ned = gear_height_m (the landed CG is at z = 0):
    # the skids' height below the centre less d_z
    gear_half_length_m: float
    gear_half_track_m: float
    rotor_quarter_radius_m: float  # R/4 of the ground-effect formula
    ge_knee_m: float  # below this hub height the ground effect is held at ge_low
    ge_low: float  # min(cap, the formula at z/R = 0.5)

    @staticmethod
    def from_params(p: Params) -> Model:
        lay = rotor_layout(p)
        inertia = inertia_about_cg(p)
        dx, dy, dz = (float(v) for v in p.geometry.cg_offset_frd_m)
        rx = tuple(x - dx for x in lay.x_m)
        ry = tuple(y - dy for y in lay.y_m)
        rz = tuple(z - dz for z in lay.z_m)
        d = p.drag
        half_rho = 0.5 * p.environment.air_density_kg_m3
        r4, knee, low = _ground_effect_constants(
            0.5 * p.geometry.rotor_diameter_m, p.rotor.ground_effect_max
        )
        return Model(
            mass_kg=p.vehicle.mass_kg,
            gravity_m_s2=p.environment.gravity_m_s2,
            rho_kg_m3=p.environment.air_density_kg_m3,
            half_rho_cda=(half_rho * d.cda_x_m2, half_rho * d.cda_y_m2, half_rho * d.cda_z_m2),
            inertia=inertia,
            inertia_inv=_inverse3(inertia),
            inertia_diagonal=all(
                inertia[a][b] == 0.0 for a in range(3) for b in range(3) if a != b
            ),
            cg_offset_m=(dx, dy, dz),
            rx=rx,
            ry=ry,
            rz=rz,
            spin=tuple(float(s) for s in lay.spin),
            rotors=tuple((i, rx[i], ry[i], rz[i], float(lay.spin[i])) for i in range(N_ROTORS)),
            arms=tuple((j, j + N_ARMS, rx[j], ry[j]) for j in range(N_ARMS)),
            hub_radius_sq=p.geometry.arm_length_m**2 - (dx * dx + dy * dy),
            z_upper=rz[0],
            z_lower=rz[N_ARMS],
            k_t=p.rotor.thrust_coeff_n_per_rad_s2,
            k_d=p.rotor.torque_coeff_nm_per_rad_s2,
            eta_t=p.coax.thrust_factor,
            eta_q=p.coax.torque_factor,
            wake_ratio=p.coax.wake_full_speed_ratio,
            k_h=p.rotor.inplane_drag_n_per_m_s_rad_s,
            k_z=p.rotor.inflow_n_per_m_s_rad_s,
            motor_k=p.motor.torque_constant_nm_per_a,
            motor_r=p.motor.resistance_ohm,
            motor_b=p.motor.viscous_nm_s_per_rad,
            rotor_j=p.motor.rotor_inertia_kg_m2,
            current_limit_a=p.motor.current_limit_a,
            unlimited_battery=p.battery.unlimited,
            esc_efficiency=p.motor.esc_efficiency,
            gear_height_m=p.geometry.gear_height_m - dz,
            gear_half_length_m=0.5 * p.geometry.gear_length_m,
            gear_half_track_m=0.5 * p.geometry.gear_track_m,
            rotor_quarter_radius_m=r4,
            ge_knee_m=knee,
            ge_low=low,
        )


@dataclass(frozen=True, slots=True)
class StepInputs:
    """What the plant's dynamics see during one step (held constant over it)."""

    motor_v: tuple[float, ...]
    mode: tuple[int, ...]
    thrust_scale: tuple[float, ...]
    wind_ned_m_s: tuple[float, float, float]
    bus_v: float


@dataclass(frozen=True, slots=True)
class Outputs:
    """Quantities derived from a state and its inputs (not integrated)."""

    thrust_n: tuple[float, ...]
    torque_nm: tuple[float, ...]
    current_a: tuple[float, ...]
    bus_current_a: float
    force_frd_n: tuple[float, float, float]
    moment_frd_nm: tuple[float, float, float]
    accel_frd_m_s2: tuple[float, float, float]
    specific_force_frd_m_s2: tuple[float, float, float]
    rate_accel_frd_rad_s2: tuple[float, float, float]


def _ground_effect_constants(radius_m: float, cap: float) -> tuple[float, float, float]:
    """(R/4, knee height, value below the knee) of the ground-effect multiplier.

    k(z) = 1/(1 - (R/4z)^2) above the knee; at and below it k = min(cap, k(R/2)) (the formula is
    used from z/R = 0.5, airframe.md 4.3). The knee is where the formula reaches the cap, or
    z = R/2 if it reaches it lower, so k is continuous in z; cap = 1 turns ground effect off."""
    r4 = 0.25 * radius_m
    at_half = 1.0 / (1.0 - (r4 / (0.5 * radius_m)) ** 2)  # 4/3
    low = min(cap, at_half)
    if cap <= 1.0:
        return r4, math.inf, 1.0
    knee = max(0.5 * radius_m, r4 / math.sqrt(1.0 - 1.0 / cap))
    return r4, knee, low


def model_const(m: Model) -> np.ndarray:
    """The dynamics' constants in the CONST layout (ESC, battery and tip-over entries left at
    zero: enough for `dynamics.derivative_into`)."""
    c = np.zeros(C_OCV)
    c[C_MASS], c[C_G] = m.mass_kg, m.gravity_m_s2
    c[C_CDA : C_CDA + 3] = m.half_rho_cda
    c[C_I : C_I + 9] = [v for row in m.inertia for v in row]
    c[C_IINV : C_IINV + 9] = [v for row in m.inertia_inv for v in row]
    c[C_DIAG] = 1.0 if m.inertia_diagonal else 0.0
    c[C_KT], c[C_KD], c[C_ETA_T], c[C_ETA_Q], c[C_WAKE] = (
        m.k_t,
        m.k_d,
        m.eta_t,
        m.eta_q,
        m.wake_ratio,
    )
    c[C_KH], c[C_KZ] = m.k_h, m.k_z
    c[C_MK], c[C_MR], c[C_MB], c[C_JR], c[C_ILIM] = (
        m.motor_k,
        m.motor_r,
        m.motor_b,
        m.rotor_j,
        m.current_limit_a,
    )
    c[C_ZU], c[C_ZL] = m.z_upper, m.z_lower
    c[C_R2] = m.hub_radius_sq
    for j, k, xj, yj in m.arms:
        if k != j + N_ARMS:
            raise ValueError(f"arm {j + 1}: lower rotor index {k}, expected {j + N_ARMS}")
        c[C_ARMS + 2 * j : C_ARMS + 2 * j + 2] = (xj, yj)
    c[C_CG], c[C_CG + 1] = m.cg_offset_m[0], m.cg_offset_m[1]
    c[C_ESC_EFF] = m.esc_efficiency
    c[C_GEAR_H], c[C_GEAR_A], c[C_GEAR_B] = (
        m.gear_height_m,
        m.gear_half_length_m,
        m.gear_half_track_m,
    )
    c[C_R4], c[C_GE_KNEE], c[C_GE_LOW] = m.rotor_quarter_radius_m, m.ge_knee_m, m.ge_low
    return c


def plant_const(params: Params, m: Model) -> np.ndarray:
    """All the constants of a tick: the model's, the ESC gains (eq. 26), the tip-over limits
    and the battery with its OCV table (CONST layout)."""
    gains = params.esc.active()
    dt_s = params.rates.dt_us * 1e-6
    c = np.zeros(C_OCV + 2 * len(params.battery.ocv_soc))
    c[:C_OCV] = model_const(m)
    c[C_KP], c[C_KI], c[C_KD_DT], c[C_DT] = (
        gains.kp_v_per_rad_s,
        gains.ki_v_per_rad,
        gains.kd_v_s_per_rad / dt_s,
        dt_s,
    )
    v = params.vehicle
    c[C_TIP_BANK] = math.radians(v.tipover_bank_deg)
    c[C_TIP_PITCH] = math.radians(v.tipover_pitch_deg)
    c[C_TIP_SIDE] = v.tipover_side_speed_m_s
    battery.put_constants(c, params.battery, dt_s)
    return c


def inertia_about_cg(p: Params) -> tuple[tuple[float, float, float], ...]:
    """The inertia tensor about the true CG (kg m^2, FRD): the file's, plus, when the offset d
    came from moving a mass m (`geometry.cg_moved_mass_kg` > 0) from the centre by
    s = M d / m, its parallel-axis term m (1 - m/M) (|s|^2 E - s s^T) (the moved mass's about
    the new CG, less the whole vehicle's about the old point: docs/plant.md, "CG offset")."""
    base = p.inertia.matrix()
    m_moved = p.geometry.cg_moved_mass_kg
    d = [float(v) for v in p.geometry.cg_offset_frd_m]
    if m_moved <= 0.0 or not any(d):
        return base
    mass = p.vehicle.mass_kg
    s = [mass * v / m_moved for v in d]
    k = m_moved * (1.0 - m_moved / mass)
    s2 = s[0] * s[0] + s[1] * s[1] + s[2] * s[2]

    def row(a: int) -> tuple[float, float, float]:
        e = [base[a][b] + k * ((s2 if a == b else 0.0) - s[a] * s[b]) for b in range(3)]
        return (e[0], e[1], e[2])

    return (row(0), row(1), row(2))


def _inverse3(a: tuple[tuple[float, float, float], ...]) -> tuple[tuple[float, float, float], ...]:
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    det = (
        a00 * (a11 * a22 - a12 * a21)
        - a01 * (a10 * a22 - a12 * a20)
        + a02 * (a10 * a21 - a11 * a20)
    )
    return (
        (
            (a11 * a22 - a12 * a21) / det,
            (a02 * a21 - a01 * a22) / det,
            (a01 * a12 - a02 * a11) / det,
        ),
        (
            (a12 * a20 - a10 * a22) / det,
            (a00 * a22 - a02 * a20) / det,
            (a02 * a10 - a00 * a12) / det,
        ),
        (
            (a10 * a21 - a11 * a20) / det,
            (a01 * a20 - a00 * a21) / det,
            (a00 * a11 - a01 * a10) / det,
        ),
    )
