"""What each PX4 SITL instance says on its second ground station link (UDP 18570 + i), read with pymavlink.

The link is PX4's "GCS link" (``etc/init.d-posix/px4-rc.mavlink``: ``mavlink start -x -u 18570+i``):
PX4 answers whoever sent to it last, so :class:`GcsLink` sends first, from a loopback port of its
own. It sends no HEARTBEAT: PX4 forwards a heartbeat to its other links (``-f``), so MAVSDK on the
API link would see a second system, and PX4 would count fleetctl sitl as a ground station (its
data-link-loss failsafe could then never fire when fleetctl dies). It sends only
MAV_CMD_SET_MESSAGE_INTERVAL requests addressed to the autopilot, which turn off the 50 Hz
streams that link carries and nobody here reads (attitude, targets, outputs), again for every
one still heard a second later; that also tells PX4 where to send. With ``--uwb`` it also asks
for :data:`UWB_STREAMS`: DISTANCE_SENSOR at 20 Hz (the link's normal mode sends it at 0.5 Hz,
``src/modules/mavlink/mavlink_main.cpp``; GLOBAL_POSITION_INT already comes at 50 Hz,
``etc/init.d-posix/px4-rc.mavlink``), again while it comes at under half that rate.

Heights: SIH's distance sensor is its true height over the ground (``current_distance =
-_lpos(2) / _q.dcm_z()(2)``, ``src/modules/simulation/simulator_sih/sih.cpp``), while
GLOBAL_POSITION_INT's ``relative_alt`` is the EKF's, which drifted up to 1.8 m from it in a
flight; a :class:`Position` carries the distance sensor's latest reading (``ground_m``).

Armable: PX4 sets ``MAV_SYS_STATUS_PREARM_CHECK`` in SYS_STATUS ``onboard_control_sensors_health``
when its arming checks allow arming in the current mode (``health_report.can_arm_mode_flags`` for
``vehicle_status.nav_state``; PX4-Autopilot ``src/modules/mavlink/streams/SYS_STATUS.hpp``), the same
bit MAVSDK's ``health.is_armable`` reads. :attr:`LinkState.armable` also wants a HEARTBEAT from
the autopilot (component 1) within ``HEARTBEAT_TIMEOUT_S`` and a HOME_POSITION (PX4 sends it once
it has set home), since fleetctl's preflight fails a vehicle without a home.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

__all__ = [
    "HEARTBEAT_TIMEOUT_S",
    "TRIMMED_STREAMS",
    "UWB_STREAMS",
    "GcsLink",
    "LinkState",
    "Position",
    "open_gcs_link",
]

HEARTBEAT_TIMEOUT_S = 3.0
RESEND_S = 1.0
SOURCE_SYSTEM = 250  # not 245/255 (ground stations, MAVSDK's default) and not a vehicle's 1..10
SOURCE_COMPONENT = mavlink.MAV_COMP_ID_MISSIONPLANNER
# message id -> interval (us) asked for on this link: -1 off
TRIMMED_STREAMS = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: -1,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: -1,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: -1,
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: -1,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: -1,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: -1,
    mavlink.MAVLINK_MSG_ID_RC_CHANNELS: -1,
    mavlink.MAVLINK_MSG_ID_OPTICAL_FLOW_RAD: -1,
}
UWB_STREAMS = {mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR: 50_000}  # the UWB server's heights, at its 20 Hz
GROUND_STALE_S = 0.2  # a distance sensor reading older than this is not a position's height


@dataclass(frozen=True, slots=True)
class Position:
    """GLOBAL_POSITION_INT: degrees, metres above home, and when it arrived (monotonic s); with the
    distance sensor's height over the ground, m, if one came within ``GROUND_STALE_S`` (else None)."""

    lat_deg: float
    lon_deg: float
    relative_alt_m: float
    stamp_s: float
    ground_m: float | None = None


@dataclass
class LinkState:
    """The latest of what one instance said (times: ``time.monotonic()``)."""

    system_id: int
    heartbeat_s: float = -math.inf
    first_heartbeat_s: float = -math.inf
    armed: bool = False
    prearm_ok: bool = False
    home_set: bool = False
    position: Position | None = None
    ground: tuple[float, float] | None = None  # the distance sensor's latest valid reading: m, when
    texts: list[tuple[int, str]] = field(default_factory=list)  # (severity, text), newest last
    messages: int = 0

    def heartbeat_fresh(self, now_s: float) -> bool:
        return now_s - self.heartbeat_s <= HEARTBEAT_TIMEOUT_S

    def armable(self, now_s: float) -> bool:
        return self.heartbeat_fresh(now_s) and self.prearm_ok and self.home_set

    def waiting_for(self, now_s: float) -> str:
        """What stands between this vehicle and armable, in words ('' when armable)."""
        if not self.heartbeat_fresh(now_s):
            return "no heartbeat yet" if self.first_heartbeat_s == -math.inf else "heartbeat lost"
        missing = [what for ok, what in ((self.prearm_ok, "arming checks"), (self.home_set, "home")) if not ok]
        return " and ".join(missing)


