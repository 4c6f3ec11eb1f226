"""numpy <-> ROS message conversions: pure functions, no rclpy.init, no game rules.

Core grids are numpy arrays indexed [x, y] with shape (X, Y) = (width, height). A
`nav_msgs/OccupancyGrid` stores cell (x, y) at `data[y * width + x]`, row 0 at the map origin,
so `data == grid.T.ravel()` and `grid == data.reshape(height, width).T`.

Cell centres in the map frame: `origin + (x + 0.5) * resolution` (same for y).
Stamps: state k of the simulator is stamped `k * step_period` (sim time, strictly increasing over
episodes); stamps are compared as integer nanoseconds.

Every function that reads a message received from the graph raises `ConversionError` (a
ValueError) with the offending value and what was expected; nodes turn it into one log line and a
counter and keep their last good state.
"""

from __future__ import annotations

import array
import json
import math
from typing import Any, Iterable, Mapping

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from nav_msgs.msg import MapMetaData, OccupancyGrid, Odometry
import numpy as np
from std_msgs.msg import String

from sfda_ros.core.dc import DCError, resample_dc

MAP_FRAME = 'map'
WALL = 100
FREE = 0
IN_DC = 100
OBJECT = 100
_NS = 1_000_000_000


class ConversionError(ValueError):
    """A message received from the graph does not match what the node expects."""


# ---------------------------------------------------------------- stamps

def stamp_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """builtin_interfaces/Time of integer nanoseconds (>= 0)."""
    ns = int(ns)
    if ns < 0:
        raise ConversionError(f'stamp {ns} ns is negative')
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def step_to_ns(step: int, step_period: float) -> int:
    """Sim time of global step `step` (one step = `step_period` seconds), in nanoseconds."""
    return int(step) * int(round(step_period * _NS))


# ---------------------------------------------------------------- map info

def make_info(shape: tuple[int, int], resolution: float = 1.0,
              origin: tuple[float, float] = (0.0, 0.0),
              load_time_ns: int = 0) -> MapMetaData:
    """MapMetaData of a (X, Y) grid with square cells of `resolution` metres, origin (x, y).

    load_time_ns: `map_load_time` (ns since the epoch): the sim and fleet_bridge put the wall
    time they started at, which then names their run in every /map and /objects (run_of)."""
    width, height = int(shape[0]), int(shape[1])
    if width <= 0 or height <= 0:
        raise ConversionError(f'grid shape {shape!r}: expected positive (width, height)')
    if not resolution > 0:
        raise ConversionError(f'resolution {resolution!r}: expected > 0')
    info = MapMetaData()
    info.resolution = float(resolution)
    info.width = width
    info.height = height
    info.origin.position.x = float(origin[0])
    info.origin.position.y = float(origin[1])
    info.origin.orientation.w = 1.0
    info.map_load_time.sec, info.map_load_time.nanosec = divmod(int(load_time_ns), _NS)
    return info


def run_of(info: MapMetaData) -> int | None:
    """The run a grid message comes from: its map_load_time in ns (set by the sim or the
    fleet bridge when it started; a restarted one has another), None when unset (0). Unlike a
    publisher GID in the message info, every supported rclpy delivers it."""
    ns = stamp_to_ns(info.map_load_time)
    return ns or None


def copy_info(info: MapMetaData) -> MapMetaData:
    """An independent copy (messages share no MapMetaData, so editing one edits no other)."""
    out = MapMetaData()
    out.map_load_time.sec = info.map_load_time.sec
    out.map_load_time.nanosec = info.map_load_time.nanosec
    out.resolution, out.width, out.height = info.resolution, info.width, info.height
    src, dst = info.origin, out.origin
    dst.position.x, dst.position.y, dst.position.z = (src.position.x, src.position.y,
                                                      src.position.z)
    dst.orientation.x, dst.orientation.y = src.orientation.x, src.orientation.y
    dst.orientation.z, dst.orientation.w = src.orientation.z, src.orientation.w
    return out


