"""Our plant as ArduCopter's physics, in lockstep over ArduPilot SITL's JSON interface.

`JsonBackend` listens on UDP 127.0.0.1:9002 + 10 N (N the instance, as ArduPilot's `-I N`
moves its own port). Each servo frame (`protocol.parse_servo`) is answered with exactly one JSON
reply, to the frame's source:

- a new frame (frame_count one more than the last) sets the 12 speed commands from its PWM
  (`motors.PwmCurve`, in the paper's rotor order), steps the vehicle's plant by the frame's
  period (`frame_rate` must be a whole number of our physics ticks: 1000 Hz physics takes 1000,
  500, 250, ... Hz frames. ArduPilot boots at 1200 Hz and moves to its SIM_RATE_HZ by 1 Hz a
  frame; those frames step the nearest whole number of ticks, but a rate that stays
  `RATE_SETTLE_FRAMES` frames and is not a divisor is refused, `RateError`) and answers with the
  state after the step;
- the same frame_count again (ArduPilot resends a frame whose reply went missing) is answered
  with the same reply, without stepping;
- a frame_count lower than the last (ArduPilot restarted) resets the vehicle to home;
- a frame_count that skips n frames counts n lost frames and steps once;
- a datagram that is not a servo frame is counted (and its first few reasons logged) and
  answered with nothing, never fatal.

Our own autopilot does not run: the vehicle steps with ArduCopter's commands
(`Vehicle.advance_commanded`), with our wind, turbulence and plant-side rotor failures (a
schedule, `FailAt`, or the vehicle's SIM_* parameters) as with our autopilot. ArduCopter sees
its own simulated battery (this build's JSON has no battery field), not our 24S pack's sag.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sitl.app.ardupilot import protocol
from sitl.app.ardupilot.motors import AP_MOTOR_OF_ROTOR, PwmCurve
from sitl.errors import SitlError
from sitl.inputs import SetParam
from sitl.params import Params
from sitl.physics.plant import FailureKind, RotorFailure
from sitl.vehicle.facade import Vehicle

log = logging.getLogger(__name__)

JSON_PORT = 9002  # ArduPilot's JSON physics port (+ 10 per instance)
BACKEND = "ardupilot-json"  # the log metadata's "backend" of such a run
SERVO_TOPIC = "/ardupilot/servo"  # every datagram from ArduPilot, as it came (log channel)
REPLY_TOPIC = "/ardupilot/reply"  # every reply, as it went out
BAD_LOGGED = 5  # bad datagrams whose reason is logged (all are counted)
RATE_SETTLE_FRAMES = 100  # frames at one rate after which it must be a whole number of ticks


class RateError(SitlError):
    """ArduPilot's frame rate is not a whole number of physics ticks."""


@dataclass(frozen=True, slots=True)
class FailAt:
    """Rotors (paper numbers 1..12) stopped at a simulated time (`--fail T:R,R,...`)."""

    time_s: float
    rotors: tuple[int, ...]

    @classmethod
    def parse(cls, text: str) -> FailAt:
        """`T:R[,R...]`: at T simulated seconds, rotors R stop."""
        t_s, sep, rest = text.partition(":")
        try:
            time_s = float(t_s)
            rotors = tuple(int(r) for r in rest.split(","))
        except ValueError:
            time_s, rotors = math.nan, ()
        if not (sep and math.isfinite(time_s) and time_s >= 0.0 and rotors) or not all(
            1 <= r <= 12 for r in rotors
        ):
            raise SitlError(
                f"--fail {text!r}: expected T:R[,R...], T seconds >= 0, rotors 1..12 (paper order)"
            )
        return cls(time_s, rotors)


@dataclass
class Counts:
    """What the backend has seen and sent."""

    frames: int = 0  # servo frames taken (new, resent or after a reset)
    replies: int = 0
    stepped: int = 0  # frames that stepped the plant
    resent: int = 0  # frames answered again without stepping
    lost: int = 0  # frame counts skipped
    resets: int = 0  # restarts of ArduPilot (frame_count went back)
    bad: int = 0  # datagrams that were not servo frames
    bad_reasons: list[str] = field(default_factory=list)


