"""Recordings of a run: MCAP files with ROS 2 schemas (rosbag2's default storage), ROS-free.

The `record` node hands this module each message as the serialized CDR bytes the middleware
delivered; they are written unchanged into MCAP channels of the `ros2` profile (message
encoding `cdr`, schema encoding `ros2msg`: the type's .msg text with every type it uses), so
`ros2 bag info` / `ros2 bag play` and Foxglove open the file. A metadata record named
`sfda_ros` (written right after the file header) marks the file as one of this project's and
says what was recorded.

Chunks are small (64 KiB by default) and written straight to the file: a recording cut by a
kill stays readable up to its last complete chunk (`read_recording` stops there and says so).
A write that fails (a full disk) raises RecordingError once; the writer is then closed.

`replay_episodes` turns the recorded states back into each episode's collections: a state
(`/objects` + `/agents/poses` of one stamp) and the next show who collected what (an object lay
where an agent stands after the step). The last step of an episode has no state after it (the
next state is the next episode's state 0), so its collections come from the episode's
`/sim/episode` rows (their `step` is H).
"""

from __future__ import annotations

import dataclasses
import re
from typing import Callable, Iterator

import numpy as np

PROFILE = 'ros2'
LIBRARY = 'sfda_ros record'
METADATA_NAME = 'sfda_ros'
"""Name of the metadata record that marks a recording as this project's."""
CHUNK_SIZE = 64 * 1024
SEPARATOR = '=' * 80

PRIMITIVES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                        'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})

# rmw enums as rosbag2 writes them into `offered_qos_profiles` (integers: every rosbag2 release
# reads them): history KEEP_LAST 1; reliability RELIABLE 1; durability TRANSIENT_LOCAL 1,
# VOLATILE 2; liveliness AUTOMATIC 1; a zero duration is the middleware default.
_ZERO = {'sec': 0, 'nsec': 0}


class RecordingError(Exception):
    """A recording that cannot be written or read (the executables exit 2 with it)."""


# -------------------------------------------------------------------------- schemas

def _field_type(line: str) -> str | None:
    """The type of a .msg line's field without its array bounds, or None (blank, comment)."""
    text = line.split('#', 1)[0].strip()
    if not text:
        return None
    type_token = text.split()[0]
    type_token = re.sub(r'\[[^\]]*\]$', '', type_token)     # int8[], Pose[3], Pose[<=3]
    return re.sub(r'<=\d+$', '', type_token)                 # string<=10


def message_definition(type_name: str, read_msg: Callable[[str, str], str]) -> str:
    """rosbag2's `ros2msg` schema text of `pkg/msg/Type` (or `pkg/Type`).

    The type's own .msg text, then for each message type it uses (depth first, each once) a
    line of 80 `=`, a line `MSG: pkg/Type` and that type's text. `read_msg(pkg, name)` returns
    a .msg file's text (RecordingError if there is none).
    """
    def split(name: str, package: str) -> tuple[str, str]:
        parts = name.split('/')
        if len(parts) == 1:
            return package, parts[0]              # a type of the same package
        return parts[0], parts[-1]

    root_package, root = split(type_name, '')
    done = {(root_package, root)}
    sections = []

    def visit(package: str, name: str) -> str:
        text = read_msg(package, name)
        for line in text.splitlines():
            used = _field_type(line)
            if used is None or used in PRIMITIVES:      # constants are primitive too
                continue
            key = split(used, package)
            if key not in done:
                done.add(key)
                slot = len(sections)
                sections.append(None)              # first seen, first listed
                sections[slot] = (key, visit(*key))
        return text

    body = visit(root_package, root)
    parts = [body.rstrip('\n')]
    for (package, name), text in sections:
        parts += [SEPARATOR, f'MSG: {package}/{name}', text.rstrip('\n')]
    return '\n'.join(parts) + '\n'


def offered_qos_yaml(transient_local: bool, depth: int) -> str:
    """`offered_qos_profiles` of one channel, in rosbag2's YAML (one reliable profile)."""
    import yaml
    profile = {'history': 1, 'depth': int(depth), 'reliability': 1,
               'durability': 1 if transient_local else 2, 'deadline': _ZERO,
               'lifespan': _ZERO, 'liveliness': 1, 'liveliness_lease_duration': _ZERO,
               'avoid_ros_namespace_conventions': False}
    return yaml.safe_dump([profile], default_flow_style=False, sort_keys=False)


# --------------------------------------------------------------------------- writer

