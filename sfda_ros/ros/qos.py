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

# /sim/episode: summaries are rare; the last 100 stay available to a reader that joins late
# (transient local), so a slow discovery never loses an episode.
EPISODE = QoSProfile(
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


def sample_key(info) -> tuple | None:
    """What tells one sample apart on every supported rclpy: (source timestamp, publication
    sequence number) of a message info (a subscription callback's second argument); one sample
    delivered to two readers has the same key. None where the middleware gives no timestamp.
    (Jazzy's rclpy 7 has no publisher GID in the message info; Kilted's rclpy 9 has: the
    behaviour must not depend on it.)"""
    stamp = (info or {}).get('source_timestamp')
    if not stamp:
        return None
    return int(stamp), (info or {}).get('publication_sequence_number')


def subscribe_any_durability(node, msg_type, topic: str, callback, keep: int = 256):
    """Subscribe `callback(msg)` to `topic` for latched *and* volatile publishers, each message
    once.

    A transient-local reader gets the latched sample of a late-joined publisher but cannot match
    a volatile writer; a volatile reader matches both. Two readers, then, and a latched writer's
    new samples reach both: the second delivery of a sample (the same `sample_key`, among the
    last `keep`) is dropped, whichever reader had it first.
    """
    from sfda_ros.core.protocol import RecentKeys
    topic = node.resolve_topic_name(topic)
    seen = RecentKeys(keep)

    def once(msg, info):
        key = sample_key(info)
        if key is None or seen.first(key):
            callback(msg)

    from rclpy.event_handler import SubscriptionEventCallbacks
    # A volatile writer is "incompatible" with the latched reader by design (the live reader
    # takes it): no warning for that.
    quiet = SubscriptionEventCallbacks(incompatible_qos=lambda _event: None)
    return (node.create_subscription(msg_type, topic, once, LATCHED_READER,
                                     event_callbacks=quiet),
            node.create_subscription(msg_type, topic, once, LIVE))
