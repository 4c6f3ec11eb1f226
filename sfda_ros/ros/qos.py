"""Explicit QoS profiles of the topic contract (docs/ROS.md)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# /map, /agent_i/dc, /agent_i/adc: a late joiner gets the last message.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# The reader side of a latched topic that several nodes write (/agent_i/dc: the manager, `dc`,
# a fleet tool): KEEP_LAST applies to the reader's one history for all writers, so with depth 1
# the manager's own re-latched DC replaced an outsider's that had arrived but was not yet taken
# (its /map callback ran first) and the outsider's DC was lost. Writers keep depth 1 (a late
# joiner gets the newest of each); readers keep one sample per plausible writer and more.
LATCHED_READER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=16,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# /objects, /agents/poses, /agent_i/odom, /agent_i/goal_pose: every state / goal delivered in
# order; a small depth so a slow reader sees the newest state instead of a backlog.
STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# /fleet/asking: the decision requests, one just before each state. Deeper than the states: a
# reader that falls behind loses old states, and then their requests last (with the states'
# depth, a state whose request was lost was answered by every agent, the sim's case).
REQUESTS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=32,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# /sim/episode: summaries are rare; the last 100 stay available to a reader that joins late
# (transient local), so a slow discovery never loses an episode.
EPISODE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# /sim/summary: the typed copy of the latest episode only, so a reader that joins late (`ros2
# topic echo --once /sim/summary`) sees the newest episode first; the history is /sim/episode's.
SUMMARY = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# The record node's readers: deep enough that a recorder a little behind loses nothing (the
# latched one also takes up to 100 latched samples of a writer, all of /sim/episode's).
RECORD_LIVE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
RECORD_LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# /clock: as rclpy's time source subscribes to it (best effort is accepted by a reliable
# publisher, not the other way round, so publish reliable).
CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# /agent_i/dc from a publisher that does not latch (a plain `ros2 topic pub`, volatile by
# default, cannot match a transient-local reader): the same profile as STATE.
LIVE = STATE


def endpoint_events(kind: str, warn: bool = True):
    """`event_callbacks` of a publisher (kind 'pub') or subscription ('sub'): rclpy's default
    handlers (a warning on an incompatible QoS or type) when `warn`, none otherwise.

    Each handler is one more entity in every wait set a Python executor builds, and it builds
    one per wake-up: with 64 robots the two handlers of each per-robot endpoint were 70 % of
    fleet_bridge's wait set (about 930 entities) and most of its CPU. Per-agent endpoints keep
    the warnings for the first agent of a process only (robots and composed policies share
    their QoS settings, so a mismatch shows there).
    """
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    kinds = {'pub': PublisherEventCallbacks, 'sub': SubscriptionEventCallbacks}
    if kind not in kinds:
        raise ValueError(f"endpoint kind {kind!r}: expected 'pub' or 'sub'")
    return kinds[kind](use_default_callbacks=warn)
