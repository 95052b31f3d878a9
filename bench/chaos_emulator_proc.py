"""The emulator of one chaos run, in a process of its own: ``fleetctl emulate``'s MAVLink vehicles
and their lasers and UWB modules on loopback, flying the run's fault schedule, the truth recorded.

    python -m bench.chaos_emulator_proc SPEC_JSON

SPEC_JSON: ``{"vehicles", "base_port", "scenario", "seed", "schedule", "fleet_toml", "truth"}``.
Writes the fleet file that flies it to ``fleet_toml``, then prints ``ready``. Until SIGTERM it
appends the World's truth to ``truth`` at 20 Hz, a JSON line each: ``wall`` (``time.time()``),
``world`` (the World's own time of the sample, s: the wall stamp jitters against it), ``ned``
(per vehicle, metres from the simulator's origin), ``armed`` (per vehicle, as its autopilot model
has it); on SIGTERM a last line ``onsets``: each fault's index and the ``wall`` time it began.
"""

from __future__ import annotations

import asyncio
import json
import signal
import sys
import threading
import time
from pathlib import Path

from bench.emulator_proc import serve_sensors
from fleetctl.sim.emulate.emulator import Emulator, StartupModel
from fleetctl.sim.faults import FaultSchedule

TRUTH_HZ = 20.0


def main(argv: list[str]) -> int:
    spec = json.loads(argv[0])
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    emulator = Emulator(spec["vehicles"], spec["base_port"], spec["scenario"], spec["seed"], start="square",
                        startup=StartupModel(settle_s=0.5, first_arm_denied=False),
                        schedule=FaultSchedule.from_dict(spec["schedule"]))
    emulator.start()
    wall0 = time.time() - emulator.now_s()  # wall time of the World's t = 0
    recorder = threading.Thread(target=_record, args=(emulator, Path(spec["truth"]), stop), daemon=True)
    recorder.start()
    try:
        return asyncio.run(serve_sensors(emulator, spec["base_port"], Path(spec["fleet_toml"]), stop))
    finally:
        stop.set()
        recorder.join(2.0)
        emulator.stop()
        onsets = {str(k): wall0 + t for k, t in emulator.world.faults.onsets_s.items()}
        with Path(spec["truth"]).open("a", encoding="utf-8") as f:
            f.write(json.dumps({"onsets": onsets}) + "\n")


def _record(emulator: Emulator, path: Path, stop: threading.Event) -> None:
    with path.open("w", encoding="utf-8") as f:
        while not stop.wait(1.0 / TRUTH_HZ):
            truth = emulator.truth()
            ned = [[round(float(x), 3) for x in p] for p in truth.pos_ned_m]
            f.write(json.dumps({"wall": time.time(), "world": round(truth.t_s, 4), "ned": ned,
                                "armed": list(truth.armed)}) + "\n")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
