"""``fleetctl sitl``: real PX4 SITL (SIH) vehicles on loopback, for rehearsal and the tests against PX4.

A rehearsal tool beside ``sim/emulate/``: it may use ``sim/``, ``sensors/``, ``config`` and the
bottom floor, never ``flight/`` or ``drivers/`` (DESIGN.md "Layers"). ``launcher.py`` starts and
stops the PX4 processes, ``px4_links.py`` holds their MAVLink links' ports and the streams
turned off on them, ``readiness.py`` reads their second ground station link, ``uwb.py`` serves
UWB ranges computed from their positions, ``fleet_file.py`` writes the fleet file and
``command.py`` is the command. Ports and instances: docs/sitl.md.
"""
