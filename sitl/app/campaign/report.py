"""`dodeca-sitl campaign report DIR`: figures (PNG) and one static HTML page from a campaign's
results.parquet.

- survival.png: the share of cases that hold, by rotor set against wind speed and against mass,
  each point with its 95 % Wilson interval;
- envelope.png: every case at its wind speed and mass, marked by outcome;
- touchdown.png: the distribution of touchdown speeds, against the 3 m/s limit;
- inputs.png (when the campaign varies them): survival against the CG offset's x and y, the
  inertia scale, and by sensor-fault set, with the same intervals;
- index.html: the counts by outcome, survival by rotor set, and the worst cases (crashes first,
  then by tilt), each with the command that flies it again alone (`campaign case`).
"""

from __future__ import annotations

import html
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from sitl.app.failcases import OUTCOME_LIMITS
from sitl.errors import SitlError

OUTCOMES = ("holds", "lands", "crashes")
#: the airframe's inputs inputs.png shows when they vary: (row column, axis label)
AIRFRAME_INPUTS = (
    ("cg_x_m", "CG offset x (m, forward)"),
    ("cg_y_m", "CG offset y (m, right)"),
    ("inertia_scale", "inertia scale"),
)
COLOURS = {"holds": "tab:green", "lands": "tab:orange", "crashes": "tab:red"}


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float, float]:
    """The share k/n and its Wilson score interval (lo, hi) at z (1.96: 95 %)."""
    if n == 0:
        return math.nan, math.nan, math.nan
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return p, max(0.0, c - h), min(1.0, c + h)


