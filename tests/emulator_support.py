"""Helpers for the tests that run the MAVLink emulator: free ports, an emulated fleet with its fleet
file, and a raw pymavlink ground station."""

from __future__ import annotations

import contextlib
import socket
import time
import tomllib
from collections.abc import Iterator, Mapping
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from fleetctl.config import FleetConfig, config_from_mapping
from fleetctl.sim.emulate.emulator import Emulator, StartupModel, VehicleFaults
from fleetctl.sim.emulate.ports import free_base_port

__all__ = ["RawGcs", "emulated_fleet", "free_base_port"]

QUICK_BOOT = StartupModel(settle_s=0.5, first_arm_denied=False)


@contextlib.contextmanager
def emulated_fleet(
    n: int = 4,
    *,
    startup: StartupModel = QUICK_BOOT,
    scenario: str = "hover",
    seed: int = 2,
    faults: Mapping[int, VehicleFaults] | None = None,
    **sections: dict[str, Any],
) -> Iterator[tuple[Emulator, FleetConfig]]:
    """A running emulator of ``n`` PX4-like vehicles on free loopback ports and the fleet file that
    flies them, stopped on exit.

    Every vehicle boots as ``startup`` (e.g. ``StartupModel(settle_s=20.0, first_arm_denied=True)``:
    not armable for 20 s, then its first arm denied), counted in emulator time, which is wall-clock
    time since the emulator started. ``sections`` are added to the fleet file as tables, e.g.
    ``mission={"end_action": "land"}``, ``safety={...}``.
    """
    emu = Emulator(n, free_base_port(n), scenario, seed, startup=startup, faults=faults)
    raw = tomllib.loads(emu.fleet_toml())
    raw.update(sections)
    config = config_from_mapping(raw, source="emulated.toml")
    emu.start()
    try:
        yield emu, config
    finally:
        emu.stop()


class RawGcs:
    """A minimal ground station on raw pymavlink: listens on a port, answers the sender."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
        self.peer: tuple[str, int] | None = None
        self.sys_id = 0
        self.backlog: list = []

    def close(self) -> None:
        self.sock.close()

    def recv(self, kind: str, timeout_s: float = 3.0, where=lambda m: True):  # noqa: ANN001, ANN201
        """The next message of type ``kind`` (satisfying ``where``), or None after the timeout."""
        for msg in self.backlog:  # kept from earlier waits for something else
            if msg.get_type() == kind and where(msg):
                self.backlog.remove(msg)
                return msg
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, BlockingIOError):
                continue
            self.peer = addr
            for msg in self.mav.parse_buffer(data) or []:
                self.sys_id = msg.get_srcSystem()
                if msg.get_type() == kind and where(msg):
                    return msg
                if msg.get_type() in ("STATUSTEXT", "COMMAND_ACK", "PARAM_VALUE"):
                    self.backlog.append(msg)
                    del self.backlog[:-100]
        return None

    def count(self, kind: str, duration_s: float) -> int:
        n = 0
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            with contextlib.suppress(TimeoutError, BlockingIOError):
                data, self.peer = self.sock.recvfrom(65535)
                n += sum(m.get_type() == kind for m in self.mav.parse_buffer(data) or [])
        return n

    def send(self, msg) -> None:  # noqa: ANN001
        assert self.peer is not None, "receive something first: the emulator's address is learnt"
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(buf, self.peer)

    def command(self, command: int, *params: float, timeout_s: float = 2.0):  # noqa: ANN201
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mavlink.MAVLink_command_long_message(self.sys_id, 1, command, 0, *p))
        return self.recv("COMMAND_ACK", timeout_s, where=lambda m: m.command == command)

    def velocity(self, vn: float, ve: float, vd: float) -> None:
        mask = 0b111 | (0b111 << 6) | (1 << 10) | (1 << 11)  # velocity only
        self.send(mavlink.MAVLink_set_position_target_local_ned_message(
            0, self.sys_id, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0
        ))
