"""`record`: the system's topics into an MCAP file that `ros2 bag` and Foxglove open.

    record run.mcap [--n-agents 4] [--ros-args ...]

Records /map, /objects, /agents/poses, every /agent_i/dc, /agent_i/adc and /agent_i/goal_pose
(i < n_agents), /sim/episode, /sim/summary and /sim/markers, as the serialized messages the
middleware delivers, with their ROS 2 schemas (core/recording.py). Latched topics are read
with a latched and a live reader, so latched samples of publishers that came before the
recorder are in the file, and volatile ones too (a `dc` command's DC).

- A path that cannot be written: one line, exit 2, before anything is subscribed.
- A write that fails later (a full disk): one error line, the recording stops (the file stays
  readable up to its last complete chunk), the node stays up and the system keeps playing.
- Ctrl-C / SIGTERM: the file is finished (summary and footer); a kill leaves it readable up to
  its last complete chunk (`replay` reads it and says it was cut).
- `/record/ready` (std_msgs/String, latched) goes out READY_SETTLE s after the readers of
  /objects, /agents/poses and every /agent_i/goal_pose have matched a publisher: a sim with
  `wait_for_recorder` holds state 0 until then, so the recording starts with the first state.
  (A reader matched does not yet mean the writer has matched it back: DDS exchanges the two
  sides' endpoint data separately; without the settle a loaded machine lost the first goal.)
- The DCs and ADCs do not hold /record/ready (`dc` may give them later, or nobody): the line
  `every agent's DC and ADC is in the recording` says, once, when the first of each arrived.
  A loaded machine may discover the manager seconds after the sim (a lost discovery
  announcement waits for the next one); stop a recording that must hold them after the line.
- Without the `mcap` package (a distro install): one line naming what to pip install, exit 2.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time

from rclpy.node import Node
from std_msgs.msg import String

from sfda_ros.core.protocol import agent_ns
from sfda_ros.core.recording import (message_definition, offered_qos_yaml, RecordingError,
                                     RecordingWriter)
from sfda_ros.core.team import TEAM
from sfda_ros.ros import qos
from sfda_ros.ros.intake import subscribe_any_durability
from sfda_ros.ros.process import spin_nodes

INSTALL_HINT = 'pip install mcap==1.6.0 mcap-ros2-support==0.6.0'
READY_SETTLE = 1.0
"""Seconds between the readers' match and /record/ready (see the module docstring)."""


def type_name(msg_type) -> str:
    """`pkg/msg/Type` of a generated message class."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def read_msg_file(package: str, name: str) -> str:
    """The .msg text of `package/msg/name` from the package's share directory."""
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        path = os.path.join(get_package_share_directory(package), 'msg', f'{name}.msg')
        with open(path, encoding='utf-8') as stream:
            return stream.read()
    except (PackageNotFoundError, OSError) as exc:
        raise RecordingError(f'no message definition for {package}/msg/{name}: {exc}') from exc


def recorded_topics(n_agents: int) -> list[tuple[str, type, bool]]:
    """(topic, message type, latched) of everything `record` takes."""
    from geometry_msgs.msg import PoseArray, PoseStamped
    from nav_msgs.msg import OccupancyGrid
    from visualization_msgs.msg import MarkerArray
    from sfda_ros.msg import EpisodeSummary
    topics = [('/map', OccupancyGrid, True), ('/objects', OccupancyGrid, False),
              ('/agents/poses', PoseArray, False)]
    for i in range(n_agents):
        ns = agent_ns(i)
        topics += [(f'/{ns}/dc', OccupancyGrid, True), (f'/{ns}/adc', OccupancyGrid, True),
                   (f'/{ns}/goal_pose', PoseStamped, False)]
    return topics + [('/sim/episode', String, True), ('/sim/summary', EpisodeSummary, True),
                     ('/sim/markers', MarkerArray, False)]


