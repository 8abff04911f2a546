"""A battery that runs out (issue 13, item 4): the cell voltage below the OCV table, the latched
72 V cutoff in both plant kernels, the default failsafe thresholds from a hover 2 km from home,
the hover endurance against the reference's usable energy, and `SIM_BATT_SOC 0` in flight.

Oracles: the extrapolation's formula (linear to 0 V at SoC 0), the cutoff's definition (under
72 V for 0.5 s), airframe.md 2.4 (14.4 kWh, 85 % usable) for the endurance. The flights are
headless and in process, at full speed."""

from __future__ import annotations

import dataclasses
import math

import pytest

from sitl.inputs import SetHome, SetParam
from sitl.log.reader import read_log
from sitl.log.recorder import McapRecorder
from sitl.physics.battery import cell_ocv_v, state_of_charge, terminal_voltage_v
from sitl.physics.core import NumbaKernel
from sitl.physics.plant import Plant
from sitl.vehicle.facade import Vehicle
from sitl.vehicle.scenario import Scenario

REF_PACK_KWH = 14.4  # airframe.md 2.4: EHang 184's 14.4 kWh
REF_USABLE = 0.85  # airframe.md 2.4: "Hover endurance (85 % usable)"


@pytest.mark.physics
def test_below_the_table_the_cell_voltage_falls_linearly_to_zero(params):
    b = params.battery
    x0, y0 = b.ocv_soc[0], b.ocv_cell_v[0]  # 2 %, 2.977 V
    assert cell_ocv_v(b, x0) == y0
    for soc in (0.015, 0.01, 0.005):
        assert cell_ocv_v(b, soc) == pytest.approx(y0 * soc / x0, rel=1e-12)
    assert cell_ocv_v(b, 0.0) == 0.0
    assert cell_ocv_v(b, -0.3) == 0.0
    # the state of charge reported stops at 0 while the charge drawn keeps counting
    assert state_of_charge(b, 2.0 * b.capacity_ah) == 0.0
    assert terminal_voltage_v(b, 0.0, 0.0) == 0.0
    # 1000 Ah drawn (six times the pack): no voltage left, whatever the current
    assert terminal_voltage_v(b, state_of_charge(b, 1000.0), 500.0) == 0.0


def test_a_cutoff_at_or_above_the_full_pack_is_refused_at_load(params):
    from sitl.errors import ParamError
    from sitl.params import params_from_dict, params_to_dict

    table = params_to_dict(params)
    table["battery"]["cutoff_v"] = 101.0  # 24 x 4.173 V = 100.2 V full
    with pytest.raises(ParamError, match=r"cutoff_v.*101.*below the full pack's 100.152 V"):
        params_from_dict(table, "bad.toml")
    table["battery"]["cutoff_time_s"] = 0.0
    with pytest.raises(ParamError, match="battery.cutoff_time_s"):
        params_from_dict(table, "bad.toml")


def test_the_event_flags_are_distinct_bits_below_the_done_count():
    from sitl.physics import layout

    flags = (layout.LIFTOFF, layout.TOUCHDOWN, layout.TAP_FULL, layout.CUTOFF)
    assert sum(flags) == layout.LIFTOFF | layout.TOUCHDOWN | layout.TAP_FULL | layout.CUTOFF
    assert max(flags) < 1 << layout.DONE_SHIFT and not layout.EVENTS & layout.TAP_FULL