def _rows(out: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    path = out / "results.parquet"
    if not path.exists():
        raise SitlError(f"{out}: no results.parquet (run the campaign first)")
    return list(pq.read_table(path).to_pylist())


def _label(rotors: str) -> str:
    return f"rotors {rotors}" if rotors else "no failure"


def _survival(ax: Any, rows: list[dict[str, Any]], key: str, xlabel: str) -> None:
    """Share that holds against `key`: by rotor set, or by the number of rotors failed when
    there are more than 8 sets; a sampled input (more than 10 values) in 8 bins."""
    sets = {r["rotors"] for r in rows}
    group = (lambda s: s) if len(sets) <= 8 else (lambda s: len(s.split(",")) if s else 0)
    xs_all = sorted({float(r[key]) for r in rows if r[key] is not None})
    if len(xs_all) > 10:
        lo, hi = xs_all[0], xs_all[-1]
        width = (hi - lo) / 8 or 1.0

        def at(x: float) -> float:
            return lo + width * (min(int((x - lo) / width), 7) + 0.5)
    else:

        def at(x: float) -> float:
            return x

    by: dict[Any, dict[float, list[bool]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        if r[key] is not None:
            by[group(r["rotors"])][at(float(r[key]))].append(r["outcome"] == "holds")
    for g in sorted(by, key=lambda g: (str(type(g)), g)):
        xs = sorted(by[g])
        p = [wilson(sum(by[g][x]), len(by[g][x])) for x in xs]
        label = _label(g) if isinstance(g, str) else f"{g} rotors failed"
        ax.errorbar(
            xs,
            [v[0] for v in p],
            yerr=[[max(0.0, v[0] - v[1]) for v in p], [max(0.0, v[2] - v[0]) for v in p]],
            marker="o",
            capsize=3,
            label=label,
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel("share that holds")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(True, alpha=0.3)


def write_report(out: str | Path) -> Path:
    """The figures and index.html in DIR/report; returns the page's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    rows = _rows(out)
    rep = out / "report"
    rep.mkdir(exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    _survival(axes[0], rows, "wind_speed_m_s", "wind speed (m/s)")
    _survival(axes[1], rows, "mass_kg", "mass (kg)")
    _legend(axes[1])
    fig.suptitle("Survival by failure set (95 % Wilson intervals)")
    fig.tight_layout()
    fig.savefig(rep / "survival.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for o in OUTCOMES:
        xs = [r["wind_speed_m_s"] for r in rows if r["outcome"] == o]
        ys = [r["mass_kg"] for r in rows if r["outcome"] == o]
        if xs:
            ax.scatter(xs, ys, s=12, color=COLOURS[o], label=o, alpha=0.6)
    ax.set_xlabel("wind speed (m/s)")
    ax.set_ylabel("mass (kg)")
    ax.legend()
    ax.set_title("Envelope: every case by outcome")
    fig.tight_layout()
    fig.savefig(rep / "envelope.png", dpi=110)
    plt.close(fig)
    speeds = [r["touchdown_m_s"] for r in rows if r["touchdown_m_s"] == r["touchdown_m_s"]]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(speeds or [0.0], bins=30, color="tab:blue")
    ax.axvline(OUTCOME_LIMITS["max_touchdown_m_s"], color="tab:red", ls="--", label="limit")
    ax.set_xlabel("touchdown speed (m/s)")
    ax.set_ylabel("cases")
    ax.legend()
    fig.tight_layout()
    fig.savefig(rep / "touchdown.png", dpi=110)
    plt.close(fig)
    inputs = _inputs_figure(plt, rows, rep / "inputs.png")
    page = rep / "index.html"
    page.write_text(_page(out, rows, inputs))
    return page


def _legend(ax: Any) -> None:
    """The rotor sets' legend, where the panel has any (an input held constant has none)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="lower left")


def _varied(rows: list[dict[str, Any]], key: str) -> bool:
    """Whether the rows hold more than one value of `key` (older results lack the column)."""
    return len({r.get(key) for r in rows}) > 1


def _inputs_figure(plt: Any, rows: list[dict[str, Any]], path: Path) -> bool:
    """inputs.png: survival against each varied airframe input and by sensor-fault set; False
    (no figure) when the campaign varies none of them."""
    keys = [(k, label) for k, label in AIRFRAME_INPUTS if _varied(rows, k)]
    faults = _varied(rows, "sensor_faults")
    n = len(keys) + faults
    if not n:
        return False
    fig, axes = plt.subplots(1, n, figsize=(6 * n, 4.5), squeeze=False)
    for ax, (key, label) in zip(axes[0], keys, strict=False):
        _survival(ax, rows, key, label)
    if faults:
        ax = axes[0][-1]
        by: dict[str, list[bool]] = defaultdict(list)
        for r in rows:
            by[r.get("sensor_faults") or "none"].append(r["outcome"] == "holds")
        names = sorted(by)
        p = [wilson(sum(by[s]), len(by[s])) for s in names]
        ax.errorbar(
            range(len(names)),
            [v[0] for v in p],
            yerr=[[max(0.0, v[0] - v[1]) for v in p], [max(0.0, v[2] - v[0]) for v in p]],
            marker="o",
            ls="none",
            capsize=3,
        )
        ax.set_xticks(range(len(names)), names, rotation=20, fontsize=7)
        ax.set_xlabel("sensor faults (SIM_*)")
        ax.set_ylabel("share that holds")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(True, alpha=0.3)
    _legend(axes[0][0])
    fig.suptitle("Survival against the airframe's and the sensors' inputs (95 % Wilson intervals)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _airframe_cell(r: dict[str, Any]) -> str:
    """The worst-case table's CG / inertia / faults cell: what differs from the nominal."""
    parts = []
    if r.get("cg_x_m") or r.get("cg_y_m"):
        parts.append(f"CG ({r['cg_x_m']:+.3f}, {r['cg_y_m']:+.3f}) m")
    if r.get("inertia_scale", 1.0) != 1.0:
        parts.append(f"inertia x{r['inertia_scale']:.2f}")
    if r.get("sensor_faults"):
        parts.append(str(r["sensor_faults"]))
    return html.escape(", ".join(parts) or "-")


def _page(out: Path, rows: list[dict[str, Any]], inputs: bool = False) -> str:
    e = html.escape
    counts = {o: sum(1 for r in rows if r["outcome"] == o) for o in OUTCOMES}
    by_set: dict[str, list[str]] = defaultdict(list)
    for r in rows:
        by_set[r["rotors"]].append(r["outcome"])
    set_rows = []
    for s in sorted(by_set, key=lambda s: (len(s.split(",")) if s else 0, s)):
        oc = by_set[s]
        p, lo, hi = wilson(oc.count("holds"), len(oc))
        set_rows.append(
            f"<tr><td>{e(_label(s))}</td><td>{len(oc)}</td>"
            + "".join(f"<td>{oc.count(o)}</td>" for o in OUTCOMES)
            + f"<td>{p:.2f} [{lo:.2f}, {hi:.2f}]</td></tr>"
        )
    worst = sorted(
        rows, key=lambda r: (r["outcome"] != "crashes", r["outcome"] != "lands", -r["max_tilt_deg"])
    )[:15]
    spec = out / "spec.toml"
    worst_rows = [
        f"<tr><td>{e(r['case_id'])}</td><td>{e(_label(r['rotors']))}</td>"
        f"<td>{r['wind_speed_m_s']:.1f}</td><td>{r['mass_kg'] if r['mass_kg'] is not None else '-'}</td>"
        f"<td>{_airframe_cell(r)}</td>"
        f"<td>{e(r['outcome'])}</td><td>{r['max_tilt_deg']:.1f}</td><td>{r['altitude_lost_m']:.2f}</td>"
        f"<td><code>dodeca-sitl campaign case {e(str(spec))} {e(r['case_id'])}</code></td></tr>"
        for r in worst
    ]
    head = "".join(f"<th>{o}</th>" for o in OUTCOMES)
    inputs_img = '<br><img src="inputs.png">' if inputs else ""
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>Campaign {e(out.name)}</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px}}</style></head><body>
<h1>Campaign {e(out.name)}: {len(rows)} cases</h1>
<p>holds {counts["holds"]}, lands {counts["lands"]}, crashes {counts["crashes"]}
(thresholds: {e(str(OUTCOME_LIMITS))})</p>
<img src="survival.png"><br><img src="envelope.png"> <img src="touchdown.png">{inputs_img}
<h2>By failure set</h2><table><tr><th>set</th><th>cases</th>{head}<th>share that holds [95 %]</th></tr>
{"".join(set_rows)}</table>
<h2>Worst cases</h2><table><tr><th>case</th><th>set</th><th>wind (m/s)</th><th>mass (kg)</th>
<th>CG, inertia, sensor faults</th><th>outcome</th><th>max tilt (deg)</th><th>altitude lost (m)</th><th>fly it again</th></tr>
{"".join(worst_rows)}</table></body></html>
"""
