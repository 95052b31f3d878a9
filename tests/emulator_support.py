"""Helpers for the tests that run the MAVLink emulator: free ports, an emulated fleet with its fleet
file (in the test's process, or in a process of its own), and a raw pymavlink ground station.

Run as ``python -m tests.emulator_support SPEC`` (SPEC: the JSON that :class:`Px4EmulatorProcess`
writes), it is that process: it serves the fleet, prints one line when it is up and one line of
state for each ``state`` line it reads, and stops when its stdin ends.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import socket
import sys
import time
import tomllib
from collections.abc import Iterator, Mapping
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from fleetctl.config import FleetConfig, config_from_mapping
from fleetctl.sim.emulate.emulator import Emulator, StartupModel, VehicleFaults, emulated_fleet_toml
from fleetctl.sim.emulate.ports import free_base_port
from fleetctl.vehicle import FlightMode
from tests.child_process import ServedChild

__all__ = ["Px4EmulatorProcess", "EmulatorState", "RawGcs", "emulated_fleet", "free_base_port"]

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


@dataclasses.dataclass(frozen=True)
class EmulatorState:
    """The emulated PX4s as they are now: their World's clock, each one's mode and arming."""

    t_s: float
    modes: list[FlightMode]
    armed: list[bool]


class Px4EmulatorProcess:
    """An :class:`Emulator` (the same arguments) served from a process of its own
    (:class:`~tests.child_process.ServedChild`), stopped by its handle.

    In the test's process the emulator is a thread that shares the interpreter with the flight it
    serves and with mavsdk's callbacks: with a core busy it once sent nothing for over a second, and
    the flight saw "link lost" (a separation test, 2026-12-17). A PX4 does not wait for its ground
    station; in its own process the emulator does not either.
    """

    def __init__(
        self,
        vehicles: int = 4,
        scenario: str = "hover",
        seed: int = 2,
        *,
        start: str = "square",
        startup: StartupModel = QUICK_BOOT,
        faults: Mapping[int, VehicleFaults] | None = None,
    ) -> None:
        self.vehicles = vehicles
        self.base_port = free_base_port(vehicles)
        spec = {
            "vehicles": vehicles, "base_port": self.base_port, "scenario": scenario, "seed": seed, "start": start,
            "startup": dataclasses.asdict(startup),
            "faults": {str(i): dataclasses.asdict(f) for i, f in (faults or {}).items()},
        }
        self._child = ServedChild("tests.emulator_support", json.dumps(spec), what="the PX4 emulator")

    def fleet_toml(self) -> str:
        return emulated_fleet_toml(self.vehicles, self.base_port)

    def state(self) -> EmulatorState:
        reply = self._child.ask("state")
        return EmulatorState(reply["t_s"], [FlightMode[m] for m in reply["modes"]], reply["armed"])

    def __enter__(self) -> Px4EmulatorProcess:
        self._child.start()  # once every vehicle's socket is bound
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        self._child.stop(check=exc_type is None)


def _serve(spec: dict[str, Any]) -> None:
    """The child of :class:`Px4EmulatorProcess`: serve until stdin ends, answering ``state`` lines."""
    faults = {int(i): VehicleFaults(**f) for i, f in spec["faults"].items()}
    emu = Emulator(spec["vehicles"], spec["base_port"], spec["scenario"], spec["seed"], start=spec["start"],
                   startup=StartupModel(**spec["startup"]), faults=faults)
    with emu:
        print(json.dumps({"base_port": emu.base_port}), flush=True)
        for line in sys.stdin:
            if line.strip() == "state":
                truth = emu.truth()
                state = {"t_s": truth.t_s, "modes": [m.name for m in truth.modes], "armed": list(truth.armed)}
                print(json.dumps(state), flush=True)
    if emu.error is not None:
        raise emu.error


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


if __name__ == "__main__":
    _serve(json.loads(sys.argv[1]))
