"""The radio's model, sans I/O: a datagram in at time t, its delivery time out (or None: lost).

:class:`Air` is the radio's serial rate: datagrams wait their turn (first come, first sent), each
occupies the air for its bytes at ``bytes_per_s``, and one that would wait more than the queue
allows is dropped as the radio's full buffer drops it. One :class:`Air` may serve both directions
of several vehicles (a shared radio). :class:`Channel` is one direction of one link: the air, then
the loss draw, then the delay; each owns its seeded generator, so one direction's draws never
shift the other's.

Loss in bursts of k: in the good state each datagram starts a burst with probability p, and a burst
loses that datagram and the k - 1 after it. A cycle is (1 - p) / p good datagrams on average, then
k lost, so the long-run loss is L = k / ((1 - p) / p + k), whence p = L / (k (1 - L) + L); k = 1 is
independent loss with p = L. Two bursts may follow each other, so a run of losses is a multiple of k.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fleetctl.sim.radio.spec import RadioLink

__all__ = ["Air", "Channel", "ChannelCounts"]


@dataclass
class Air:
    """A radio's air time: ``bytes_per_s``, and at most ``queue_s`` of waiting for it."""

    bytes_per_s: float
    queue_s: float
    busy_until_s: float = -np.inf
    bytes_sent: int = 0

    def transmit(self, t_s: float, size: int) -> float | None:
        """When a datagram of ``size`` bytes offered at ``t_s`` has left the radio; None if dropped."""
        start = max(t_s, self.busy_until_s)
        if start - t_s > self.queue_s:
            return None
        self.busy_until_s = start + size / self.bytes_per_s
        self.bytes_sent += size
        return self.busy_until_s


@dataclass
class ChannelCounts:
    """What one direction did, counted: ``lost`` by the loss draw, ``overflowed`` by a full radio."""

    received: int = 0
    bytes_received: int = 0
    lost: int = 0
    overflowed: int = 0
    delivered: int = 0  # scheduled for delivery
    overtaken: int = 0  # delivered before one that came earlier (reordering)
    delay_sum_s: float = 0.0
    delay_max_s: float = 0.0

    @property
    def loss(self) -> float:
        return (self.lost + self.overflowed) / self.received if self.received else 0.0

    @property
    def delay_mean_ms(self) -> float:
        return 1000 * self.delay_sum_s / self.delivered if self.delivered else 0.0


@dataclass
class Channel:
    """One direction of one link; :meth:`admit` each datagram in arrival order."""

    link: RadioLink
    rng: np.random.Generator
    air: Air | None = None
    counts: ChannelCounts = field(default_factory=ChannelCounts)
    _burst_left: int = 0
    _last_delivery_s: float = -np.inf

    @classmethod
    def seeded(cls, link: RadioLink, stream: int, air: Air | None = None) -> Channel:
        """A channel whose draws are ``link.seed``'s and this ``stream``'s (a direction of a vehicle) only."""
        return cls(link, np.random.default_rng([link.seed, stream]), air)

    @property
    def start_probability(self) -> float:
        loss, k = self.link.loss, self.link.burst
        return loss / (k * (1 - loss) + loss)

    def admit(self, t_s: float, size: int) -> float | None:
        """The delivery time of a datagram of ``size`` bytes that arrived at ``t_s``; None if it is lost."""
        c = self.counts
        c.received += 1
        c.bytes_received += size
        sent = t_s if self.air is None else self.air.transmit(t_s, size)
        if sent is None:
            c.overflowed += 1
            return None
        if self._lost():
            c.lost += 1
            return None
        link = self.link
        delay_s = (link.delay_ms + link.jitter_ms * self.rng.uniform(-1.0, 1.0)) / 1000
        at = sent + delay_s
        if not link.reorder:
            at = max(at, self._last_delivery_s)  # in order: never before the one ahead of it
        elif at < self._last_delivery_s:
            c.overtaken += 1
        self._last_delivery_s = max(self._last_delivery_s, at)
        c.delivered += 1
        c.delay_sum_s += at - t_s
        c.delay_max_s = max(c.delay_max_s, at - t_s)
        return at

    def _lost(self) -> bool:
        if self._burst_left > 0:
            self._burst_left -= 1
            return True
        if self.link.loss > 0 and self.rng.random() < self.start_probability:
            self._burst_left = self.link.burst - 1
            return True
        return False
