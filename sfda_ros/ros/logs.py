"""Log lines of the nodes: core.protocol.Log lines at their level, and rate-limited lines.

A node that logs through `log_limited` holds `counters` (a collections.Counter, or a protocol's
counters): the counts its status and episode summaries report, and the rate limit's state.
"""

from __future__ import annotations


def log_line(node, line) -> None:
    """Log a core.protocol.Log line at its level."""
    # One call line per severity: rclpy's logger refuses a call site whose severity changes
    # between calls ("Logger severity cannot be changed between calls").
    logger = node.get_logger()
    if line.level == 'info':
        logger.info(line.text)
    elif line.level == 'warning':
        logger.warning(line.text)
    else:
        logger.error(line.text)


def log_limited(node, key: str, text: str, level: str = 'error') -> int:
    """Count `key` in node.counters and log `text` when core.protocol.log_due says so (the
    first 5 times, then every 100th). Returns the count."""
    from sfda_ros.core.protocol import limited
    for line in limited(node.counters, key, text, level):
        log_line(node, line)
    return node.counters[key]
