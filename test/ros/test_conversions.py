"""numpy <-> message conversions, tested by building messages (no rclpy.init, no graph)."""

import array

from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from std_msgs.msg import String

from sfda_ros.ros import conversions as cv
from sfda_ros.ros import intake

SHAPE = (49, 25)


def info(resolution=1.0, origin=(0.0, 0.0), shape=SHAPE):
    return cv.make_info(shape, resolution, origin)


def test_grid_layout_is_data_y_times_width_plus_x():
    grid = np.zeros(SHAPE, np.int8)
    grid[3, 7] = 100
    grid[48, 0] = 42
    msg = cv.grid_to_msg(grid, info())
    assert isinstance(msg.data, array.array) and len(msg.data) == 49 * 25
    assert msg.data[7 * 49 + 3] == 100
    assert msg.data[0 * 49 + 48] == 42
    assert msg.info.width == 49 and msg.info.height == 25
    assert msg.header.frame_id == 'map'
    np.testing.assert_array_equal(cv.msg_to_grid(msg), grid)


def test_messages_do_not_share_info():
    inf = info()
    msg = cv.grid_to_msg(np.zeros(SHAPE, np.int8), inf)
    msg.info.width = 3
    assert inf.width == 49


def test_walls_round_trip():
    rng = np.random.default_rng(0)
    walls = rng.random(SHAPE) < 0.3
    msg = cv.walls_to_msg(walls, info())
    assert set(msg.data) <= {0, 100}
    np.testing.assert_array_equal(cv.msg_to_walls(msg), walls)


def test_objects_round_trip():
    objects = np.zeros(SHAPE, bool)
    objects[5, 6] = objects[40, 20] = True
    msg = cv.objects_to_msg(objects, info())
    np.testing.assert_array_equal(cv.msg_to_objects(msg, info()), objects)


def test_dc_canonical_and_any_positive_value_means_in_dc():
    dc = np.zeros(SHAPE, bool)
    dc[:24] = True
    msg = cv.dc_to_msg(dc, info())
    assert set(msg.data) == {0, 100}
    np.testing.assert_array_equal(cv.msg_to_dc(msg, info()), dc)
    raw = np.zeros(SHAPE, np.int8)
    raw[1, 1], raw[2, 2] = 1, 55
    got = cv.msg_to_dc(cv.grid_to_msg(raw, info()), info())
    assert got.sum() == 2 and got[1, 1] and got[2, 2]


@pytest.mark.parametrize('field,value,match', [
    ('width', 48, '48 x 25'),
    ('height', 26, '49 x 26'),
])
def test_dc_of_the_wrong_size_on_the_maps_grid_is_rejected(field, value, match):
    msg = cv.dc_to_msg(np.ones(SHAPE, bool), info())
    setattr(msg.info, field, type(getattr(msg.info, field))(value))
    with pytest.raises(cv.ConversionError, match=match):
        cv.msg_to_dc(msg, info())


def test_dc_drawn_on_a_finer_shifted_grid_is_resampled():
    game = info(resolution=0.5, origin=(-3.0, 2.0))          # 49 x 25 cells of 0.5 m
    # Drawn at 0.05 m from (-3.5, 1.5): the rectangle x in [-1.0, 0.02) m, y in [2.0, 2.5) m.
    fine = np.zeros((300, 200), dtype=bool)
    fine[50:70, 10:20] = True             # x: -3.5 + [2.5, 3.5) = [-1.0, 0.0); y: [2.0, 2.5)
    fine[70, 10:20] = True                # a 0.05 m sliver into cell x = 6: under half of it
    drawn = cv.dc_to_msg(fine, cv.make_info(fine.shape, 0.05, (-3.5, 1.5)))
    dc = cv.msg_to_dc(drawn, game)
    assert dc.shape == SHAPE
    assert np.argwhere(dc).tolist() == [[4, 0], [5, 0]]      # x cells [-1, -0.5), [-0.5, 0)
    # A coarser grid: one 2 m cell at the game origin covers 4 x 4 game cells.
    coarse = np.zeros((3, 3), dtype=bool)
    coarse[0, 0] = True
    dc = cv.msg_to_dc(cv.dc_to_msg(coarse, cv.make_info((3, 3), 2.0, (-3.0, 2.0))), game)
    assert dc.sum() == 16 and dc[:4, :4].all()
    far = cv.dc_to_msg(coarse, cv.make_info((3, 3), 2.0, (100.0, 100.0)))
    with pytest.raises(cv.ConversionError, match='covers no cell of the map'):
        cv.msg_to_dc(far, game)
    assert not cv.msg_to_dc(cv.dc_to_msg(np.zeros((3, 3), bool),
                                         cv.make_info((3, 3), 2.0, (100.0, 100.0))), game).any()