class _Writer:
    def __init__(self) -> None:
        self.transport: asyncio.DatagramTransport | None = None

    def write(self, data: bytes) -> None:
        if self.transport is not None and not self.transport.is_closing():
            self.transport.sendto(data)


class GcsLink(asyncio.DatagramProtocol):
    """One instance's GCS link: parses what PX4 sends into :attr:`state`; :meth:`poll` every ~0.2 s."""

    def __init__(
        self,
        system_id: int,
        streams: dict[int, int] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.state = LinkState(system_id)
        self._clock = clock
        self._writer = _Writer()
        self._mav = mavlink.MAVLink(self._writer, srcSystem=SOURCE_SYSTEM, srcComponent=SOURCE_COMPONENT)
        self._mav.robust_parsing = True
        self._streams = dict(TRIMMED_STREAMS if streams is None else streams)
        self._heard: dict[int, int] = {}  # asked-for streams: messages since the last requests
        self._window_s = -math.inf  # since when self._heard counts
        self.on_text: Callable[[int, str], None] | None = None

    # --- asyncio ---------------------------------------------------------------------------

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._writer.transport = transport  # type: ignore[assignment]
        self.poll()

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        for msg in self._mav.parse_buffer(data) or []:
            if msg.get_srcSystem() == self.state.system_id:
                self._handle(msg)

    def error_received(self, exc: Exception) -> None:
        """PX4 not listening yet (ICMP port unreachable): :meth:`poll` sends again."""

    def close(self) -> None:
        if self._writer.transport is not None:
            self._writer.transport.close()

    # --- what is sent ----------------------------------------------------------------------

    def poll(self) -> None:
        """Ask for every stream until PX4 is heard, then again for those not yet as asked (one asked
        off still heard, one asked at a rate coming at under half of it); every ``RESEND_S``."""
        now = self._clock()
        if now - self._window_s < RESEND_S:
            return
        elapsed, self._window_s = now - self._window_s, now
        heard, self._heard = self._heard, {}
        if self.state.messages == 0:
            wanted = self._streams
        else:
            wanted = {
                k: us for k, us in self._streams.items()
                if (us < 0 and heard.get(k, 0) > 0) or (us > 0 and heard.get(k, 0) < 0.5 * elapsed * 1e6 / us)
            }  # fmt: skip
        if not wanted:
            return
        for message_id, interval_us in wanted.items():
            self._mav.send(
                self._mav.command_long_encode(
                    self.state.system_id, mavlink.MAV_COMP_ID_AUTOPILOT1,
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, message_id, interval_us, 0, 0, 0, 0, 0,
                )
            )

    # --- what is heard ---------------------------------------------------------------------

    def _handle(self, msg: mavlink.MAVLink_message) -> None:
        state, now, kind = self.state, self._clock(), msg.get_type()
        state.messages += 1
        if msg.get_msgId() in self._streams:
            self._heard[msg.get_msgId()] = self._heard.get(msg.get_msgId(), 0) + 1
        if kind == "GLOBAL_POSITION_INT":
            ground = state.ground[0] if state.ground is not None and now - state.ground[1] <= GROUND_STALE_S else None
            state.position = Position(msg.lat * 1e-7, msg.lon * 1e-7, msg.relative_alt * 1e-3, now, ground)
        elif kind == "DISTANCE_SENSOR" and msg.min_distance <= msg.current_distance <= msg.max_distance:
            state.ground = (msg.current_distance * 1e-2, now)  # cm; SIH reports 655.35 m beyond its range
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1:
            if state.first_heartbeat_s == -math.inf:
                state.first_heartbeat_s = now
            state.heartbeat_s = now
            state.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "SYS_STATUS":
            state.prearm_ok = bool(msg.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)
        elif kind == "HOME_POSITION":
            state.home_set = True
        elif kind == "STATUSTEXT":
            text = msg.text.rstrip("\x00").strip()
            state.texts = [*state.texts[-19:], (msg.severity, text)]
            if self.on_text is not None:
                self.on_text(msg.severity, text)


async def open_gcs_link(port: int, system_id: int, streams: dict[int, int] | None = None) -> GcsLink:
    """A :class:`GcsLink` to PX4's GCS link on ``127.0.0.1:port`` (sent from a free loopback port)."""
    loop = asyncio.get_running_loop()
    _, protocol = await loop.create_datagram_endpoint(
        lambda: GcsLink(system_id, streams), local_addr=("127.0.0.1", 0), remote_addr=("127.0.0.1", port)
    )
    return protocol
