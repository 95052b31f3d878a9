"""One MAVLink system id per vehicle: the rule, for every backend and for preflight.

Two vehicles that report the same system id cannot be told apart on a shared MAVLink network
(a ground station merges them), so ``connect_fleet`` refuses them and preflight fails them, with
the one message below.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["system_id_clashes"]


def system_id_clashes(links: Iterable[tuple[str, str, int | None]]) -> dict[str, str]:
    """Vehicle id -> why it clashes, for each vehicle whose system id an earlier one reported.

    ``links``: (vehicle id, link, system id or None when not known), in fleet-file order.
    """
    first: dict[int, tuple[str, str]] = {}
    clashes = {}
    for vid, link, system_id in links:
        if system_id is None:
            continue
        if system_id in first:
            other, other_link = first[system_id]
            clashes[vid] = (
                f"{link} reports MAVLink system id {system_id}, already taken by {other} ({other_link}); "
                "give every vehicle its own MAV_SYS_ID"
            )
        else:
            first[system_id] = (vid, link)
    return clashes
