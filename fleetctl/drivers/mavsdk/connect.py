"""The MAVSDK backend: real PX4 vehicles over ``mavsdk`` >= 4, connected as one fleet.

- :class:`~fleetctl.drivers.mavsdk.vehicle.MavsdkVehicle`: one vehicle (the Vehicle protocol);
- :func:`connect_fleet`: every vehicle of a fleet file, connected concurrently on one ``Mavsdk``
  (``network.py``), each URL's system id heard first (``probe.py``); all or none.

A swarm that fails to open one link closes all and says so (crazyflie-lib-python's Swarm does
the same, test/crazyflie/test_swarm.py): flying three of four vehicles by accident is worse than
not flying.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

from fleetctl.config import FleetConfig
from fleetctl.drivers.mavsdk.log_routing import route_mavsdk_logs
from fleetctl.drivers.mavsdk.network import MavsdkNetwork
from fleetctl.drivers.mavsdk.probe import system_id_at
from fleetctl.drivers.mavsdk.vehicle import MavsdkVehicle
from fleetctl.drivers.system_ids import system_id_clashes
from fleetctl.telemetry_rates import DISTANCE_SENSOR_HZ, distance_sensor_hz  # re-exported: the driver's rates
from fleetctl.vehicle import ConnectError, VehicleError

__all__ = ["DISTANCE_SENSOR_HZ", "FleetConnectError", "MavsdkVehicle", "connect_fleet", "distance_sensor_hz"]

class FleetConnectError(ConnectError):
    """Some vehicles of the fleet did not connect (or clashed); every link has been closed.

    ``errors`` holds one :class:`ConnectError` per vehicle at fault; ``vehicle_id`` is the first.
    """

    def __init__(self, errors: Sequence[VehicleError], total: int) -> None:
        self.errors = tuple(errors)
        detail = "; ".join(str(e) for e in self.errors)
        super().__init__(
            self.errors[0].vehicle_id,
            f"{len(self.errors)} of {total} vehicles failed to connect, all links closed: {detail}",
        )


async def connect_fleet(
    config: FleetConfig,
    now: Callable[[], float],
    *,
    timeout_s: float | None = None,
    ready_timeout_s: float = 60.0,
) -> list[MavsdkVehicle]:
    """Connect every ``[[vehicles]]`` entry concurrently; all connected, or :class:`ConnectError`.

    ``timeout_s`` defaults to ``[mission] connect_timeout_s``; ``now`` stamps telemetry (the
    flight's clock); ``[mission] forward_url``: a ground station every vehicle's messages are forwarded to.
    Refused: no vehicles, two entries with one URL, two vehicles reporting the same MAVLink system
    id (heard at each URL before MAVSDK opens any). On any failure every link opened is closed
    before the error is raised.
    """
    route_mavsdk_logs()
    if not config.vehicles:
        raise ConnectError("fleet", f"{config.source}: no [[vehicles]] to connect")
    timeout = config.mission.connect_timeout_s if timeout_s is None else timeout_s
    by_url: dict[str, str] = {}
    for v in config.vehicles:
        if v.url in by_url:
            raise ConnectError(v.id, f"url {v.url} is also the url of {by_url[v.url]}")
        by_url[v.url] = v.id
    system_ids = await _heard_system_ids(config, timeout)
    telemetry_hz = config.mission.rate_hz  # the position the laws read each tick at the loop's rate, no faster:
    # every message is a callback into Python (about 100 us of CPU each; docs/mavsdk-fleet.md)
    network = MavsdkNetwork()
    network.acquire()  # until every vehicle has its link (or failed): one that fails must not destroy it
    vehicles = [
        MavsdkVehicle(
            v.id,
            v.url,
            now,
            position_rate_hz=telemetry_hz,
            distance_sensor_rate_hz=distance_sensor_hz(config) if v.laser == "mavlink" else 0.0,
            ready_timeout_s=ready_timeout_s,
            network=network,
            system_id=system_ids[v.id],
        )
        for v in config.vehicles
    ]
    try:
        if config.mission.forward_url:
            await network.forward_to(config.mission.forward_url)
        results = await asyncio.gather(*(v.connect(timeout) for v in vehicles), return_exceptions=True)
        errors = [r for r in results if isinstance(r, VehicleError)]
        for result in results:
            if isinstance(result, BaseException) and not isinstance(result, VehicleError):
                raise result
        if errors:
            raise FleetConnectError(errors, len(vehicles))
    except BaseException:
        await asyncio.gather(*(v.close() for v in vehicles), return_exceptions=True)
        raise
    finally:
        network.release()
    return vehicles


async def _heard_system_ids(config: FleetConfig, timeout_s: float) -> dict[str, int]:
    """Vehicle id -> the system id its URL reports, all listened to at once; a silent URL or a
    clash is a :class:`FleetConnectError`."""
    loop = asyncio.get_running_loop()
    with ThreadPoolExecutor(len(config.vehicles), thread_name_prefix="fleetctl-probe") as pool:
        results = await asyncio.gather(
            *(loop.run_in_executor(pool, system_id_at, v.id, v.url, timeout_s) for v in config.vehicles),
            return_exceptions=True,
        )
    errors: list[VehicleError] = []
    heard: dict[str, int] = {}
    for v, result in zip(config.vehicles, results, strict=True):
        if isinstance(result, VehicleError):
            errors.append(result)
        elif isinstance(result, BaseException):
            raise result
        else:
            heard[v.id] = result
    clashes = system_id_clashes((v.id, v.url, heard.get(v.id)) for v in config.vehicles)
    errors += [ConnectError(vid, reason) for vid, reason in clashes.items()]
    if errors:
        raise FleetConnectError(errors, len(config.vehicles))
    return heard