def test_dc_data_length_and_empty_data_rejected():
    msg = cv.dc_to_msg(np.ones(SHAPE, bool), info())
    msg.data = array.array('b')
    with pytest.raises(cv.ConversionError, match='empty data'):
        cv.msg_to_dc(msg, info())
    msg.data = array.array('b', [100] * 10)
    with pytest.raises(cv.ConversionError, match='10 cells'):
        cv.msg_to_dc(msg, info())


@pytest.mark.parametrize('bad', [-1, 127, 101, -128])
def test_dc_values_outside_semantics_rejected(bad):
    raw = np.full(SHAPE, 100, np.int8)
    raw[4, 4] = bad
    msg = cv.dc_to_msg(np.ones(SHAPE, bool), info())
    msg.data = array.array('b', raw.T.tobytes())
    with pytest.raises(cv.ConversionError, match=str(bad)):
        cv.msg_to_dc(msg, info())


def test_all_zero_dc_rejected():
    msg = cv.grid_to_msg(np.zeros(SHAPE, np.int8), info())
    assert not cv.msg_to_dc(msg, info()).any()  # the core's 'none' DC
    with pytest.raises(cv.ConversionError, match='no cell'):
        cv.msg_to_dc(msg, info(), allow_none=False)


def test_adc_counts_round_trip_and_validation():
    adc = np.zeros(SHAPE, np.float32)
    adc[:, :12] = 2
    adc[:, 12:] = 1
    msg = cv.adc_to_msg(adc, info())
    assert msg.data[0] == 2 and msg.data[24 * 49] == 1
    np.testing.assert_array_equal(cv.msg_to_adc(msg, info()), adc)
    msg.data[0] = -1
    with pytest.raises(cv.ConversionError, match='-1'):
        cv.msg_to_adc(msg, info())


def test_pose_array_cell_centres_and_back():
    inf = info(resolution=0.5, origin=(-3.0, 2.0))
    positions = np.array([[22, 14], [26, 14], [0, 0], [48, 24]])
    msg = cv.positions_to_pose_array(positions, inf)
    assert msg.header.frame_id == 'map' and len(msg.poses) == 4
    assert msg.poses[0].position.x == pytest.approx(-3.0 + 22.5 * 0.5)
    assert msg.poses[0].position.y == pytest.approx(2.0 + 14.5 * 0.5)
    assert msg.poses[0].orientation.w == 1.0
    np.testing.assert_array_equal(cv.pose_array_to_positions(msg, inf, 4), positions)
    with pytest.raises(cv.ConversionError, match='expected 5'):
        cv.pose_array_to_positions(msg, inf, 5)
    msg.poses[1].position.x = 100.0
    with pytest.raises(cv.ConversionError, match='outside'):
        cv.pose_array_to_positions(msg, inf)


