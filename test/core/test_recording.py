"""core.recording without rclpy: schemas, the MCAP writer and reader, a cut file, a full disk,
files that are not this project's, and the replay of collections from states."""

import errno

import numpy as np
import pytest

from sfda_ros.core import recording as rec

MSGS = {
    ('nav_msgs', 'OccupancyGrid'): 'std_msgs/Header header\nMapMetaData info  # same package\n'
                                   'int8[] data\n',
    ('nav_msgs', 'MapMetaData'): 'builtin_interfaces/Time map_load_time\nfloat32 resolution\n'
                                 'geometry_msgs/Pose origin\n',
    ('std_msgs', 'Header'): 'builtin_interfaces/Time stamp\nstring frame_id\n',
    ('builtin_interfaces', 'Time'): 'int32 sec\nuint32 nanosec\n',
    ('geometry_msgs', 'Pose'): 'Point position\nQuaternion orientation\n',
    ('geometry_msgs', 'Point'): 'float64 x\nfloat64 y\nfloat64 z\n',
    ('geometry_msgs', 'Quaternion'): 'float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n',
    ('demo', 'Bounded'): 'uint8 RED=1  # a constant\nstring<=8 name\ngeometry_msgs/Point[<=3] p\n',
}


def read_msg(package, name):
    return MSGS[(package, name)]


def test_message_definition_lists_every_used_type_once_depth_first():
    text = rec.message_definition('nav_msgs/msg/OccupancyGrid', read_msg)
    sections = text.split(rec.SEPARATOR + '\n')
    assert sections[0] == MSGS[('nav_msgs', 'OccupancyGrid')]
    names = [s.splitlines()[0] for s in sections[1:]]
    assert names == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time',
                     'MSG: nav_msgs/MapMetaData', 'MSG: geometry_msgs/Pose',
                     'MSG: geometry_msgs/Point', 'MSG: geometry_msgs/Quaternion']
    bounded = rec.message_definition('demo/Bounded', read_msg)
    assert bounded.count('MSG: ') == 1 and 'MSG: geometry_msgs/Point' in bounded


def write_file(path, n=600, chunk=4096, metadata=True):
    writer = rec.RecordingWriter(str(path), {'n_agents': 2}, chunk_size=chunk)
    channel = writer.add_channel('/x', 'std_msgs/String', 'string data\n',
                                 rec.offered_qos_yaml(True, 1))
    for i in range(n):
        writer.write(channel, i.to_bytes(4, 'little') + bytes(60), 1000 + i, 500 + i)
    return writer


def test_a_finished_recording_reads_back_whole(tmp_path):
    path = tmp_path / 'run.mcap'
    write_file(path).close()
    got = rec.read_recording(str(path))
    assert not got.truncated and got.metadata['n_agents'] == '2'
    assert got.topics() == {'/x': ('std_msgs/msg/String', 600)}
    assert [int.from_bytes(m.data[:4], 'little') for m in got.messages] == list(range(600))
    assert got.messages[3].log_time_ns == 1003 and got.messages[3].publish_time_ns == 503


def test_a_killed_recording_keeps_every_complete_chunk(tmp_path):
    """No close(): what a kill leaves (the writer flushes each finished chunk at once)."""
    path = tmp_path / 'cut.mcap'
    writer = write_file(path, n=600, chunk=4096)
    size = path.stat().st_size
    got = rec.read_recording(str(path))
    assert got.truncated and 0 < len(got.messages) < 600
    assert [int.from_bytes(m.data[:4], 'little') for m in got.messages] == \
        list(range(len(got.messages)))
    path.write_bytes(path.read_bytes()[:size - 100])      # and cut inside a chunk
    assert rec.read_recording(str(path)).truncated
    del writer


def test_a_full_disk_stops_the_recording_with_one_error(tmp_path, monkeypatch):
    written = {'bytes': 0}
    real = rec._FlushingFile.write

    def limited(self, data):
        if written['bytes'] + len(data) > 20000:
            raise OSError(errno.ENOSPC, 'No space left on device')
        written['bytes'] += len(data)
        return real(self, data)
    monkeypatch.setattr(rec._FlushingFile, 'write', limited)
    writer = rec.RecordingWriter(str(tmp_path / 'full.mcap'), {}, chunk_size=4096)
    channel = writer.add_channel('/x', 'std_msgs/String', 'string data\n', '')
    with pytest.raises(rec.RecordingError, match='No space left on device'):
        for i in range(10000):
            writer.write(channel, bytes(64), i, i)
    assert writer.closed and 0 < writer.messages < 10000
    with pytest.raises(rec.RecordingError, match='closed'):
        writer.write(channel, bytes(64), 0, 0)
    writer.close()                                          # a no-op once closed
    assert rec.read_recording(str(tmp_path / 'full.mcap')).messages


def test_unwritable_path_and_foreign_files_are_refused_in_one_line(tmp_path):
    with pytest.raises(rec.RecordingError, match='cannot write the recording'):
        rec.RecordingWriter(str(tmp_path / 'no' / 'such' / 'dir.mcap'), {})
    text = tmp_path / 'notes.mcap'
    text.write_text('not an mcap file at all\n')
    with pytest.raises(rec.RecordingError, match='is not an MCAP file'):
        rec.read_recording(str(text))
    with pytest.raises(rec.RecordingError, match='cannot read'):
        rec.read_recording(str(tmp_path / 'missing.mcap'))
    from mcap.writer import Writer
    other = tmp_path / 'other.mcap'
    with open(other, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='someone else')
        writer.finish()
    with pytest.raises(rec.RecordingError, match='not a sfda_ros recording'):
        rec.read_recording(str(other))


def test_replay_counts_collections_from_consecutive_states_and_the_last_step_from_the_rows():
    """Two agents on a 4 x 1 strip, 3 states an episode: agent 0 walks onto the object at
    (1, 0) in step 1 (inside its DC); agent 1's in step 3 (the last, no state after it) comes
    from the summary's rows."""
    shape = (4, 1)
    objects0 = np.array([[0], [1], [0], [0]], bool)
    objects1 = np.array([[0], [0], [1], [0]], bool)       # collected (1, 0), respawned (2, 0)
    states = {0: (objects0, np.array([[0, 0], [3, 0]]), 10),
              100: (objects1, np.array([[1, 0], [3, 0]]), 20),
              200: (objects1, np.array([[1, 0], [3, 0]]), 30),
              300: (objects0, np.array([[0, 0], [3, 0]]), 40)}     # episode 1, state 0
    dc0 = np.array([[1], [1], [0], [0]], bool)
    summaries = [{'episode': 0, 'steps': 3, 'next_episode_stamp_ns': 300,
                  'collections': [[0, 1, 0, True, 1], [1, 2, 0, True, 3]]}]
    episodes = rec.replay_episodes(states, [(5, 0, dc0)], summaries, 2, shape)
    assert [e.index for e in episodes] == [0, 1]
    first = episodes[0]
    assert first.stamps == [0, 100, 200]
    assert first.collections == [[0, 1, 0, True, 1], [1, 2, 0, True, 3]]
    assert first.per_agent(2) == ([1, 1], [1, 1])
    assert (first.dcs[0][0] == dc0).all() and first.dcs[0][1].all()
    assert episodes[1].summary is None and episodes[1].collections == []
