"""Scale-out across network namespaces (docs/FLEET.md): fleet_bridge, its stand-in robots and
the manager here; two policy groups, each in a network namespace of its own joined to this one
by a veth link, as on other hosts. Every process of this test uses the SUBNET discovery range
instead of LOCALHOST, with the other side of its links as static peers (ROS_STATIC_PEERS), and
loads config/dds/fastdds_many_addresses.xml. Fast DDS keeps 4 unicast addresses of each remote
participant by default; a host with more (here: three spare addressed links, as Docker bridges
or other test runs beside this one give) announces addresses the groups cannot reach first,
and without the profile the groups never got /map (20 of 20 runs four at a time failed before
the profile; with it and the spare links, 12 of 12)."""

import os
import shutil
import subprocess
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from test_fleet import facility, fleet_file, scenario_file  # noqa: E402, I100, I202

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which('ip') is None,
    reason='network namespaces need root and iproute2')

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# The installed copy, where docs/FLEET.md points users: $(ros2 pkg prefix sfda_ros)/share/...
PROFILE = os.path.join(os.environ.get('SFDA_INSTALL_BASE') or os.path.join(REPO, 'install'),
                       'sfda_ros', 'share', 'sfda_ros', 'config', 'dds',
                       'fastdds_many_addresses.xml')

CHECKER = r"""
import sys, time
import rclpy
from geometry_msgs.msg import Pose, PoseArray
from sfda_ros.msg import FleetStatus
from sfda_ros.ros import qos
rclpy.init()
node = rclpy.create_node('scale_out_checker')
tasks = PoseArray()
tasks.header.frame_id = 'map'
for x in range(1, 15, 2):
    for y in (2, 5):
        pose = Pose()
        pose.position.x, pose.position.y = -2.0 + (x + 0.5) * 0.5, -1.0 + (y + 0.5) * 0.5
        tasks.poses.append(pose)
publisher = node.create_publisher(PoseArray, '/tasks', qos.LATCHED)
publisher.publish(tasks)
last = {}
node.create_subscription(FleetStatus, '/fleet/status',
                         lambda m: last.update({r.name: r.tasks_done_in_dc for r in m.robots}),
                         qos.STATE)
deadline = time.monotonic() + float(sys.argv[1])
while time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.2)
    if len(last) == 3 and all(v >= 1 for v in last.values()):
        print('every robot collected in its DC:', dict(sorted(last.items())), flush=True)
        sys.exit(0)
print('timed out; last status:', last, flush=True)
sys.exit(1)
"""


def ip(*args):
    subprocess.run(['ip', *args], check=True, capture_output=True, text=True)


@pytest.fixture
def namespaces(ros):
    """Two network namespaces, each joined to this one by a veth pair on its own /24 (named
    by the run's ROS_DOMAIN_ID, which no other run on this machine holds): a list of
    (namespace, address here, address there). Three spare veth pairs with an address each are
    made here first, so that this namespace always has more than Fast DDS's default of 4
    unicast addresses, and the first 4 it announces are not the ones the groups can reach (as
    on a host with Docker bridges or VPNs, or with other test runs beside this one)."""
    tag = int(ros.env['ROS_DOMAIN_ID'])
    made, spares = [], []
    try:
        for j in (1, 2, 3):
            spare = f'sfs{tag}{j}'
            ip('link', 'add', spare, 'type', 'veth', 'peer', 'name', f'sft{tag}{j}')
            spares.append(spare)
            ip('addr', 'add', f'10.{80 + j}.{tag}.1/24', 'dev', spare)
            ip('link', 'set', spare, 'up', 'multicast', 'on')
            ip('link', 'set', f'sft{tag}{j}', 'up')
        for k in (1, 2):
            ns, host, peer = f'sfda{tag}g{k}', f'sfh{tag}{k}', f'sfn{tag}{k}'
            subnet = f'10.{76 + k}.{tag}'
            ip('netns', 'add', ns)
            made.append((ns, f'{subnet}.1', f'{subnet}.2'))
            ip('link', 'add', host, 'type', 'veth', 'peer', 'name', peer)
            ip('link', 'set', peer, 'netns', ns)
            ip('addr', 'add', f'{subnet}.1/24', 'dev', host)
            ip('link', 'set', host, 'up', 'multicast', 'on')
            inside = ['netns', 'exec', ns, 'ip']
            ip(*inside, 'addr', 'add', f'{subnet}.2/24', 'dev', peer)
            ip(*inside, 'link', 'set', peer, 'up', 'multicast', 'on')
            ip(*inside, 'link', 'set', 'lo', 'up')
            ip(*inside, 'route', 'add', '224.0.0.0/4', 'dev', peer)
        yield made
    finally:
        for ns, _here, _there in made:
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)
        for spare in spares:
            subprocess.run(['ip', 'link', 'del', spare], capture_output=True)


def test_policy_groups_in_two_network_namespaces_drive_one_bridge(ros, tmp_path, namespaces):
    assert os.path.exists(PROFILE), f'{PROFILE} is not installed'
    env = {**ros.env, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
           'FASTDDS_DEFAULT_PROFILES_FILE': PROFILE, 'FASTRTPS_DEFAULT_PROFILES_FILE': PROFILE,
           'ROS_STATIC_PEERS': ';'.join(there for _ns, _here, there in namespaces)}
    ros.start('fleet_bridge_node', env=env, params={
        'fleet': fleet_file(tmp_path), 'map': facility(tmp_path), 'cell_size': 0.5})
    for k, (x, y) in enumerate([(3, 3), (12, 3), (7, 4)]):
        ros.start('standin_robot_node', ns=f'/r{k}', env=env, params={
            'x': -2.0 + (x + 0.5) * 0.5, 'y': -1.0 + (y + 0.5) * 0.5, 'speed': 2.0,
            'pose_type': 'amcl' if k == 1 else 'odometry'})
    ros.start('manager_node', env=env, params={
        'scenario': scenario_file(tmp_path, ['half0', 'half1', 'entire']), 'n_agents': 3})
    policies = [ros.start('policy_node', env={**env, 'ROS_STATIC_PEERS': here},
                          prefix=['ip', 'netns', 'exec', ns], extra=['--agents', agents])
                for (ns, here, _there), agents in zip(namespaces, ('0', '1,2'))]
    done = subprocess.run([sys.executable, '-c', CHECKER, '120'], env=env, capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr + ros.logs()
    for group in policies:
        assert 'first state' in group.output(), group.output()
