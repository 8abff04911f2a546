"""ArduCopter's motor outputs to the paper's rotors, and PWM to ESC speed commands.

Numbering (../shared/reference/ardupilot.md): ArduCopter's dodeca-hexa frame (FRAME_CLASS 12)
numbers its motors in pairs around the frame, the paper numbers its upper (CW) rotors 1-6 and
its lower (CCW) rotors 7-12 on arms 1-6 (30 deg + 60 deg (j - 1), clockwise from the nose).
Matched by arm and spin, the paper's rotors 1..12 are ArduCopter's motors (SERVO1..12, their
default SERVOn_FUNCTION) 2, 3, 6, 7, 10, 11, 1, 4, 5, 8, 9, 12.

PWM to speed (`PwmCurve`): ArduCopter turns a thrust demand t (0..1 of full thrust) into an
actuator value a = spin_min + (spin_max - spin_min) r, where r solves its thrust model
t = (1 - e) r + e r^2 (e = MOT_THST_EXPO), and the PWM = pwm_min + (pwm_max - pwm_min) a
(AP_MotorsMulticopter's thrust linearisation, without battery scaling: MOT_BAT_VOLT_MAX 0).
Our ESCs close a speed loop, and a rotor's thrust goes with its speed squared, so the curve that
makes ArduCopter's model true is its inverse: r from the PWM, t from r, and the speed command
w = w_max sqrt(t). With e = 1 (the shipped MOT_THST_EXPO) that is w = w_max r: a speed command
linear in PWM between the spin_min and spin_max points. At and below spin_min the rotor is
commanded to stop (t = 0 there in ArduCopter's model too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from sitl.errors import SitlError

#: the ArduCopter motor (1-based SERVO channel) of each paper rotor 1..12
AP_MOTOR_OF_ROTOR = (2, 3, 6, 7, 10, 11, 1, 4, 5, 8, 9, 12)


@dataclass(frozen=True, slots=True)
class PwmCurve:
    """ArduCopter's MOT_* output range and thrust model (module docstring)."""

    pwm_min_us: float = 1000.0
    pwm_max_us: float = 2000.0
    spin_min: float = 0.15
    spin_max: float = 0.95
    thst_expo: float = 1.0

    def __post_init__(self) -> None:
        if not (0.0 < self.pwm_max_us - self.pwm_min_us <= 2000.0 and self.pwm_min_us >= 0.0):
            raise SitlError(
                f"MOT_PWM_MIN {self.pwm_min_us} / MOT_PWM_MAX {self.pwm_max_us}: expected "
                "0 <= min < max (the ESC's PWM range, us)"
            )
        if not 0.0 <= self.spin_min < self.spin_max <= 1.0:
            raise SitlError(
                f"MOT_SPIN_MIN {self.spin_min} / MOT_SPIN_MAX {self.spin_max}: expected "
                "0 <= min < max <= 1"
            )
        if not -1.0 <= self.thst_expo <= 1.0:
            raise SitlError(f"MOT_THST_EXPO {self.thst_expo}: expected -1..1")

    def thrust_fraction(self, pwm_us: float) -> float:
        """ArduCopter's thrust demand (0..1) that gave this PWM."""
        span = self.pwm_max_us - self.pwm_min_us
        a = (pwm_us - self.pwm_min_us) / span
        r = (a - self.spin_min) / (self.spin_max - self.spin_min)
        if not r > 0.0:  # at or below spin_min (and a NaN): no thrust
            return 0.0
        r = min(r, 1.0)
        e = self.thst_expo
        return (1.0 - e) * r + e * r * r

    def speed_rad_s(self, pwm_us: float, max_speed_rad_s: float) -> float:
        """The ESC speed command (rad/s) for a PWM (us): thrust goes with speed squared."""
        return max_speed_rad_s * math.sqrt(self.thrust_fraction(pwm_us))

    def commands(self, pwm_us: tuple[int, ...], max_speed_rad_s: float) -> list[float]:
        """The 12 speed commands (rad/s, paper order) of a servo frame's channels."""
        return [self.speed_rad_s(pwm_us[m - 1], max_speed_rad_s) for m in AP_MOTOR_OF_ROTOR]

    def table(self, max_speed_rad_s: float) -> list[float]:
        """`speed_rad_s` of every PWM a frame can carry (0..65535 us, whole numbers), for a
        per-frame lookup instead of the curve's arithmetic."""
        top = self.speed_rad_s(self.pwm_max_us + 1.0, max_speed_rad_s)
        hi = int(self.pwm_max_us) + 1
        return [self.speed_rad_s(float(p), max_speed_rad_s) for p in range(hi)] + [top] * (
            65536 - hi
        )

    @classmethod
    def from_parm(cls, files: list[Path]) -> PwmCurve:
        """The curve of the MOT_* values in ArduPilot parameter files (NAME VALUE lines, `#`
        comments; later files win), defaults for those not set."""
        keys = {
            "MOT_PWM_MIN": "pwm_min_us",
            "MOT_PWM_MAX": "pwm_max_us",
            "MOT_SPIN_MIN": "spin_min",
            "MOT_SPIN_MAX": "spin_max",
            "MOT_THST_EXPO": "thst_expo",
        }
        values: dict[str, float] = {}
        for f in files:
            for name, value in read_parm(f).items():
                if name in keys:
                    values[keys[name]] = value
        return cls(**values)


def read_parm(path: Path) -> dict[str, float]:
    """NAME -> value of an ArduPilot .parm file (`NAME VALUE` or `NAME,VALUE` lines; `#`
    starts a comment). A line that is neither is a SitlError naming the file and line."""
    out: dict[str, float] = {}
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise SitlError(f"{path}: {exc.strerror or exc}") from None
    for number, line in enumerate(text.splitlines(), 1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        parts = body.replace(",", " ").split()
        try:
            if len(parts) != 2:
                raise ValueError
            value = float(parts[1])
        except ValueError:
            raise SitlError(f"{path}:{number}: {line.strip()!r}: expected NAME VALUE") from None
        out[parts[0]] = value
    return out