@pytest.mark.physics
@pytest.mark.parametrize("kernel", [NumbaKernel()], ids=["numba"])
def test_the_pack_disconnects_after_half_a_second_under_72_v_and_stays_off(params, kernel):
    b = params.battery
    assert (b.cutoff_v, b.cutoff_time_s) == (72.0, 0.5)  # airframe.md 2.4; the 0.5 s
    plant = Plant(params, kernel=kernel)
    plant.reset((0.0, 0.0, -50.0), motor_speed_rad_s=(100.0,) * 12)
    plant.set_charge_used(0.99 * b.capacity_ah)  # 1 % left: 35.7 V open circuit
    cmd = [100.0] * 12
    while not plant.battery_cut_off and plant.time_us < 2_000_000:
        plant.step(cmd)
        assert plant.state().battery_soc >= 0.0
    (ev,) = [e for e in plant.drain_events() if e.kind == "battery_cutoff"]
    assert ev.time_us == 500_000  # under 72 V from the first tick, 0.5 s held
    assert ev.value < 72.0
    for _ in range(300):  # latched: no bus, no drive, every rotor freewheels down
        plant.step(cmd)
    s = plant.state()
    assert plant.battery_cut_off and s.battery_v == 0.0 and s.battery_a == 0.0
    assert s.motor_voltage_v == (0.0,) * 12 and s.motor_current_a == (0.0,) * 12
    assert max(s.motor_speed_rad_s) < 100.0
    plant.reset((0.0, 0.0, -50.0))  # a fresh plant, a full pack: connected again
    plant.step(cmd)
    assert not plant.battery_cut_off and plant.bus_v > 72.0


def _hover_power_w(v: Vehicle) -> tuple[float, float]:
    """(terminal power W, current A) of the steady hover now."""
    s = v.plant.state()
    return s.battery_v * s.battery_a, s.battery_a


def test_hover_2_km_from_home_gets_low_then_critical_and_lands_before_the_cutoff(params):
    # from a full pack: hover in GUIDED at 10 m, home 2 km south, the fence off (300 m radius)
    sc = Scenario(params).hover(10.0)
    v = sc.vehicle
    assert v.handle(SetParam("FENCE_ENABLE", 0)).ok
    assert v.handle(SetHome((-2000.0, 0.0, 0.0))).ok
    v.advance(10_000)
    p_hover, i_hover = _hover_power_w(v)
    tr = sc.run(960.0, sample_hz=1.0)
    t0 = sc._t0_us
    kinds = [(e.kind, e.text) for e in tr.events if e.kind != "mode"]
    times = {e.kind + e.text: (e.time_us - t0) * 1e-6 for e in tr.events}
    low = times["failsafe_batteryFailsafe: battery low"]
    crit = times["failsafe_batteryFailsafe: battery critical"]
    (down,) = [e for e in tr.events if e.kind == "touchdown"]
    t_down = (down.time_us - t0) * 1e-6
    assert ("mode", "Mode RTL (battery failsafe)") in [(e.kind, e.text) for e in tr.events]
    assert ("mode", "Mode LAND (battery failsafe)") in [(e.kind, e.text) for e in tr.events]
    assert low < crit < t_down
    assert "battery_cutoff" not in [k for k, _ in kinds]
    assert down.value < 1.0  # a normal landing, not a fall
    assert not v.armed and v.plant.landed and not v.plant.battery_cut_off
    (n, e, _), (hn, he, _) = v.plant.state().pos_ned_m, v.home
    home_m = math.hypot(n - hn, e - he)
    assert home_m > 500.0  # the critical failsafe caught it on the way home: it landed there
    # the margin: charge left at touchdown over what the cutoff leaves at hover power (the
    # terminal voltage at 72 V with the hover power drawn: I = P / 72 V)
    b = params.battery
    ocv_cut = (b.cutoff_v + p_hover / b.cutoff_v * b.internal_resistance_ohm) / b.cells_series
    lo, hi = 0.0, 1.0
    for _ in range(60):  # the SoC whose open-circuit voltage that is (bisection)
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cell_ocv_v(b, mid) < ocv_cut else (lo, mid)
    left_ah = b.capacity_ah - v.plant.state().charge_used_ah
    margin_ah = left_ah - lo * b.capacity_ah
    margin_s = margin_ah * 3600.0 / i_hover
    print(
        f"hover {p_hover / 1e3:.1f} kW {i_hover:.0f} A; low {low:.1f} s, critical {crit:.1f} s, "
        f"touchdown {t_down:.1f} s at {home_m:.0f} m from home; left {left_ah:.1f} Ah, "
        f"cutoff at {lo * b.capacity_ah:.1f} Ah: margin {margin_ah:.1f} Ah = {margin_s:.0f} s"
    )
    assert margin_s > 60.0


