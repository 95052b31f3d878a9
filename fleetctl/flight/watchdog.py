"""The dead-man watchdog: a stalled mission loop must not leave the fleet flying its last velocity.

MAVSDK resends the last offboard setpoint by itself at 20 Hz (SENSORS.md; MAVSDK
offboard_impl.cpp), so when fleetctl's loop stalls (a blocked event loop, a dead task) PX4 keeps
receiving setpoints and its own offboard-loss failsafe (COM_OF_LOSS_T) never fires. The watchdog
is a thread, independent of the asyncio loop: the loop calls :meth:`Watchdog.kick` once per
completed tick; when no kick came for ``timeout_s`` (default 0.3 s) the watchdog calls
``emergency_halt()`` on every vehicle (zero velocity, then Hold; thread-safe and quick: it sends,
and returns a future of the autopilot's answer, see ``vehicle.py``), every vehicle's before it
waits for any answer, all from its one thread, and records a :class:`WatchdogTrip` per vehicle
saying why and what happened.

After tripping it stays quiet until the next kick (the loop is alive again); a later stall trips
it again. Times are ``time.monotonic()`` seconds: a stall is a wall-clock matter, also when the
flight itself runs on a simulated clock.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass

from fleetctl.vehicle import Vehicle, VehicleError

__all__ = ["HALT_ANSWER_S", "Watchdog", "WatchdogTrip"]

HALT_ANSWER_S = 10.0  # how long the Holds' answers are awaited, all together


@dataclass(frozen=True, slots=True)
class WatchdogTrip:
    """What the watchdog did to one vehicle, and why."""

    vehicle_id: str
    stamp_s: float  # monotonic time of the trip
    stale_s: float  # how long the loop had been silent
    halted: bool  # zero velocity + Hold were sent and accepted
    text: str  # for the flight log's event line

    @property
    def level(self) -> str:
        return "error" if not self.halted and "failed" in self.text else "warning"


class Watchdog:
    """Kick it every tick; if the kicks stop for ``timeout_s``, it halts every vehicle.

    ``on_trip`` (optional) is called from the watchdog's thread with each trip, so it must be
    thread-safe (``loop.call_soon_threadsafe``, a queue, a list append); :meth:`drain` returns the
    trips not yet drained, for the loop to log once it runs again.
    """

    def __init__(
        self,
        vehicles: Sequence[Vehicle],
        timeout_s: float = 0.3,
        on_trip: Callable[[WatchdogTrip], None] | None = None,
        poll_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout_s: expected > 0, got {timeout_s}")
        self.vehicles = list(vehicles)
        self.timeout_s = timeout_s
        self.on_trip = on_trip
        self.poll_s = poll_s if poll_s is not None else min(0.02, timeout_s / 10)
        self._clock = clock
        self._lock = threading.Lock()
        self._last_kick_s = clock()
        self._tripped = False
        self._trips: list[WatchdogTrip] = []
        self._undrained = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- the loop's side -----------------------------------------------------------------

    def start(self) -> Watchdog:
        """Start watching; counts as a first kick."""
        if self._thread is not None:
            raise RuntimeError("watchdog already started")
        self.kick()
        self._thread = threading.Thread(target=self._run, name="fleetctl-watchdog", daemon=True)
        self._thread.start()
        return self

    def kick(self) -> None:
        """A tick completed: the loop is alive. Re-arms a tripped watchdog."""
        with self._lock:
            self._last_kick_s = self._clock()
            self._tripped = False

    def stop(self) -> None:
        """Stop watching (on every exit path, before the vehicles are closed)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)

    def __enter__(self) -> Watchdog:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def tripped(self) -> bool:
        """True from a trip until the next kick."""
        with self._lock:
            return self._tripped

    @property
    def trips(self) -> list[WatchdogTrip]:
        """Every trip so far, oldest first."""
        with self._lock:
            return list(self._trips)

    def drain(self) -> list[WatchdogTrip]:
        """The trips recorded since the last drain, oldest first."""
        with self._lock:
            new = self._trips[len(self._trips) - self._undrained :] if self._undrained else []
            self._undrained = 0
            return new

    # --- the thread ----------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.wait(self.poll_s):
            with self._lock:
                stale_s = self._clock() - self._last_kick_s
                due = not self._tripped and stale_s >= self.timeout_s
                if due:
                    self._tripped = True
            if due:
                self._halt_all(stale_s)

    def _halt_all(self, stale_s: float) -> None:
        """Every vehicle's zero velocity and Hold go out before any answer is awaited: one slow
        link must not delay the others'."""
        stamp = self._clock()
        why = f"no completed tick for {stale_s:.2f} s"
        started = [(v, _start_halt(v)) for v in self.vehicles]
        deadline = time.monotonic() + HALT_ANSWER_S
        for vehicle, halt in started:
            trip = WatchdogTrip(vehicle.id, stamp, stale_s, *_outcome(halt, why, deadline))
            with self._lock:
                self._trips.append(trip)
                self._undrained += 1
            if self.on_trip is not None:
                self.on_trip(trip)


def _start_halt(vehicle: Vehicle) -> Future[bool]:
    try:
        return vehicle.emergency_halt()
    except Exception as exc:  # noqa: BLE001 - one vehicle's bug must not stop the others
        failed: Future[bool] = Future()
        failed.set_exception(exc)
        return failed


def _outcome(halt: Future[bool], why: str, deadline: float) -> tuple[bool, str]:
    """(halted, text) of one vehicle's trip."""
    try:
        acted = halt.result(timeout=max(0.0, deadline - time.monotonic()))
    except FutureTimeout:
        return False, f"{why}; halt failed: no answer to Hold within {HALT_ANSWER_S:g} s"
    except VehicleError as exc:
        return False, f"{why}; halt failed: {exc}"
    except Exception as exc:  # noqa: BLE001
        return False, f"{why}; halt failed: {type(exc).__name__}: {exc}"
    return acted, f"{why}; zero velocity, then Hold" if acted else f"{why}; not in offboard, left alone"
