"""Explicit QoS profiles of the topic contract (docs/ROS.md, DESIGN.md)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# /map, /agent_i/dc, /agent_i/adc: a late joiner gets the last message.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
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
