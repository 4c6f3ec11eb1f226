"""What survives a manager restart: the assignment it last published (saved, taken up again
within restore_within), and a DC an outsider still latches (taken up even when it arrives
before /map): one DC per agent on the graph, and every ADC consistent with it."""

import signal
import threading
import time

from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest

from sfda_ros.core.dc import aggregate_adc, named_dc
from sfda_ros.core.world import load_world
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos

WORLD = load_world('central_room')
SHAPE = WORLD.shape
INFO = cv.make_info(SHAPE)
EXP2 = ('entire', 'half0', 'half1', 'half2')


def latched_view(ros):
    """A fresh subscriber's view of every latched /agent_i/dc and /agent_i/adc: the newest
    sample of each publisher (each latched publisher delivers its own). The publisher is told
    by its GID where the message info has one (Kilted). Jazzy's has none: there the manager's
    samples (stamped with its clock) are one publisher and the outsiders' here (unstamped)
    another."""
    seen = {('dc', i): {} for i in range(4)}
    seen.update({('adc', i): {} for i in range(4)})
    subs = []
    for (kind, i), bucket in seen.items():
        def keep(msg, info, bucket=bucket):
            gid = (info.get('publisher_gid') or {}).get('data')
            bucket[bytes(gid) if gid else cv.stamp_to_ns(msg.header.stamp) > 0] = msg
        subs.append(ros.node.create_subscription(
            OccupancyGrid, f'/agent_{i}/{kind}', keep, qos.LATCHED_READER))
    return seen, subs


def assignment_is(ros, names):
    """Every fresh latched sample agrees with the DCs `names` and their ADCs."""
    dcs = np.stack([named_dc(n, SHAPE) for n in names])
    adcs = aggregate_adc(dcs)
    seen, subs = latched_view(ros)

    def agrees():
        if not all(seen.values()):
            return False
        return all(np.array_equal(cv.msg_to_grid(m) > 0, dcs[i])
                   for i in range(4) for m in seen[('dc', i)].values()) and \
            all(np.array_equal(cv.msg_to_grid(m), adcs[i])
                for i in range(4) for m in seen[('adc', i)].values())
    ok = ros.spin_until(agrees, 15)
    for sub in subs:
        ros.node.destroy_subscription(sub)
    return ok


def start_manager(ros, **params):
    return ros.start('manager_node', params={'scenario': 'exp2', **params})


def test_restarted_manager_takes_up_the_assignment_it_last_published(ros, tmp_path):
    world_map = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world_map.publish(cv.walls_to_msg(WORLD.walls, INFO))
    state = str(tmp_path / 'state.npz')
    manager = start_manager(ros, state_file=state)
    assert assignment_is(ros, EXP2), manager.output()
    # an outsider re-directs agent 2 and goes away (as the `dc` command does)
    outsider = ros.node.create_publisher(OccupancyGrid, '/agent_2/dc', qos.STATE)
    assert ros.spin_until(lambda: outsider.get_subscription_count() > 0, 10)
    outsider.publish(cv.dc_to_msg(named_dc('upper', SHAPE), INFO))
    moved = ('entire', 'half0', 'upper', 'half2')
    assert assignment_is(ros, moved), manager.output()
    ros.node.destroy_publisher(outsider)
    assert manager.stop(signal.SIGINT, 10) == 0
    again = start_manager(ros, state_file=state)
    assert again.wait_for_output('restored the assignment', 20), again.output()
    assert assignment_is(ros, moved), again.output()
    # restore_within 0: a fresh start from the scenario
    assert again.stop(signal.SIGINT, 10) == 0
    fresh = start_manager(ros, state_file=state, restore_within=0.0)
    assert fresh.wait_for_output("scenario 'exp2' case 'exp2'", 20), fresh.output()
    assert assignment_is(ros, EXP2), fresh.output()


def test_a_dc_given_with_the_dc_command_survives_a_sigterm_restart(ros, tmp_path):
    """The sequence a user hit: `dc agent_1 lower` (which exits once the manager adopted it),
    then SIGTERM to the manager, then a new manager: agent 1 keeps `lower`, not the scenario's
    DC."""
    world_map = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world_map.publish(cv.walls_to_msg(WORLD.walls, INFO))
    state = str(tmp_path / 'state.npz')
    manager = start_manager(ros, state_file=state)
    assert assignment_is(ros, EXP2), manager.output()
    code, out = ros.run('dc_cli', ['agent_1', 'lower'], timeout=60)
    assert code == 0 and 'adopted' in out, out
    moved = ('entire', 'lower', 'half1', 'half2')
    assert assignment_is(ros, moved), manager.output()
    assert manager.stop(signal.SIGTERM, 10) == 0, manager.output()
    again = start_manager(ros, state_file=state)
    assert again.wait_for_output('restored the assignment', 20), again.output()
    assert assignment_is(ros, moved), again.output()


@pytest.mark.parametrize('delay', [0.0, 1.0, 3.0])
def test_a_dc_given_while_the_manager_restarts_is_adopted(ros, tmp_path, delay):
    """`dc agent_3 upper` started while no manager runs; the new manager starts `delay` s
    later, so the DC lands anywhere in its start-up. It is adopted (the command says so) and
    every sample on the graph agrees, with the other agents' saved DCs."""
    world_map = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world_map.publish(cv.walls_to_msg(WORLD.walls, INFO))
    state = str(tmp_path / 'state.npz')
    manager = start_manager(ros, state_file=state)
    assert assignment_is(ros, EXP2), manager.output()
    assert manager.stop(signal.SIGTERM, 10) == 0, manager.output()
    given = {}
    command = threading.Thread(target=lambda: given.update(
        result=ros.run('dc_cli', ['agent_3', 'upper', '--timeout', '60'], timeout=90)))
    command.start()
    time.sleep(delay)
    again = start_manager(ros, state_file=state)
    command.join(100)
    code, out = given['result']
    assert code == 0 and 'adopted' in out, out + again.output()
    assert assignment_is(ros, ('entire', 'half0', 'half1', 'upper')), again.output()


