"""`dodeca-sitl export LOG --csv DIR`: one CSV file per channel, one row per message.

Columns: `log_time_s` (sim time), `publish_time_ns` (wall time), then every field, nested fields
as dotted names and arrays as `name[i]`; raw MAVLink frames as hex. Floats are written with
`repr`, so they read back bit for bit.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path
from typing import TYPE_CHECKING

from sitl.errors import SitlError

if TYPE_CHECKING:
    from sitl.log.reader import RunLog

HELP = "write one CSV file per channel of a log"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="an MCAP log written by `dodeca-sitl run`")
    p.add_argument(
        "--csv",
        required=True,
        metavar="DIR",
        help="directory for the CSV files (created if missing)",
    )


def csv_name(topic: str) -> str:
    """/vehicle/state -> vehicle.state.csv"""
    return topic.strip("/").replace("/", ".") + ".csv"


def export_csv(run_log: RunLog, out_dir: Path) -> dict[str, int]:
    from sitl.log.reader import flatten

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SitlError(
            f"--csv {out_dir}: cannot create the directory ({exc.strerror or exc})"
        ) from None
    rows_written: dict[str, int] = {}
    for topic in run_log.topics():
        rows = [(m, flatten(rec)) for m, rec in run_log.decoded(topic)]
        columns: dict[str, None] = {}
        for _, row in rows:
            columns.update(dict.fromkeys(row))
        path = out_dir / csv_name(topic)
        try:
            with open(path, "w", newline="", encoding="utf-8") as fh:
                w = csv.writer(fh)
                w.writerow(["log_time_s", "publish_time_ns", *columns])
                for m, row in rows:
                    w.writerow(
                        [
                            repr(m.log_time_ns * 1e-9),
                            m.publish_time_ns,
                            *(_cell(row.get(c, "")) for c in columns),
                        ]
                    )
        except OSError as exc:
            raise SitlError(f"{path}: cannot be written ({exc.strerror or exc})") from None
        rows_written[topic] = len(rows)
    return rows_written


def _cell(v: object) -> object:
    if isinstance(v, float):
        return repr(v)
    if v is None:
        return ""
    return v


def run(args: argparse.Namespace) -> int:
    from sitl.log.reader import read_log

    log = read_log(args.log)
    counts = export_csv(log, Path(args.csv))
    for topic, n in counts.items():
        print(f"{Path(args.csv) / csv_name(topic)}: {n} rows")
    return 0