def info_shape(info: MapMetaData) -> tuple[int, int]:
    """(X, Y) = (width, height) of a MapMetaData."""
    return int(info.width), int(info.height)


def check_info(info: MapMetaData, expected: MapMetaData, what: str = 'grid') -> None:
    """Raise ConversionError unless `info` has the expected size, resolution and origin (all
    finite: a NaN origin never compares unequal, so it is refused first)."""
    _check_finite(info, what)
    if (info.width, info.height) != (expected.width, expected.height):
        raise ConversionError(
            f"{what} is {info.width} x {info.height} cells: expected the map's "
            f'{expected.width} x {expected.height}')
    if not _same_resolution(info, expected):
        raise ConversionError(f"{what} resolution {info.resolution!r}: expected the map's "
                              f'{expected.resolution!r} m/cell')
    if not _same_origin(info, expected):
        got = (info.origin.position.x, info.origin.position.y, info.origin.position.z)
        want = (expected.origin.position.x, expected.origin.position.y,
                expected.origin.position.z)
        raise ConversionError(f"{what} origin {got!r}: expected the map's origin {want!r}")
    _check_orientation(info, expected, what)


def _check_finite(info: MapMetaData, what: str) -> None:
    o = info.origin
    numbers = (info.resolution, o.position.x, o.position.y, o.position.z, o.orientation.x,
               o.orientation.y, o.orientation.z, o.orientation.w)
    if not all(math.isfinite(v) for v in numbers):
        raise ConversionError(f'{what} has a non-finite resolution or origin {numbers}')


def _check_orientation(info: MapMetaData, expected: MapMetaData, what: str) -> None:
    q, e = info.origin.orientation, expected.origin.orientation
    # A zero quaternion (message default) is read as identity, as many tools publish it.
    qv = (q.x, q.y, q.z, q.w) if (q.x, q.y, q.z, q.w) != (0, 0, 0, 0) else (0, 0, 0, 1)
    ev = (e.x, e.y, e.z, e.w) if (e.x, e.y, e.z, e.w) != (0, 0, 0, 0) else (0, 0, 0, 1)
    if any(abs(a - b) > 1e-6 for a, b in zip(qv, ev)):
        raise ConversionError(f'{what} origin orientation {qv!r}: expected {ev!r}')


def _same_resolution(info: MapMetaData, expected: MapMetaData) -> bool:
    return math.isclose(info.resolution, expected.resolution, rel_tol=1e-4, abs_tol=1e-6)


def _same_origin(info: MapMetaData, expected: MapMetaData) -> bool:
    """The same origin position, to a thousandth of the map's cell."""
    tol = 1e-3 * max(expected.resolution, 1e-6)
    a, b = info.origin.position, expected.origin.position
    return all(abs(u - v) <= tol for u, v in ((a.x, b.x), (a.y, b.y), (a.z, b.z)))


# ---------------------------------------------------------------- grids

def grid_to_msg(grid: np.ndarray, info: MapMetaData, stamp: Time | None = None,
                frame_id: str = MAP_FRAME) -> OccupancyGrid:
    """OccupancyGrid of an (X, Y) integer grid with values in [-1, 100] (cell (x, y) at
    data[y * width + x])."""
    grid = np.asarray(grid)
    if grid.shape != info_shape(info):
        raise ConversionError(f'grid shape {grid.shape}: expected {info_shape(info)}')
    if grid.dtype != np.int8:
        if grid.size and (grid.min() < -1 or grid.max() > 100):
            raise ConversionError(f'grid values in [{grid.min()}, {grid.max()}]: '
                                  'expected [-1, 100]')
        grid = grid.astype(np.int8)
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.info = copy_info(info)
    msg.data = array.array('b', np.ascontiguousarray(grid.T).tobytes())
    return msg