def test_points_to_positions_is_point_to_cell_for_every_point():
    """The vectorized cells of /agents/poses read from its bytes are point_to_cell's, on cell
    edges and with an origin that is no multiple of the resolution too."""
    inf = info(resolution=0.3, origin=(-1.1, 0.7))
    rng = np.random.default_rng(0)
    xy = np.concatenate([rng.uniform(-1.1, 13.0, (200, 2)),
                         cv.positions_to_points(rng.integers(0, 24, (50, 2)), inf) - 0.15,
                         [[-1.1, 0.7], [13.3999, 0.7 + 0.3 * 24 - 1e-9]]])
    want = np.array([cv.point_to_cell(x, y, inf) for x, y in xy])
    inside = ((want >= 0) & (want < (inf.width, inf.height))).all(axis=1)
    np.testing.assert_array_equal(cv.points_to_positions(xy[inside], inf), want[inside])
    centres = cv.positions_to_points([[3, 4], [0, 0]], inf)
    assert centres.tolist() == [list(cv.cell_to_point(3, 4, inf)),
                                list(cv.cell_to_point(0, 0, inf))]
    with pytest.raises(cv.ConversionError, match=r'poses\[1\] at cell .*outside'):
        cv.points_to_positions(np.array([[0.0, 1.0], [50.0, 1.0]]), inf)
    with pytest.raises(cv.ConversionError, match=r'poses\[0\].*not finite'):
        cv.points_to_positions(np.array([[np.nan, 1.0]]), inf)


def test_goal_round_trip_and_frame_check():
    inf = info(resolution=2.0, origin=(1.0, 1.0))
    stamp = cv.ns_to_stamp(cv.step_to_ns(7, 0.1))
    msg = cv.goal_to_msg((5, 9), inf, stamp)
    assert isinstance(msg, PoseStamped)
    assert cv.stamp_to_ns(msg.header.stamp) == 700_000_000
    assert cv.goal_to_cell(msg, inf) == (5, 9)
    # Any point inside the cell maps to it (a navigator need not hit the centre exactly).
    msg.pose.position.x += 0.9
    assert cv.goal_to_cell(msg, inf) == (5, 9)
    msg.header.frame_id = 'odom'
    with pytest.raises(cv.ConversionError, match='frame'):
        cv.goal_to_cell(msg, inf)
    msg.header.frame_id = ''
    msg.pose.position.x = float('nan')
    with pytest.raises(cv.ConversionError, match='finite'):
        cv.goal_to_cell(msg, inf)


@pytest.mark.parametrize('field, value', [
    ('x', 1e19), ('x', -1e19), ('y', 1e300), ('x', 0.5), ('y', 1e9)])
def test_goal_off_the_grid_is_refused_before_any_integer_overflow(field, value):
    inf = info(resolution=2.0, origin=(1.0, 1.0))        # grid spans x, y in [1, 1 + 2 * size)
    msg = cv.goal_to_msg((5, 9), inf, cv.ns_to_stamp(0))
    setattr(msg.pose.position, field, value)
    with pytest.raises(cv.ConversionError, match='outside'):
        cv.goal_to_cell(msg, inf)


@pytest.mark.parametrize('part, field', [('position', 'z'), ('orientation', 'w'),
                                         ('orientation', 'x')])
def test_goal_with_any_non_finite_field_is_refused(part, field):
    inf = info(resolution=2.0, origin=(1.0, 1.0))
    msg = cv.goal_to_msg((5, 9), inf, cv.ns_to_stamp(0))
    setattr(getattr(msg.pose, part), field, float('inf'))
    with pytest.raises(cv.ConversionError, match='finite'):
        cv.goal_to_cell(msg, inf)


def test_stamps_are_exact_integers():
    for k in (0, 1, 199, 10_000_001):
        ns = cv.step_to_ns(k, 0.1)
        assert cv.stamp_to_ns(cv.ns_to_stamp(ns)) == ns
    assert cv.step_to_ns(3, 0.1) == 300_000_000


def test_odometry():
    msg = cv.odometry_msg((3, 4), info(), cv.ns_to_stamp(5), 'agent_1/base_link')
    assert msg.pose.pose.position.x == 3.5 and msg.child_frame_id == 'agent_1/base_link'


