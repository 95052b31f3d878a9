"""The PX4 SITL fleet the tests in this folder share (marker ``px4``; docs/sitl.md).

The PX4 build is ``$FLEETCTL_PX4_SITL``, else ``../shared/px4-sitl`` beside the repository; without
one every test here is skipped, saying so. One fleet of four is booted per test session (about
40 s) and shared: before each test it must be alive, landed, disarmed and armable by PX4's own
account. A vehicle left on the ground in a mode other than Hold, or still flying, is tidied as a
pilot would (px4-commander: land, then Hold); a fleet that is still not ready, or has lost a PX4,
is replaced by a new one. Either is reported as a warning at the end of the session. Right after
boot, with stock parameters, the fleet records ``fleetctl preflight --json`` and then
``fleetctl params apply --yes`` (the issue's one command), which every flight here relies on.
"""

from __future__ import annotations

import warnings

import pytest
from px4_support import SitlFleet

from fleetctl.sitl.launcher import SitlError, find_px4_build


class FleetKeeper:
    def __init__(self, tmp_path_factory: pytest.TempPathFactory) -> None:
        self.factory = tmp_path_factory
        self.fleet: SitlFleet | None = None
        self.boots = 0
        self.notes: list[str] = []  # a fleet tidied or given up, and why (shown at the end of the session)

    def get(self) -> SitlFleet:
        fleet = self.fleet
        if fleet is not None:
            untidy = fleet.untidy() if fleet.process.poll() is None else "fleetctl sitl is gone"
            if untidy and fleet.tidy():
                self.notes.append(f"the fleet needed tidying before the next test: {untidy}")
            if why := fleet.not_ready():
                self.notes.append(f"a PX4 fleet was booted again: {why} (before tidying: {untidy or 'tidy'})")
                fleet.stop()
                fleet = None
        if fleet is None:
            fleet = self.fleet = self._boot()
        return fleet

    def _boot(self) -> SitlFleet:
        self.boots += 1
        fleet = SitlFleet(self.factory.mktemp(f"px4-fleet-{self.boots}"))
        fleet.start()
        try:
            stock = fleet.fleet_file("stock")
            fleet.records["stock preflight"] = fleet.fleetctl("preflight", "-c", str(stock), "--json", timeout_s=60)
            applied = fleet.fleetctl("params", "apply", "-c", str(stock), "--yes", timeout_s=60)
            fleet.records["params apply"] = applied
            assert applied.returncode == 0, applied.stdout + applied.stderr
        except BaseException:
            fleet.stop()
            raise
        return fleet

    def close(self) -> None:
        if self.fleet is not None:
            self.fleet.stop()


@pytest.fixture(scope="session")
def px4_keeper(tmp_path_factory):
    try:
        find_px4_build()
    except SitlError as exc:
        pytest.skip(f"no PX4 SITL build ({exc})")
    keeper = FleetKeeper(tmp_path_factory)
    yield keeper
    keeper.close()
    for note in keeper.notes:
        warnings.warn(note, stacklevel=1)


@pytest.fixture
def px4(px4_keeper) -> SitlFleet:
    """The shared fleet, alive, landed, disarmed and armable."""
    return px4_keeper.get()