def msg_to_grid(msg: OccupancyGrid, expected: MapMetaData | None = None,
                what: str = 'grid') -> np.ndarray:
    """(X, Y) int8 grid of an OccupancyGrid; checks data length (and info if `expected`)."""
    if expected is not None:
        check_info(msg.info, expected, what)
    width, height = int(msg.info.width), int(msg.info.height)
    n = len(msg.data)
    if n == 0:
        raise ConversionError(f'{what} has empty data: expected {width * height} cells')
    if n != width * height:
        raise ConversionError(f'{what} has {n} cells: expected width * height = '
                              f'{width} * {height} = {width * height}')
    data = np.frombuffer(msg.data, dtype=np.int8) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data, dtype=np.int8)
    return data.reshape(height, width).T.copy()


def saliency_to_msg(saliency: np.ndarray, info: MapMetaData, stamp: Time | None = None,
                    frame_id: str = MAP_FRAME) -> OccupancyGrid:
    """/agent_i/saliency/<stream>: an (X, Y) map in [0, 1] as occupancy 0-100 (100: the most
    attended patch)."""
    values = np.asarray(saliency, dtype=np.float64)
    if values.size and not (np.isfinite(values).all() and values.min() >= 0
                            and values.max() <= 1):
        raise ConversionError('saliency values must be finite and in [0, 1]')
    return grid_to_msg(np.rint(values * 100).astype(np.int8), info, stamp, frame_id)


def walls_to_msg(walls: np.ndarray, info: MapMetaData, stamp: Time | None = None,
                 frame_id: str = MAP_FRAME) -> OccupancyGrid:
    """/map: walls 100, free 0."""
    return grid_to_msg(np.where(np.asarray(walls, bool), WALL, FREE).astype(np.int8), info,
                       stamp, frame_id)


def msg_to_walls(msg: OccupancyGrid) -> np.ndarray:
    """(X, Y) bool walls of a /map: occupied (>= 50) or unknown (-1) cells count as walls."""
    grid = msg_to_grid(msg, what='/map')
    return (grid >= 50) | (grid < 0)


def objects_to_msg(objects: np.ndarray, info: MapMetaData, stamp: Time | None = None,
                   frame_id: str = MAP_FRAME) -> OccupancyGrid:
    """/objects: object 100, none 0."""
    return grid_to_msg(np.where(np.asarray(objects, bool), OBJECT, 0).astype(np.int8), info,
                       stamp, frame_id)


def msg_to_objects(msg: OccupancyGrid, expected: MapMetaData | None = None) -> np.ndarray:
    """(X, Y) bool objects of an /objects grid (> 0 means an object)."""
    grid = msg_to_grid(msg, expected, '/objects')
    if grid.size and grid.min() < 0:
        raise ConversionError(f'/objects has value {int(grid.min())}: expected 0 or 100')
    return grid > 0


def dc_to_msg(dc: np.ndarray, info: MapMetaData, stamp: Time | None = None,
              frame_id: str = MAP_FRAME) -> OccupancyGrid:
    """A DC as an OccupancyGrid: in DC 100 (canonical), outside 0."""
    return grid_to_msg(np.where(np.asarray(dc, bool), IN_DC, 0).astype(np.int8), info, stamp,
                       frame_id)


