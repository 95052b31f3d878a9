"""A simulated radio link between PX4 and fleetctl: delay, jitter, loss in bursts, reordering and a
(shared) bandwidth limit, seeded, each direction apart, counting what it did.

``spec.py`` the parameter objects and the one-line spec; ``channel.py`` the model, sans I/O;
``relay.py`` the UDP relay; ``traffic.py`` its tally of MAVLink frames by message and second;
``session.py`` routes from a fleet file and :func:`run_radio`.
"""

from fleetctl.sim.radio.channel import Air, Channel, ChannelCounts
from fleetctl.sim.radio.relay import RadioRelay, Route, open_relay
from fleetctl.sim.radio.session import RadioRouteError, counts_text, fleet_routes, relayed_fleet_text, run_radio
from fleetctl.sim.radio.spec import Direction, RadioLink, RadioSpec, RadioSpecError, parse_radio_spec
from fleetctl.sim.radio.traffic import Traffic, mavlink_frames

__all__ = [
    "Air",
    "Channel",
    "ChannelCounts",
    "Direction",
    "RadioLink",
    "RadioRelay",
    "RadioRouteError",
    "RadioSpec",
    "RadioSpecError",
    "Route",
    "Traffic",
    "counts_text",
    "fleet_routes",
    "mavlink_frames",
    "open_relay",
    "parse_radio_spec",
    "relayed_fleet_text",
    "run_radio",
]
