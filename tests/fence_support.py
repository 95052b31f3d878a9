"""PX4's fence on emulated vehicles as ``fleetctl params apply`` leaves it, for tests that start from
an already configured fleet (stock emulated PX4 has GF_MAX_HOR_DIST = GF_MAX_VER_DIST = 0: off)."""

from __future__ import annotations

from fleetctl.config import FleetConfig
from fleetctl.config.px4_fence import fences_at_rest
from fleetctl.sim.emulate.emulator import Emulator

__all__ = ["apply_px4_fence"]


def apply_px4_fence(emu: Emulator, config: FleetConfig | None = None) -> list[dict[str, int | float]]:
    """Set every emulated PX4's GF_* from ``config``'s ``[safety]`` (the defaults) and where each
    vehicle stands now; returns what each was given."""
    config = config or FleetConfig()

    def apply(fleet) -> list[dict[str, int | float]]:  # noqa: ANN001 - the emulator's SimWorld
        fences = fences_at_rest(config.safety, config.mission, fleet.world.pos_ned_m[:, :2])
        values = [fence.applied() for fence in fences]
        for vehicle, applied in zip(emu.vehicles, values, strict=True):
            vehicle.params_extra.update({name: float(value) for name, value in applied.items()})
        return values

    return emu.with_world(apply)  # type: ignore[return-value]
