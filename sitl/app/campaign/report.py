"""`dodeca-sitl campaign report DIR`: figures (PNG) and one static HTML page from a campaign's
results.parquet.

- survival.png: the share of cases that hold, by rotor set against wind speed and against mass,
  each point with its 95 % Wilson interval;
- envelope.png: every case at its wind speed and mass, marked by outcome;
- touchdown.png: the distribution of touchdown speeds, against the 3 m/s limit;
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
    axes[1].legend(fontsize=7, loc="lower left")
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
    page = rep / "index.html"
    page.write_text(_page(out, rows))
    return page


def _page(out: Path, rows: list[dict[str, Any]]) -> str:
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
        f"<td>{e(r['outcome'])}</td><td>{r['max_tilt_deg']:.1f}</td><td>{r['altitude_lost_m']:.2f}</td>"
        f"<td><code>dodeca-sitl campaign case {e(str(spec))} {e(r['case_id'])}</code></td></tr>"
        for r in worst
    ]
    head = "".join(f"<th>{o}</th>" for o in OUTCOMES)
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>Campaign {e(out.name)}</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px}}</style></head><body>
<h1>Campaign {e(out.name)}: {len(rows)} cases</h1>
<p>holds {counts["holds"]}, lands {counts["lands"]}, crashes {counts["crashes"]}
(thresholds: {e(str(OUTCOME_LIMITS))})</p>
<img src="survival.png"><br><img src="envelope.png"> <img src="touchdown.png">
<h2>By failure set</h2><table><tr><th>set</th><th>cases</th>{head}<th>share that holds [95 %]</th></tr>
{"".join(set_rows)}</table>
<h2>Worst cases</h2><table><tr><th>case</th><th>set</th><th>wind (m/s)</th><th>mass (kg)</th>
<th>outcome</th><th>max tilt (deg)</th><th>altitude lost (m)</th><th>fly it again</th></tr>
{"".join(worst_rows)}</table></body></html>
"""
