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

# each varied input: (lowest, highest) accepted
RANGES: dict[str, tuple[float, float]] = {
    "mass_kg": (50.0, 1000.0),
    "wind_speed_m_s": (0.0, 30.0),
    "wind_dir_deg": (0.0, 360.0),
    "turbulence_m_s": (0.0, 10.0),
    "battery_soc": (0.05, 1.0),
}
DEFAULTS = {
    "mass_kg": None,
    "wind_speed_m_s": 0.0,
    "wind_dir_deg": 0.0,
    "turbulence_m_s": 0.0,
    "battery_soc": 1.0,
}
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
    vary = dict(data.get("vary", {}))
    rotors = _rotor_sets(where, vary.pop("rotors", "none"))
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
            raise _fail(where, f"vary.{key}", "a range {lo, hi} needs a sampled design")
        if rotor_sample:
            pick = rng.choice(len(rotors), size=min(rotor_sample, len(rotors)), replace=False)
            rotors = [rotors[i] for i in sorted(pick)]
        grids = [a if isinstance(a, list) else [a] for a in axes.values()]
        combos: list[tuple[Any, ...]] = [
            (r, *vals_) for r in rotors for vals_ in itertools.product(*grids)
        ]
    else:
        if n < 1:
            raise _fail(where, "design.n", "a sampled design needs n >= 1 cases")
        combos = _sampled(where, kind, n, seed, rotors, axes)
    cases = []
    for i, (r, mass, wind, wdir, turb, soc) in enumerate(combos):
        case_seed = int(np.random.SeedSequence([seed, i]).generate_state(1)[0])
        cases.append(Case(f"{i:05d}", case_seed, tuple(r), mass, wind, wdir, turb, soc))
    return Spec(
        str(data.get("name", path.stem)),
        seed,
        scenario,
        tuple(cases),
        kind,
        hashlib.sha256(raw).hexdigest(),
    )


def _axis(where: str, key: str, v: Any) -> Any:
    """A constant (number or None), a grid (list) or a range (lo, hi) tuple, checked."""
    lo, hi = RANGES[key]

    def ok(x: Any) -> float:
        if not (isinstance(x, (int, float)) and not isinstance(x, bool) and lo <= x <= hi):
            raise _fail(where, f"vary.{key}", f"{x!r}: expected a number in [{lo:g}, {hi:g}]")
        return float(x)

    if v is None:
        return None
    if isinstance(v, list):
        if not v:
            raise _fail(where, f"vary.{key}", "an empty list")
        return [ok(x) for x in v]
    if isinstance(v, dict):
        if set(v) != {"lo", "hi"}:
            raise _fail(where, f"vary.{key}", "a range is {lo = ..., hi = ...}")
        a, b = ok(v["lo"]), ok(v["hi"])
        if not a < b:
            raise _fail(where, f"vary.{key}", "expected lo < hi")
        return (a, b)
    return ok(v)


def _sampled(
    where: str, kind: str, n: int, seed: int, rotors: list[tuple[int, ...]], axes: dict[str, Any]
) -> list[tuple[Any, ...]]:
    """n cases from a Sobol or Latin hypercube design (scipy.stats.qmc, seeded by the
    campaign's seed) over the ranges, one more dimension picking the rotor set."""
    from scipy.stats import qmc

    ranged = [k for k, a in axes.items() if isinstance(a, tuple)]
    d = len(ranged) + 1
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
        vals = []
        j = 1
        for key, a in axes.items():
            if isinstance(a, tuple):
                vals.append(float(a[0] + row[j] * (a[1] - a[0])))
                j += 1
            elif isinstance(a, list):
                raise SitlError(
                    f"vary.{key}: a grid list in a sampled design: give a range or a number"
                )
            else:
                vals.append(a)
        out.append((r, *vals))
    return out
