"""The plant's array layouts, declared once: the state vector, the kernel's work array, its
outputs, the sample, the constants and the log tap's header.

Each layout is a table of fields (name, size, unit, frame, what it is); the index constants
below (`X_*`, `W_*`, `O_*`, `S_*`, `C_*`, `T_*`) are assigned from the tables in one place
each, in table order. They stay plain module-level ints so that numba freezes them into the
compiled functions as constants (a global read at compile time, no lookup at run time).

Frames: NED world (x north, y east, z down), FRD body (x forward, y right, z down); the
quaternion is w first, body to NED (`sitl.rotations`). Rotor order is the paper's: 1..6 the
upper (CW, spin +1) rotors of arms 1..6, 7..12 the lower (CCW) ones, array index = number - 1.

Python code outside `sitl.physics` reads the state through `Plant` (its properties, `state()`,
`x`, `x_view`); these constants are for the plant's own modules and for the recorder's tap.
"""

from __future__ import annotations

from dataclasses import dataclass

from sitl.physics.airframe import N_ARMS, N_ROTORS


@dataclass(frozen=True, slots=True)
class Field:
    """One named run of float64 slots in a layout."""

    name: str
    size: int
    unit: str
    frame: str  # "NED", "FRD", "-" (a scalar or per rotor)
    doc: str


@dataclass(frozen=True, slots=True)
class Layout:
    """A table of fields laid end to end from offset 0."""

    name: str
    fields: tuple[Field, ...]

    @property
    def starts(self) -> tuple[int, ...]:
        """Each field's first index, in table order."""
        out, at = [], 0
        for f in self.fields:
            out.append(at)
            at += f.size
        return tuple(out)

    @property
    def size(self) -> int:
        """Slots in all (where the next field would start)."""
        return sum(f.size for f in self.fields)

    def slice(self, name: str) -> slice:
        """The slice of the field called `name`."""
        at = 0
        for f in self.fields:
            if f.name == name:
                return slice(at, at + f.size)
            at += f.size
        raise KeyError(f"{self.name} layout has no field {name!r}")

    def table(self) -> str:
        """The layout as a Markdown table (docs/plant.md quotes these)."""
        rows = ["| slice | name | unit | frame | what |", "|---|---|---|---|---|"]
        for f, at in zip(self.fields, self.starts, strict=True):
            rows.append(f"| {at}:{at + f.size} | {f.name} | {f.unit} | {f.frame} | {f.doc} |")
        return "\n".join(rows)


# --- the state vector x: what RK4 integrates -------------------------------------------------
STATE = Layout(
    "state",
    (
        Field("pos_ned_m", 3, "m", "NED", "CG position from home (z = 0: landed on the gear)"),
        Field("vel_frd_m_s", 3, "m/s", "FRD", "CG velocity in body axes"),
        Field("q_body_to_ned", 4, "-", "-", "attitude quaternion, w first, body to NED"),
        Field("rates_frd_rad_s", 3, "rad/s", "FRD", "body rates p, q, r"),
        Field("motor_speed_rad_s", N_ROTORS, "rad/s", "-", "rotor speeds, >= 0 (paper order)"),
        Field("charge_used_ah", 1, "Ah", "-", "charge drawn from the battery"),
    ),
)
X_POS, X_VEL, X_QUAT, X_RATES, X_MOTOR, X_CHARGE = STATE.starts
N_STATE = STATE.size

# --- outputs of one evaluation of the dynamics (not integrated) -------------------------------
OUTPUT = Layout(
    "output",
    (
        Field("thrust_n", N_ROTORS, "N", "-", "rotor thrusts (along -z body)"),
        Field("torque_nm", N_ROTORS, "N m", "-", "rotor drag torques"),
        Field("current_a", N_ROTORS, "A", "-", "motor currents"),
        Field("bus_current_a", 1, "A", "-", "battery current"),
        Field("force_frd_n", 3, "N", "FRD", "body force but gravity"),
        Field("moment_frd_nm", 3, "N m", "FRD", "body moment about the CG"),
        Field("accel_frd_m_s2", 3, "m/s^2", "FRD", "dv/dt of the body-axis velocity"),
        Field("specific_force_frd_m_s2", 3, "m/s^2", "FRD", "force / mass (accelerometer)"),
        Field("rate_accel_frd_rad_s2", 3, "rad/s^2", "FRD", "dp/dt, dq/dt, dr/dt"),
    ),
)
O_THRUST, O_TORQUE, O_CURRENT, O_BUS_A, O_FORCE, O_MOMENT, O_ACCEL, O_SF, O_RATE_ACC = OUTPUT.starts
N_OUT = OUTPUT.size

