"""The fleet file: robot names to agent ids, topics, and clear errors."""

import numpy as np
import pytest

from sfda_ros.core.fleet import (FleetError, GoalVerdict, load_fleet, parse_fleet, PoseEvent,
                                 top_up_tasks)


def test_example_fleet_file():
    fleet = load_fleet('fleet')                      # config/fleet.yaml
    assert fleet.n_agents == 4
    assert [r.name for r in fleet.robots] == ['robot_a', 'robot_b', 'robot_c', 'robot_d']
    a, _, c, d = fleet.robots
    assert (a.pose_topic, a.pose_type, a.goal_topic) == ('/robot_a/amcl_pose', 'amcl',
                                                         '/robot_a/goal_pose')
    assert c.pose_topic == '/robot_c/odom' and c.pose_type == 'odometry'
    assert d.pose_topic == '/warehouse/robot_d/odom'
    assert fleet.agent_of('robot_c') == 2 and fleet.agent_of('/robot_d') == 3
    with pytest.raises(FleetError, match="robot 'robot_z' is not in the fleet file"):
        fleet.agent_of('robot_z')


def test_explicit_agent_ids_order_the_robots():
    fleet = parse_fleet({'robots': [{'name': 'b', 'agent': 1},
                                    {'name': 'a', 'agent': 0, 'pose_topic': '/abs/pose'}]})
    assert [r.name for r in fleet.robots] == ['a', 'b']
    assert fleet.robots[0].pose_topic == '/abs/pose'


@pytest.mark.parametrize('data, message', [
    ({}, "non-empty list 'robots'"),
    ({'robots': []}, "non-empty list 'robots'"),
    ({'robots': [{'name': 'a'}], 'speed': 1}, 'unknown key'),
    ({'robots': [{'name': 'a b'}]}, 'not a valid ROS name'),
    ({'robots': [{'name': 'a'}, {'name': 'a'}]}, 'names repeat'),
    ({'robots': [{'name': 'a', 'agent': 1}]}, 'expected each of 0..0 once'),
    ({'robots': [{'name': 'a', 'pose_type': 'gps'}]}, 'pose_type'),
    ({'robots': [{'name': 'a', 'colour': 'red'}]}, 'unknown key'),
    ({'robots': [{'name': 'a'}], 'goal_timeout': 0}, 'goal_timeout'),
    ({'robots': ['a']}, "mapping with a 'name'"),
])
def test_bad_fleet_files(data, message):
    with pytest.raises(FleetError, match=message):
        parse_fleet(data)


def test_missing_fleet_file(tmp_path):
    with pytest.raises(FleetError, match='does not exist'):
        load_fleet(str(tmp_path / 'none.yaml'))


def tracker(n=2):
    import numpy as np
    from sfda_ros.core.fleet import FleetTracker
    walls = np.zeros((6, 4), dtype=bool)
    walls[0], walls[-1], walls[:, 0], walls[:, -1] = True, True, True, True
    fleet = parse_fleet({'robots': [{'name': f'r{k}'} for k in range(n)]})
    return FleetTracker(fleet, walls, retry=0.2)


def test_tracker_asks_once_per_robot_and_forwards_the_answer_to_a_newer_state():
    t = tracker()
    t.on_pose(0, (1, 1), now=0.0)
    assert not t.ready and not t.wants_state(0.0, 0.5)      # every robot must report first
    t.on_pose(1, (4, 2), now=0.0)
    assert t.ready and t.waiting(0.0) == [0, 1] and t.wants_state(0.0, 0.5)
    assert t.due(0.0, 0.5) == [0, 1]
    t.on_state(100, now=0.0, asked=[0, 1])
    assert not t.wants_state(0.1, 0.5)                      # covered, not yet resent
    assert t.wants_state(0.6, 0.5) and t.due(0.6, 0.5) == [0, 1]   # re-ask after resend
    assert t.on_goal(0, 99, (2, 1), now=0.1) == 'old_state'
    assert t.on_goal(0, 100, (2, 1), now=0.1) is GoalVerdict.FORWARD
    assert t.on_goal(0, 100, (2, 1), now=0.1) == 'not_waiting'
    assert t.robots[0].goal == (2, 1) and t.waiting(0.1) == [1]
    assert t.on_pose(0, (2, 1), now=0.3) == [PoseEvent.REACHED]
    assert t.waiting(0.3) == [0, 1] and t.wants_state(0.3, 0.5)
    assert t.due(0.3, 0.5) == [0]          # robot 1's answer to state 100 is on its way
    assert t.to_ask(0.3, 0.5) == [0]       # both questions in one scan (the bridge's)
    t.on_state(101, now=0.3, asked=[0])
    assert t.to_ask(0.35, 0.5) == [] and not t.wants_state(0.35, 0.5)
    assert t.to_ask(0.6, 0.5) == t.due(0.6, 0.5) == [1]     # robot 1 asked 0.6 s ago


