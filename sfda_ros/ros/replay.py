"""`replay`: a recording of `record` back into each episode's statistics and an animation.

    replay run.mcap                      # per episode: states, collections per agent
    replay run.mcap --gif runs/gifs      # + one GIF per episode (map, objects, agents, DCs)
    replay run.mcap --json stats.json    # the figures as JSON

The collections are rebuilt from the recorded states (core.recording.replay_episodes) and
printed beside the sim's own /sim/summary figures of the same episode, with `match` when they
agree. A file that is not MCAP, or an MCAP file that is not a sfda_ros recording, exits 2
with one line; a recording cut by a kill is read up to its last complete chunk, and replay
says so.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from sfda_ros.core.recording import read_recording, RecordingError, replay_episodes


def decode(recording):
    """(walls, info, states, dc changes, goals, summaries, typed summaries) of a recording;
    RecordingError when it has no /map."""
    from geometry_msgs.msg import PoseArray, PoseStamped
    from nav_msgs.msg import OccupancyGrid
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String
    from sfda_ros.msg import EpisodeSummary
    from sfda_ros.ros import conversions as cv
    from sfda_ros.ros.intake import agent_id_from_namespace

    def agent_id_of_topic(topic: str):
        return agent_id_from_namespace(topic.rsplit('/', 1)[0])

    maps = recording.of('/map')
    if not maps:
        raise RecordingError('the recording has no /map: nothing to replay')
    first_map = deserialize_message(maps[0].data, OccupancyGrid)
    info, walls = first_map.info, cv.msg_to_walls(first_map)
    objects, poses, dcs, goals = {}, {}, [], {}
    summaries, typed = [], []
    for m in recording.messages:
        try:
            if m.topic == '/objects':
                msg = deserialize_message(m.data, OccupancyGrid)
                objects[cv.stamp_to_ns(msg.header.stamp)] = (cv.msg_to_objects(msg, info),
                                                             m.log_time_ns)
            elif m.topic == '/agents/poses':
                msg = deserialize_message(m.data, PoseArray)
                poses[cv.stamp_to_ns(msg.header.stamp)] = (
                    cv.pose_array_to_positions(msg, info), m.log_time_ns)
            elif m.topic.endswith('/dc'):
                agent = agent_id_of_topic(m.topic)
                msg = deserialize_message(m.data, OccupancyGrid)
                if agent is not None:
                    dcs.append((m.log_time_ns, agent, cv.msg_to_dc(msg, info)))
            elif m.topic.endswith('/goal_pose'):
                agent = agent_id_of_topic(m.topic)
                msg = deserialize_message(m.data, PoseStamped)
                if agent is not None:
                    goals[(cv.stamp_to_ns(msg.header.stamp), agent)] = cv.goal_to_cell(msg, info)
            elif m.topic == '/sim/episode':
                summaries.append(cv.msg_to_episode(deserialize_message(m.data, String)))
            elif m.topic == '/sim/summary':
                typed.append(deserialize_message(m.data, EpisodeSummary))
        except cv.ConversionError as exc:
            print(f'replay: skipped a {m.topic} message: {exc}', file=sys.stderr)
    states = {stamp: (objects[stamp][0], poses[stamp][0],
                      max(objects[stamp][1], poses[stamp][1]))
              for stamp in objects.keys() & poses.keys()}
    unique = {s['episode']: s for s in summaries}         # latched + live: each once
    return walls, info, states, dcs, goals, [unique[k] for k in sorted(unique)], typed


def episode_frames(episode, walls, goals: dict, trail_steps: int = 3) -> list:
    """The animation frames of a replayed episode: one per state."""
    from sfda_ros.core.animation import render_frame
    from sfda_ros.core.scene import collected_cells, CollectionTrail
    trail = CollectionTrail(trail_steps)
    frames = []
    n_agents = len(episode.positions[0])
    for k, stamp in enumerate(episode.stamps):
        if k:
            trail.add(collected_cells(episode.objects[k - 1], episode.objects[k],
                                      episode.positions[k]))
        cells = np.array([goals.get((stamp, i), (-1, -1)) for i in range(n_agents)])
        frames.append(render_frame(walls, episode.objects[k], episode.positions[k],
                                   episode.dcs[k], cells, trail.cells()[0]))
    return frames


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='replay', description=__doc__.split('\n')[0])
    parser.add_argument('path', help='a recording of `record` (.mcap)')
    parser.add_argument('--gif', default='', help='folder for one animation per episode')
    parser.add_argument('--json', default='', help='write the replayed figures here')
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        if args.gif:
            from sfda_ros.core.animation import check_writable_folder
            check_writable_folder(args.gif, 'GIF folder')
        recording = read_recording(args.path)
        walls, _info, states, dcs, goals, summaries, typed = decode(recording)
    except (RecordingError, OSError) as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 2
    n_agents = int(recording.metadata.get('n_agents') or
                   max((len(p) for _o, p, _t in states.values()), default=0))
    episodes = replay_episodes(states, dcs, summaries, n_agents, walls.shape)
    by_episode = {m.episode: m for m in typed}
    report = []
    for episode in episodes:
        objects, in_dc = episode.per_agent(n_agents)
        row = {'episode': episode.index, 'states': len(episode.stamps), 'objects': objects,
               'objects_in_dc': in_dc, 'complete': episode.summary is not None}
        line = (f'episode {episode.index}: {len(episode.stamps)} states, objects per agent '
                f'{objects} (in DC {in_dc})')
        sim = by_episode.get(episode.index)
        if sim is not None:
            sim_objects = [a.objects for a in sim.agents]
            row['sim_objects'] = sim_objects
            line += (f'; /sim/summary {sim_objects}: '
                     f"{'match' if sim_objects == objects else 'MISMATCH'}")
        elif episode.summary is None:
            line += ' (the recording ends inside this episode)'
        if args.gif:
            from sfda_ros.core.animation import save_gif
            path = os.path.join(args.gif, f'episode_{episode.index}.gif')
            row['gif'] = save_gif(episode_frames(episode, walls, goals), path)
            line += f'; {path}'
        report.append(row)
        print(line, flush=True)
    if recording.truncated:
        print('replay: the recording was cut (no footer): read up to its last complete chunk',
              flush=True)
    if not episodes:
        print('replay: no complete state in the recording', file=sys.stderr)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            json.dump({'episodes': report, 'truncated': recording.truncated}, stream, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
