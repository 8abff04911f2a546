"""Streams built ahead of their tick (`Bridge.prepare`, what a paced loop does before it waits)
are what `publish` sends, unless an input arrived in between: then what goes out says so.
"""

from __future__ import annotations

import socket
from typing import Any

import pytest

from mavlink_bridge.bridge import Bridge
from mavlink_bridge.wire import make_parser
from sitl.inputs import FlightMode, SetMode
from sitl.params import load_params
from sitl.vehicle.facade import Vehicle


@pytest.fixture()
def rig() -> Any:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(5.0)
    vehicle = Vehicle(load_params(None), seed=0)
    b = Bridge(vehicle, listen=("127.0.0.1", 0), outs=[sink.getsockname()[:2]])
    yield b, sink
    b.close()
    sink.close()


def _received(sink: socket.socket, n: int) -> list[Any]:
    parser = make_parser()
    out: list[Any] = []
    while len(out) < n:
        out += parser.parse_buffer(sink.recv(65535)) or []
    return out


def _step_to(b: Bridge, tick: int) -> None:
    while b.vehicle.tick < tick:
        b.vehicle.step()


def test_prepared_streams_are_sent_as_built_and_in_sequence(rig: Any) -> None:
    b, sink = rig
    first = b.prepare()
    assert first is not None and first.sends  # everything is due at tick 0
    b.publish(first)
    got = _received(sink, len(first.sends))
    assert [m.get_type() for m in got] == [built[0] for built, _ in first.sends]
    seqs = [m.get_seq() for m in got]
    assert seqs == list(range(seqs[0], seqs[0] + len(got)))
    _step_to(b, b.next_due_min)
    prepared = b.prepare()
    assert prepared is not None
    b.send(b.mav.timesync_encode(0, 1))  # another frame in between: the sequence still runs on
    b.publish(prepared)
    got = _received(sink, 1 + len(prepared.sends))
    assert [m.get_seq() for m in got] == [(seqs[-1] + 1 + i) % 256 for i in range(len(got))]
    assert [m.get_type() for m in got[1:]] == [bt[0] for bt, _ in prepared.sends]


def test_an_input_between_prepare_and_publish_is_in_what_goes_out(rig: Any) -> None:
    b, sink = rig
    b.publish()  # tick 0: everything, HEARTBEAT included; the next HEARTBEAT is a second later
    while True:
        _step_to(b, b.next_due_min)
        p = b.prepare()
        assert p is not None
        if any(bt[0] == "HEARTBEAT" for bt, _ in p.sends):
            break
        b.publish(p)
    assert b.vehicle.tick == 1000
    sink.settimeout(0.2)
    try:
        while True:
            sink.recv(65535)
    except TimeoutError:
        pass
    sink.settimeout(5.0)
    prepared = b.prepare()
    assert prepared is not None
    assert b.apply(SetMode(FlightMode.LOITER)).ok
    b.publish(prepared)
    hb = [m for m in _received(sink, len(prepared.sends)) if m.get_type() == "HEARTBEAT"]
    assert hb and hb[0].custom_mode == FlightMode.LOITER.value