def test_tracker_holds_blocks_collects_times_out_and_skips_a_stale_robot():
    import numpy as np
    t = tracker()
    assert t.set_tasks([(2, 1), (0, 0), (9, 9)]) == [(0, 0), (9, 9)]   # wall, off the map
    t.set_dc(1, np.zeros((6, 4), dtype=bool))          # robot 1 earns nowhere
    t.on_pose(0, (1, 1), 0.0)
    t.on_pose(1, (3, 1), 0.0)
    t.on_state(1, 0.0, t.due(0.0, 0.5))
    assert t.on_goal(0, 1, (1, 1), 0.0) == 'hold'            # its own cell: ask again later
    assert t.waiting(0.1) == [1] and t.waiting(0.25) == [0, 1]
    assert t.on_goal(1, 1, (2, 1), 0.0) == 'forward'
    t.on_state(2, 0.3, t.due(0.3, 0.5))
    assert t.on_goal(0, 2, (2, 1), 0.3) == 'blocked'         # robot 1's goal cell
    t.on_state(3, 0.6, t.due(0.6, 0.5))
    assert t.on_goal(0, 3, (0, 1), 0.6) == 'wall'
    assert t.on_pose(1, (2, 1), 0.4) == ['collected', 'reached']   # outside its DC
    assert t.robots[1].collected == 1 and t.robots[1].collected_in_dc == 0
    assert not t.objects.any()
    t.on_state(4, 0.5, t.due(0.5, 0.5))
    assert t.on_goal(1, 4, (2, 2), 0.5) == 'forward'
    assert t.tick(0.6, pose_timeout=1.0, goal_timeout=5.0) == []
    # robot 0 keeps reporting, robot 1 goes silent: stale at 1.5 s; its goal is dropped.
    t.on_pose(0, (1, 1), 1.2)
    assert t.tick(1.5, pose_timeout=1.0, goal_timeout=5.0) == [(1, 'stale')]
    assert t.robots[1].stale and t.robots[1].goal is None and t.waiting(1.5) == [0]
    assert t.on_goal(1, 5, (3, 2), 1.5) == 'stale_robot'
    assert t.on_pose(1, (2, 2), 1.6) == ['back'] and 1 in t.waiting(1.6)
    t.on_state(6, 1.6, t.due(1.6, 0.5))
    assert t.on_goal(0, 6, (1, 2), 1.6) == 'forward'
    assert t.tick(7.0, pose_timeout=100.0, goal_timeout=5.0) == [(0, 'timeout')]
    assert t.robots[0].timeouts == 1 and 0 in t.waiting(7.0)


def test_a_blocked_robot_is_asked_again_once_the_cell_it_wanted_changes():
    """A blocked answer holds the robot `retry` s at most: robot 1's arrival in its goal cell
    (which robot 0 wanted) and its leaving its old cell (which robot 2 wanted) end both holds
    at once; a pose in the same cell ends none, and a wall's hold stays a full retry."""
    t = tracker(3)
    for agent, cell in enumerate([(1, 1), (3, 1), (4, 2)]):
        t.on_pose(agent, cell, now=0.0)
    t.on_state(1, 0.0, t.due(0.0, 0.5))
    assert t.reserved().shape == (0, 2)
    assert t.on_goal(1, 1, (2, 1), now=0.01) is GoalVerdict.FORWARD
    assert t.reserved().tolist() == [[2, 1]]          # what the next request names
    assert t.on_goal(0, 1, (2, 1), now=0.02) is GoalVerdict.BLOCKED   # robot 1's goal
    assert t.on_goal(2, 1, (3, 1), now=0.02) is GoalVerdict.BLOCKED   # robot 1's cell
    assert t.waiting(0.05) == []
    assert t.on_pose(1, (3, 1), now=0.05) == [] and t.waiting(0.05) == []   # not moved yet
    assert t.on_pose(1, (2, 1), now=0.08) == [PoseEvent.REACHED]
    assert t.waiting(0.08) == [0, 1, 2]                 # 0.14 s before the retry's end
    t.on_state(2, 0.08, t.due(0.08, 0.5))
    assert t.on_goal(0, 2, (0, 1), now=0.09) is GoalVerdict.WALL
    assert t.on_goal(1, 2, (3, 1), now=0.09) is GoalVerdict.FORWARD
    assert t.on_pose(1, (3, 1), now=0.1) == [PoseEvent.REACHED]
    assert 0 not in t.waiting(0.25) and 0 in t.waiting(0.3)            # the wall: a full retry
    assert t.blocked_waiters == {}


