"""`dodeca-sitl rerun LOG`: re-simulate a run from its log and check that every tick matches.

The vehicle is rebuilt from the log's full parameter set and seed; the recorded inputs are fed
at their recorded ticks, in their recorded order (a command's answer is compared too), and the
vehicle's state digest is compared with the recorded one every `tick_stride` ticks (the plant's
running digest, folded after every tick, so a difference at any tick shows in the next sample;
the first difference is then named to within the stride, e.g. "between ticks 321 and 340"; a
log with the per-tick CRC-32 digests of builds before issue 14 is refused by name). At the first sample that differs, the re-simulation runs on to the next recorded state
sample and names the first quantity that differs there. Identical is promised on the same
build and machine type (the log's metadata says which). `--set KEY=VALUE` changes a parameter
of the airframe file (`vehicle.mass_kg=310`) to see where a change first shows.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from typing import Any

from sitl.errors import SitlError

HELP = (
    "re-simulate a log from its parameters, seed and inputs; print `identical` or the first "
    "difference"
)


@dataclass(frozen=True, slots=True)
class RerunResult:
    """The outcome: identical, or the first tick that differs and what differs there."""

    identical: bool
    ticks: int  # ticks compared
    inputs: int  # inputs fed
    first_tick: int | None = None  # first tick whose state (or answer) differs
    quantity: str = ""  # what differs, e.g. "/vehicle/state pos_ned_m[2] at tick 2360"
    recorded: Any = None
    rerun: Any = None
    note: str = ""  # e.g. the log was cut short by a kill
    since_tick: int | None = (
        None  # the difference appeared after this tick (the last digest that agreed)
    )

    def describe(self, dt_us: int) -> str:
        if self.identical:
            secs = self.ticks * dt_us * 1e-6
            text = f"identical ({self.ticks} ticks, {secs:.3f} s, {self.inputs} inputs)"
        else:
            t = (self.first_tick or 0) * dt_us * 1e-6
            text = f"first difference at tick {self.first_tick} ({t:.3f} s): {self.quantity}"
            if (
                self.since_tick is not None
                and self.first_tick is not None
                and self.since_tick + 1 < self.first_tick
            ):
                text = (
                    f"first difference at tick {self.first_tick} ({t:.3f} s; "
                    "it appeared between ticks "
                    f"{self.since_tick + 1} and {self.first_tick}): {self.quantity}"
                )
            if self.recorded is not None or self.rerun is not None:
                text += f": recorded {self.recorded!r}, rerun {self.rerun!r}"
        return text + (f" [{self.note}]" if self.note else "")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="an MCAP log written by `dodeca-sitl run`")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="change an airframe parameter before re-simulating "
        "(dotted key, e.g. vehicle.mass_kg=310)",
    )


def run(args: argparse.Namespace) -> int:
    import sys

    from sitl.app.status import load_kernels_first

    load_kernels_first(sys.stderr)  # before the reader and the vehicle import them
    from sitl.log.reader import read_log

    overrides = [_parse_set(s) for s in args.set]
    run_log = read_log(args.log)
    result = rerun_log(run_log, overrides)
    print(result.describe(int(run_log.meta["dt_us"])))
    return 0 if result.identical else 1


def _parse_set(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise SitlError(f"--set {text!r}: expected KEY=VALUE, e.g. vehicle.mass_kg=310")
    try:
        parsed = json.loads(value)
    except ValueError:
        parsed = value
    return key.strip(), parsed


def _apply_override(table: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node: Any = table
    for p in parts[:-1]:
        if not isinstance(node, dict) or p not in node:
            raise SitlError(f"--set {key}: no parameter {p!r} in the log's parameter set")
        node = node[p]
    if not isinstance(node, dict) or parts[-1] not in node:
        raise SitlError(f"--set {key}: no parameter {parts[-1]!r} in the log's parameter set")
    node[parts[-1]] = value


def rerun_log(run_log: Any, overrides: list[tuple[str, Any]] | None = None) -> RerunResult:
    """Re-simulate `run_log` (a `sitl.log.reader.RunLog`); see the module docstring."""
    from sitl.log.codec import DataclassProto, decode_proto
    from sitl.log.recorder import TickDigest, autopilot_sample, build_id
    from sitl.machine import package_version
    from sitl.params import params_from_dict
    from sitl.vehicle.facade import Vehicle

    meta = run_log.meta
    recorded, ours = meta.get("version", "unknown"), package_version()
    if recorded != ours:
        # another version may model, record or digest differently: comparing would report
        # differences that are not the run's
        raise SitlError(
            f"{run_log.path}: recorded by dodeca-sitl {recorded}, this is dodeca-sitl {ours}: "
            "a log is re-simulated by the version that recorded it (record the run again)"
        )
    table = json.loads(meta["params"])
    for key, value in overrides or []:
        _apply_override(table, key, value)
    params = params_from_dict(table, source=meta.get("params_source", "<log>"))
    if int(meta.get("start_tick", "0")) != 0:
        raise SitlError(f"{run_log.path}: the run started at tick {meta['start_tick']}: expected 0")
    if meta.get("backend") == "ardupilot-json":  # ArduCopter flew it: its servo frames again
        from sitl.app.ardupilot.rerun import rerun_frames

        return RerunResult(**rerun_frames(run_log, params))
    # one plant and one autopilot model: a log of this version was recorded on them
    vehicle = Vehicle(params, seed=int(meta["seed"]))
    try:
        digest = TickDigest(
            vehicle, int(meta.get("full_digest_ticks", "1")), meta.get("tick_digest", "x")
        ).fn
    except SitlError as exc:
        raise SitlError(
            f"{run_log.path}: {exc}: rerun with the kernel the log names ({meta.get('kernel')})"
        ) from None
    recorded = run_log.digests()
    if not recorded:
        raise SitlError(f"{run_log.path}: no /digest records: nothing to compare")
    last = max(recorded)
    notes = []
    if meta.get("build") and meta["build"] != build_id():
        notes.append(
            f"recorded by build {meta['build']}, re-simulated by build {build_id()}: "
            "identical is promised on the same build only"
        )
    if not run_log.complete:
        notes.append(f"interrupted run: compared up to tick {last}, its last complete chunk")
    note = "; ".join(notes)
    inputs = run_log.inputs()
    samples = _samples(run_log)
    codecs: dict[str, DataclassProto] = {}

    def compare_sample(tick: int) -> tuple[str, Any, Any] | None:
        rec = samples.get(tick)
        if rec is None:
            return None
        for topic, obj, name in (
            ("/vehicle/state", vehicle.plant.state(), "VehicleState"),
            ("/autopilot", autopilot_sample(vehicle), None),
        ):
            if topic not in rec:
                continue
            codec = codecs.get(topic)
            if codec is None:
                codec = codecs[topic] = DataclassProto(type(obj), name)
            mine = decode_proto(codec.schema_data, codec.schema_name, codec.encode(obj))
            diff = _first_diff(rec[topic], mine)
            if diff is not None:
                return (f"{topic} {diff[0]} at tick {tick}", diff[1], diff[2])
        return None

    first_bad: int | None = None
    last_ok: int | None = None  # the last tick whose digest agreed
    reason: tuple[str, Any, Any] | None = None
    i = 0
    n_fed = 0
    tick = 0

    def feed(inp: Any) -> RerunResult | None:
        nonlocal n_fed
        n_fed += 1
        item = inp.item
        if item is None or type(item).__name__ == "PilotInput":
            vehicle.set_pilot(item)
            return None
        result = vehicle.handle(item)
        if first_bad is None and inp.result is not None:
            mine, theirs = _result_name(result), _recorded_result(inp.result)
            if mine != theirs:
                return RerunResult(
                    False,
                    vehicle.tick,
                    n_fed,
                    vehicle.tick,
                    f"answer to {type(item).__name__}",
                    theirs,
                    mine,
                    note,
                )
        return None

    while i < len(inputs) and inputs[i].before_start:
        bad = feed(inputs[i])
        i += 1
        if bad is not None:
            return bad
    if 0 in recorded:
        if digest() != recorded[0]:
            first_bad = 0
            reason = compare_sample(0)
        else:
            last_ok = 0
    while tick < last and reason is None:
        while i < len(inputs) and inputs[i].tick <= tick:
            inp = inputs[i]
            i += 1
            if inp.tick < tick:
                continue  # cannot happen: inputs are applied before the step of their tick
            bad = feed(inp)
            if bad is not None:
                return bad
        vehicle.step()
        vehicle.drain_events()
        tick = vehicle.tick
        if first_bad is None:
            want = recorded.get(tick)
            if want is not None:
                if digest() != want:
                    first_bad = tick
                else:
                    last_ok = tick
        if first_bad is not None:
            reason = compare_sample(tick)
            if (
                reason is not None
                or tick >= last
                or tick - first_bad > 10 * params.rates.physics_hz
            ):
                break
    if first_bad is None:
        return RerunResult(True, tick, n_fed, note=note)
    if reason is None:
        return RerunResult(
            False,
            tick,
            n_fed,
            first_bad,
            "state digest (no recorded sample differs: an internal state, e.g. an integrator)",
            note=note,
            since_tick=last_ok,
        )
    return RerunResult(
        False, tick, n_fed, first_bad, reason[0], reason[1], reason[2], note, last_ok
    )


def _samples(run_log: Any) -> dict[int, dict[str, dict[str, Any]]]:
    dt_us = int(run_log.meta["dt_us"])
    out: dict[int, dict[str, dict[str, Any]]] = {}
    for topic in ("/vehicle/state", "/autopilot"):
        for m, rec in run_log.decoded(topic):
            tick = (m.log_time_ns // 1000) // dt_us
            out.setdefault(tick, {})[topic] = rec
    return out


def _first_diff(a: Any, b: Any, path: str = "") -> tuple[str, Any, Any] | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in a:
            d = _first_diff(a[k], b.get(k), f"{path}.{k}" if path else k)
            if d is not None:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return (path, a, b)
        for j, (x, y) in enumerate(zip(a, b, strict=False)):
            d = _first_diff(x, y, f"{path}[{j}]")
            if d is not None:
                return d
        return None
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return None
    return None if a == b else (path, a, b)


def _result_name(result: Any) -> str:
    r = getattr(result, "result", None)
    return f"{getattr(r, 'name', r)} {getattr(result, 'reason', '')}".strip()


def _recorded_result(rec: dict[str, Any]) -> str:
    fields = rec.get("fields", {})
    return f"{fields.get('result')} {fields.get('reason', '')}".strip()
