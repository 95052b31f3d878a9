"""The sensors of a source without serial ports (the simulator's) as the port rows the checks judge.

A serial source reports its ports itself (:meth:`~fleetctl.sensors.fleet_sensors.SerialSensors.ports`);
a source that only gives :class:`~fleetctl.sensors.base.SensorFrame` s is described from what the
:class:`~fleetctl.preflight.sampling.SensorSampler` heard: connected, the rate and age of its new
readings, the newest laser reading. So ``sensor_checks`` holds the simulator's lasers and UWB
modules to the same rules as real ones.

A frame gives a laser's distance or NaN; the simulator's Evo model gives NaN below 0.5 m and
beyond 60 m (``sim/sensors.py``), so a NaN reads "too close" on the ground and "unable to
measure" in the air.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from fleetctl.config import FleetConfig
from fleetctl.preflight.sampling import Arrivals, SensorSampler
from fleetctl.sensors.base import LaserReading, LaserStatus
from fleetctl.sensors.fleet_sensors import MAVLINK_LASER, PortStatus
from fleetctl.sensors.serial_port import PortCounters

__all__ = ["frame_ports"]


def frame_ports(config: FleetConfig, sampler: SensorSampler, on_ground: Mapping[str, bool]) -> list[PortStatus]:
    """A row for every configured laser (but ``"mavlink"``) and UWB module; lasers first, as SerialSensors."""
    lasers = [
        _port(v.id, i, "laser", v.laser, sampler.laser, sampler.t_s,
              laser=_reading(sampler, i, on_ground.get(v.id, True)))
        for i, v in enumerate(config.vehicles)
        if v.laser and v.laser != MAVLINK_LASER
    ]
    uwb = [_port(v.id, i, "uwb", v.uwb, sampler.uwb, sampler.t_s) for i, v in enumerate(config.vehicles) if v.uwb]
    return lasers + uwb


def _port(
    vid: str, i: int, kind: str, url: str, arrivals: Arrivals, t_s: float, *, laser: LaserReading | None = None
) -> PortStatus:
    """Vehicle ``i``'s port row from the readings ``arrivals`` counted by ``t_s``; ``laser``: its newest."""
    counters = PortCounters(bytes=0, frames=int(arrivals.count[i]), checksum_errors=0, resyncs=0, reconnects=0,
                            open_failures=0)
    age_s = t_s - float(arrivals.last_s[i])
    return PortStatus(vid, i, kind, url, connected=True, last_error=None, counters=counters,
                      rate_hz=arrivals.rate_hz(i), age_s=age_s, latest_laser=laser)


def _reading(sampler: SensorSampler, i: int, on_ground: bool) -> LaserReading | None:
    if sampler.laser.count[i] == 0:
        return None
    value, stamp = float(sampler.laser_m[i]), float(sampler.laser_stamp_s[i])
    if math.isfinite(value):
        return LaserReading(value, LaserStatus.OK, stamp)
    return LaserReading(math.nan, LaserStatus.TOO_CLOSE if on_ground else LaserStatus.UNABLE, stamp)
