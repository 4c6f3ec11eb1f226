"""`record` and `replay` with real nodes: a seeded lockstep run into MCAP and back, a killed
recorder, a full disk, paths that cannot be written and files that are not recordings."""

import json
import os
import signal
import subprocess
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest

from sfda_ros.core.recording import read_recording

STEPS, EPISODES = 20, 2


def play(ros, **sim):
    """A seeded lockstep team (greedy) playing EPISODES episodes; returns the sim process."""
    params = {'episodes': EPISODES, 'episode_steps': STEPS, 'max_rate_hz': 40.0,
              'exit_when_done': True, 'wait_for_recorder': True, **sim}
    team = [ros.start('sim_node', params=params), ros.start('manager_node'),
            ros.start('policy_node', extra=['--agents', '0,1,2,3'])]
    return team


def start_recorder(ros, path, *extra):
    recorder = ros.start('record_node', extra=[str(path), *extra])
    assert recorder.wait_for_output('recording 18 topics', 30), recorder.output()
    return recorder


def replay(ros, *args):
    done = subprocess.run([sys.executable, '-m', 'sfda_ros.ros.replay', *map(str, args)],
                          env=ros.env, capture_output=True, text=True, timeout=120)
    return done.returncode, done.stdout + done.stderr


def test_a_recorded_run_has_every_message_and_replays_to_the_sims_figures(ros, tmp_path):
    path = tmp_path / 'run.mcap'
    recorder = start_recorder(ros, path)
    sim = play(ros)[0]
    assert sim.popen.wait(timeout=120) == 0, sim.output()
    # the DCs do not hold the sim's state 0 (a loaded CI machine once discovered the manager
    # after the whole run: a lost announcement waits for the next, seconds later)
    assert recorder.wait_for_output("every agent's DC and ADC is in the recording", 60), \
        recorder.output()
    assert recorder.stop(signal.SIGINT, 20) == 0, recorder.output()
    assert 'messages written' in recorder.output()

    # read back with an independent ROS 2 decoder: the schemas are right for other tools
    counts, summaries, stamps = {}, [], {}
    types = {'/objects': 'nav_msgs/msg/OccupancyGrid',
             '/agents/poses': 'geometry_msgs/msg/PoseArray',
             **{f'/agent_{i}/goal_pose': 'geometry_msgs/msg/PoseStamped' for i in range(4)}}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            key = (channel.topic, schema.name)
            counts[key] = counts.get(key, 0) + 1
            if channel.topic in types:
                stamp = decoded.header.stamp
                stamps.setdefault(channel.topic, set()).add((stamp.sec, stamp.nanosec))
            if channel.topic == '/sim/summary':
                summaries.append([a.objects for a in decoded.agents])
    # every state and every goal once at least (lockstep re-sends an unanswered state, and a
    # policy its goal): one distinct stamp per step
    states = EPISODES * STEPS
    for topic in ['/objects', '/agents/poses'] + [f'/agent_{i}/goal_pose' for i in range(4)]:
        assert len(stamps[topic]) == states and counts[(topic, types[topic])] >= states, topic
    for i in range(4):
        assert counts[(f'/agent_{i}/dc', 'nav_msgs/msg/OccupancyGrid')] >= 1
        assert counts[(f'/agent_{i}/adc', 'nav_msgs/msg/OccupancyGrid')] >= 1
    assert counts[('/map', 'nav_msgs/msg/OccupancyGrid')] == 1
    assert counts[('/sim/episode', 'std_msgs/msg/String')] == EPISODES
    assert counts[('/sim/summary', 'sfda_ros/msg/EpisodeSummary')] == EPISODES

    code, out = replay(ros, path, '--json', tmp_path / 'stats.json', '--gif', tmp_path / 'gif')
    assert code == 0, out
    stats = json.loads((tmp_path / 'stats.json').read_text())
    assert not stats['truncated'] and len(stats['episodes']) == EPISODES
    for row, sim_objects in zip(stats['episodes'], summaries):
        assert row['states'] == STEPS and row['objects'] == sim_objects == row['sim_objects']
        assert os.path.getsize(row['gif']) > 1000
    assert out.count(': match') == EPISODES, out


def test_a_killed_recorder_leaves_a_file_replay_reads_to_its_last_chunk(ros, tmp_path):
    path = tmp_path / 'cut.mcap'
    recorder = start_recorder(ros, path, '--chunk-kib', '4')
    play(ros, episodes=0)
    assert ros.spin_until(lambda: path.stat().st_size > 40000, 120), recorder.output()
    recorder.popen.send_signal(signal.SIGKILL)
    recorder.popen.wait(timeout=10)
    got = read_recording(str(path))
    assert got.truncated and got.topics()['/objects'][1] > 5
    code, out = replay(ros, path)
    assert code == 0 and 'the recording was cut' in out, out
    assert 'the recording ends inside this episode' in out, out


def test_a_full_disk_stops_the_recording_and_the_team_plays_on(ros, tmp_path):
    """RLIMIT_FSIZE stands in for a full disk: writes past 16 KiB fail (EFBIG; Python ignores
    SIGXFSZ; Fast DDS falls back from shared memory to UDP). The recorder says so once and
    stays up; the sim plays every episode."""
    path = tmp_path / 'full.mcap'
    cmd = [sys.executable, '-m', 'sfda_ros.launcher', 'record_node', str(path),
           '--chunk-kib', '4']
    log = open(tmp_path / 'record.log', 'w')
    recorder = subprocess.Popen(['bash', '-c', 'ulimit -f 16; exec "$@"', 'record', *cmd],
                                env=ros.env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        text = lambda: (tmp_path / 'record.log').read_text()  # noqa: E731
        assert ros.spin_until(lambda: 'recording 18 topics' in text(), 30), text()
        sim = play(ros, episodes=3)[0]
        assert sim.popen.wait(timeout=180) == 0, sim.output()
        assert 'played 3 episodes' in sim.output()
        assert text().count('the recording stops here') == 1, text()
        assert 'File too large' in text() and recorder.poll() is None, text()
    finally:
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=20)
        log.close()
    assert read_recording(str(path)).messages


@pytest.mark.parametrize('target', ['missing_dir', 'directory'])
def test_a_recording_path_that_cannot_be_written_fails_at_start(ros, tmp_path, target):
    path = tmp_path / 'no' / 'run.mcap' if target == 'missing_dir' else tmp_path
    recorder = ros.start('record_node', extra=[str(path)])
    assert recorder.popen.wait(timeout=60) == 2, recorder.output()
    lines = [line for line in recorder.output().splitlines() if line.strip()]
    assert len(lines) == 1 and 'cannot write the recording' in lines[0], lines


def test_replay_refuses_what_is_not_a_recording_in_one_line(ros, tmp_path):
    text = tmp_path / 'notes.txt'
    text.write_text('hello\n')
    from mcap.writer import Writer
    other = tmp_path / 'other.mcap'
    with open(other, 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='ros2', library='another project')
        writer.finish()
    for path, reason in ((text, 'is not an MCAP file'), (other, 'not a sfda_ros recording'),
                         (tmp_path / 'missing.mcap', 'cannot read')):
        code, out = replay(ros, path)
        lines = [line for line in out.splitlines() if line.strip()]
        assert code == 2 and len(lines) == 1 and reason in lines[0], out
