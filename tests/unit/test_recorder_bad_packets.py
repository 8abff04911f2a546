"""Bad packets in the log: a runner with the recorder, garbage sent to its UDP port on 127.0.0.1;
every rejected datagram is counted once a second in /mavlink/bad_count, the raw bytes of only a
few a second are kept in /mavlink/bad, and `dodeca-sitl info` shows the count."""

from __future__ import annotations

import socket

import pytest

from mavlink_bridge.wire import make_encoder
from sitl.app.runner import Runner
from sitl.log.reader import read_log
from sitl.log.recorder import BAD_RAW_MAX_BYTES, BAD_RAW_PER_S, McapRecorder


def _send_all(target, datagrams):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for d in datagrams:
            sock.sendto(d, target)
    finally:
        sock.close()


def _good_heartbeat():
    enc = make_encoder(255, 190)
    return enc.heartbeat_encode(6, 8, 0, 0, 0).pack(enc)


@pytest.fixture(scope="module")
def flooded(tmp_path_factory, params):
    path = tmp_path_factory.mktemp("bad") / "bad.mcap"
    rec = McapRecorder(path)
    runner = Runner(params, listen=("127.0.0.1", 0), outs=(), speed=None, hooks=[rec])
    target = runner.bridge.listen_addr
    hb = _good_heartbeat()
    bad_crc = hb[:-2] + bytes(((hb[-2] + 1) & 0xFF, hb[-1]))
    try:
        runner.run(0.1)
        # second 0: 150 bad frames (three kinds) and a good one; second 1: 5 more
        _send_all(target, [bad_crc] * 50 + [b"\xfd\x09garbage"] * 50 + [b"\x00" * 2000] * 50 + [hb])
        runner.run(1.2)
        _send_all(target, [bad_crc] * 5)
        runner.run(0.5)
        counted = runner.bridge.errors_comm
    finally:
        runner.close()
    return path, rec, counted


def test_every_rejected_packet_is_counted_once_a_second(flooded):
    path, rec, counted = flooded
    log = read_log(path)
    counts = [r for _, r in log.decoded("/mavlink/bad_count")]
    assert (
        counted >= 150 and rec.bad_packets == counted
    )  # what arrived; the good heartbeat is not among them
    assert [c["second"] for c in counts] == [0, 1]
    assert sum(c["count"] for c in counts) == counted and counts[-1]["total"] == counted
    assert (
        counts[1]["count"] == 5 and counts[1]["raw_recorded"] == 5 and counts[1]["raw_dropped"] == 0
    )
    assert sum(counts[0]["reasons"].values()) == counts[0]["count"]
    assert any("CRC" in r for r in counts[0]["reasons"]), counts[0]["reasons"]


def test_raw_bytes_are_kept_for_only_a_few_a_second_and_cut_short(flooded):
    path, *_ = flooded
    log = read_log(path)
    raw = [r for _, r in log.decoded("/mavlink/bad")]
    assert len(raw) == BAD_RAW_PER_S + 5
    first = raw[0]
    assert first["peer"].startswith("127.0.0.1:") and first["reason"]
    assert bytes.fromhex(first["raw_hex"])[:1] == b"\xfd"  # the bad-CRC heartbeat, as it came
    counts = [r for _, r in log.decoded("/mavlink/bad_count")]
    assert counts[0]["raw_recorded"] == BAD_RAW_PER_S
    assert counts[0]["raw_dropped"] == counts[0]["count"] - BAD_RAW_PER_S
    assert all(len(r["raw_hex"]) <= 2 * BAD_RAW_MAX_BYTES for r in raw)


def test_info_shows_the_bad_packet_count(flooded, capsys):
    from sitl.app.cli import main

    path, rec, counted = flooded
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"bad packets: {counted} rejected" in out