class _FlushingFile:
    """A file whose every write reaches the OS at once: the MCAP writer writes a chunk in one
    go, so a finished chunk is on disk even if the process is killed right after."""

    def __init__(self, path: str):
        self.file = open(path, 'wb')

    def write(self, data) -> int:
        written = self.file.write(data)
        self.file.flush()
        return written

    def tell(self) -> int:
        return self.file.tell()

    def flush(self) -> None:
        self.file.flush()

    def close(self) -> None:
        self.file.close()


class RecordingWriter:
    """An MCAP file of the `ros2` profile. `add_channel` once per topic, then `write`."""

    def __init__(self, path: str, metadata: dict[str, str], chunk_size: int = CHUNK_SIZE):
        from mcap.writer import CompressionType, Writer
        try:
            self.stream = _FlushingFile(path)
        except OSError as exc:
            raise RecordingError(f'cannot write the recording {path!r}: '
                                 f'{exc.strerror or exc}') from exc
        self.path = path
        self.writer = Writer(self.stream, chunk_size=chunk_size,
                             compression=CompressionType.ZSTD)
        self.channels: dict[str, int] = {}
        self.messages = 0
        self.closed = False
        self._guarded(lambda: self.writer.start(profile=PROFILE, library=LIBRARY))
        self._guarded(lambda: self.writer.add_metadata(
            METADATA_NAME, {str(k): str(v) for k, v in metadata.items()}))

    def _guarded(self, write: Callable[[], object]):
        """Run a write; an OSError (a full disk) closes the file and raises RecordingError."""
        if self.closed:
            raise RecordingError(f'the recording {self.path!r} is closed')
        try:
            return write()
        except OSError as exc:
            self.closed = True
            try:
                self.stream.close()
            except OSError:
                pass
            raise RecordingError(f'recording {self.path!r} stopped after {self.messages} '
                                 f'messages: {exc.strerror or exc}') from exc

    def add_channel(self, topic: str, type_name: str, schema_text: str, qos_yaml: str) -> int:
        """The channel id of `topic` (registered with its schema the first time)."""
        if topic in self.channels:
            return self.channels[topic]
        schema_name = type_name if '/msg/' in type_name else type_name.replace('/', '/msg/', 1)
        schema = self._guarded(lambda: self.writer.register_schema(
            name=schema_name, encoding='ros2msg', data=schema_text.encode()))
        channel = self._guarded(lambda: self.writer.register_channel(
            topic=topic, message_encoding='cdr', schema_id=schema,
            metadata={'offered_qos_profiles': qos_yaml}))
        self.channels[topic] = channel
        return channel

    def write(self, channel: int, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        self._guarded(lambda: self.writer.add_message(
            channel_id=channel, log_time=int(log_time_ns), data=bytes(data),
            publish_time=int(publish_time_ns), sequence=self.messages))
        self.messages += 1

    def close(self) -> None:
        """Write the summary and the footer (a complete file); a no-op once closed."""
        if self.closed:
            return
        self._guarded(self.writer.finish)
        self.closed = True
        self.stream.close()


# --------------------------------------------------------------------------- reader

@dataclasses.dataclass
class RecordedMessage:
    topic: str
    schema_name: str         # pkg/msg/Type
    log_time_ns: int
    publish_time_ns: int
    data: bytes              # serialized CDR


@dataclasses.dataclass
class Recording:
    """What `read_recording` found: the project metadata, the messages in file order, and
    whether the file ended early (cut by a kill: everything up to the last complete chunk)."""

    metadata: dict
    messages: list
    truncated: bool

    def topics(self) -> dict[str, tuple[str, int]]:
        """topic -> (schema name, message count)."""
        out: dict[str, tuple[str, int]] = {}
        for m in self.messages:
            out[m.topic] = (m.schema_name, out.get(m.topic, ('', 0))[1] + 1)
        return out

    def of(self, topic: str) -> list:
        return [m for m in self.messages if m.topic == topic]


def read_recording(path: str) -> Recording:
    """Read a recording of this project (RecordingError: missing, not MCAP, another project's
    MCAP, or cut before its metadata)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise RecordingError(f'cannot read {path!r}: {exc.strerror or exc}') from exc
    header, metadata, messages = None, None, []
    schemas, channels = {}, {}
    truncated = False
    with stream:
        try:
            for record in StreamReader(stream, skip_magic=False).records:
                if isinstance(record, Header):
                    header = record
                elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                    metadata = dict(record.metadata)
                elif isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, record.schema_id)
                elif isinstance(record, Message) and record.channel_id in channels:
                    topic, schema = channels[record.channel_id]
                    messages.append(RecordedMessage(topic, schemas.get(schema, ''),
                                                    record.log_time, record.publish_time,
                                                    bytes(record.data)))
        except (McapError, EOFError, ValueError, OSError) as exc:
            if header is None:
                raise RecordingError(f'{path!r} is not an MCAP file ({exc})') from exc
            truncated = True        # cut mid-chunk: keep what the complete chunks held
        except Exception as exc:  # noqa: BLE001 - the mcap reader's struct/zstd errors
            if header is None:
                raise RecordingError(f'{path!r} is not an MCAP file ({exc})') from exc
            truncated = True
    if header is None:
        raise RecordingError(f'{path!r} is not an MCAP file (empty)')
    if metadata is None:
        raise RecordingError(f'{path!r} is an MCAP file but not a sfda_ros recording (no '
                             f'{METADATA_NAME!r} metadata; profile {header.profile!r}, library '
                             f'{header.library!r})')
    return Recording(metadata, messages, truncated)


# --------------------------------------------------------------------------- replay

@dataclasses.dataclass
class ReplayedEpisode:
    """One episode rebuilt from its states.

    states: stamps (ns) of its states in order; objects[k] (X, Y) bool and positions[k] (N, 2)
    the state k; dcs[k] (N, X, Y) bool the DCs in force at state k; collections: rows
    [agent, x, y, in_dc, step] (steps 1..H-1 from the states, step H from the summary).
    """

    index: int
    stamps: list
    objects: list
    positions: list
    dcs: list
    collections: list
    summary: dict | None

    def per_agent(self, n_agents: int) -> tuple[list, list]:
        """(objects, objects_in_dc) per agent, from the collections."""
        objects, in_dc = [0] * n_agents, [0] * n_agents
        for agent, _x, _y, inside, _step in self.collections:
            objects[agent] += 1
            in_dc[agent] += int(bool(inside))
        return objects, in_dc


def replay_episodes(states: dict[int, tuple[np.ndarray, np.ndarray, int]],
                    dc_changes: list[tuple[int, int, np.ndarray]],
                    summaries: list[dict], n_agents: int,
                    shape: tuple[int, int]) -> list[ReplayedEpisode]:
    """Episodes of a recording.

    states: stamp ns -> (objects (X, Y) bool, positions (N, 2) int, log time ns), the states
    that had both halves recorded; dc_changes: (log time ns, agent, DC (X, Y) bool), each in
    force from the first state recorded after it (log times are the recorder's clock, stamps the
    sim's); summaries: the /sim/episode summaries in order (an episode
    without one, cut by the end of the recording, is still returned). `shape` (X, Y).
    """
    starts = [0] + [int(s['next_episode_stamp_ns']) for s in summaries]
    ordered = sorted(states)
    dcs = np.ones((n_agents,) + tuple(shape), dtype=bool)
    changes = sorted(dc_changes, key=lambda change: change[0])
    next_change = 0
    episodes = []
    for index, start in enumerate(starts):
        end = starts[index + 1] if index + 1 < len(starts) else None
        stamps = [s for s in ordered if s >= start and (end is None or s < end)]
        if not stamps:
            continue
        episode = ReplayedEpisode(index, stamps, [], [], [], [],
                                  summaries[index] if index < len(summaries) else None)
        for step, stamp in enumerate(stamps):
            objects, positions, logged = states[stamp]
            while next_change < len(changes) and changes[next_change][0] <= logged:
                _time, agent, dc = changes[next_change]
                if 0 <= agent < n_agents:
                    dcs[agent] = dc
                next_change += 1
            episode.objects.append(objects)
            episode.positions.append(positions)
            episode.dcs.append(dcs.copy())
            if step:
                before = episode.objects[step - 1]
                for agent, (x, y) in enumerate(positions):
                    if before[x, y]:
                        episode.collections.append(
                            [agent, int(x), int(y), bool(episode.dcs[step - 1][agent, x, y]),
                             step])
        if episode.summary is not None:
            last = int(episode.summary.get('steps', len(stamps)))
            episode.collections += [list(row) for row in episode.summary.get('collections', [])
                                    if len(row) > 4 and int(row[4]) == last]
        episodes.append(episode)
    return episodes


def iter_topics(recording: Recording, prefix: str) -> Iterator[RecordedMessage]:
    """The messages whose topic starts with `prefix`, in file order."""
    return (m for m in recording.messages if m.topic.startswith(prefix))
