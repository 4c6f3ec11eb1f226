"""sim + manager + N policy nodes (namespaces agent_0..agent_{N-1}) on a ROS 2 distro.

    ros2 launch sfda_ros sfda.launch.py n_agents:=4 scenario:=pattern1 episodes:=3
    ros2 launch sfda_ros sfda.launch.py policy:=checkpoint checkpoint:=/path/sfda7.pt
    ros2 launch sfda_ros sfda.launch.py rviz:=true      # + the sim's markers and RViz 2
    ros2 launch sfda_ros sfda.launch.py record:=run.mcap episodes:=1   # + a recording

Without `launch` (the PyPI wheels), `bringup` starts the same processes with the same parameters.
The sim, the manager and the policies are required nodes (as in nav2): one that exits with an
error (a checkpoint that cannot drive n_agents: status 3) ends the launch with a line naming it.
"""

import os

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction
from launch.actions import RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from sfda_ros.core.team import TEAM

ARGUMENTS = {
    'n_agents': (str(TEAM.n_agents), 'N, number of agents and policy nodes'),
    'map': (TEAM.map, "the sim's map (config/maps/<name> or a map file)"),
    'scenario': (TEAM.scenario, 'DC scenario in config/scenarios/'),
    'case': (TEAM.case, 'case of the scenario (index or name)'),
    'policy': ('checkpoint', 'checkpoint | greedy | adc_greedy | local_greedy | '
                             'local_adc_greedy | local_scout | local_adc_scout | random | '
                             'untrained_sfda7'),
    'checkpoint': ('', "checkpoint file for policy:=checkpoint; '': the shipped policy "
                       '(models/sfda7_teacher.pt, else sfda7_rich.pt, sfda7_iqn.pt; on '
                       'another map the map-independent models/sfda7_anymap.pt)'),
    'episodes': ('0', 'episodes to play (0: forever)'),
    'episode_steps': ('200', 'H, steps per episode'),
    'seed': (str(TEAM.seed), 'game seed'),
    'mode': ('lockstep', 'lockstep | realtime'),
    'use_sim_time': ('false', 'policy and manager nodes follow /clock'),
    'dc_guard': ('true', 'model policies keep instructed agents in their DC (a shield)'),
    'gap_guard': ('true', 'model policies hold an uninstructed agent to the area no other DC '
                          'covers'),
    'compose': ('false', 'true: the N policy nodes in one process (one batched forward pass)'),
    'params_file': ('', 'ROS parameter file (default: share/sfda_ros/config/ros/sfda.yaml)'),
    'viz': ('false', 'true: the sim publishes the team as markers on /sim/markers '
                     '(its markers:=true)'),
    'rviz': ('false', "true: the sim's markers and rviz2 with share/sfda_ros/rviz/sfda.rviz"),
    'record': ('', 'an MCAP file: the record node records the run into it (state 0 waits for '
                   'its readers)'),
}


def _true(text: str) -> bool:
    return text.lower() in ('1', 'true', 'yes')


def _required(node, label: str):
    """Shut the launch down, with a line, when `node` exits with an error (not on a clean exit
    or Ctrl-C, which the launch's own shutdown handles)."""
    def on_exit(event, _context):
        if event.returncode in (0, -2, 130):
            return None
        reason = f'{label} exited with status {event.returncode} (its last lines are above)'
        return [LogInfo(msg=f'sfda_ros: {reason}; ending the launch'),
                EmitEvent(event=Shutdown(reason=reason))]
    return RegisterEventHandler(OnProcessExit(target_action=node, on_exit=on_exit))


def _nodes(context):
    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    params_file = value['params_file'] or os.path.join(
        get_package_share_directory('sfda_ros'), 'config', 'ros', 'sfda.yaml')
    n_agents = int(value['n_agents'])
    sim_time = _true(value['use_sim_time'])
    sim = {'map': value['map'], 'n_agents': n_agents, 'episodes': int(value['episodes']),
           'episode_steps': int(value['episode_steps']), 'seed': int(value['seed']),
           'mode': value['mode']}
    from sfda_ros.core.dc import reassigns_during_play
    from sfda_ros.core.protocol import agent_ns
    if reassigns_during_play(value['scenario']):
        sim['episode_dcs'] = True      # random draws, schedules: state 0 waits for the DCs
    # episodes > 0: the sim exits after the last one and the whole launch ends with it
    sim['exit_when_done'] = sim['episodes'] > 0
    sim['wait_for_recorder'] = bool(value['record'])
    # The sim builds the markers from the game itself (10 a second): unlike a viz node
    # beside it, no other process has to take every state (viz is for fleet_bridge).
    sim['markers'] = _true(value['viz']) or _true(value['rviz'])
    sim_node = Node(package='sfda_ros', executable='sim', name='sim', output='screen',
                    parameters=[params_file, sim])
    manager = Node(package='sfda_ros', executable='manager', name='manager', output='screen',
                   parameters=[params_file, {
                       'n_agents': n_agents, 'scenario': value['scenario'],
                       'case': value['case'], 'use_sim_time': sim_time}])
    nodes = [
        sim_node,
        # the sim ends the launch whichever way it exits (its episodes played, or an error)
        RegisterEventHandler(OnProcessExit(
            target_action=sim_node,
            on_exit=[EmitEvent(event=Shutdown(reason='the sim has played its episodes'))])),
        manager, _required(manager, 'manager'),
    ]
    policy = {'policy': value['policy'], 'checkpoint': value['checkpoint'], 'n_agents': n_agents,
              'seed': int(value['seed']), 'use_sim_time': sim_time,
              'dc_guard': _true(value['dc_guard']), 'gap_guard': _true(value['gap_guard'])}
    if _true(value['compose']):
        # One process, namespaces agent_0..: the executable sets each node's agent_id itself.
        team = Node(package='sfda_ros', executable='policy', output='screen',
                    arguments=['--agents', ','.join(map(str, range(n_agents)))],
                    parameters=[params_file, policy])
        nodes += [team, _required(team, 'the policies')]
    else:
        for i in range(n_agents):
            agent = Node(
                package='sfda_ros', executable='policy', name='policy', namespace=agent_ns(i),
                output='screen', parameters=[params_file, {**policy, 'agent_id': i}])
            nodes += [agent, _required(agent, f'{agent_ns(i)}/policy')]
    if value['record']:
        recorder = Node(package='sfda_ros', executable='record', name='record', output='screen',
                        arguments=[value['record'], '--n-agents', str(n_agents)])
        nodes += [recorder, _required(recorder, 'record')]
    return nodes + _viewers(value)


def _viewers(value: dict) -> list:
    """rviz2 (rviz:=true) when it is installed; the markers come from the sim."""
    if not _true(value['rviz']):
        return []
    try:
        get_package_share_directory('rviz2')
    except PackageNotFoundError:
        return [LogInfo(msg='rviz:=true but rviz2 is not installed (apt install '
                            'ros-$ROS_DISTRO-rviz2); the markers are on /sim/markers for any '
                            'viewer (Foxglove)')]
    config = os.path.join(get_package_share_directory('sfda_ros'), 'rviz', 'sfda.rviz')
    return [Node(package='rviz2', executable='rviz2', name='rviz2', arguments=['-d', config],
                 output='screen')]


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=_nodes)])
