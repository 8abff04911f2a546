"""A soak of ten simulated minutes at --speed max, in this process, under the scripted client.

Issue 6 asks CI for ten simulated minutes (about 30 s of wall time on a quiet 2-core machine);
`dodeca-sitl soak --minutes 120` is the long one (figures in docs/reliability.md).
"""

from __future__ import annotations

import dataclasses

import pytest

from sitl.app.commands.soak import MAX_GROWTH_MB, soak
from sitl.params import load_params

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_ten_simulated_minutes_of_random_commands(tmp_path):
    params = load_params(None)
    params = dataclasses.replace(
        params, battery=dataclasses.replace(params.battery, unlimited=True)
    )
    rep = soak(10.0, 7, tmp_path / "soak.mcap", params)
    assert rep.error == ""
    assert rep.sim_s == pytest.approx(600.0)
    assert rep.handler_errors == 0 and rep.encode_errors == 0
    assert rep.takeoffs >= 2 and rep.actions >= 50  # it was driven, not left alone
    assert rep.rss_growth_mb < MAX_GROWTH_MB
    assert rep.log_complete and rep.log_messages > 50_000