# --- the sample: PlantState's float fields, in its field order --------------------------------
SAMPLE = Layout(
    "sample",
    (
        Field("pos_ned_m", 3, "m", "NED", "CG position"),
        Field("vel_ned_m_s", 3, "m/s", "NED", "CG velocity"),
        Field("vel_frd_m_s", 3, "m/s", "FRD", "CG velocity in body axes"),
        Field("q_body_to_ned", 4, "-", "-", "attitude, w first"),
        Field("euler_rad", 3, "rad", "-", "ZYX roll, pitch, yaw"),
        Field("rates_frd_rad_s", 3, "rad/s", "FRD", "body rates"),
        Field("accel_ned_m_s2", 3, "m/s^2", "NED", "kinematic acceleration of the CG"),
        Field("specific_force_frd_m_s2", 3, "m/s^2", "FRD", "what an accelerometer reads"),
        Field("motor_speed_rad_s", N_ROTORS, "rad/s", "-", "rotor speeds"),
        Field("motor_current_a", N_ROTORS, "A", "-", "motor currents"),
        Field("motor_voltage_v", N_ROTORS, "V", "-", "ESC output voltages"),
        Field("rotor_thrust_n", N_ROTORS, "N", "-", "rotor thrusts"),
        Field("battery_v", 1, "V", "-", "terminal voltage held over the last tick"),
        Field("battery_a", 1, "A", "-", "current of the last tick"),
        Field("battery_soc", 1, "-", "-", "state of charge 0..1"),
        Field("charge_used_ah", 1, "Ah", "-", "charge drawn"),
    ),
)
(
    S_POS,
    S_VEL_NED,
    S_VEL_FRD,
    S_QUAT,
    S_EULER,
    S_RATES,
    S_ACCEL,
    S_SF,
    S_SPEED,
    S_CURRENT,
    S_VOLTS,
    S_THRUST,
    S_BUS_V,
    S_BUS_A,
    S_SOC,
    S_CHARGE,
) = SAMPLE.starts
S_SIZE = SAMPLE.size

# --- the work array: everything one plant's tick reads or writes ------------------------------
# The persistent state comes first (up to W_V_DOWN: `Plant.state_words` hashes it), then the
# scratch rows of RK4, the outputs, the digest, the sample and the helpers' state. The order is
# part of the logs' full digests: append, do not reorder.
WORK = Layout(
    "work",
    (
        Field("x", N_STATE, "-", "-", "the state vector (STATE layout)"),
        Field("esc_integ", N_ROTORS, "rad", "-", "ESC speed-error integrators"),
        Field("esc_last_w", N_ROTORS, "rad/s", "-", "ESC's last measured speeds"),
        Field("volts", N_ROTORS, "V", "-", "ESC output voltages of the last tick"),
        Field("mode", N_ROTORS, "-", "-", "DRIVE / FREEWHEEL / STUCK, as floats"),
        Field("thrust_scale", N_ROTORS, "-", "-", "thrust and drag scale (1 = healthy)"),
        Field("stuck_w", N_ROTORS, "rad/s", "-", "speed a STUCK rotor holds"),
        Field("wind", 3, "m/s", "NED", "the air's velocity"),
        Field("bus_v", 1, "V", "-", "battery terminal voltage held over the last tick"),
        Field("bus_a", 1, "A", "-", "battery current of the last tick"),
        Field("landed", 1, "-", "-", "1.0 while held by the ground"),
        Field("v_down", 1, "m/s", "-", "vertical speed at the last touchdown, down positive"),
        Field("k1", N_STATE, "-", "-", "RK4 slope 1 (scratch)"),
        Field("k2", N_STATE, "-", "-", "RK4 slope 2 (scratch)"),
        Field("k3", N_STATE, "-", "-", "RK4 slope 3 (scratch)"),
        Field("k4", N_STATE, "-", "-", "RK4 slope 4 (scratch)"),
        Field("stage", N_STATE, "-", "-", "RK4 stage state (scratch)"),
        Field("new", N_STATE, "-", "-", "RK4's new state (scratch)"),
        Field("out", N_OUT, "-", "-", "outputs of the last evaluation kept (OUTPUT layout)"),
        Field("digest", 1, "-", "-", "running digest: a uint64 bit pattern in a float64 slot"),
        Field("tick", 1, "-", "-", "the plant's tick after the last step, as a float"),
        Field("sample", S_SIZE, "-", "-", "the last sample (SAMPLE layout)"),
        Field("cutoff", 1, "-", "-", "1.0 once the pack has disconnected (latched)"),
        Field("under", 1, "-", "-", "consecutive ticks under the cutoff voltage"),
        Field("cutoff_at_v", 1, "V", "-", "terminal voltage of the tick it disconnected at"),
        Field("mode_req", N_ROTORS, "-", "-", "modes asked for (mode: FREEWHEEL once cut off)"),
        Field("cmd_scale", N_ROTORS, "-", "-", "ESC speed command factor (1 = healthy)"),
        Field("tipped", 1, "-", "-", "1.0 if the last touchdown tipped it over"),
        Field("roll", 1, "rad", "-", "roll at the last touchdown"),
        Field("pitch", 1, "rad", "-", "pitch at the last touchdown"),
        Field("side", 1, "m/s", "-", "speed across the skids at the last touchdown"),
        Field("sens_at", 1, "-", "-", "where the sensors' arrays start (SensorBank.place)"),
        Field("sens_width", 1, "-", "-", "normals in each of the sensors' random block rows"),
        Field("sens_left", 1, "ticks", "-", "ticks the sensors' blocks cover before a refill"),
    ),
)
(
    W_X,
    W_INTEG,
    W_LAST_W,
    W_VOLTS,
    W_MODE,
    W_SCALE,
    W_STUCK,
    W_WIND,
    W_BUS_V,
    W_BUS_A,
    W_LANDED,
    W_V_DOWN,
    W_K1,
    W_K2,
    W_K3,
    W_K4,
    W_STAGE,
    W_NEW,
    W_OUT,
    W_DIGEST,
    W_TICK,
    W_SAMPLE,
    W_CUTOFF,
    W_UNDER,
    W_CUTOFF_AT_V,
    W_MODE_REQ,
    W_CMD_SCALE,
    W_TIPPED,
    W_ROLL,
    W_PITCH,
    W_SIDE,
    W_SENS_AT,
    W_SENS_WIDTH,
    W_SENS_LEFT,
) = WORK.starts
W_SIZE = WORK.size  # the constants (CONST layout) follow in the same array

