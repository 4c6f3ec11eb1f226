"""What comes in on the agents' topics: agent namespaces, DCs (read from latched and volatile
publishers, each sample once), the backlog before /map."""

from __future__ import annotations

import re

from sfda_ros.core.protocol import agent_ns
from sfda_ros.ros import qos
from sfda_ros.ros.logs import log_limited

AGENT_NAMESPACE = re.compile(r'(?:^|/)agent_(\d+)$')


def agent_id_from_namespace(namespace: str) -> int | None:
    """3 for '/agent_3' (or '/robots/agent_3'), None when the namespace names no agent."""
    match = AGENT_NAMESPACE.search(namespace.rstrip('/'))
    return int(match.group(1)) if match else None


def convert_or_log(node, key: str, what: str, convert, *args):
    """convert(*args), or None after a rate-limited `rejected <what>: <reason>` line counted as
    node.counters[key] when the message does not convert (conversions.ConversionError)."""
    from sfda_ros.ros import conversions as cv
    try:
        return convert(*args)
    except cv.ConversionError as exc:
        log_limited(node, key, f'rejected {what}: {exc}')
        return None


def accept_dc(node, agent: int, msg, info, frame_id: str | None = None):
    """The DC grid (X, Y) bool of a message on /agent_<agent>/dc, or None when it is bad.

    A bad DC is counted in `node.counters['bad_dc']` and logged (rate-limited); the caller
    keeps the agent's last good DC. `frame_id`: the map's frame, which the DC must share.
    """
    from sfda_ros.ros import conversions as cv
    try:
        return cv.msg_to_dc(msg, info, f'DC on /{agent_ns(agent)}/dc', frame_id=frame_id)
    except cv.ConversionError as exc:
        log_limited(node, 'bad_dc', f'rejected {exc}; {agent_ns(agent)} keeps its last good DC')
        return None


def take_up_backlog(node, backlog, what: str) -> None:
    """Handle what came before /map (core.protocol.Backlog); log how much had to be dropped."""
    dropped = backlog.drain()
    if dropped:
        log_limited(node, 'early_dropped', f'{dropped} {what} message(s) that came before /map '
                    f'were dropped (the last {backlog.maxlen} are kept)', level='warning')


def report_unknown_agents(node, suffix: str, n_agents: int, reported: set) -> None:
    """Log once (error, counter `unknown_agent`) each topic `/agent_<k><suffix>` on the graph
    with k >= n_agents: nothing in the team reads it (`reported` remembers the topics)."""
    for name, _types in node.get_topic_names_and_types():
        if not name.endswith(suffix):
            continue
        match = AGENT_NAMESPACE.search(name[:-len(suffix)])
        if match and int(match.group(1)) >= n_agents and name not in reported:
            reported.add(name)
            node.counters['unknown_agent'] += 1
            node.get_logger().error(
                f'{name}: agent {match.group(1)} is not in the team (agents 0..{n_agents - 1});'
                f' ignored (unknown_agent #{node.counters["unknown_agent"]})')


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


def subscribe_any_durability(node, msg_type, topic: str, callback, keep: int = 256,
                             raw: bool = False, with_info: bool = False,
                             latched_qos=None, live_qos=None, warn: bool = True):
    """Subscribe `callback(msg)` to `topic` for latched *and* volatile publishers, each message
    once.

    A transient-local reader gets the latched sample of a late-joined publisher but cannot match
    a volatile writer; a volatile reader matches both. Two readers, then, and a latched writer's
    new samples reach both: the second delivery of a sample (the same `sample_key`, among the
    last `keep`) is dropped, whichever reader had it first. raw: the serialized bytes instead
    of the message; with_info: `callback(msg, info)` with the message info; the readers'
    profiles default to qos.LATCHED_READER and qos.LIVE; warn False: no QoS event handlers
    (qos.endpoint_events).
    """
    from sfda_ros.core.protocol import RecentKeys
    topic = node.resolve_topic_name(topic)
    seen = RecentKeys(keep)

    def once(msg, info):
        key = sample_key(info)
        if key is None or seen.first(key):
            if with_info:
                callback(msg, info)
            else:
                callback(msg)

    from rclpy.event_handler import SubscriptionEventCallbacks
    # A volatile writer is "incompatible" with the latched reader by design (the live reader
    # takes it): no warning for that.
    quiet = SubscriptionEventCallbacks(incompatible_qos=lambda _event: None) if warn \
        else qos.endpoint_events('sub', warn=False)
    return (node.create_subscription(msg_type, topic, once, latched_qos or qos.LATCHED_READER,
                                     event_callbacks=quiet, raw=raw),
            node.create_subscription(msg_type, topic, once, live_qos or qos.LIVE, raw=raw,
                                     event_callbacks=qos.endpoint_events('sub', warn)))
