"""What the protocol classes (core.sim_protocol, core.policy_protocol) hand back to their node.

A protocol takes events with the time passed in and returns a list of outputs; the node turns
each output into messages or log lines. Outputs are plain values, so a unit test reads them.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from typing import Any, Callable

LOG_FIRST = 5
LOG_EVERY = 100


def log_due(count: int) -> bool:
    """True for the counts a rate-limited log line is printed at: the first 5, then every
    100th (a 1 kHz stream of bad input prints about 10 lines a second, not a thousand)."""
    return count <= LOG_FIRST or count % LOG_EVERY == 0


@dataclass(frozen=True)
class Log:
    """One log line; level 'info', 'warning' or 'error'."""

    level: str
    text: str


def limited(counters, key: str, text: str, level: str = 'error') -> list[Log]:
    """Count `key` in `counters` (a collections.Counter) and return its log line when due."""
    counters[key] += 1
    count = counters[key]
    return [Log(level, f'{text} ({key} #{count})')] if log_due(count) else []


class Backlog:
    """Inputs that came before a node could check them (a DC before /map), kept in arrival
    order and handled once it can: each then gets the checks, and the error line, a later one
    gets, and the last good one wins. At most `maxlen`; older ones are dropped and counted."""

    def __init__(self, maxlen: int = 64):
        self.items = collections.deque()
        self.maxlen = maxlen
        self.dropped = 0

    def add(self, handler: Callable[..., Any], *args) -> None:
        if len(self.items) == self.maxlen:
            self.items.popleft()
            self.dropped += 1
        self.items.append((handler, args))

    def drain(self) -> int:
        """Call each handler in arrival order; returns how many were dropped before (the
        count starts again)."""
        items, self.items = self.items, collections.deque()
        dropped, self.dropped = self.dropped, 0
        for handler, args in items:
            handler(*args)
        return dropped


class RecentKeys:
    """The last `maxlen` keys seen: `first(key)` is True the first time a key comes (and keeps
    it), False when it is one of the recent ones (a message delivered twice)."""

    def __init__(self, maxlen: int = 256):
        self.order = collections.deque()
        self.keys = set()
        self.maxlen = maxlen

    def first(self, key) -> bool:
        if key in self.keys:
            return False
        self.keys.add(key)
        self.order.append(key)
        if len(self.order) > self.maxlen:
            self.keys.discard(self.order.popleft())
        return True


def agent_ns(agent: int) -> str:
    """'agent_3' for agent 3: the namespace of agent 3's topics (/agent_3/dc, ...) and node."""
    return f'agent_{int(agent)}'