# --- the constants: the model, the ESC gains and the battery (the tail of the work array) -----
CONST = Layout(
    "const",
    (
        Field("mass", 1, "kg", "-", "vehicle mass"),
        Field("g", 1, "m/s^2", "-", "gravity"),
        Field("half_rho_cda", 3, "kg/m", "FRD", "1/2 rho CdA per body axis"),
        Field("inertia", 9, "kg m^2", "FRD", "inertia about the CG, row-major"),
        Field("inertia_inv", 9, "1/(kg m^2)", "FRD", "its inverse, row-major"),
        Field("diagonal", 1, "-", "-", "1.0 if the inertia is diagonal"),
        Field("k_t", 1, "N s^2", "-", "thrust coefficient"),
        Field("k_d", 1, "N m s^2", "-", "drag torque coefficient"),
        Field("eta_t", 1, "-", "-", "lower rotor thrust factor in the wake"),
        Field("eta_q", 1, "-", "-", "lower rotor torque factor in the wake"),
        Field("wake", 1, "-", "-", "upper/lower speed ratio of a full wake"),
        Field("k_h", 1, "N s^2/m", "-", "in-plane (H) drag coefficient"),
        Field("k_z", 1, "N s^2/m", "-", "axial inflow coefficient"),
        Field("motor_k", 1, "N m/A", "-", "torque (= back-EMF) constant"),
        Field("motor_r", 1, "ohm", "-", "winding resistance"),
        Field("motor_b", 1, "N m s", "-", "viscous friction"),
        Field("rotor_j", 1, "kg m^2", "-", "rotor and motor inertia"),
        Field("i_lim", 1, "A", "-", "motor current limit"),
        Field("z_upper", 1, "m", "FRD", "upper hubs' z"),
        Field("z_lower", 1, "m", "FRD", "lower hubs' z"),
        Field("hub_r2", 1, "m^2", "FRD", "R^2 - |d_xy|^2: arm length R, CG offset d"),
        Field("arms", 2 * N_ARMS, "m", "FRD", "per arm: hub x, y from the CG"),
        Field("cg", 2, "m", "FRD", "the CG's x, y offset d from the geometric centre"),
        Field("esc_eff", 1, "-", "-", "ESC efficiency"),
        Field("gear_h", 1, "m", "-", "gear height: the ground is at z_ned = gear_h"),
        Field("gear_a", 1, "m", "-", "half the skid length"),
        Field("gear_b", 1, "m", "-", "half the skid track"),
        Field("r4", 1, "m", "-", "ground effect: R/4"),
        Field("ge_knee", 1, "m", "-", "ground effect: knee height"),
        Field("ge_low", 1, "-", "-", "ground effect: value below the knee"),
        Field("tip_bank", 1, "rad", "-", "tip-over limit: bank"),
        Field("tip_pitch", 1, "rad", "-", "tip-over limit: pitch"),
        Field("tip_side", 1, "m/s", "-", "tip-over limit: speed across the skids"),
        Field("kp", 1, "V s/rad", "-", "ESC proportional gain"),
        Field("ki", 1, "V/rad", "-", "ESC integral gain"),
        Field("kd_dt", 1, "V s/rad", "-", "ESC derivative gain / dt"),
        Field("dt", 1, "s", "-", "physics tick"),
        Field("cells", 1, "-", "-", "battery cells in series"),
        Field("capacity", 1, "Ah", "-", "battery capacity"),
        Field("r_int", 1, "ohm", "-", "pack internal resistance"),
        Field("soc0", 1, "-", "-", "initial state of charge"),
        Field("unlimited", 1, "-", "-", "1.0: the charge drawn never lowers the SoC"),
        Field("cutoff_v", 1, "V", "-", "cutoff voltage"),
        Field("cutoff_ticks", 1, "-", "-", "ticks under cutoff_v that disconnect the pack"),
        Field("n_ocv", 1, "-", "-", "rows of the OCV table (SoCs, then cell volts, follow)"),
    ),
)
(
    C_MASS,
    C_G,
    C_CDA,
    C_I,
    C_IINV,
    C_DIAG,
    C_KT,
    C_KD,
    C_ETA_T,
    C_ETA_Q,
    C_WAKE,
    C_KH,
    C_KZ,
    C_MK,
    C_MR,
    C_MB,
    C_JR,
    C_ILIM,
    C_ZU,
    C_ZL,
    C_R2,
    C_ARMS,
    C_CG,
    C_ESC_EFF,
    C_GEAR_H,
    C_GEAR_A,
    C_GEAR_B,
    C_R4,
    C_GE_KNEE,
    C_GE_LOW,
    C_TIP_BANK,
    C_TIP_PITCH,
    C_TIP_SIDE,
    C_KP,
    C_KI,
    C_KD_DT,
    C_DT,
    C_CELLS,
    C_CAP,
    C_RINT,
    C_SOC0,
    C_UNLIMITED,
    C_CUTOFF_V,
    C_CUTOFF_TICKS,
    C_N_OCV,
) = CONST.starts
C_OCV = CONST.size  # the OCV table: n_ocv SoCs, then n_ocv cell voltages (V)