class RecordNode(Node):
    """See the module docstring."""

    def __init__(self, path: str, n_agents: int, chunk_kib: int = 64, **kwargs):
        super().__init__('record', **kwargs)
        try:
            import mcap  # noqa: F401 - only to say what is missing
            import mcap_ros2  # noqa: F401
        except ImportError as exc:
            raise RecordingError(f'record needs the mcap packages ({exc.name} is missing): '
                                 f'{INSTALL_HINT}') from exc
        if n_agents < 1:
            raise RecordingError(f'--n-agents {n_agents}: expected >= 1')
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise RecordingError(f'cannot write the recording {path!r}: no folder {folder!r}')
        self.topics = recorded_topics(n_agents)
        self.schemas = {name: message_definition(name, read_msg_file)
                        for name in {type_name(t) for _topic, t, _latched in self.topics}}
        self.writer = RecordingWriter(path, {
            'project': 'sfda_ros', 'format': '1', 'n_agents': n_agents,
            'ros_distro': os.environ.get('ROS_DISTRO', ''),
            'started': datetime.datetime.now(datetime.timezone.utc).isoformat()},
            chunk_size=chunk_kib * 1024)
        self.path = path
        self.subscriptions_made = []
        self.per_step = []           # the readers of /objects, /agents/poses and the goals
        # the DC / ADC topics not yet in the file (the line when the last one comes)
        self.channels_awaited = {topic for topic, _type, _latched in self.topics
                                 if topic.endswith(('/dc', '/adc'))}
        for topic, msg_type, latched in self.topics:
            made = self._subscribe(topic, msg_type, latched)
            self.subscriptions_made += made
            if topic in ('/objects', '/agents/poses') or topic.endswith('/goal_pose'):
                self.per_step += made
        self.pub_ready = self.create_publisher(String, '/record/ready', qos.LATCHED)
        self.matched_at = None
        self.ready_timer = self.create_timer(0.1, self.check_ready)
        self.get_logger().info(f'recording {len(self.topics)} topics into {path}')

    def check_ready(self) -> None:
        """Say `/record/ready` once every per-step reader has matched a publisher."""
        if not all(sub.get_publisher_count() > 0 for sub in self.per_step):
            self.matched_at = None
            return
        now = time.monotonic()
        self.matched_at = self.matched_at or now
        if now - self.matched_at < READY_SETTLE:
            return
        self.ready_timer.cancel()
        self.pub_ready.publish(String(data=f'recording into {self.path}'))
        self.get_logger().info('matched the publishers of the state and every goal: ready')

    def _subscribe(self, topic: str, msg_type, latched: bool) -> list:
        qos_yaml = offered_qos_yaml(latched, 100 if topic == '/sim/episode' else 1 if latched
                                    else 5)
        name = type_name(msg_type)

        def on_message(data: bytes, info) -> None:
            if self.writer.closed:
                return
            received = info.get('received_timestamp') or time.time_ns()
            try:
                channel = self.writer.add_channel(topic, name, self.schemas[name], qos_yaml)
                self.writer.write(channel, data, received,
                                  info.get('source_timestamp') or received)
                self.note_recorded(topic)
            except RecordingError as exc:
                self.get_logger().error(f'{exc}; the recording stops here, the system plays '
                                        'on')
                self.stop_subscriptions()
        if latched:
            return list(subscribe_any_durability(self, msg_type, topic, on_message, raw=True,
                                                 with_info=True,
                                                 latched_qos=qos.RECORD_LATCHED,
                                                 live_qos=qos.RECORD_LIVE))
        return [self.create_subscription(msg_type, topic, on_message, qos.RECORD_LIVE,
                                         raw=True)]

    def note_recorded(self, topic: str) -> None:
        """Say once when every agent's DC and ADC has a message in the file."""
        if topic in self.channels_awaited:
            self.channels_awaited.discard(topic)
            if not self.channels_awaited:
                self.get_logger().info("every agent's DC and ADC is in the recording")

    def stop_subscriptions(self) -> None:
        # the readiness check reads the per-step readers: a recording that stops before it is
        # ready (a disk full while the state's publishers are still being matched) must not
        # leave it polling destroyed subscriptions (InvalidHandle, the recorder exited 1)
        self.ready_timer.cancel()
        self.per_step = []
        for sub in self.subscriptions_made:
            self.destroy_subscription(sub)
        self.subscriptions_made = []

    def destroy_node(self):
        """Finish the file (summary, footer) before the node goes."""
        self.stop_subscriptions()
        try:
            self.writer.close()
            self.get_logger().info(f'{self.writer.messages} messages written to {self.path}')
        except RecordingError as exc:
            self.get_logger().error(str(exc))
        return super().destroy_node()


def main(args=None):
    import rclpy
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog='record', description=__doc__.split('\n')[0])
    parser.add_argument('path', help='the MCAP file to write (e.g. run.mcap)')
    parser.add_argument('--n-agents', type=int, default=TEAM.n_agents,
                        help=f'record /agent_i/* for i < N (default {TEAM.n_agents})')
    parser.add_argument('--chunk-kib', type=int, default=64,
                        help='MCAP chunk size; a killed recording keeps every complete chunk')
    ours = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    spin_nodes(lambda nodes: nodes.append(RecordNode(ours.path, ours.n_agents, ours.chunk_kib)),
               'record', argv, {RecordingError: 2})


if __name__ == '__main__':
    main()