def test_a_dc_latched_before_the_map_arrives_is_taken_up(ros, tmp_path):
    outsider = ros.node.create_publisher(OccupancyGrid, '/agent_1/dc', qos.LATCHED)
    outsider.publish(cv.dc_to_msg(named_dc('lower', SHAPE), INFO))
    manager = start_manager(ros, state_file=str(tmp_path / 'state.npz'))
    assert manager.wait_for_output('waiting for /map', 20), manager.output()
    ros.spin_for(2.0)                              # the latched DC reaches it before /map
    world_map = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world_map.publish(cv.walls_to_msg(WORLD.walls, INFO))
    # the outsider's sample and the manager's re-latched one agree: one DC per agent
    assert assignment_is(ros, ('entire', 'lower', 'half1', 'half2')), manager.output()
    # the manager logs after it published (and saved): the line may trail the message
    assert manager.wait_for_output('re-directed by an external DC', 10), manager.output()


def test_an_outsiders_dc_waiting_in_the_reader_outlives_the_managers_own(ros, tmp_path):
    """The cause of a lost latched DC under load: the outsider's sample had arrived but was not
    yet taken when the manager's /map callback ran and published its own DC for that agent; a
    depth-1 reader history kept only the newer one. Replayed in-process: the outsider's sample
    is delivered first, then /map is handled before the DC callback runs."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sfda_ros.ros.manager_node import ManagerNode
    outsider = ros.node.create_publisher(OccupancyGrid, '/agent_1/dc', qos.LATCHED)
    outsider.publish(cv.dc_to_msg(named_dc('lower', SHAPE), INFO))
    node = ManagerNode(context=ros._context, parameter_overrides=[
        Parameter('state_file', value=str(tmp_path / 'state.npz'))])
    executor = SingleThreadedExecutor(context=ros._context)
    executor.add_node(node)
    try:
        dc_readers = [s for s in node.subscriptions if s.topic_name == '/agent_1/dc']
        assert ros.spin_until(lambda: all(s.get_publisher_count() >= 1 for s in dc_readers))
        time.sleep(1.0)                       # the latched sample reaches the reader's history
        node.on_map(cv.walls_to_msg(WORLD.walls, INFO))        # publishes agent_1's half0
        deadline = time.monotonic() + 10.0
        while node.counters['external_dc'] == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert node.counters['external_dc'] == 1
        assert node.dc_names[1] == 'external'
        assert np.array_equal(node.dcs[1], named_dc('lower', SHAPE))
    finally:
        executor.remove_node(node)
        node.destroy_node()


def test_an_assignment_is_saved_before_anyone_sees_it(ros, tmp_path):
    """A Ctrl-C raises KeyboardInterrupt wherever the manager's callback is: once a DC has
    been published (the test saw it, then sent SIGINT) it must already be in the state file.
    The manager's publish is made to raise right away: the adopted DC is saved all the same."""
    from sfda_ros.ros.manager_node import ManagerNode
    from rclpy.parameter import Parameter
    state = tmp_path / 'state.npz'
    assert ros.node is not None                      # the test's rclpy context, initialised
    node = ManagerNode(context=ros._context, parameter_overrides=[
        Parameter('state_file', value=str(state))])
    try:
        node.on_map(cv.walls_to_msg(WORLD.walls, INFO))
        with np.load(state) as data:
            assert list(data['dc_names']) == list(EXP2)

        def interrupted(_i):
            raise KeyboardInterrupt
        node.publish_dc = interrupted
        try:
            node.on_dc(2, cv.dc_to_msg(named_dc('upper', SHAPE), INFO))
        except KeyboardInterrupt:
            pass
        with np.load(state) as data:
            assert data['dc_names'][2] == 'external'
            assert np.array_equal(data['dcs'][2], named_dc('upper', SHAPE))
    finally:
        node.destroy_node()


def test_two_systems_on_one_host_keep_their_own_saved_assignment(ros, tmp_path):
    """No state_file given: the default file is per domain id and node name, so managers in
    two namespaces (or domains) of one host never take up each other's assignment."""
    ros.env['ROS_HOME'] = str(tmp_path)
    world_map = ros.node.create_publisher(OccupancyGrid, '/map', qos.LATCHED)
    world_map.publish(cv.walls_to_msg(WORLD.walls, INFO))
    first = ros.start('manager_node', ns='/site_a', params={'scenario': 'pattern1'},
                      extra=['--ros-args', '-r', 'map:=/map'])
    second = ros.start('manager_node', ns='/site_b', params={'scenario': 'pattern2'},
                       extra=['--ros-args', '-r', 'map:=/map'])
    for proc in (first, second):
        assert proc.wait_for_output("case 'pattern", 20), proc.output()
    files = sorted(p.name for p in (tmp_path / 'sfda_ros').iterdir())
    assert files == [f'manager_state_d{ros.domain}_site_a__manager.npz',
                     f'manager_state_d{ros.domain}_site_b__manager.npz'], files
    names = {}
    for name in files:
        with np.load(tmp_path / 'sfda_ros' / name) as data:
            names[name] = list(data['dc_names'])
    assert sorted(map(tuple, names.values())) == [
        ('entire', 'half2', 'half2', 'half2'), ('half1', 'half1', 'half1', 'entire')]
