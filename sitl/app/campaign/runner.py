"""A campaign on dask.distributed (`run_campaign`): each case a task, flown headless by a worker
(`sitl.app.campaign.cases.fly_case`) and written as its own part file, then the parts merged into
`results.parquet`.

- The cluster: a `LocalCluster` of `workers` processes with one thread each (a case is
  single-threaded Python around compiled kernels; the GIL makes threads useless), or the
  scheduler at `scheduler` (tcp://HOST:PORT: `dask scheduler` and `dask worker` started by you,
  or a dask-jobqueue / dask-kubernetes deployment; docs/campaigns.md). Each worker process loads
  the compiled kernels once, at its first case, and the airframe file once.
- Resumable: a case's row is written to DIR/parts/<case id>.json through a temporary file and an
  atomic rename, so a part is whole or absent; a run skips the cases whose part exists. DIR
  remembers its spec's digest (DIR/campaign.json): a different spec in the same DIR is refused.
- A task is a batch of consecutive cases (`batch_size`: up to 8, so that each worker still
  gets many tasks and the last ones end together), each case written as its own part as soon as
  it is flown: the scheduler's work per case is divided by the batch's size.
- A worker that dies mid-batch: the scheduler gives the batch to another worker (`retries`),
  which skips the cases whose part is there; a case flown twice (it died while writing) writes
  the same part twice (the flight is a function of the case), so every case is in the results
  exactly once.
- The LocalCluster's processes run without Dask's statistical profiler and with its event-loop
  tick and system monitor slowed (`QUIET_DASK`); give your own `dask worker`s the same
  settings in their environment (docs/campaigns.md).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sitl.app.campaign.spec import Case, Scenario, Spec, load_spec
from sitl.errors import SitlError

PARTS = "parts"
LOGS = "logs"  # the MCAP logs of the cases that did not hold
RESULTS = "results.parquet"

_params_cache: dict[str, Any] = {}  # per worker process: the airframe file, loaded once


def _params(path: str | None) -> Any:
    key = path or ""
    if key not in _params_cache:
        from sitl.params import load_params

        _params_cache[key] = load_params(path)
    return _params_cache[key]


def fly_and_write(
    case: Case, scenario: Scenario, params_path: str | None, parts: str, logs: bool = True
) -> dict[str, Any]:
    """A worker's task: fly `case`, write its part atomically, return its row. A case that did
    not hold is flown again with the recorder (when `logs`): a case is a function of its inputs
    and the recorder does not change the flight (checked: the same figures), so only those
    cases pay for a log, kept as DIR/logs/<case id>.mcap."""
    from sitl.app.campaign.cases import FIGURES, fly_case

    params = _params(params_path)
    row = fly_case(params, scenario, case)
    row["log"] = ""
    if logs and row["outcome"] != "holds":
        log_dir = Path(parts).parent / LOGS
        log_dir.mkdir(exist_ok=True)
        tmp_log = log_dir / f".{case.case_id}.{os.getpid()}.mcap"
        again = fly_case(params, scenario, case, tmp_log)
        differ = [k for k in FIGURES if again[k] != row[k] and again[k] == again[k]]
        if differ:
            raise RuntimeError(f"case {case.case_id}: the recorded flight differs in {differ}")
        kept = log_dir / f"{case.case_id}.mcap"
        os.replace(tmp_log, kept)
        row["log"] = f"{LOGS}/{kept.name}"
    row["worker_pid"] = os.getpid()
    final = Path(parts) / f"{case.case_id}.json"
    tmp = final.with_name(f".{case.case_id}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(row, allow_nan=True))
    os.replace(tmp, final)
    return row


def fly_batch(
    cases: list[Case], scenario: Scenario, params_path: str | None, parts: str, logs: bool = True
) -> int:
    """A worker's task: the cases of a batch in order, each flown and written by
    `fly_and_write`; a case whose part is already there (the batch given again after its first
    worker died) is not flown again. Returns how many it flew."""
    flown = 0
    for case in cases:
        if not (Path(parts) / f"{case.case_id}.json").exists():
            fly_and_write(case, scenario, params_path, parts, logs)
            flown += 1
    return flown


# Dask's periodic work that a campaign does not need, off or slower in the LocalCluster's
# processes (its workers, and the scheduler in this one): the statistical profiler (it samples
# the flying thread's stack every 10 ms), the 20 ms tick that watches for a blocked event loop
# (a case blocks it on purpose) and the 0.5 s system monitor. Measured on this 2-core machine:
# an idle worker used 2.4 % of a core and the client process 5 %; with these, 0.8 % and 1.2 %.
QUIET_DASK = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
}

MAX_BATCH = 8  # cases a task at most (0.1-0.2 s each: a task of about a second)
TASKS_PER_THREAD = 16  # at least this many tasks a worker thread before batches grow


def batch_size(cases: int, threads: int) -> int:
    """Cases a task: 1 for a small campaign (each case its own task, as a dying worker would
    lose least), up to MAX_BATCH once every thread still gets TASKS_PER_THREAD tasks."""
    return max(1, min(MAX_BATCH, cases // (max(1, threads) * TASKS_PER_THREAD)))


@dataclass(frozen=True, slots=True)
class CampaignRun:
    spec: Spec
    out: Path
    flown: int  # cases flown by this run
    skipped: int  # cases whose part was already there
    wall_s: float
    results: Path


def _prepare(spec: Spec, spec_path: Path, out: Path) -> Path:
    parts = out / PARTS
    parts.mkdir(parents=True, exist_ok=True)
    meta = out / "campaign.json"
    if meta.exists():
        try:
            old = json.loads(meta.read_text())
        except (OSError, json.JSONDecodeError):
            old = {}
        if old.get("digest") != spec.digest:
            raise SitlError(
                f"{out}: holds another campaign ({old.get('name', '?')}, spec digest "
                f"{str(old.get('digest', '?'))[:12]}): resume it with its own spec, or use another --out"
            )
    else:
        meta.write_text(spec.to_json())
        shutil.copyfile(spec_path, out / "spec.toml")
    return parts


def run_campaign(
    spec_path: str | Path,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    params_path: str | None = None,
    dashboard: bool = True,
    logs: bool = True,
    progress: Callable[[int, int, float], None] | None = None,
    client_hook: Callable[[Any], None] | None = None,
    batch: int | None = None,
) -> CampaignRun:
    """Fly every case of the spec not yet in `out`, then merge the parts into results.parquet.
    `progress(done, total, eta_s)` after each task (cases done so far); `client_hook(client)`
    once the cluster is up (the tests' way in); `batch` cases a task (default `batch_size`)."""
    import logging

    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker"):
        logging.getLogger(name).setLevel(logging.WARNING)  # not every worker's start and stop

    spec_path = Path(spec_path)
    spec = load_spec(spec_path)
    out = Path(out)
    parts = _prepare(spec, spec_path, out)
    done = {p.stem for p in parts.glob("*.json")}
    todo = [c for c in spec.cases if c.case_id not in done]
    t0 = time.monotonic()
    cluster = None
    if todo:
        if scheduler:
            client = Client(scheduler)
        else:
            # On a cold cache, compiled here once, before the workers start (each would compile
            # them itself), the fused loop included; on a warm one the client flies nothing and
            # loads nothing (a second of serial time before the cluster starts).
            from sitl import jitcache
            from sitl.app.status import kernels_are_cold, load_kernels_first

            if kernels_are_cold():
                load_kernels_first(sys.stderr)
                jitcache.fused_loop(wait=True)
            n = workers or os.cpu_count() or 1
            with dask.config.set(QUIET_DASK):
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0" if dashboard else None,
                )
                client = Client(cluster)
        try:
            if dashboard and client.dashboard_link:
                print(f"campaign: Dask dashboard at {client.dashboard_link}", file=sys.stderr)
            if client_hook is not None:
                client_hook(client)
            size = batch or batch_size(len(todo), sum(client.nthreads().values()))
            batches = [todo[i : i + size] for i in range(0, len(todo), size)]
            futures = client.map(
                fly_batch,
                batches,
                scenario=spec.scenario,
                params_path=params_path,
                parts=str(parts),
                logs=logs,
                pure=False,
                retries=3,
                key=[f"cases-{spec.digest[:8]}-{b[0].case_id}-{b[-1].case_id}" for b in batches],
            )
            cases_of = {f.key: len(b) for f, b in zip(futures, batches, strict=True)}
            k = 0
            for future in as_completed(futures):
                k += cases_of[future.key]
                if progress is not None:
                    el = time.monotonic() - t0
                    progress(k, len(todo), el / k * (len(todo) - k))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    results = merge_parts(spec, out)
    return CampaignRun(spec, out, len(todo), len(done), time.monotonic() - t0, results)