def test_a_robot_whose_answer_is_on_its_way_is_not_asked_again_until_resend():
    """Robot 2's answer to state 1 is late: the state for robot 0, which reached its goal
    meanwhile, waits in_flight_wait for it, then asks robot 0 alone; robot 2 is asked again
    only resend s after state 1, and its late answer to state 1 is still taken."""
    t = tracker(3)
    for agent, cell in enumerate([(1, 1), (4, 2), (1, 2)]):
        t.on_pose(agent, cell, now=0.0)
    t.on_state(1, 0.0, t.due(0.0, 0.5))
    assert t.on_goal(0, 1, (2, 1), now=0.01) is GoalVerdict.FORWARD
    assert t.on_goal(1, 1, (3, 2), now=0.01) is GoalVerdict.FORWARD
    assert t.on_pose(0, (2, 1), now=0.02) == [PoseEvent.REACHED]
    assert not t.wants_state(0.05, 0.5)                 # robot 2's answer is awaited
    assert t.wants_state(0.11, 0.5) and t.due(0.11, 0.5) == [0]
    t.on_state(2, 0.11, [0])
    assert not t.wants_state(0.2, 0.5)
    assert t.on_goal(2, 1, (2, 2), now=0.2) is GoalVerdict.FORWARD   # state 1's late answer
    assert t.on_goal(0, 2, (3, 1), now=0.2) is GoalVerdict.FORWARD
    assert t.on_pose(1, (3, 2), now=0.3) == [PoseEvent.REACHED]
    t.on_state(3, 0.3, t.due(0.3, 0.5))                 # robot 1 asked; its answer is lost
    assert t.due(0.79, 0.5) == [] and not t.wants_state(0.79, 0.5)
    assert t.wants_state(0.8, 0.5) and t.due(0.8, 0.5) == [1]
    t.on_state(4, 0.8, [1])
    assert t.on_goal(1, 3, (4, 2), now=0.81) is GoalVerdict.FORWARD   # the first answer wins
    assert t.on_goal(1, 4, (4, 1), now=0.82) == 'not_waiting'


def test_the_walkthrough_fleet_file_loads():
    fleet = load_fleet('config/examples/fleet.yaml')
    assert [r.name for r in fleet.robots] == ['robot_a', 'robot_b', 'robot_c']
    assert [r.pose_type for r in fleet.robots] == ['amcl', 'amcl', 'odometry']
    assert fleet.robots[2].pose_topic == '/robot_c/odom'


def test_a_standin_task_source_keeps_its_open_tasks_and_tops_up_on_free_cells():
    walls = np.zeros((6, 5), bool)
    walls[0, :] = walls[:, 0] = True
    open_tasks = np.zeros_like(walls)
    open_tasks[2, 3] = open_tasks[4, 1] = True
    rng = np.random.default_rng(0)
    cells = top_up_tasks(open_tasks, walls, 5, rng)
    assert cells.shape == (5, 2) and cells[:2].tolist() == [[2, 3], [4, 1]]
    assert len({tuple(c) for c in cells}) == 5 and not walls[cells[:, 0], cells[:, 1]].any()
    assert top_up_tasks(open_tasks, walls, 2, rng).tolist() == [[2, 3], [4, 1]]
    assert len(top_up_tasks(open_tasks, walls, 100, rng)) == (~walls).sum()   # map full