def msg_to_dc(msg: OccupancyGrid, expected: MapMetaData, what: str = 'DC',
              allow_none: bool = True, frame_id: str | None = None) -> np.ndarray:
    """(X, Y) bool DC of a received OccupancyGrid: value > 0 means "in DC".

    A DC with the map's resolution and origin must have the map's size. A DC drawn on another
    grid (another resolution or origin, e.g. on the 0.05 m map in an image editor or RViz;
    axis-aligned) is resampled onto the game grid by core.dc.resample_dc: a game cell is in the
    DC when at least half of its 4 x 4 sample points fall in DC cells.

    Raises ConversionError on a frame other than `frame_id` (when given; an empty frame is
    read as the map's), a wrong size on the map's own grid, a rotated or non-finite grid,
    empty data, values outside [0, 100] (e.g. -1 unknown or 127), a resampled DC that covers
    no game cell while it has cells, or, unless `allow_none` (the core's 'none' DC: the agent
    earns nothing), a DC with no cell in it.
    """
    if frame_id is not None and msg.header.frame_id not in ('', frame_id):
        raise ConversionError(f'{what} is in frame {msg.header.frame_id!r}: expected the '
                              f"map's {frame_id!r}")
    resample = not (_same_resolution(msg.info, expected) and _same_origin(msg.info, expected))
    grid = msg_to_grid(msg, None if resample else expected, what)
    lo, hi = int(grid.min()), int(grid.max())
    if lo < 0 or hi > 100:
        bad = lo if lo < 0 else hi
        raise ConversionError(f'{what} has value {bad}: expected 0 (outside) or 1..100 '
                              '(in DC; canonical 100)')
    dc = grid > 0
    if resample:
        _check_finite(msg.info, what)
        _check_orientation(msg.info, expected, what)
        o, e = msg.info.origin.position, expected.origin.position
        try:
            dc_on_map = resample_dc(dc, msg.info.resolution, (o.x, o.y), info_shape(expected),
                                    expected.resolution, (e.x, e.y))
        except DCError as exc:
            raise ConversionError(f'{what}: {exc}') from exc
        if dc.any() and not dc_on_map.any():
            raise ConversionError(
                f'{what} ({msg.info.width} x {msg.info.height} cells of '
                f'{msg.info.resolution:g} m at ({o.x:g}, {o.y:g})) covers no cell of the map')
        dc = dc_on_map
    if not allow_none and not dc.any():
        raise ConversionError(f'{what} has no cell > 0: a DC must contain at least one cell')
    return dc


def adc_to_msg(adc: np.ndarray, info: MapMetaData, stamp: Time | None = None,
               frame_id: str = MAP_FRAME) -> OccupancyGrid:
    """An ADC (count of the other agents' DCs per cell) as an OccupancyGrid."""
    adc = np.rint(np.asarray(adc, dtype=np.float64))
    if adc.size and (adc.min() < 0 or adc.max() > 100):
        raise ConversionError(f'ADC counts in [{adc.min()}, {adc.max()}]: expected [0, 100]')
    return grid_to_msg(adc.astype(np.int8), info, stamp, frame_id)


def msg_to_adc(msg: OccupancyGrid, expected: MapMetaData, what: str = 'ADC') -> np.ndarray:
    """(X, Y) float32 ADC (counts) of a received OccupancyGrid; values must be in [0, 100]."""
    grid = msg_to_grid(msg, expected, what)
    lo, hi = int(grid.min()), int(grid.max())
    if lo < 0 or hi > 100:
        raise ConversionError(f'{what} has value {lo if lo < 0 else hi}: expected counts '
                              'in [0, 100]')
    return grid.astype(np.float32)


# ---------------------------------------------------------------- cells and poses

def cell_to_point(x: int, y: int, info: MapMetaData) -> tuple[float, float]:
    """Centre of cell (x, y) in the map frame."""
    r = info.resolution
    return (info.origin.position.x + (x + 0.5) * r, info.origin.position.y + (y + 0.5) * r)


def point_to_cell(px: float, py: float, info: MapMetaData) -> tuple[int, int]:
    """Cell (x, y) holding map-frame point (px, py) (may lie outside the grid)."""
    if not (math.isfinite(px) and math.isfinite(py)):
        raise ConversionError(f'point ({px!r}, {py!r}) is not finite')
    r = info.resolution
    return (int(math.floor((px - info.origin.position.x) / r)),
            int(math.floor((py - info.origin.position.y) / r)))


def cell_to_pose(x: int, y: int, info: MapMetaData) -> Pose:
    """Pose at the centre of cell (x, y), identity orientation."""
    pose = Pose()
    pose.position.x, pose.position.y = cell_to_point(x, y, info)
    pose.orientation.w = 1.0
    return pose