class JsonBackend:
    """The vehicle's plant served to ArduCopter (module docstring)."""

    def __init__(
        self,
        params: Params,
        instance: int = 0,
        seed: int = 0,
        curve: PwmCurve | None = None,
        failures: tuple[FailAt, ...] = (),
        sim_params: tuple[tuple[str, float], ...] = (),
        host: str = "127.0.0.1",
        listen: bool = True,
        recorder: Any = None,
        argv: tuple[str, ...] = (),
        on_stride: tuple[int, Callable[[Vehicle], None]] | None = None,
    ) -> None:
        if not 0 <= instance <= 99:
            raise SitlError(f"--instance {instance}: expected 0..99")
        self.params = params
        self.seed = seed
        self.curve = curve or PwmCurve()
        self.failures = tuple(sorted(failures, key=lambda f: f.time_s))
        self.sim_params = sim_params
        self.counts = Counts()
        self._max_speed = params.rotor.max_speed_rad_s
        self._speed_of_pwm = self.curve.table(self._max_speed)  # rad/s by whole PWM us
        self._physics_hz = params.rates.physics_hz
        self._rate_hz = 0
        self._ticks = 0
        self._last_count: int | None = None
        self._last_reply = b""
        self._stopped = False
        self._rate_frames = 0
        self.vehicle = self._new_vehicle()
        #: (stride, fn): fn(vehicle) after each tick that is a multiple of stride (a recorder's
        #: on_tick, rerun's digest check); the frames' steps stop there
        self._every = on_stride
        self.recorder = recorder
        if recorder is not None:
            recorder.extra_metadata = {"backend": BACKEND, "ardupilot": json.dumps(self.spec())}
            recorder.on_start(self.vehicle, list(argv), seed)
            self._every = (recorder.tick_stride, recorder.on_tick)
        self.addr: tuple[str, int] = ("", 0)
        if not listen:
            return
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, JSON_PORT + 10 * instance))
        except OSError as exc:
            self.sock.close()
            raise SitlError(
                f"JSON port udp:{host}:{JSON_PORT + 10 * instance}: {exc.strerror or exc}"
            ) from None
        self.addr = self.sock.getsockname()

    def spec(self) -> dict[str, Any]:
        """What a re-simulation needs besides the parameters and the seed (the log keeps it)."""
        return {
            "curve": dataclasses.asdict(self.curve),
            "failures": [[f.time_s, list(f.rotors)] for f in self.failures],
            "sim_params": [list(kv) for kv in self.sim_params],
        }

    def _new_vehicle(self) -> Vehicle:
        v = Vehicle(self.params, seed=self.seed)
        for name, value in self.sim_params:
            v.handle(SetParam(name, value))
        self._next_fail = 0
        return v

    @property
    def time_s(self) -> float:
        """Simulated time (s)."""
        return self.vehicle.plant.time_us / 1e6

    def handle(self, data: bytes) -> bytes | None:
        """The reply to one datagram, or None for one that is not a servo frame (counted, the
        first reasons logged). RateError when ArduPilot settles on a frame rate that is not a
        whole number of physics ticks."""
        rec = self.recorder
        if rec is None:
            return self._handle(data)
        rec.on_datagram(self.vehicle.plant.time_us, SERVO_TOPIC, data, "ardupilot-servo")
        out = self._handle(data)
        rec = self.recorder  # (None after a restart: that log has ended)
        if out is not None and rec is not None:
            rec.on_datagram(self.vehicle.plant.time_us, REPLY_TOPIC, out, "json")
        return out

    def _handle(self, data: bytes) -> bytes | None:
        c = self.counts
        rec = self.recorder
        try:
            frame = protocol.parse_servo(data)
        except protocol.BadDatagram as exc:
            c.bad += 1
            if len(c.bad_reasons) < BAD_LOGGED:
                c.bad_reasons.append(str(exc))
                log.warning("dodeca-sitl: bad datagram from ArduPilot ignored: %s", exc)
            return None
        self._take_rate(frame.frame_rate_hz)
        c.frames += 1
        last = self._last_count
        if last is not None:
            if frame.frame_count == last:
                c.resent += 1
                return self._last_reply
            if frame.frame_count < last:
                c.resets += 1
                log.info(
                    "dodeca-sitl: ArduPilot restarted (frame %d after %d): back to home",
                    frame.frame_count,
                    last,
                )
                if rec is not None:  # the log is of one run: it ends here
                    rec.on_close()
                    self.recorder = rec = None
                self.vehicle = self._new_vehicle()
            elif frame.frame_count > last + 1:
                c.lost += frame.frame_count - last - 1
        self._last_count = frame.frame_count
        self._fail_due()
        v = self.vehicle
        table, pwm = self._speed_of_pwm, frame.pwm_us
        cmd = [table[pwm[m - 1]] for m in AP_MOTOR_OF_ROTOR]
        every = self._every
        if every is None:
            v.advance_commanded(cmd, self._ticks)
        else:  # in pieces that end at the stride's multiples, where its function runs
            stride, fn = every
            left = self._ticks
            while left:
                k = min(left, stride - v.plant.tick % stride)
                v.advance_commanded(cmd, k)
                left -= k
                if v.plant.tick % stride == 0:
                    fn(v)
        c.stepped += 1
        self._last_reply = self._reply()
        return self._last_reply

    def _take_rate(self, rate_hz: int) -> None:
        """A frame's rate: its period in whole physics ticks (the nearest, at least one). While
        ArduPilot moves its rate (from 1200 Hz at boot to SIM_RATE_HZ, 1 Hz a frame) any rate
        is stepped so; one that stays for RATE_SETTLE_FRAMES frames must be a whole number of
        ticks, or RateError."""
        if rate_hz != self._rate_hz:
            self._rate_hz = rate_hz
            self._rate_frames = 0
            self._ticks = max(1, round(self._physics_hz / rate_hz))
            return
        self._rate_frames += 1
        if self._rate_frames == RATE_SETTLE_FRAMES and self._physics_hz % rate_hz:
            divisors = [d for d in (1000, 500, 400, 250, 200) if self._physics_hz % d == 0]
            raise RateError(
                f"ArduPilot's frame rate {rate_hz} Hz is not a whole number of our "
                f"{self._physics_hz} Hz physics ticks: set SIM_RATE_HZ on the ArduCopter side to "
                f"{' or '.join(map(str, divisors))} (params/ardupilot/dodeca_pav.parm sets 1000)"
            )

    def _fail_due(self) -> None:
        fails = self.failures
        while self._next_fail < len(fails) and fails[self._next_fail].time_s <= self.time_s:
            f = fails[self._next_fail]
            self._next_fail += 1
            v = self.vehicle
            now = list(v.plant.failures)
            for r in f.rotors:
                now[r - 1] = RotorFailure(FailureKind.STOPPED)
            v.set_failures(now)
            log.info("dodeca-sitl: %.3f s: rotors %s stopped", self.time_s, f.rotors)

    def _reply(self) -> bytes:
        s = self.vehicle.plant.state()
        roll, pitch, _ = s.euler_rad
        tilt = math.cos(roll) * math.cos(pitch)
        # the CG above the ground (the sensor's place; the plant's ground plane, CG offset included)
        height = self.vehicle.plant.model.gear_height_m - s.pos_ned_m[2]
        rng = height / tilt if tilt > 0.1 else math.inf
        return protocol.reply(
            s.time_us / 1e6,
            s.rates_frd_rad_s,
            s.specific_force_frd_m_s2,
            s.pos_ned_m,
            s.vel_ned_m_s,
            s.q_body_to_ned,
            rng if 0.2 <= rng <= 40.0 else None,
        )

    def serve(
        self,
        duration_s: float | None = None,
        quiet_s: float = 2.0,
        poll: Callable[[], None] | None = None,
        poll_frames: int = 16,
    ) -> Counts:
        """Answer frames until `duration_s` simulated seconds (None: until `stop()`); a peer
        quiet for `quiet_s` wall seconds is waited for (said once). `poll()` (the SIM_* port)
        runs after every `poll_frames` replies and while the peer is quiet."""
        sock = self.sock
        sock.settimeout(quiet_s if poll is None else min(quiet_s, 0.2))
        told = False
        quiet_since = time.monotonic()
        c = self.counts
        while not self._stopped:
            try:
                data, peer = sock.recvfrom(4096)
            except TimeoutError:
                if poll is not None:
                    poll()
                if not told and time.monotonic() - quiet_since >= quiet_s:
                    print(
                        f"dodeca-sitl: waiting for ArduPilot's servo frames on udp:{self.addr[0]}:"
                        f"{self.addr[1]}",
                        flush=True,
                    )
                    told = True
                continue
            except OSError:
                if self._stopped:
                    break
                raise
            told = False
            out = self.handle(data)
            if out is None:
                continue
            c.replies += 1  # (before the send: a peer that has the reply sees it counted)
            sock.sendto(out, peer)
            if poll is not None and c.replies % poll_frames == 0:
                poll()
                quiet_since = time.monotonic()
            if duration_s is not None and self.time_s >= duration_s:
                break
        return c

    def stop(self) -> None:
        """End `serve` (from a signal handler)."""
        self._stopped = True

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.on_close()
            self.recorder = None
        if hasattr(self, "sock"):
            self.sock.close()