def test_hover_endurance_is_the_usable_energy_over_hover_power(params):
    # usable energy: the reference's 85 % of 14.4 kWh (airframe.md 2.4), failsafes off
    ap = dataclasses.replace(params.autopilot, batt_low_mah=0.0, batt_crt_mah=0.0)
    v = Vehicle(dataclasses.replace(params, autopilot=ap))
    v.start_hover(10.0)
    v.advance(10_000)
    p_hover, _ = _hover_power_w(v)
    charge = v.plant.state().charge_used_ah
    while not v.plant.battery_cut_off and v.time_us < 2_000_000_000:
        v.advance(10_000)
        now = v.plant.state().charge_used_ah
        assert now > charge  # it keeps counting
        charge = now
    (ev,) = [e for e in v.drain_events() if e.kind == "battery_cutoff"]
    endurance_s = ev.time_us * 1e-6
    predicted_s = REF_USABLE * REF_PACK_KWH * 3.6e6 / p_hover
    print(f"hover {p_hover / 1e3:.1f} kW: {endurance_s:.0f} s, {predicted_s:.0f} s predicted")
    assert endurance_s == pytest.approx(predicted_s, rel=0.10)
    assert ev.text == "Battery cutoff: motors unpowered" and ev.severity == 2  # CRITICAL


def test_sim_batt_soc_0_in_flight_ends_in_the_cutoff_and_a_fall_logged(tmp_path, params):
    v = Vehicle(params)
    v.start_hover(10.0)
    path = tmp_path / "cutoff.mcap"
    rec = McapRecorder(path)
    rec.on_start(v, ["test"], 0)
    every = ((rec.tick_stride, rec.on_tick),)
    v.advance(1000, every)
    cmd = SetParam("SIM_BATT_SOC", 0.0)
    rec.on_input(v.tick, cmd, v.handle(cmd))
    t_set = v.time_us
    for _ in range(16):  # as the runner: batches, the events drained (so logged) after each
        v.advance(250, every)
        v.drain_events()
    rec.on_close()
    s = v.plant.state()
    assert s.landed and s.battery_v == 0.0 and s.battery_soc == 0.0
    log = read_log(path)
    events = [r for _, r in log.decoded("/events")]
    kinds = [e["kind"] for e in events]
    cut = events[kinds.index("battery_cutoff")]
    assert cut["text"] == "Battery cutoff: motors unpowered"
    assert cut["time_us"] == t_set + 500_000  # applied with the next tick, held under 0.5 s
    hard = events[kinds.index("hard_landing")]  # the fall: 10 m unpowered
    assert hard["time_us"] > cut["time_us"] and hard["value"] > 8.0
    texts = [r["message"] for _, r in log.decoded("/log")]
    assert "Battery cutoff: motors unpowered" in texts


@pytest.mark.physics
def test_compiled_and_uncompiled_agree_through_a_command_factor_and_a_cutoff():
    # the new paths, a rotor at 30 % of its command, then the pack cut off and every rotor
    # freewheeling: the same functions compiled here and uncompiled in a child
    import flights

    a, b = flights.run_here_and_uncompiled("command_factor_and_cutoff")
    assert a["cut_off"] and b["cut_off"]
    assert [e[0] for e in a["events"]] == [e[0] for e in b["events"]]
    for name in ("pos_ned_m", "vel_ned_m_s", "motor_speed_rad_s", "euler_rad"):
        assert a[name] == pytest.approx(b[name], rel=1e-9, abs=1e-9), name
    assert a["charge_used_ah"] == pytest.approx(b["charge_used_ah"], rel=1e-12)