def merge_parts(spec: Spec, out: Path) -> Path:
    """results.parquet: one row per case of the spec, in case order, from its part."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = []
    missing = []
    for c in spec.cases:
        part = out / PARTS / f"{c.case_id}.json"
        if not part.exists():
            missing.append(c.case_id)
            continue
        rows.append(json.loads(part.read_text()))
    if missing:
        raise SitlError(f"{out}: {len(missing)} case(s) without a result (first {missing[0]})")
    table = pa.Table.from_pylist(rows)
    path = out / RESULTS
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def progress_bar(stream: Any = sys.stderr) -> Callable[[int, int, float], None]:
    """A one-line bar with the count and the ETA (rewritten in place on a terminal)."""
    tty = hasattr(stream, "isatty") and stream.isatty()
    shown = [-1]  # the last tenth written (not on a terminal)

    def show(done: int, total: int, eta_s: float) -> None:
        width = 30
        fill = int(width * done / total) if total else width
        line = f"campaign: [{'#' * fill}{'.' * (width - fill)}] {done}/{total} ETA {eta_s:5.0f} s"
        tenth = 10 * done // total if total else 10
        if tty:
            stream.write("\r" + line + ("\n" if done == total else ""))
        elif tenth > shown[0]:  # a line at each tenth (a task may hold several cases)
            shown[0] = tenth
            stream.write(line + "\n")
        stream.flush()

    return show