def positions_to_pose_array(positions: np.ndarray, info: MapMetaData,
                            stamp: Time | None = None,
                            frame_id: str = MAP_FRAME) -> PoseArray:
    """/agents/poses of (N, 2) cells [x, y]: index = agent id, cell centres."""
    positions = np.asarray(positions)
    if positions.ndim != 2 or positions.shape[1] != 2:
        raise ConversionError(f'positions shape {positions.shape}: expected (N, 2)')
    msg = PoseArray()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.poses = [cell_to_pose(int(x), int(y), info) for x, y in positions]
    return msg


def pose_array_to_positions(msg: PoseArray, info: MapMetaData,
                            n_agents: int | None = None) -> np.ndarray:
    """(N, 2) int64 cells of an /agents/poses message; each pose must lie inside the grid."""
    if n_agents is not None and len(msg.poses) != n_agents:
        raise ConversionError(f'/agents/poses has {len(msg.poses)} poses: expected {n_agents}')
    xy = np.array([(pose.position.x, pose.position.y) for pose in msg.poses],
                  dtype=np.float64).reshape(-1, 2)
    return points_to_positions(xy, info)


def points_to_positions(xy: np.ndarray, info: MapMetaData) -> np.ndarray:
    """(N, 2) int64 cells of the map-frame points xy (N, 2) of /agents/poses (its poses read
    from their bytes: ros/cdr.py), as point_to_cell computes them; each must lie inside the
    grid."""
    xy = np.asarray(xy, dtype=np.float64)
    finite = np.isfinite(xy).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        raise ConversionError(f'/agents/poses[{i}]: point ({xy[i, 0]!r}, {xy[i, 1]!r}) is '
                              'not finite')
    origin = np.array([info.origin.position.x, info.origin.position.y])
    cells = np.floor((xy - origin) / info.resolution).astype(np.int64)
    inside = ((cells >= 0) & (cells < (info.width, info.height))).all(axis=1)
    if not inside.all():
        i = int(np.argmin(inside))
        raise ConversionError(f'/agents/poses[{i}] at cell ({cells[i, 0]}, {cells[i, 1]}): '
                              f'outside the {info.width} x {info.height} map')
    return cells


def positions_to_points(positions: np.ndarray, info: MapMetaData) -> np.ndarray:
    """(N, 2) float64 map-frame centres of the cells positions (N, 2), as cell_to_point."""
    origin = np.array([info.origin.position.x, info.origin.position.y])
    return origin + (np.asarray(positions, dtype=np.float64) + 0.5) * info.resolution


def goal_to_msg(cell: Iterable[int], info: MapMetaData, stamp: Time,
                frame_id: str = MAP_FRAME) -> PoseStamped:
    """Goal PoseStamped at the centre of `cell`, stamped with the state's stamp."""
    x, y = (int(v) for v in cell)
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.pose = cell_to_pose(x, y, info)
    return msg


def goal_to_cell(msg: PoseStamped, info: MapMetaData,
                 frame_id: str = MAP_FRAME) -> tuple[int, int]:
    """Cell (x, y) of a goal inside the grid; the frame must be the map frame (or empty).

    Every pose field must be finite, and the point must lie on the grid: a goal far outside
    (x = 1e19) is refused here, before any integer arithmetic could overflow.
    """
    if msg.header.frame_id not in ('', frame_id):
        raise ConversionError(f'goal frame {msg.header.frame_id!r}: expected {frame_id!r}')
    p, q = msg.pose.position, msg.pose.orientation
    values = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values):
        raise ConversionError(f'goal pose has a non-finite field {values}')
    x, y = point_to_cell(p.x, p.y, info)            # Python ints: no overflow here
    if not (0 <= x < info.width and 0 <= y < info.height):
        raise ConversionError(f'goal ({p.x:.6g}, {p.y:.6g}) lies outside the '
                              f'{info.width} x {info.height} map')
    return x, y


def odometry_msg(cell: Iterable[int], info: MapMetaData, stamp: Time, child_frame_id: str,
                 frame_id: str = MAP_FRAME) -> Odometry:
    """nav_msgs/Odometry of an agent standing at the centre of `cell` (zero twist)."""
    x, y = (int(v) for v in cell)
    msg = Odometry()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.child_frame_id = child_frame_id
    msg.pose.pose = cell_to_pose(x, y, info)
    return msg