def test_episode_json_round_trip():
    summary = {'episode': np.int64(2), 'objects': np.array([3, 4]), 'reward': [1.5, np.float32(2)],
               'collisions': [0, 1]}
    msg = cv.episode_to_msg(summary)
    back = cv.msg_to_episode(msg)
    assert back == {'episode': 2, 'objects': [3, 4], 'reward': [1.5, 2.0], 'collisions': [0, 1]}
    with pytest.raises(cv.ConversionError, match='JSON'):
        cv.msg_to_episode(String(data='{nope'))
    with pytest.raises(cv.ConversionError, match='keys'):
        cv.msg_to_episode(String(data='{"episode": 1}'))


def test_no_rclpy_context_or_node_is_used():
    """The conversions are pure: they run in a process where creating an rclpy context, node,
    clock or logger raises (a conversion that started to use one would fail here)."""
    import subprocess
    import sys
    code = (
        'import numpy as np, rclpy, rclpy.node, rclpy.clock, rclpy.logging\n'
        'def forbidden(*args, **kwargs):\n'
        '    raise AssertionError("a conversion used rclpy state")\n'
        'rclpy.init = rclpy.create_node = rclpy.logging.get_logger = forbidden\n'
        'rclpy.node.Node.__init__ = rclpy.clock.Clock.__init__ = forbidden\n'
        'from sfda_ros.ros import conversions as cv\n'
        'info = cv.make_info((49, 25), 0.5, (-3.0, 2.0))\n'
        'grid = np.zeros((49, 25), bool); grid[3, 7] = True\n'
        'assert (cv.msg_to_dc(cv.dc_to_msg(grid, info), info) == grid).all()\n'
        'assert (cv.msg_to_walls(cv.walls_to_msg(grid, info)) == grid).all()\n'
        'adc = np.full((49, 25), 2.0, np.float32)\n'
        'assert (cv.msg_to_adc(cv.adc_to_msg(adc, info), info) == adc).all()\n'
        'cells = np.array([[3, 7], [10, 2]])\n'
        'poses = cv.positions_to_pose_array(cells, info)\n'
        'assert (cv.pose_array_to_positions(poses, info) == cells).all()\n'
        'stamp = cv.ns_to_stamp(1_500_000_000)\n'
        'assert cv.stamp_to_ns(stamp) == 1_500_000_000\n'
        'assert tuple(cv.goal_to_cell(cv.goal_to_msg((4, 5), info, stamp), info)) == (4, 5)\n'
        'print("pure")\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and 'pure' in out.stdout, out.stderr


@pytest.mark.parametrize('field', ['x', 'y', 'w', 'resolution'])
def test_dc_with_a_nan_origin_orientation_or_resolution_is_refused(field):
    inf = info()
    msg = cv.dc_to_msg(np.ones(SHAPE, bool), inf)
    if field == 'resolution':
        msg.info.resolution = float('nan')
    elif field == 'w':
        msg.info.origin.orientation.w = float('nan')
    else:
        setattr(msg.info.origin.position, field, float('nan'))
    with pytest.raises(cv.ConversionError, match='non-finite'):
        cv.msg_to_dc(msg, inf)


def test_dc_in_another_frame_is_refused_and_an_empty_frame_is_the_maps():
    inf = info()
    msg = cv.dc_to_msg(np.ones(SHAPE, bool), inf)
    msg.header.frame_id = 'odom'
    with pytest.raises(cv.ConversionError, match="frame 'odom'"):
        cv.msg_to_dc(msg, inf, frame_id='map')
    msg.header.frame_id = ''
    assert cv.msg_to_dc(msg, inf, frame_id='map').all()


def test_log_limited_counts_everything_and_prints_the_first_five_then_every_hundredth():
    import collections
    from sfda_ros.ros.logs import log_limited

    class FakeNode:
        counters = collections.Counter()
        lines = []

        def get_logger(self):
            return self

        def error(self, text):
            self.lines.append(text)
    node = FakeNode()
    for _ in range(1000):
        log_limited(node, 'bad_dc', 'rejected')
    assert node.counters['bad_dc'] == 1000
    assert len(node.lines) == 5 + 10 and node.lines[-1] == 'rejected (bad_dc #1000)'


def test_log_limited_mixes_severities_on_a_real_rclpy_logger():
    """rclpy refuses a call site whose severity changes; log_limited is called with several."""
    import collections
    import rclpy
    from rclpy.node import Node
    from sfda_ros.ros.logs import log_limited
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = Node('log_probe', context=context)
        node.counters = collections.Counter()
        for level in ('info', 'error', 'warning', 'info', 'error'):
            log_limited(node, f'k_{level}', 'line', level=level)
        assert sum(node.counters.values()) == 5
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_the_run_is_the_start_time_carried_in_every_grid():
    info = cv.make_info((5, 4), load_time_ns=1_797_606_804_081_659_708)
    msg = cv.objects_to_msg(np.zeros((5, 4), bool), info)
    assert cv.run_of(msg.info) == 1_797_606_804_081_659_708
    assert cv.run_of(cv.walls_to_msg(np.zeros((5, 4), bool), info).info) == cv.run_of(info)
    assert cv.run_of(cv.make_info((5, 4))) is None            # unset: no run named


# Message infos as rclpy hands them to a callback: Kilted (rclpy 9) names the publisher,
# Jazzy (rclpy 7) does not; the sample key is the same on both.
KILTED_INFO = {'source_timestamp': 1797606804081659708, 'received_timestamp': 1797606804081669536,
               'publication_sequence_number': 7, 'reception_sequence_number': None,
               'publisher_gid': {'implementation_identifier': 'rmw_fastrtps_cpp',
                                 'data': b'\x01\x0fx\xfd\xa9O+B\x00\x00\x00\x00\x00\x00\x14\x03'}}
JAZZY_INFO = {'source_timestamp': 1797606804081659708, 'received_timestamp': 1797606804081670001,
              'publication_sequence_number': 7, 'reception_sequence_number': None}


def test_one_sample_has_one_key_on_every_rclpy_and_is_handled_once():
    from sfda_ros.core.protocol import RecentKeys
    assert intake.sample_key(KILTED_INFO) == intake.sample_key(JAZZY_INFO) == \
        (1797606804081659708, 7)
    assert intake.sample_key({}) is None and intake.sample_key(None) is None
    seen = RecentKeys(maxlen=2)
    # the same sample through the latched and the live reader: handled once
    assert seen.first(intake.sample_key(KILTED_INFO))
    assert not seen.first(intake.sample_key(JAZZY_INFO))
    later = dict(JAZZY_INFO, source_timestamp=JAZZY_INFO['source_timestamp'] + 1,
                 publication_sequence_number=8)
    assert seen.first(intake.sample_key(later))
    seen.first((1, 1))                                        # the oldest key ages out
    assert seen.first(intake.sample_key(KILTED_INFO))


def test_a_decision_request_round_trips_its_stamp_agents_and_reserved_cells():
    msg = cv.decision_request_msg(1_500_000_123, [3, 0, 2], np.array([[4, 1], [0, 7]]))
    assert list(msg.agents) == [0, 2, 3]
    assert list(msg.reserved_x) == [4, 0] and list(msg.reserved_y) == [1, 7]
    stamp, agents, reserved = cv.msg_to_decision_request(msg)
    assert (stamp, agents) == (1_500_000_123, frozenset({0, 2, 3}))
    assert reserved.tolist() == [[4, 1], [0, 7]]
    stamp, agents, reserved = cv.msg_to_decision_request(cv.decision_request_msg(7, []))
    assert (stamp, agents, reserved.shape) == (7, frozenset(), (0, 2))
    with pytest.raises(cv.ConversionError, match='negative'):
        cv.decision_request_msg(7, [0], [(-1, 2)])
    msg.reserved_y = [1]
    with pytest.raises(cv.ConversionError, match='2 reserved x but 1 y'):
        cv.msg_to_decision_request(msg)
