"""The plant's continuous dynamics: 12 DC motors with rotors, and the 6-DOF rigid body.

`derivative(x, u, m)` is a pure function: no clock, randomness, I/O or globals. The fixed-step
integrator `rk4_step` is separate. This module is the pure-Python reference kernel; a compiled
kernel must agree with it (tests/unit/test_kernels.py).

Speed (the reference ran about 100 us a physics tick before ground effect and the ESC loss were
added, which cost it a few us more; its 100 us target is withdrawn): `rk4_step` evaluates
through `_slope` with every rotor driven at full thrust through a loop that reads no modes or
scales, and the model's scalars come unpacked from one tuple (`Model.scalars`). The
arithmetic is the general loop's, operation for operation, so the results are the same to the
bit (tests/unit/test_reference_fast_path.py: rk4_step == the textbook RK4 of `derivative`).

State x (flat list of 26 floats, the index map is `X_*` below):
  pos_ned_m (3), vel_frd_m_s (3, body axes), q_body_to_ned (4, w first), rates_frd_rad_s (3),
  motor_speed_rad_s (12, paper rotor order, always >= 0: the spin sense is the layout's),
  charge_used_ah (1).

Inputs u (`StepInputs`, held for the step: zero-order hold from the ESC and the battery):
  motor_v (12, volts applied to each motor), mode (12, `DRIVE`, `FREEWHEEL` or `STUCK`),
  thrust_scale (12, 1 = healthy), wind_ned_m_s (3), bus_v (battery terminal voltage).

Models (paper equation numbers; corrections in paper-notes.md and airframe.md section 6):
- Motor (eq. 25 with the propeller load): J w' = K i - b w - Q(w). The winding's L/R = 1.7 ms is
  shorter than two 1 ms steps, so the current is quasi-static, i = (V - K w)/R, clipped to
  +-current_limit (regenerative braking allowed). FREEWHEEL: i = 0 (spin-down on drag and
  friction). STUCK: w' = 0, the motor supplies whatever torque that takes.
- Rotor: T = k_GE eta_T s (k_T w^2 - k_z w V_in), Q = eta_Q s k_D w^2, with eta = 1 for an upper
  rotor; a lower rotor's eta fade to 1 when its upper rotor slows below `wake_full_speed_ratio` of
  it. s is the thrust scale of a THRUST_LOSS failure: a damaged propeller loses thrust and drag
  torque alike. In-plane (H) drag -k_d w v_perp at the hub, from the hub's air-relative velocity.
- Ground effect (airframe.md 4.3, Cheeseman & Bennett 1955), per rotor from its own hub height z
  above the ground: k_GE = 1/(1 - (R/4z)^2), at z/R < 0.5 its value there, capped at
  `rotor.ground_effect_max`. It multiplies the thrust at the same speed and the same drag torque,
  i.e. at the same shaft power: the formula's own statement (T_IGE/T_OGE at constant power) holds
  at every operating point. A speed-controlled rotor hovering in ground effect so turns
  k_GE^-1/2 slower and draws k_GE^-3/2 of the power. The ground is the plane z_ned = gear_height
  (the NED origin is the CG of the vehicle standing on its gear at home), so a hub's height is
  gear_height - z_cg - (R r_hub)_z.
- Rigid body (eq. 2), body axes: m (v' + w x v) = F, I w' + w x (I w + h_r) + h_r' = M, with the
  rotors' angular momentum h_r = J sum(s_i w_i) z_b (gyroscopic and spin-up reaction terms that
  the paper leaves out). F: gravity (eq. 12), thrust along -z_b (eq. 6 corrected), body drag
  -1/2 rho CdA |v_a| v_a per axis, rotor H drag. Wind enters through the air-relative velocity.
- Kinematics: p_ned' = R(q) v, q' = 1/2 q (x) (0, w).
- Battery: charge_used' = I_bus / 3600,
  I_bus = sum(P_i / eta_ESC if P_i > 0 else P_i eta_ESC) / V_bus, with P_i = V_i i_i each
  motor's electrical power and eta_ESC `motor.esc_efficiency` (the ESC's loss shows in the
  current the battery gives; regeneration returns eta_ESC of the motor's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sitl.params import Params
from sitl.physics.airframe import N_ARMS, N_ROTORS, rotor_layout

X_POS = 0
X_VEL = 3
X_QUAT = 6
X_RATES = 10
X_MOTOR = 13
X_CHARGE = 25
N_STATE = 26

DRIVE = 0
FREEWHEEL = 1
STUCK = 2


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
    rx: tuple[float, ...]
    ry: tuple[float, ...]
    rz: tuple[float, ...]
    spin: tuple[float, ...]
    rotors: tuple[tuple[int, float, float, float, float], ...]  # (index, x, y, z, spin)
    arms: tuple[tuple[int, int, float, float], ...]  # (upper index, lower index, x, y)
    hub_radius_sq: float  # x^2 + y^2 of every hub (m^2): all arms are one length
    z_upper: float  # every upper rotor's hub z (m, FRD)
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
    gear_height_m: float  # the ground is at z_ned = gear_height_m (the landed CG is at z = 0)
    gear_half_length_m: float
    gear_half_track_m: float
    rotor_quarter_radius_m: float  # R/4 of the ground-effect formula
    ge_knee_m: float  # below this hub height the ground effect is held at ge_low
    ge_low: float  # min(cap, the formula at z/R = 0.5)
    # The scalars one evaluation reads, in `_evaluate`'s order (one unpacking instead of 21
    # attribute reads per evaluation); derived in __post_init__.
    scalars: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "scalars",
            (
                self.k_t,
                self.k_d,
                self.k_z,
                self.eta_t,
                self.eta_q,
                self.wake_ratio,
                self.motor_k,
                self.motor_r,
                self.motor_b,
                self.rotor_j,
                self.current_limit_a,
                self.z_upper,
                self.z_lower,
                self.z_upper * self.z_upper,
                self.z_lower * self.z_lower,
                self.hub_radius_sq,
                self.k_h,
                -self.k_h,
                *self.half_rho_cda,
                self.mass_kg,
                self.gravity_m_s2,
                self.inertia[0][0],
                self.inertia[1][1],
                self.inertia[2][2],
                self.inertia_inv[0][0],
                self.inertia_inv[1][1],
                self.inertia_inv[2][2],
                self.esc_efficiency,
                self.gear_height_m,
                self.rotor_quarter_radius_m,
                self.ge_knee_m,
                self.ge_low,
            ),
        )

    @staticmethod
    def from_params(p: Params) -> Model:
        lay = rotor_layout(p)
        inertia = p.inertia.matrix()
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
            rx=lay.x_m,
            ry=lay.y_m,
            rz=lay.z_m,
            spin=tuple(float(s) for s in lay.spin),
            rotors=tuple(
                (i, lay.x_m[i], lay.y_m[i], lay.z_m[i], float(lay.spin[i])) for i in range(N_ROTORS)
            ),
            arms=tuple((j, j + N_ARMS, lay.x_m[j], lay.y_m[j]) for j in range(N_ARMS)),
            hub_radius_sq=p.geometry.arm_length_m**2,
            z_upper=lay.z_m[0],
            z_lower=lay.z_m[N_ARMS],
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
            gear_height_m=p.geometry.gear_height_m,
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


def derivative(x: list[float], u: StepInputs, m: Model) -> list[float]:
    """dx/dt at state x with inputs u (see the module docstring for the layout)."""
    return _evaluate(x, u, m, None)


def outputs(x: list[float], u: StepInputs, m: Model) -> Outputs:
    """Forces, moments, thrusts, currents and accelerations at state x with inputs u."""
    sink: list[object] = []
    _evaluate(x, u, m, sink)
    return sink[0]  # type: ignore[return-value]


def _evaluate(x: list[float], u: StepInputs, m: Model, sink: list[object] | None) -> list[float]:
    return _slope(x, u.motor_v, u.mode, u.thrust_scale, u.wind_ned_m_s, u.bus_v, m, sink, False)


def _slope(
    x: list[float],
    volts: tuple[float, ...] | list[float],
    modes: tuple[int, ...],
    scales: tuple[float, ...],
    wind: tuple[float, float, float],
    bus_v: float,
    m: Model,
    sink: list[object] | None,
    healthy: bool,
) -> list[float]:
    """dx/dt (and with `sink`, the Outputs) at x. `healthy` promises that every rotor is
    driven at full thrust (modes all DRIVE, scales all 1): the arm loop then skips the mode and
    scale reads, with the same arithmetic, so the same result to the bit."""
    (_pn, _pe, _pd, vu, vv, vw, qw, qx, qy, qz, p, q, r) = x[0:13]
    w_rot = x[13:25]

    # Rotation R = R_body_to_ned(q); columns are body axes in NED.
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    # (float constants: a float op is faster than a mixed int-float one, with the same result)
    r00 = 1.0 - 2.0 * (yy + zz)
    r01 = 2.0 * (xy - wz)
    r02 = 2.0 * (xz + wy)
    r10 = 2.0 * (xy + wz)
    r11 = 1.0 - 2.0 * (xx + zz)
    r12 = 2.0 * (yz - wx)
    r20 = 2.0 * (xz - wy)
    r21 = 2.0 * (yz + wx)
    r22 = 1.0 - 2.0 * (xx + yy)

    wn, we, wd = wind
    # Air-relative velocity in body axes: v - R^T wind.
    if wn or we or wd:
        au = vu - (r00 * wn + r10 * we + r20 * wd)
        av = vv - (r01 * wn + r11 * we + r21 * wd)
        aw = vw - (r02 * wn + r12 * we + r22 * wd)
    else:
        au, av, aw = vu, vv, vw

    (
        k_t,
        k_d,
        k_z,
        eta_t_l,
        eta_q_l,
        wake_ratio,
        mk,
        mr,
        mb,
        jr,
        ilim,
        zu,
        zl,
        zu2,
        zl2,
        hub_r2,
        k_h,
        neg_k_h,
        c0,
        c1,
        c2,
        mass,
        g,
        i00,
        i11,
        i22,
        j00,
        j11,
        j22,
        eta_esc,
        gear_h,
        r4,
        ge_knee,
        ge_low,
    ) = m.scalars
    nlim = -ilim
    inv_eta = 1.0 / eta_esc
    wdot = [0.0] * N_ROTORS
    # Hub heights above the ground: h = gear_h - z_cg - (R r)_z, (R r)_z = r20 x + r21 y + r22 z.
    g0 = gear_h - x[2]
    g0u = g0 - r22 * zu
    g0l = g0 - r22 * zl

    # One arm (a coaxial pair: upper rotor j, CW, spin +1; lower k = j+6, CCW, spin -1) at a
    # time: both hubs of an arm share x, y and so the axial inflow. The H (in-plane) drag
    # -k_h w_i (v_a + omega x r_i)_xy is linear in w_i, so its force and moment need only the
    # sums of w_i, x_i w_i, y_i w_i per rotor level (all uppers share one z, all lowers another,
    # and every hub is one arm length from the z axis); they are taken here and resolved after
    # the loop.
    fz = mx = my = mz = 0.0
    power_w = 0.0
    su = sl = sxu = sxl = syu = syl = 0.0
    if healthy and sink is None:
        # The loop below for driven, full-thrust rotors, without reading modes and scales
        # (x * 1.0 == x): the reference kernel's hot path. Change both loops or neither.
        for j, k, xj, yj in m.arms:
            wu = w_rot[j]
            wl = w_rot[k]
            hw = aw + p * yj - q * xj
            tilt = r20 * xj + r21 * yj
            geu = _ge_ratio(g0u - tilt, r4, ge_knee, ge_low)
            gel = _ge_ratio(g0l - tilt, r4, ge_knee, ge_low)
            tu = wu * (k_t * wu + k_z * hw)
            qu = k_d * wu * wu
            tl = wl * (k_t * wl + k_z * hw)
            ql = k_d * wl * wl
            ref = wake_ratio * wl
            if wu >= ref:
                tl *= eta_t_l
                ql *= eta_q_l
            else:
                s = (wu / ref) ** 2
                tl *= 1.0 - (1.0 - eta_t_l) * s
                ql *= 1.0 - (1.0 - eta_q_l) * s
            tu = 0.0 if tu < 0.0 else tu * geu
            tl = 0.0 if tl < 0.0 else tl * gel
            vi = volts[j]
            cu = (vi - mk * wu) / mr
            if cu > ilim:
                cu = ilim
            elif cu < nlim:
                cu = nlim
            tau_u = mk * cu - mb * wu
            pw = vi * cu
            power_w += pw * inv_eta if pw > 0.0 else pw * eta_esc
            vi = volts[k]
            cl = (vi - mk * wl) / mr
            if cl > ilim:
                cl = ilim
            elif cl < nlim:
                cl = nlim
            tau_l = mk * cl - mb * wl
            pw = vi * cl
            power_w += pw * inv_eta if pw > 0.0 else pw * eta_esc
            wdot[j] = (tau_u - qu) / jr
            wdot[k] = (tau_l - ql) / jr
            mz += tau_l - tau_u
            t_arm = tu + tl
            fz -= t_arm
            mx -= yj * t_arm
            my += xj * t_arm
            su += wu
            sl += wl
            sxu += xj * wu
            sxl += xj * wl
            syu += yj * wu
            syl += yj * wl
    else:
        keep = sink is not None
        thrusts = [0.0] * N_ROTORS
        torques = [0.0] * N_ROTORS
        currents = [0.0] * N_ROTORS
        for j, k, xj, yj in m.arms:
            wu = w_rot[j]
            wl = w_rot[k]
            hw = aw + p * yj - q * xj  # hub axial air speed, V_in = -hw (climbing: from above)
            # ground effect from each hub's height above the ground
            tilt = r20 * xj + r21 * yj
            geu = _ge_ratio(g0u - tilt, r4, ge_knee, ge_low)
            gel = _ge_ratio(g0l - tilt, r4, ge_knee, ge_low)
            tu = wu * (k_t * wu + k_z * hw)
            qu = k_d * wu * wu
            tl = wl * (k_t * wl + k_z * hw)
            ql = k_d * wl * wl
            # The lower rotor works in the upper's wake, fully unless the upper slows below
            # the ratio.
            ref = wake_ratio * wl
            if wu >= ref:
                tl *= eta_t_l
                ql *= eta_q_l
            else:
                s = (wu / ref) ** 2
                tl *= 1.0 - (1.0 - eta_t_l) * s
                ql *= 1.0 - (1.0 - eta_q_l) * s
            # a damaged propeller (THRUST_LOSS) loses its drag torque with its thrust
            su_j = scales[j]
            sl_k = scales[k]
            tu = 0.0 if tu < 0.0 else tu * geu * su_j
            tl = 0.0 if tl < 0.0 else tl * gel * sl_k
            qu *= su_j
            ql *= sl_k

            # Motors (eq. 25, quasi-static current): J w' = tau - Q with the drive torque tau;
            # its reaction -s tau acts on the body about z.
            if modes[j] == DRIVE:
                vi = volts[j]
                cu = (vi - mk * wu) / mr
                cu = ilim if cu > ilim else (nlim if cu < nlim else cu)
                tau_u = mk * cu - mb * wu
                pw = vi * cu
            else:
                cu, tau_u, pw = _undriven(modes[j], wu, qu, m)
            power_w += pw * inv_eta if pw > 0.0 else pw * eta_esc
            if modes[k] == DRIVE:
                vi = volts[k]
                cl = (vi - mk * wl) / mr
                cl = ilim if cl > ilim else (nlim if cl < nlim else cl)
                tau_l = mk * cl - mb * wl
                pw = vi * cl
            else:
                cl, tau_l, pw = _undriven(modes[k], wl, ql, m)
            power_w += pw * inv_eta if pw > 0.0 else pw * eta_esc
            wdot[j] = (tau_u - qu) / jr
            wdot[k] = (tau_l - ql) / jr
            mz += tau_l - tau_u

            t_arm = tu + tl
            fz -= t_arm
            mx -= yj * t_arm
            my += xj * t_arm
            su += wu
            sl += wl
            sxu += xj * wu
            sxl += xj * wl
            syu += yj * wu
            syl += yj * wl
            if keep:
                thrusts[j], thrusts[k] = tu, tl
                torques[j], torques[k] = qu, ql
                currents[j], currents[k] = cu, cl
    h_r = jr * (su - sl)  # the rotors' angular momentum along z body (CW positive)

    # H drag resolved from the sums: hx_i = -k_h w_i (au + q z_i - r y_i),
    # hy_i = -k_h w_i (av + r x_i - p z_i); moments r_i x (hx_i, hy_i, 0).
    s_w = su + sl
    s_wx = sxu + sxl
    s_wy = syu + syl
    s_wrr = hub_r2 * s_w  # sum of (x_i^2 + y_i^2) w_i
    s_wz = zu * su + zl * sl
    s_wzz = zu2 * su + zl2 * sl  # (zu * zu) * su, as written out before
    s_wxz = zu * sxu + zl * sxl
    s_wyz = zu * syu + zl * syl
    fx = neg_k_h * (au * s_w + q * s_wz - r * s_wy)
    fy = neg_k_h * (av * s_w + r * s_wx - p * s_wz)
    mx += k_h * (av * s_wz + r * s_wxz - p * s_wzz)
    my -= k_h * (au * s_wz + q * s_wzz - r * s_wyz)
    mz -= k_h * (av * s_wx - au * s_wy + r * s_wrr - p * s_wxz - q * s_wyz)

    # Body drag, quadratic per body axis.
    fx -= c0 * abs(au) * au
    fy -= c1 * abs(av) * av
    fz -= c2 * abs(aw) * aw

    # Translational: v' = F/m + R^T g - omega x v.
    du = fx / mass + g * r20 - (q * vw - r * vv)
    dv = fy / mass + g * r21 - (r * vu - p * vw)
    dw = fz / mass + g * r22 - (p * vv - q * vu)

    # Rotational: I omega' = M - omega x (I omega + h_r z).
    if m.inertia_diagonal:  # no products of inertia: the same sums without their zero terms
        lx = i00 * p
        ly = i11 * q
        lz = i22 * r + h_r
        tx = mx - (q * lz - r * ly)
        ty = my - (r * lx - p * lz)
        tz = mz - (p * ly - q * lx)
        dp = j00 * tx
        dq = j11 * ty
        dr = j22 * tz
    else:
        (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = m.inertia
        lx = i00 * p + i01 * q + i02 * r
        ly = i10 * p + i11 * q + i12 * r
        lz = i20 * p + i21 * q + i22 * r + h_r
        tx = mx - (q * lz - r * ly)
        ty = my - (r * lx - p * lz)
        tz = mz - (p * ly - q * lx)
        (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = m.inertia_inv
        dp = j00 * tx + j01 * ty + j02 * tz
        dq = j10 * tx + j11 * ty + j12 * tz
        dr = j20 * tx + j21 * ty + j22 * tz

    bus_current = power_w / bus_v if bus_v > 0.0 else 0.0
    if sink is not None:
        sink.append(
            Outputs(
                thrust_n=tuple(thrusts),
                torque_nm=tuple(torques),
                current_a=tuple(currents),
                bus_current_a=bus_current,
                force_frd_n=(fx, fy, fz),
                moment_frd_nm=(mx, my, mz),
                accel_frd_m_s2=(du, dv, dw),
                specific_force_frd_m_s2=(fx / mass, fy / mass, fz / mass),
                rate_accel_frd_rad_s2=(dp, dq, dr),
            )
        )

    return [
        r00 * vu + r01 * vv + r02 * vw,
        r10 * vu + r11 * vv + r12 * vw,
        r20 * vu + r21 * vv + r22 * vw,
        du,
        dv,
        dw,
        0.5 * (-qx * p - qy * q - qz * r),
        0.5 * (qw * p + qy * r - qz * q),
        0.5 * (qw * q - qx * r + qz * p),
        0.5 * (qw * r + qx * q - qy * p),
        dp,
        dq,
        dr,
        *wdot,
        bus_current
        / 3600.0,  # counted even when unlimited: battery.state_of_charge ignores it then
    ]


def _undriven(mode: int, w: float, torque: float, m: Model) -> tuple[float, float, float]:
    """(current, drive torque, electrical power) of a motor that is not driven by its ESC.

    FREEWHEEL: no current, spins down on friction and drag. STUCK: w' = 0, so the motor
    supplies the drag torque (tau = Q) with the current and power that takes.
    """
    if mode == FREEWHEEL:
        return 0.0, -m.motor_b * w, 0.0
    cur = (torque + m.motor_b * w) / m.motor_k
    return cur, torque, (m.motor_k * w + m.motor_r * cur) * cur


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


def ground_effect(height_m: float, m: Model) -> float:
    """T_IGE / T_OGE of a rotor whose hub is `height_m` above the ground (the model's formula)."""
    return _ge_ratio(height_m, m.rotor_quarter_radius_m, m.ge_knee_m, m.ge_low)


def _ge_ratio(height_m: float, r4: float, knee_m: float, low: float) -> float:
    """Cheeseman and Bennett's 1 / (1 - (R / 4z)^2) at hub height z, held at `low` (its value
    at the knee, the cap or z/R = 0.5) at and below `knee_m`; r4 = R / 4."""
    if height_m <= knee_m:
        return low
    if height_m == math.inf:  # (the out-of-ground-effect trim's hub)
        return 1.0
    h2 = height_m * height_m  # z^2 / (z^2 - (R/4)^2): the ratio with one division (the kernel's)
    return h2 / (h2 - r4 * r4)


def rotor_heights_m(x: list[float], m: Model) -> tuple[float, ...]:
    """Each rotor hub's height above the ground (m, paper order) at state x."""
    qw, qx, qy, qz = x[X_QUAT : X_QUAT + 4]
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    g0 = m.gear_height_m - x[X_POS + 2]
    return tuple(g0 - (r20 * m.rx[i] + r21 * m.ry[i] + r22 * m.rz[i]) for i in range(N_ROTORS))


def gear_drop_m(x: list[float], m: Model) -> float:
    """How far the lowest skid end lies below the level-landed gear plane at state x's attitude
    (m; 0 when level), or NaN while the gear is not touching down: it touches when
    z_cg + drop > 0 and either the CG is below its landed height (z_cg > 0) or the CG is
    moving down (a vehicle tilting as it lifts off does not bounce back on a skid edge)."""
    qw, qx, qy, qz = x[X_QUAT : X_QUAT + 4]
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    drop = (
        abs(r20) * m.gear_half_length_m
        + abs(r21) * m.gear_half_track_m
        - (1.0 - r22) * m.gear_height_m
    )
    z = x[X_POS + 2]
    if z + drop > 0.0 and (
        z > 0.0 or r20 * x[X_VEL] + r21 * x[X_VEL + 1] + r22 * x[X_VEL + 2] > 0.0
    ):
        return drop
    return math.nan


_ALL_DRIVE = (DRIVE,) * N_ROTORS
_FULL_THRUST = (1.0,) * N_ROTORS


def rk4_step(x: list[float], u: StepInputs, m: Model, dt_s: float) -> list[float]:
    """One classic fourth-order Runge-Kutta step of `derivative`, quaternion renormalised."""
    return rk4_step_with(x, u.motor_v, u.mode, u.thrust_scale, u.wind_ned_m_s, u.bus_v, m, dt_s)


def rk4_step_with(
    x: list[float],
    volts: tuple[float, ...] | list[float],
    modes: tuple[int, ...],
    scales: tuple[float, ...],
    wind: tuple[float, float, float],
    bus_v: float,
    m: Model,
    dt_s: float,
) -> list[float]:
    """`rk4_step` with the inputs as arguments (no StepInputs built: the reference plant's
    tick calls this)."""
    h = 0.5 * dt_s
    healthy = modes == _ALL_DRIVE and scales == _FULL_THRUST
    k1 = _slope(x, volts, modes, scales, wind, bus_v, m, None, healthy)
    # (strict=False: all are 26 long, and a strict zip costs 0.4 us a stage here)
    x2 = [a + h * b for a, b in zip(x, k1, strict=False)]
    k2 = _slope(x2, volts, modes, scales, wind, bus_v, m, None, healthy)
    x3 = [a + h * b for a, b in zip(x, k2, strict=False)]
    k3 = _slope(x3, volts, modes, scales, wind, bus_v, m, None, healthy)
    x4 = [a + dt_s * b for a, b in zip(x, k3, strict=False)]
    k4 = _slope(x4, volts, modes, scales, wind, bus_v, m, None, healthy)
    s = dt_s / 6.0
    out = [
        a + s * (b1 + 2.0 * (b2 + b3) + b4)
        for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=False)
    ]
    qw, qx, qy, qz = out[6:10]
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    out[6] = qw / n
    out[7] = qx / n
    out[8] = qy / n
    out[9] = qz / n
    return out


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