# ---------------------------------------------------------------- episode summary

def episode_summary_msg(summary: Mapping[str, Any], stamp: Time | None = None):
    """sfda_ros/EpisodeSummary of a sim episode summary (the dict /sim/episode carries)."""
    from sfda_ros.msg import AgentEpisode, EpisodeSummary
    msg = EpisodeSummary()
    if stamp is not None:
        msg.stamp = stamp
    msg.episode, msg.steps, msg.seed = (int(summary[k]) for k in ('episode', 'steps', 'seed'))
    msg.map = str(summary['map'])
    msg.objects = int(np.sum(summary['objects']))
    msg.objects_in_dc = int(np.sum(summary['objects_in_dc']))
    msg.reward = float(np.sum(summary['reward']))
    msg.wall_s = float(summary.get('wall_s', 0.0))
    latency = summary.get('decision_latency_ms') or {}
    msg.decision_latency_p50_ms = float(latency.get('p50', 0.0))
    msg.decision_latency_p99_ms = float(latency.get('p99', 0.0))
    fields = ('objects', 'objects_in_dc', 'reward', 'collisions', 'late', 'rejected', 'holds',
              'dc_changes')
    for values in zip(*(summary[f] for f in fields)):
        agent = AgentEpisode()
        for name, value in zip(fields, values):
            setattr(agent, name, float(value) if name == 'reward' else int(value))
        msg.agents.append(agent)
    return msg


EPISODE_KEYS = ('episode', 'objects', 'reward')


def episode_to_msg(summary: Mapping[str, Any]) -> String:
    """std_msgs/String holding the episode summary as JSON (numpy values become plain)."""
    return String(data=json.dumps(_plain(summary), separators=(',', ':')))


def msg_to_episode(msg: String) -> dict:
    """Episode summary dict of a /sim/episode message; needs keys episode, objects, reward."""
    try:
        summary = json.loads(msg.data)
    except json.JSONDecodeError as exc:
        raise ConversionError(f'/sim/episode is not JSON: {exc}') from exc
    if not isinstance(summary, dict) or any(k not in summary for k in EPISODE_KEYS):
        raise ConversionError(f'/sim/episode: expected an object with keys {EPISODE_KEYS}')
    return summary


def _plain(value):
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


ASKING_TOPIC = '/fleet/asking'
"""fleet_bridge's decision requests (sfda_ros/DecisionRequest), one before each state."""


def decision_request_msg(stamp_ns: int, agents: Iterable[int], reserved=()):
    """sfda_ros/DecisionRequest (/fleet/asking): the agents asked to decide on the state
    stamped `stamp_ns`, and the reserved cells (K, 2) [x, y]: the driving robots' goals."""
    from sfda_ros.msg import DecisionRequest
    msg = DecisionRequest()
    msg.stamp = ns_to_stamp(stamp_ns)
    msg.agents = sorted(int(a) for a in agents)
    cells = np.asarray(reserved, dtype=np.int64).reshape(-1, 2)
    if (cells < 0).any():
        raise ConversionError(f'a reserved cell with a negative index: {cells.tolist()}')
    msg.reserved_x = cells[:, 0].tolist()
    msg.reserved_y = cells[:, 1].tolist()
    return msg


def msg_to_decision_request(msg) -> tuple[int, frozenset, np.ndarray]:
    """(stamp ns, agents, reserved cells (K, 2) int64) of a DecisionRequest; ConversionError
    when its reserved x and y differ in length."""
    if len(msg.reserved_x) != len(msg.reserved_y):
        raise ConversionError(f'{len(msg.reserved_x)} reserved x but {len(msg.reserved_y)} y')
    reserved = np.stack([np.asarray(msg.reserved_x, dtype=np.int64),
                         np.asarray(msg.reserved_y, dtype=np.int64)], axis=-1).reshape(-1, 2)
    return stamp_to_ns(msg.stamp), frozenset(int(a) for a in msg.agents), reserved
