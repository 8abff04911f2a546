"""A short soak (two simulated minutes at --speed max, in this process) under the scripted client.

CI runs two simulated minutes, not the issue's ten: ten take about a minute of wall time on the
loaded 2-core machine, more than this part's share of the suite's budget. `dodeca-sitl soak
--minutes 120` is the long one (figures in docs/reliability.md).
"""

from __future__ import annotations

import dataclasses

import pytest

from sitl.commands.soak import MAX_GROWTH_MB, soak
from sitl.params import load_params

pytestmark = pytest.mark.integration


def test_two_simulated_minutes_of_random_commands(tmp_path):
    params = load_params(None)
    params = dataclasses.replace(
        params, battery=dataclasses.replace(params.battery, unlimited=True)
    )
    rep = soak(2.0, 7, tmp_path / "soak.mcap", params)
    assert rep.error == ""
    assert rep.sim_s == pytest.approx(120.0)
    assert rep.handler_errors == 0 and rep.encode_errors == 0
    assert rep.takeoffs >= 1 and rep.actions >= 10  # it was driven, not left alone
    assert rep.rss_growth_mb < MAX_GROWTH_MB
    assert rep.log_complete and rep.log_messages > 10_000
