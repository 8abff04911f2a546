"""Hooks through which the runner tells observers (the MCAP recorder) what happens in a run.

The runner (`mavlink_bridge`) calls these; `sitl.log.recorder` implements them. Every typed input
that reaches the vehicle goes through `on_input` with the tick at which it was applied, including
what the bridge decides on its own (an override expiring, a heartbeat lost, a mission upload
completed, a parameter changed), so that a run can be re-simulated from its log.
"""

from __future__ import annotations

from typing import Any, Protocol


class RunHooks(Protocol):
    def on_start(self, vehicle: Any, argv: list[str], seed: int) -> None:
        """Before the first tick: the vehicle (its params, parameter table), the command line and
        the seed."""
        ...

    def on_input(self, tick: int, item: Any, result: Any = None) -> None:
        """A typed input (sitl.inputs record, or PilotInput / None for the pilot) applied at
        `tick`."""
        ...

    def on_mavlink(
        self, time_us: int, direction: str, peer: tuple[str, int], raw: bytes, msg: Any
    ) -> None:
        """A MAVLink message in ("in") or out ("out"): raw bytes, the decoded pymavlink message,
        the peer's address."""
        ...

    def on_tick(self, vehicle: Any) -> None:
        """After a physics step: at every tick, or only at multiples of the hook's `tick_stride`
        (an int attribute, read once `on_start` has returned; 1 if absent), between which the
        runner may step several ticks at once."""
        ...

    # Optional: on_bad_packet(time_us, peer, raw, reason), for each datagram or frame the bridge
    # rejects (bad CRC, truncated, unknown message id, refused by signing, ...).
    # Optional: on_mavlink_frames(time_us, direction, peer, frames, data), the frames of one
    # datagram ((raw, msg) pairs, in order) and its bytes in one call; a hook that has it gets no
    # on_mavlink for them.
    # Optional: use_mavlink_decoder(decode), called once by the bridge with a function that
    # decodes one whole frame (bytes -> pymavlink message or None). A hook that has it may get
    # telemetry frames whose msg is None (packed straight from their fields), and decodes them
    # itself when it needs a message.

    def on_close(self) -> None:
        """The run ends (normal exit, SIGINT or SIGTERM): flush and close."""
        ...


class NoHooks:
    """Observes nothing."""

    def on_start(self, vehicle: Any, argv: list[str], seed: int) -> None:
        pass

    def on_input(self, tick: int, item: Any, result: Any = None) -> None:
        pass

    def on_mavlink(
        self, time_us: int, direction: str, peer: tuple[str, int], raw: bytes, msg: Any
    ) -> None:
        pass

    def on_tick(self, vehicle: Any) -> None:
        pass

    def on_bad_packet(self, time_us: int, peer: tuple[str, int], raw: bytes, reason: str) -> None:
        pass

    def on_close(self) -> None:
        pass
