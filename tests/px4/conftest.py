"""The PX4 SITL fleet the tests in this folder share (marker ``px4``; docs/sitl.md).

The PX4 build is ``$FLEETCTL_PX4_SITL``, else ``../shared/px4-sitl`` beside the repository; without one
every test here is skipped, saying so. One fleet of four is booted for the module's tests (about 40 s)
and shared; they are one xdist group, run in a row on one worker, and the fleet stops after the last of
them rather than at the end of the session: idle, each PX4 SIH takes a tenth of a core (measured: 3 CPU-s
in 30 s), which the rest of the suite needs. Before each test it must be alive, landed, disarmed and
armable by PX4's own account. A vehicle left on the ground in a mode other than Hold, or still flying, is
tidied as a pilot would (px4-commander: land, then Hold); a fleet that is still not ready, or has lost a
PX4, is replaced by a new one. Either is reported as a warning at the end of the session, except a
vehicle that only came back to Offboard when Land disarmed it, as PX4 does (``SitlFleet.untidy``). A test
that fails because PX4 itself lost its simulated sensors ("No valid data from Baro 0": SIH stalled on a
busy machine, seen once in CI, the instance broken until restarted) runs once more on a fleet booted anew
(pytest-rerunfailures); every failure report carries the last warnings and errors of each PX4's own
console.
Right after boot, with stock parameters, the fleet records ``fleetctl preflight --json`` and then
``fleetctl params apply --yes`` (the issue's one command), which every flight here relies on.
"""

from __future__ import annotations

import re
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
            untidy, worth_a_note = fleet.untidy() if fleet.process.poll() is None else ("fleetctl sitl is gone", True)
            try:
                tidied = bool(untidy) and fleet.tidy()
            except RuntimeError as exc:  # a PX4 whose shell stopped answering (docs/sitl.md)
                untidy, tidied = f"{untidy}; tidying failed: {exc}", False
            if tidied and worth_a_note:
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


@pytest.fixture(scope="module")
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


PX4_CONSOLE_LINES = 12  # of each PX4's own WARN/ERROR lines, in the report of a failed test
BOOT_NOISE = re.compile(r"Parameter \w+ not found|no gyro selected")  # every boot of this build (its README)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    keeper = getattr(item, "funcargs", {}).get("px4_keeper")
    fleet = keeper.fleet if keeper is not None else None
    if report.when != "call" or not report.failed or fleet is None:
        return
    for k, path in enumerate(sorted(fleet.workdir.glob("*/px4.log"))):
        lines = [
            ln
            for ln in path.read_text(errors="replace").splitlines()
            if re.match(r"(WARN|ERROR)", ln) and not BOOT_NOISE.search(ln)
        ]
        report.sections.append((f"px4-{k} console ({path})", "\n".join(lines[-PX4_CONSOLE_LINES:]) or "(quiet)"))
