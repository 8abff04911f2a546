"""Campaigns on dask.distributed (issue 17): the 20-case example on a 2-worker LocalCluster gives
the same row for every case as the case flown alone in this process (the cases that did not
hold logged, and their logs re-run identical; its report's figures and page, and `campaign case`
flying one again); a worker killed mid-campaign
and a client stopped and started again still give every case exactly once."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from sitl.app.campaign.cases import FIGURES, fly_case
from sitl.app.campaign.runner import PARTS, run_campaign
from sitl.app.campaign.spec import load_spec
from sitl.params import load_params

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "campaign.toml"

SPEC_40 = """
name = "forty"
seed = 3
[scenario]
alt_m = 10.0
fail_at_s = 0.5
hold_s = 6.0
land = false
[vary]
rotors = [[], [1], [2], [1, 7], [2, 8]]
wind_speed_m_s = [0.0, 2.0, 4.0, 6.0]
mass_kg = [260.0, 300.0]
"""


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_the_example_on_two_workers_matches_each_case_flown_alone(tmp_path):
    run = run_campaign(EXAMPLE, tmp_path / "out", workers=2, dashboard=False)
    assert (run.flown, run.skipped) == (20, 0)
    rows = pq.read_table(run.results).to_pylist()
    spec = load_spec(EXAMPLE)
    assert [r["case_id"] for r in rows] == [c.case_id for c in spec.cases]
    assert len({r["worker_pid"] for r in rows}) == 2  # both workers flew cases
    params = load_params()
    for case, row in zip(spec.cases, rows, strict=True):
        alone = fly_case(params, spec.scenario, case)
        for key in FIGURES:
            assert _same(row[key], alone[key]), (case.case_id, key, row[key], alone[key])
    outcomes = {r["rotors"]: r["outcome"] for r in rows}
    assert outcomes[""] == "holds" and outcomes["1"] == "holds"  # no failure; one rotor
    # the cases that did not hold have their logs, and a log re-simulates identically
    failed = [r for r in rows if r["outcome"] != "holds"]
    assert failed and all(r["log"] == f"logs/{r['case_id']}.mcap" for r in failed)
    assert all(r["log"] == "" for r in rows if r["outcome"] == "holds")
    assert sorted(p.name for p in (tmp_path / "out" / "logs").iterdir()) == sorted(
        f"{r['case_id']}.mcap" for r in failed
    )  # and nothing else (the held cases' logs are gone)
    rerun = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "rerun", str(tmp_path / "out" / failed[0]["log"])],
        env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert rerun.returncode == 0 and rerun.stdout.startswith("identical"), rerun.stdout
    again = run_campaign(EXAMPLE, tmp_path / "out", workers=2, dashboard=False)
    assert (again.flown, again.skipped) == (0, 20)  # nothing flown twice
    _report_and_one_case(tmp_path / "out")


def test_a_worker_killed_mid_campaign_still_gives_every_case_once(tmp_path):
    spec_path = tmp_path / "forty.toml"
    spec_path.write_text(SPEC_40)
    out = tmp_path / "out"
    killed: list[int] = []

    def kill_one_worker(client) -> None:
        pids = sorted(client.run(os.getpid).values())

        def later() -> None:
            deadline = time.monotonic() + 60
            while len(list((out / PARTS).glob("*.json"))) < 5 and time.monotonic() < deadline:
                time.sleep(0.01)
            os.kill(pids[0], signal.SIGKILL)  # a worker process this campaign started
            killed.append(pids[0])

        threading.Thread(target=later, daemon=True).start()

    seen: list[int] = []
    run = run_campaign(
        spec_path, out, workers=2, dashboard=False, client_hook=kill_one_worker, batch=4,
        progress=lambda done, total, eta: seen.append(done),
    )  # fmt: skip
    assert killed
    rows = pq.read_table(run.results).to_pylist()
    ids = [r["case_id"] for r in rows]
    assert ids == [f"{i:05d}" for i in range(40)]  # every case, once
    assert seen == sorted(seen) and seen[-1] == 40  # batches of 4: progress counts cases
    assert len(seen) == 10  # one report a batch


def test_batches_grow_with_the_campaign_but_every_thread_keeps_many_tasks():
    from sitl.app.campaign.runner import MAX_BATCH, batch_size

    assert batch_size(20, 2) == 1 and batch_size(40, 2) == 1  # each case its own task
    assert batch_size(1000, 2) == MAX_BATCH
    for cases, threads in ((100, 2), (300, 2), (1000, 2), (1000, 64), (5, 0)):
        size = batch_size(cases, threads)
        assert 1 <= size <= MAX_BATCH
        assert size == 1 or cases / size >= 16 * threads  # many tasks a thread


def test_a_stopped_client_resumes_where_it_stopped(tmp_path):
    spec_path = tmp_path / "forty.toml"
    spec_path.write_text(SPEC_40)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "sitl.app.cli", "campaign", "run", str(spec_path), "--out",
           str(out), "--workers", "2", "--no-dashboard"]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    deadline = time.monotonic() + 120
    while len(list((out / PARTS).glob("*.json"))) < 8 and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)  # the client this test started
    text, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, text
    assert "run it again" in text
    done = len(list((out / PARTS).glob("*.json")))
    assert 8 <= done < 40, done
    again = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"({40 - done} flown now, {done} already done)" in again.stdout
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["case_id"] for r in rows] == [f"{i:05d}" for i in range(40)]


def _report_and_one_case(out: Path) -> None:
    """`campaign report` writes its figures and page; `campaign case` flies a case alone."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    rep = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "campaign", "report", str(out)],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert rep.returncode == 0, rep.stderr
    for name in ("survival.png", "envelope.png", "touchdown.png"):
        png = (out / "report" / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000, name
    page = (out / "report" / "index.html").read_text()
    assert "20 cases" in page and "dodeca-sitl campaign case" in page
    rows = {r["case_id"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}
    one = subprocess.run(
        [sys.executable, "-m", "sitl.app.cli", "campaign", "case", str(out / "spec.toml"), "00007"],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert one.returncode == 0, one.stderr
    import json

    again = json.loads(one.stdout)
    for key in FIGURES:
        assert _same(again[key], rows["00007"][key]), key
