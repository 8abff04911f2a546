"""A campaign's spec (a TOML file) and the cases it expands to (`load_spec`, `Spec.cases`).

    name = "pairs-wind-mass"
    seed = 1                       # the campaign's seed: each case's seed and sampled designs

    [scenario]                     # hover at alt_m (GUIDED), the failure at fail_at_s, hold, land
    alt_m = 10.0
    fail_at_s = 1.0
    hold_s = 15.0
    land = true                    # LAND after the hold (the touchdown speed), else stop there
    land_limit_s = 40.0

    [vary]                         # a list is a grid axis; a number is constant;
    rotors = "pairs"               # singles | arms | pairs | triples | none | [[1], [1, 7], ...]
    mass_kg = [200.0, 300.0]       # {lo = 200.0, hi = 300.0} is a range (sampled designs)
    wind_speed_m_s = [0.0, 5.0]
    wind_dir_deg = 270.0
    turbulence_m_s = 0.0           # SIM_WIND_TURB
    battery_soc = 1.0              # state of charge at the start (0..1)
    cg_offset_m = {x = [0.0, 0.05], y = 0.0}   # the CG from the centre (m, FRD; the plant's only)
    inertia_scale = 1.0            # times the inertia (after the mass's scaling)
    sensor_faults = [{}, {SIM_GPS1_ENABLE = 0}, {SIM_MAG1_FAIL = 1}]   # SIM_* sets at fail_at_s

    [design]
    kind = "grid"                  # grid (every combination) | sobol | lhs (scipy.stats.qmc)
    n = 64                         # sampled designs: the number of cases
    rotor_sample = 0               # grid: fly a random subset of this many rotor sets (0: all)

A mistake (an unknown key, a value out of range, a sampled design over a grid) is one SitlError
naming the file and the key. The cases are a pure function of the spec: the same file gives the
same cases, ids and seeds anywhere (which worker flies a case does not matter).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sitl.errors import SitlError
from sitl.physics.airframe import N_ARMS
from sitl.vehicle.simparams import SENSOR_FAULTS

# each varied input: (lowest, highest) accepted
RANGES: dict[str, tuple[float, float]] = {
    "mass_kg": (50.0, 1000.0),
    "wind_speed_m_s": (0.0, 30.0),
    "wind_dir_deg": (0.0, 360.0),
    "turbulence_m_s": (0.0, 10.0),
    "battery_soc": (0.05, 1.0),
    "cg_x_m": (-0.5, 0.5),
    "cg_y_m": (-0.5, 0.5),
    "inertia_scale": (0.25, 4.0),
}
DEFAULTS = {
    "mass_kg": None,
    "wind_speed_m_s": 0.0,
    "wind_dir_deg": 0.0,
    "turbulence_m_s": 0.0,
    "battery_soc": 1.0,
    "cg_x_m": 0.0,
    "cg_y_m": 0.0,
    "inertia_scale": 1.0,
}
#: where each axis is in the spec (its key in errors): the CG's two are one table
SPEC_KEY = {"cg_x_m": "vary.cg_offset_m.x", "cg_y_m": "vary.cg_offset_m.y"}
#: the SIM_* sensor faults a case may set: name -> (integer, lowest, highest)
FAULTS = {f.name: (f.is_int, float(f.lo), float(f.hi)) for f in SENSOR_FAULTS}
SCENARIO = {
    "alt_m": (10.0, 1.0, 100.0),
    "fail_at_s": (1.0, 0.0, 600.0),
    "hold_s": (15.0, 1.0, 600.0),
    "land_limit_s": (40.0, 1.0, 600.0),
}
DESIGNS = ("grid", "sobol", "lhs")
ROTOR_SETS = ("none", "singles", "arms", "pairs", "triples")


@dataclass(frozen=True, slots=True)
class Case:
    """One flight: its id (its index in the design, 5 digits), seed and inputs."""

    case_id: str
    seed: int
    rotors: tuple[int, ...]  # paper numbers, () = no failure
    mass_kg: float | None  # None: the airframe file's
    wind_speed_m_s: float
    wind_dir_deg: float  # where the wind comes from, degrees from north
    turbulence_m_s: float
    battery_soc: float
    cg_x_m: float = 0.0  # the CG's offset from the geometric centre (m, FRD)
    cg_y_m: float = 0.0
    inertia_scale: float = 1.0  # times the inertia (after the mass's scaling)
    sensor_faults: tuple[tuple[str, float], ...] = ()  # SIM_* (name, value) set at fail_at_s

    def inputs(self) -> dict[str, Any]:
        return {
            "case_id": self.case_id,
            "seed": self.seed,
            "rotors": ",".join(str(r) for r in self.rotors),
            "mass_kg": self.mass_kg,
            "wind_speed_m_s": self.wind_speed_m_s,
            "wind_dir_deg": self.wind_dir_deg,
            "turbulence_m_s": self.turbulence_m_s,
            "battery_soc": self.battery_soc,
            "cg_x_m": self.cg_x_m,
            "cg_y_m": self.cg_y_m,
            "inertia_scale": self.inertia_scale,
            "sensor_faults": ",".join(f"{k}={v:g}" for k, v in self.sensor_faults),
        }


@dataclass(frozen=True, slots=True)
class Scenario:
    alt_m: float
    fail_at_s: float
    hold_s: float
    land: bool
    land_limit_s: float


@dataclass(frozen=True, slots=True)
class Spec:
    name: str
    seed: int
    scenario: Scenario
    cases: tuple[Case, ...]
    design: str
    digest: str  # sha256 of the spec's contents: a resumed campaign must be the same one

    def to_json(self) -> str:
        return json.dumps({"name": self.name, "seed": self.seed, "design": self.design,
                           "digest": self.digest, "cases": len(self.cases)})  # fmt: skip


def _fail(where: str, key: str, msg: str) -> SitlError:
    return SitlError(f"{where}: {key}: {msg}")


def _rotor_sets(where: str, value: Any) -> list[tuple[int, ...]]:
    if isinstance(value, str):
        if value not in ROTOR_SETS:
            raise _fail(where, "vary.rotors", f"{value!r}: expected one of {', '.join(ROTOR_SETS)}")
        if value == "none":
            return [()]
        if value == "singles":
            return [(r,) for r in range(1, 13)]
        if value == "arms":
            return [(a, a + N_ARMS) for a in range(1, N_ARMS + 1)]
        k = 2 if value == "pairs" else 3
        return list(itertools.combinations(range(1, 13), k))
    if isinstance(value, list) and value:
        sets = []
        for s in value:
            if not (
                isinstance(s, list)
                and all(isinstance(r, int) and 1 <= r <= 12 for r in s)
                and len(set(s)) == len(s)
            ):
                raise _fail(
                    where, "vary.rotors", f"{s!r}: expected a list of distinct rotors 1..12"
                )
            sets.append(tuple(sorted(s)))
        return sets
    raise _fail(where, "vary.rotors", f"{value!r}: a set name or a list of rotor lists")


def load_spec(path: str | Path) -> Spec:
    """The spec in `path` and its cases. Raises SitlError naming the file and the key."""
    path = Path(path)
    where = str(path)
    try:
        raw = path.read_bytes()
        data = tomllib.loads(raw.decode())
    except OSError as exc:
        raise SitlError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SitlError(f"{where}: not TOML: {exc}") from None
    unknown = set(data) - {"name", "seed", "scenario", "vary", "design"}
    if unknown:
        raise _fail(where, sorted(unknown)[0], "unknown key")
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or seed < 0:
        raise _fail(where, "seed", f"{seed!r}: expected an integer >= 0")
    sc = dict(data.get("scenario", {}))
    land = sc.pop("land", True)
    if not isinstance(land, bool):
        raise _fail(where, "scenario.land", f"{land!r}: expected true or false")
    vals: dict[str, float] = {}
    for key, (default, lo, hi) in SCENARIO.items():
        v = sc.pop(key, default)
        if not (isinstance(v, (int, float)) and not isinstance(v, bool) and lo <= v <= hi):
            raise _fail(where, f"scenario.{key}", f"{v!r}: expected a number in [{lo:g}, {hi:g}]")
        vals[key] = float(v)
    if sc:
        raise _fail(where, f"scenario.{sorted(sc)[0]}", "unknown key")
    scenario = Scenario(
        vals["alt_m"], vals["fail_at_s"], vals["hold_s"], land, vals["land_limit_s"]
    )
    vary = data.get("vary", {})
    if not isinstance(vary, dict):
        raise _fail(where, "vary", f"{vary!r}: expected a table of inputs")
    vary = dict(vary)
    rotors = _rotor_sets(where, vary.pop("rotors", "none"))
    faults = _fault_sets(where, vary.pop("sensor_faults", {}))
    cg = vary.pop("cg_offset_m", {})
    if not isinstance(cg, dict):
        raise _fail(where, "vary.cg_offset_m", f"{cg!r}: expected a table {{x = ..., y = ...}}")
    cg = dict(cg)
    vary["cg_x_m"], vary["cg_y_m"] = cg.pop("x", 0.0), cg.pop("y", 0.0)
    if cg:
        raise _fail(where, f"vary.cg_offset_m.{sorted(cg)[0]}", "unknown key (x or y)")
    axes: dict[str, Any] = {}
    for key in RANGES:
        axes[key] = _axis(where, key, vary.pop(key, DEFAULTS[key]))
    if vary:
        raise _fail(where, f"vary.{sorted(vary)[0]}", "unknown key")
    design = dict(data.get("design", {}))
    kind = design.pop("kind", "grid")
    if kind not in DESIGNS:
        raise _fail(where, "design.kind", f"{kind!r}: expected one of {', '.join(DESIGNS)}")
    n = design.pop("n", 0)
    rotor_sample = design.pop("rotor_sample", 0)
    if design:
        raise _fail(where, f"design.{sorted(design)[0]}", "unknown key")
    for key, v in (("design.n", n), ("design.rotor_sample", rotor_sample)):
        if not isinstance(v, int) or v < 0:
            raise _fail(where, key, f"{v!r}: expected an integer >= 0")
    rng = np.random.default_rng(seed)
    if kind == "grid":
        if any(isinstance(a, tuple) for a in axes.values()):
            key = next(k for k, a in axes.items() if isinstance(a, tuple))
            raise _fail(where, _key(key), "a range {lo, hi} needs a sampled design")
        if rotor_sample:
            pick = rng.choice(len(rotors), size=min(rotor_sample, len(rotors)), replace=False)
            rotors = [rotors[i] for i in sorted(pick)]
        grids = [a if isinstance(a, list) else [a] for a in axes.values()]
        combos: list[tuple[Any, ...]] = [
            (r, f, *vals_) for r in rotors for f in faults for vals_ in itertools.product(*grids)
        ]
    else:
        if n < 1:
            raise _fail(where, "design.n", "a sampled design needs n >= 1 cases")
        combos = _sampled(where, kind, n, seed, rotors, faults, axes)
    cases = []
    for i, (r, f, *vals_) in enumerate(combos):
        case_seed = int(np.random.SeedSequence([seed, i]).generate_state(1)[0])
        named = dict(zip(RANGES, vals_, strict=True))
        cases.append(Case(f"{i:05d}", case_seed, tuple(r), sensor_faults=f, **named))
    return Spec(
        str(data.get("name", path.stem)),
        seed,
        scenario,
        tuple(cases),
        kind,
        hashlib.sha256(raw).hexdigest(),
    )


def _key(key: str) -> str:
    """Where the axis `key` is written in a spec (errors name it so)."""
    return SPEC_KEY.get(key, f"vary.{key}")


def _axis(where: str, key: str, v: Any) -> Any:
    """A constant (number or None), a grid (list) or a range (lo, hi) tuple, checked."""
    lo, hi = RANGES[key]
    name = _key(key)

    def ok(x: Any) -> float:
        if not (isinstance(x, (int, float)) and not isinstance(x, bool) and lo <= x <= hi):
            raise _fail(where, name, f"{x!r}: expected a number in [{lo:g}, {hi:g}]")
        return float(x)

    if v is None and DEFAULTS[key] is None:
        return None
    if isinstance(v, list):
        if not v:
            raise _fail(where, name, "an empty list")
        return [ok(x) for x in v]
    if isinstance(v, dict):
        if set(v) != {"lo", "hi"}:
            raise _fail(where, name, "a range is {lo = ..., hi = ...}")
        a, b = ok(v["lo"]), ok(v["hi"])
        if not a < b:
            raise _fail(where, name, "expected lo < hi")
        return (a, b)
    return ok(v)


def _fault_sets(where: str, value: Any) -> list[tuple[tuple[str, float], ...]]:
    """The sensor-fault sets: a table of SIM_* name = value (one set, `{}` none) or a list of
    them (a grid axis, or a dimension of a sampled design), each checked against the vehicle's
    SIM_* table (`sitl.vehicle.simparams.SENSOR_FAULTS`)."""
    key = "vary.sensor_faults"
    sets = value if isinstance(value, list) else [value]
    if not sets:
        raise _fail(where, key, "an empty list")
    out = []
    for one in sets:
        if not isinstance(one, dict):
            raise _fail(where, key, f"{one!r}: expected a table of SIM_* = value ({{}}: none)")
        pairs = []
        for name, v in one.items():
            if name not in FAULTS:
                raise _fail(
                    where, f"{key}.{name}", f"unknown; expected one of {', '.join(sorted(FAULTS))}"
                )
            whole, lo, hi = FAULTS[name]
            if not (
                isinstance(v, (int, float))
                and not isinstance(v, bool)
                and lo <= v <= hi
                and (not whole or float(v).is_integer())
            ):
                kind = "an integer" if whole else "a number"
                raise _fail(where, f"{key}.{name}", f"{v!r}: expected {kind} in [{lo:g}, {hi:g}]")
            pairs.append((name, float(v)))
        out.append(tuple(pairs))
    return out


def _sampled(
    where: str,
    kind: str,
    n: int,
    seed: int,
    rotors: list[tuple[int, ...]],
    faults: list[tuple[tuple[str, float], ...]],
    axes: dict[str, Any],
) -> list[tuple[Any, ...]]:
    """n cases from a Sobol or Latin hypercube design (scipy.stats.qmc, seeded by the
    campaign's seed) over the ranges, one more dimension picking the rotor set and, with more
    than one, one more (the last) picking the sensor-fault set."""
    from scipy.stats import qmc

    ranged = [k for k, a in axes.items() if isinstance(a, tuple)]
    d = len(ranged) + 1 + (len(faults) > 1)
    sampler = (
        qmc.Sobol(d, scramble=True, seed=seed)
        if kind == "sobol"
        else qmc.LatinHypercube(d, seed=seed)
    )
    with warnings.catch_warnings():  # Sobol's balance wants n = 2^k: docs/campaigns.md says so
        warnings.simplefilter("ignore", UserWarning)
        u = sampler.random(n)
    out = []
    for row in u:
        r = rotors[min(int(row[0] * len(rotors)), len(rotors) - 1)]
        f = (
            faults[min(int(row[-1] * len(faults)), len(faults) - 1)]
            if len(faults) > 1
            else faults[0]
        )
        vals = []
        j = 1
        for key, a in axes.items():
            if isinstance(a, tuple):
                vals.append(float(a[0] + row[j] * (a[1] - a[0])))
                j += 1
            elif isinstance(a, list):
                raise _fail(
                    where, _key(key), "a grid list in a sampled design: give a range or a number"
                )
            else:
                vals.append(a)
        out.append((r, f, *vals))
    return out
