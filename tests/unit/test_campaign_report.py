"""The campaign report (sitl.app.campaign.report) with the airframe's and the sensors' inputs:
inputs.png and the worst cases' CG / inertia / faults column when a campaign varies them, and
neither for results that lack them."""

from __future__ import annotations

import math

import pyarrow as pa
import pyarrow.parquet as pq

from sitl.app.campaign.report import write_report


def _row(i: int, **kw: object) -> dict[str, object]:
    row: dict[str, object] = {
        "case_id": f"{i:05d}",
        "seed": i,
        "rotors": "1,7" if i % 2 else "",
        "mass_kg": None,
        "wind_speed_m_s": 0.0,
        "wind_dir_deg": 0.0,
        "turbulence_m_s": 0.0,
        "battery_soc": 1.0,
        "outcome": "crashes" if i == 3 else "holds",
        "max_tilt_deg": 2.0 + i,
        "altitude_lost_m": 0.1,
        "max_position_err_m": 0.2,
        "touchdown_m_s": math.nan,
        "energy_wh": 10.0,
        "charge_used_ah": 0.1,
        "detection_s": 0.2,
        "sim_s": 5.0,
        "wall_s": 0.1,
    }
    row.update(kw)
    return row


def test_a_campaign_varying_the_cg_and_faults_gets_their_figure_and_column(tmp_path):
    rows = [
        _row(
            i,
            cg_x_m=0.1 * (i // 2 % 2),
            cg_y_m=0.0,
            inertia_scale=1.0,
            sensor_faults="SIM_GPS1_ENABLE=0" if i >= 4 else "",
        )
        for i in range(8)
    ]
    pq.write_table(pa.Table.from_pylist(rows), tmp_path / "results.parquet")
    page = write_report(tmp_path).read_text()
    assert (tmp_path / "report" / "inputs.png").stat().st_size > 10_000
    assert '<img src="inputs.png">' in page
    assert "CG (+0.100, +0.000) m" in page and "SIM_GPS1_ENABLE=0" in page


def test_results_without_those_inputs_get_the_report_as_before(tmp_path):
    pq.write_table(pa.Table.from_pylist([_row(i) for i in range(4)]), tmp_path / "results.parquet")
    page = write_report(tmp_path).read_text()
    assert not (tmp_path / "report" / "inputs.png").exists()
    assert "inputs.png" not in page and "4 cases" in page
