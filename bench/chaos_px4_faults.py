"""The px4 catalogue's faults made on real PX4 SITL, with PX4's own knobs (../shared/px4-sitl/README.md):

| fault | made by | undone by |
|---|---|---|
| ``laser_stuck`` | ``px4-param set SIH_DISTSNSR_OVR <m>`` | the value before (-1: the real reading) |
| ``gnss_lost`` | ``px4-param set SIM_GPS_USED 2`` (EKF2 drops GNSS) | the value before (10) |
| ``battery_drain`` | ``SIM_BAT_MIN_PCT <value>``, then ``SIM_BAT_DRAIN 5`` (20 %/s) | the values before |
| ``link_freeze`` | SIGSTOP of that PX4 (the whole autopilot) | SIGCONT to its main thread (``SitlFleet.resume``) |
| ``pilot_takeover`` | ``px4-commander mode posctl`` (``auto:loiter`` if PX4 stays in Offboard) | nothing |

PX4 v1.15's battery simulator takes ``dt / SIM_BAT_DRAIN`` off the charge each step while armed,
floored at ``SIM_BAT_MIN_PCT`` (src/modules/simulation/battery_simulator/BatterySimulator.cpp), so
the drain starts from whatever charge the flight has left and a raised floor never refills it.

:class:`Px4Faults` applies one run's schedule: each fault at its time after the mission's first
tick, undone at its end; what is left (for good) is undone by :meth:`Px4Faults.undo_sensors` when
the fleet's landing begins (a laser stuck through the landing fools PX4's own land detector,
docs/safety.md) and by :meth:`Px4Faults.restore` after the flight, which also puts back every
knob the run touched and checks it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

from bench.px4_fleet import SitlFleet, wait_for
from bench.px4_state import NAV_LOITER, NAV_OFFBOARD, NAV_POSCTL, listener_fields
from fleetctl.sim.faults import DRAIN_PCT_S, Fault, FaultKind

__all__ = ["KNOBS", "Px4Faults", "knob_settings"]

KNOBS = ("SIH_DISTSNSR_OVR", "SIM_GPS_USED", "SIM_BAT_DRAIN", "SIM_BAT_MIN_PCT")
GPS_LOST_SATELLITES = 2
DRAIN_S = 100.0 / DRAIN_PCT_S  # SIM_BAT_DRAIN: full to empty in 5 s
# px4-commander's names and the vehicle_status.nav_state each gives: Position, else Hold
TAKEOVER_MODES = (("posctl", NAV_POSCTL), ("auto:loiter", NAV_LOITER))
BATTERY_READ_S = 0.5  # how often PX4's charge of a drained vehicle is read


def knob_settings(fault: Fault) -> list[tuple[str, float]]:
    """The params that make ``fault`` on PX4 SITL, in the order they are set (none: not a knob)."""
    K = FaultKind
    if fault.kind is K.LASER_STUCK:
        return [("SIH_DISTSNSR_OVR", round(fault.value, 3))]
    if fault.kind is K.GNSS_LOST:
        return [("SIM_GPS_USED", float(GPS_LOST_SATELLITES))]
    if fault.kind is K.BATTERY_DRAIN:  # the floor first: a drain under the old 50 % floor would stop there
        return [("SIM_BAT_MIN_PCT", round(fault.value, 3)), ("SIM_BAT_DRAIN", DRAIN_S)]
    return []


@dataclass
class Px4Faults:
    """One run's faults on ``fleet``; ``baseline[k][name]``: each knob's value before the campaign."""

    fleet: SitlFleet
    faults: tuple[Fault, ...]
    baseline: dict[int, dict[str, float]]
    min_battery_pct: float = 25.0  # [safety]: a drain is under way from the knobs, low from PX4's own report
    onsets_wall: dict[int, float] = field(default_factory=dict)  # fault index -> time.time() it took effect
    # a drain's index -> when PX4's own battery_status.remaining first read under min_battery_pct
    low_wall: dict[int, float] = field(default_factory=dict)
    ends_wall: dict[int, float] = field(default_factory=dict)  # fault index -> time.time() it was undone
    _battery_read: float = 0.0
    notes: list[str] = field(default_factory=list)  # what PX4 refused or failed
    _undone: set[int] = field(default_factory=set)
    _frozen: set[int] = field(default_factory=set)  # vehicles under SIGSTOP

    def step(self, mission_s: float, landing: bool) -> None:
        """Apply what is due ``mission_s`` after the mission's first tick, undo what has ended;
        nothing new once the fleet is ``landing``."""
        for i, f in enumerate(self.faults):
            if knob_settings(f) and f.vehicle in self._frozen:
                continue  # PX4's shell does not answer a frozen PX4: after its return
            if i not in self.onsets_wall and i not in self._undone and not landing and f.start_s <= mission_s:
                self._apply(i, f)
            if i in self.onsets_wall and i not in self._undone and mission_s >= f.end_s:
                self._undo(i, f)
        if not landing:  # a charge read low in the landing asks nothing more of fleetctl
            self._watch_batteries()

    def _watch_batteries(self) -> None:
        """Every :data:`BATTERY_READ_S`, PX4's own charge of each drained vehicle until it reads low.

        PX4 does not report SIH's simulated charge: its battery library filters the voltage and
        adds back a load drop in proportion to the throttle (BAT1_V_LOAD_DROP, src/lib/battery/
        battery.cpp), so in flight it reads the charge high and falls slowly to it (measured here:
        a drain to 14 % at 20 %/s read low by PX4 24 s later, after the landing). What fleetctl
        can be asked to tell is PX4's own reading."""
        now = time.time()
        due = [i for i, f in enumerate(self.faults) if f.kind is FaultKind.BATTERY_DRAIN and i in self.onsets_wall
               and i not in self.low_wall and f.vehicle not in self._frozen]
        if not due or now - self._battery_read < BATTERY_READ_S:
            return
        self._battery_read = now
        for i in due:
            k = self.faults[i].vehicle
            fields = listener_fields(self.fleet.client(k, "listener", "battery_status", "-n", "1").stdout)
            if "remaining" in fields and float(fields["remaining"]) * 100.0 < self.min_battery_pct:
                self.low_wall[i] = now

    def onset_wall(self, i: int) -> float | None:
        """When fault ``i`` began as fleetctl can see it: a drain once PX4 reads the charge low."""
        if self.faults[i].kind is FaultKind.BATTERY_DRAIN:
            return self.low_wall.get(i)
        return self.onsets_wall.get(i)

    def as_flown(self, started_wall: float) -> list[tuple[Fault, float | None]]:
        """Each fault as it was flown, in a flight log's seconds (``t = wall - started_wall``):
        from its onset to its undoing (inf: it lasted past the flight), with that onset (None:
        never made, or a drain PX4 never read low)."""
        flown: list[tuple[Fault, float | None]] = []
        for i, f in enumerate(self.faults):
            onset = self.onset_wall(i)
            if onset is None:
                flown.append((f, None))
                continue
            end = self.ends_wall.get(i)
            start_s = onset - started_wall
            end_s = math.inf if end is None or f.kind is FaultKind.BATTERY_DRAIN else max(end - started_wall, start_s)
            flown.append((replace(f, start_s=start_s, end_s=end_s), start_s))
        return flown

    def undo_sensors(self) -> None:
        """The fleet is landing: the knobs' lies end (the battery's stays, as a real one would)."""
        for i, f in enumerate(self.faults):
            frozen = knob_settings(f) and f.vehicle in self._frozen
            if i in self.onsets_wall and i not in self._undone and f.kind is not FaultKind.BATTERY_DRAIN and not frozen:
                self._undo(i, f)

    def restore(self) -> list[str]:
        """Every fault undone, every knob the run touched back to its baseline; what did not come back."""
        self.thaw()
        for i, f in enumerate(self.faults):
            if i in self.onsets_wall and i not in self._undone:
                self._undo(i, f)
        wrong = []
        for k in sorted({f.vehicle for f in self.faults if knob_settings(f)}):
            for name in KNOBS:
                want = self.baseline[k][name]
                if not math.isclose(self.fleet.param(k, name), want, abs_tol=1e-3):
                    self._set(k, name, want)
                    if not math.isclose(self.fleet.param(k, name), want, abs_tol=1e-3):
                        wrong.append(f"px4-{k} {name} is not back to {want:g}")
        return wrong

    def thaw(self) -> None:
        """Every PX4 this run froze, continued (its freeze undone)."""
        for i, f in enumerate(self.faults):
            if f.kind is FaultKind.LINK_FREEZE and i in self.onsets_wall and i not in self._undone:
                self._undo(i, f)
        for k in sorted(self._frozen):
            self.fleet.resume(k)
        self._frozen.clear()

    def _apply(self, i: int, f: Fault) -> None:
        """Make fault ``i``; its onset is the moment before the command that made it (strict)."""
        k = f.vehicle
        at: float | None = time.time()
        if f.kind is FaultKind.LINK_FREEZE:
            self.fleet.freeze(k)
            self._frozen.add(k)
        elif f.kind is FaultKind.PILOT_TAKEOVER:
            at = self._take_over(k)
        elif not all(self._set(k, name, value) for name, value in knob_settings(f)):
            at = None
        if at is not None:
            self.onsets_wall[i] = at
        else:
            self._undone.add(i)  # never made: not judged (no onset)

    def _take_over(self, k: int) -> float | None:
        """A pilot's switch out of Offboard: Position mode, or Hold where PX4 refuses Position
        (it needs manual control, and SITL has no stick); the time of the switch PX4 followed
        (its nav_state is that mode within a second), None if it followed none or the vehicle
        was not in Offboard (held or landing already: no takeover of fleetctl's)."""
        try:
            for mode, nav in TAKEOVER_MODES:
                # asked again before each switch: the refused Position takes a second, in which fleetctl
                # may hold the vehicle itself (chaos px4 seed 19: its Hold 20 ms before the pilot's)
                if self.fleet.state(k, where=False).nav_state != NAV_OFFBOARD:
                    self.notes.append(f"px4-{k} not in Offboard at the takeover's {mode}: not made")
                    return None
                at = time.time()
                done = self.fleet.client(k, "commander", "mode", mode)
                if done.returncode == 0 and wait_for(lambda n=nav: self.fleet.state(k, where=False).nav_state == n,
                                                     1.0, 0.1):
                    return at
                said = (done.stdout + done.stderr).strip()[-160:]
                self.notes.append(f"px4-{k} did not follow mode {mode}: {said}".rstrip(": "))
        except RuntimeError as exc:  # the shell did not answer: as good as not taken
            self.notes.append(f"px4-{k} at the takeover: {exc}")
        return None

    def _undo(self, i: int, f: Fault) -> None:
        self._undone.add(i)
        self.ends_wall[i] = time.time()
        k = f.vehicle
        if f.kind is FaultKind.LINK_FREEZE:
            if k in self._frozen:
                self.fleet.resume(k)
                self._frozen.discard(k)
            return
        for name, _ in knob_settings(f):
            if name != "SIM_BAT_MIN_PCT":  # a higher floor would not refill it; restore() puts it back
                self._set(k, name, self.baseline[k][name])

    def _set(self, k: int, name: str, value: float) -> bool:
        if k in self._frozen:
            self.notes.append(f"px4-{k} {name} not set to {value:g}: the autopilot is frozen")
            return False
        done = self.fleet.client(k, "param", "set", name, f"{value:g}")
        if done.returncode != 0:
            self.notes.append(f"px4-{k} param set {name} {value:g}: {(done.stdout + done.stderr).strip()[-200:]}")
        return done.returncode == 0