# --- the log tap's header (a recorder-owned array the compiled tick loop writes rows into) ----
# After the header, T_CAP rows of T_WIDTH floats: the SAMPLE floats, src[:T_NSRC] (the compiled
# autopilot's state array), the time (us), src[T_MODE], src[T_MODE + 1] (the vehicle's mode
# and arming), the landed flag and the running digest (its uint64 bit pattern). The reader
# empties the tap by setting T_COUNT back to 0.
TAP = Layout(
    "tap",
    (
        Field("count", 1, "-", "-", "rows written"),
        Field("cap", 1, "-", "-", "rows the tap holds"),
        Field("period", 1, "ticks", "-", "ticks between rows"),
        Field("width", 1, "-", "-", "floats a row"),
        Field("n_src", 1, "-", "-", "floats of src a row copies"),
        Field("mode_at", 1, "-", "-", "where src holds the mode (arming follows it)"),
        Field("dt_us", 1, "us", "-", "the tick's length"),
        Field("last_mode", 1, "-", "-", "the mode of the last row written"),
        Field("mode_row", 1, "-", "-", "first row whose mode differs from the one before (-1)"),
        Field("reserved", 1, "-", "-", "unused"),
    ),
)
T_COUNT, T_CAP, T_PERIOD, T_WIDTH, T_NSRC, T_MODE, T_DT_US, T_LAST_MODE, T_MODE_ROW, _T_SPARE = (
    TAP.starts
)
T_ROWS = TAP.size  # where the first row starts

# --- rotor modes (a plant input per rotor) and the tick's event flags -------------------------
DRIVE = 0  # its ESC drives it
FREEWHEEL = 1  # no drive: spins down on its own drag and friction
STUCK = 2  # held at its speed, the motor supplying what torque that takes
LIFTOFF = 1  # event flags a tick returns
TOUCHDOWN = 2
TAP_FULL = 4  # tick_n_tap: the tap is full (the reader must empty it)
CUTOFF = 8  # the battery disconnected
REFILL = 16  # the sensors' random blocks are used up: the caller refills them (not an event)
EVENTS = LIFTOFF | TOUCHDOWN | CUTOFF
DONE_SHIFT = 5  # tick_n returns ticks_done << DONE_SHIFT | flags
