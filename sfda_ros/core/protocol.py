"""What the protocol classes (core.sim_protocol, core.policy_protocol) hand back to their node.

A protocol takes events with the time passed in and returns a list of outputs; the node turns
each output into messages or log lines. Outputs are plain values, so a unit test reads them.
"""

from __future__ import annotations

from dataclasses import dataclass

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
