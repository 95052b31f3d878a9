"""PX4's ROMFS (a build's ``etc/``) for instances from 10 on: a copy whose API link keeps its own port.

PX4 v1.15's ``etc/init.d-posix/px4-rc.mavlink`` sends instance ``i``'s API/offboard link to UDP
``14540 + i``, except from ``i = 10`` on: ``[ "$px4_instance" -gt 9 ] &&
udp_offboard_port_remote=14549``, so instances 9, 10, 11, ... would all send to one port and one
MAVSDK would hear several vehicles there. ``../shared/px4-sitl/README.md`` gives the remedy: an
``etc/`` of one's own with that line changed. :func:`romfs_for` makes it once per fleet folder (the
build's own ``etc/`` is left alone, and read-only in ``../shared``), so instance ``i`` sends to
``14540 + i`` for every ``i`` up to :data:`MAX_INSTANCE`; below 10 the build's ``etc/`` is used as it
is. PX4's other links keep their ports (``14580 + i``, ``18570 + i``, ``14280 + i``, ``13030 + i``,
``19450 + i`` and their remotes): none of them meets another's below ``i = 40``.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

__all__ = ["MAX_INSTANCE", "SHARED_PORT_LINE", "RomfsError", "romfs_for"]

MAX_INSTANCE = 39  # from 40 on, 14540 + i meets 14580 + (i - 40), the API link's own listening port
STOCK_LAST_OWN_PORT = 9  # PX4's script gives instances 0..9 their own API port
SHARED_PORT_LINE = '[ "$px4_instance" -gt 9 ] && udp_offboard_port_remote=14549'
_MAVLINK_RC = Path("init.d-posix") / "px4-rc.mavlink"


class RomfsError(RuntimeError):
    """The build's API link lines are not the ones this copy knows how to change."""


def romfs_for(build: Path, instances: list[int], folder: Path) -> Path:
    """The ``etc/`` to start ``instances`` with: the build's when all are below 10, else
    ``folder/etc``, a copy of it without the shared-port line (made once, writable)."""
    etc = build / "etc"
    if max(instances, default=0) <= STOCK_LAST_OWN_PORT:
        return etc
    own = folder / "etc"
    rc = own / _MAVLINK_RC
    if not rc.is_file():
        shutil.copytree(etc, own, symlinks=True, copy_function=shutil.copyfile, dirs_exist_ok=True)
        for root, dirs, _ in os.walk(own):  # copytree keeps the folders' modes: ../shared's are read-only
            for name in dirs:
                os.chmod(Path(root) / name, 0o755)
        os.chmod(own, 0o755)
    lines = rc.read_text(encoding="utf-8").splitlines(keepends=True)
    shared = [n for n, line in enumerate(lines) if line.startswith(SHARED_PORT_LINE)]
    for n in shared:  # the whole line, its comment too
        lines[n] = "# fleetctl sitl: every instance its own API port, 14540 + i\n"
    text = "".join(lines)
    if shared:
        rc.write_text(text, encoding="utf-8")
    elif "udp_offboard_port_remote=$((14540+px4_instance))" not in text:
        raise RomfsError(f"{etc / _MAVLINK_RC}: not PX4 v1.15's API link lines; cannot give instances "
                           f"{', '.join(str(i) for i in instances if i > STOCK_LAST_OWN_PORT)} their own ports")
    return own
