"""MAVLink 2 signing over loopback UDP: `--signing-key FILE` against pymavlink's own signing.

A simulator with a key signs everything it sends (a pymavlink client with the key and no
unsigned callback accepts its frames), acts on signed commanding messages, and refuses and counts
unsigned, badly signed, MAVLink 1, replayed (from the same or another port) and stale ones.
"""

from __future__ import annotations

import hashlib
import time

import pytest
from pymavlink import mavutil

from mavlink_bridge.signing import EPOCH_2015_S, load_key, parse_key
from sitl.app.commands.fuzz import drain
from sitl.errors import SitlError

pytestmark = pytest.mark.integration

PASSPHRASE = "correct horse battery staple"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()  # as MAVProxy's `signing setup PASSPHRASE`
C = mavutil.mavlink


def _sign(conn, key=KEY, link_id=1):
    conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None, link_id=link_id)


def _signed_with(msg, key, link_id, timestamp):
    """`msg` packed and signed by an encoder of our own (the client that sends it stays unsigned)."""
    enc = C.MAVLink(None, srcSystem=255, srcComponent=190, use_native=False)
    enc.signing.secret_key, enc.signing.sign_outgoing = key, True
    enc.signing.link_id, enc.signing.timestamp = link_id, timestamp
    return msg.pack(enc)


def _param(sim, name, conn=None):
    conn = conn or sim.mav
    drain(conn.port)  # echoes of earlier sets may be waiting
    sim.send(conn.mav.param_request_read_encode(1, 1, name.encode(), -1), conn)
    return sim.recv("PARAM_VALUE", lambda m: m.param_id == name, timeout=20, conn=conn).param_value


def _param_set(conn, name, value):
    return conn.mav.param_set_encode(1, 1, name.encode(), value, C.MAV_PARAM_TYPE_REAL32)


def test_key_files_hex_and_passphrase(tmp_path):
    hexfile = tmp_path / "hex.key"
    hexfile.write_text(KEY.hex().upper() + "\n")
    assert load_key(hexfile) == KEY
    phrase = tmp_path / "phrase.key"
    phrase.write_text(PASSPHRASE + "\n")
    assert load_key(phrase) == KEY
    with pytest.raises(SitlError, match="empty"):
        parse_key("  \n")
    with pytest.raises(SitlError, match="missing.key"):
        load_key(tmp_path / "missing.key")


def test_signed_link_works_and_everything_else_is_refused(start_sim, tmp_path):
    keyfile = tmp_path / "sim.key"
    keyfile.write_text(PASSPHRASE + "\n")
    sim = start_sim("--signing-key", str(keyfile), clients=2)
    good, other = sim.mav, sim.extra_clients[0]
    _sign(good)  # rejects any frame of ours that is not validly signed
    hb = sim.recv("HEARTBEAT")
    assert hb.get_signed() and good.mav.signing.goodsig_count > 0
    assert good.mav.signing.badsig_count == 0

    # signed: a parameter set is applied and echoed, a command answered
    assert _param(sim, "SR_VFR_HUD") == 4.0
    first = _param_set(good, "SR_VFR_HUD", 5.0)
    first_bytes = first.pack(good.mav)
    good.port.sendto(first_bytes, sim.addr)
    sim.recv("PARAM_VALUE", lambda m: m.param_id == "SR_VFR_HUD" and m.param_value == 5.0)
    ack = sim.command(C.MAV_CMD_REQUEST_MESSAGE, C.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == C.MAV_RESULT_ACCEPTED and ack.get_signed()
    sim.send(_param_set(good, "SR_VFR_HUD", 6.0))
    sim.recv("PARAM_VALUE", lambda m: m.param_id == "SR_VFR_HUD" and m.param_value == 6.0)

    def refused(raw: bytes, why: str, conn) -> None:
        conn.port.sendto(raw, sim.addr)
        sim.recv("STATUSTEXT", lambda m: why in m.text, timeout=20, conn=conn)

    # other's frames: unsigned, wrongly signed, MAVLink 1 -- reads still work unsigned
    assert _param(sim, "SR_VFR_HUD", other) == 6.0
    refused(_param_set(other, "SR_VFR_HUD", 7.0).pack(other.mav), "unsigned", other)
    arm = other.mav.command_long_encode(
        1, 1, C.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )
    refused(arm.pack(other.mav), "unsigned", other)
    refused(other.mav.manual_control_encode(1, 0, 0, 500, 0, 0).pack(other.mav), "unsigned", other)
    refused(
        other.mav.command_long_encode(1, 1, C.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10).pack(
            other.mav, force_mavlink1=True
        ),
        "MAVLink 1",
        other,
    )
    now = int((time.time() - EPOCH_2015_S) * 100_000)
    refused(
        _signed_with(_param_set(other, "SR_VFR_HUD", 7.0), b"\x01" * 32, 7, now),
        "bad signature",
        other,
    )
    # replays: the first signed frame again, from its own port and from another one
    refused(first_bytes, "replayed", good)
    refused(first_bytes, "replayed", other)
    # a new stream (link id 9) whose timestamp is two minutes behind ours
    stale = _signed_with(_param_set(other, "SR_VFR_HUD", 7.0), KEY, 9, now - 120 * 100_000)
    refused(stale, "over 1 min old", other)

    assert _param(sim, "SR_VFR_HUD") == 6.0  # none of the refused ones took effect
    status = sim.recv("SYS_STATUS")
    assert status.errors_comm >= 8
    drain(good.port)
    assert (
        not sim.recv("HEARTBEAT").base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED
    )  # the unsigned arm did nothing


def test_non_loopback_listen_without_key_warns(start_sim):
    sim = start_sim("--listen", "0.0.0.0:0")
    sim.recv("HEARTBEAT")
    code, out = sim.stop()
    assert "without --signing-key" in out
