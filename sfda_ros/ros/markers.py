"""visualization_msgs/MarkerArray of a team's state for RViz / Foxglove (the `viz` node's
/sim/markers): pure functions of arrays and the map's info, tested without a running graph.

Namespaces (one marker per agent where it says i; the ids are stable, so RViz updates them):
- `agents`  (id i): a cube on agent i's cell, in its colour.
- `goals`   (id i): an arrow from agent i's cell to its goal cell (deleted while it has none).
- `dc`      (id i): the outline of agent i's DC, in its colour, moved inward by an inset per
  agent so that outlines sharing an edge stay visible side by side (none for an entire DC).
- `objects` (id 0): a cube list of the objects.
- `collected` (id 0): a sphere list of the collections of the last steps, fading with age.
"""

from __future__ import annotations

from geometry_msgs.msg import Point
from nav_msgs.msg import MapMetaData
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from sfda_ros.core.scene import AGENT_PALETTE, collected_cells, CollectionTrail, outline_segments

OBJECT_COLOUR = (0.95, 0.80, 0.10)
COLLECTED_COLOUR = (1.0, 1.0, 1.0)


def agent_colour(i: int, alpha: float = 1.0) -> ColorRGBA:
    r, g, b = (c / 255.0 for c in AGENT_PALETTE[i % len(AGENT_PALETTE)])
    return ColorRGBA(r=r, g=g, b=b, a=float(alpha))


def _colour(rgb, alpha: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=float(alpha))


def _point(cell_xy, info: MapMetaData, z: float = 0.0) -> Point:
    """A point at cell coordinates (x, y) (floats; corners at integers) in the map frame."""
    r = info.resolution
    return Point(x=info.origin.position.x + float(cell_xy[0]) * r,
                 y=info.origin.position.y + float(cell_xy[1]) * r, z=float(z))


def _marker(ns: str, marker_id: int, kind: int, frame: str, stamp) -> Marker:
    m = Marker()
    m.header.frame_id = frame
    if stamp is not None:
        m.header.stamp = stamp
    m.ns, m.id, m.type, m.action = ns, int(marker_id), kind, Marker.ADD
    m.pose.orientation.w = 1.0
    return m


def _delete(ns: str, marker_id: int, frame: str, stamp) -> Marker:
    m = _marker(ns, marker_id, Marker.CUBE, frame, stamp)
    m.action = Marker.DELETE
    return m


def team_markers(info: MapMetaData, positions: np.ndarray, goals: np.ndarray | None = None,
                 dcs=None, objects: np.ndarray | None = None,
                 collected: tuple[np.ndarray, np.ndarray] | None = None, trail_steps: int = 10,
                 frame: str = 'map', stamp=None) -> MarkerArray:
    """The markers of one state (module docstring).

    Args:
        info: the map's MapMetaData (resolution, origin; cells as in core: x along width).
        positions: (N, 2) int agent cells.
        goals: (N, 2) int goal cells, -1 where an agent has none (None: no goal markers).
        dcs: a list of N (X, Y) bool DCs or None each (not known yet: no outline).
        objects: (X, Y) bool.
        collected: ((K, 2) int cells, (K,) int ages in steps) (core.scene.CollectionTrail).
        trail_steps: the age at which a collection has faded out.
    Returns:
        MarkerArray.
    """
    r = info.resolution
    positions = np.asarray(positions, dtype=np.int64).reshape(-1, 2)
    out = MarkerArray()
    for i, (x, y) in enumerate(positions):
        m = _marker('agents', i, Marker.CUBE, frame, stamp)
        m.pose.position = _point((x + 0.5, y + 0.5), info, 0.4 * r)
        m.scale.x = m.scale.y = m.scale.z = 0.8 * r
        m.color = agent_colour(i)
        out.markers.append(m)
    if goals is not None:
        goals = np.asarray(goals, dtype=np.int64).reshape(-1, 2)
        for i, (goal, here) in enumerate(zip(goals, positions)):
            if goal[0] < 0:
                out.markers.append(_delete('goals', i, frame, stamp))
                continue
            m = _marker('goals', i, Marker.ARROW, frame, stamp)
            m.points = [_point(here + 0.5, info, 0.9 * r), _point(goal + 0.5, info, 0.9 * r)]
            m.scale.x, m.scale.y, m.scale.z = 0.15 * r, 0.35 * r, 0.3 * r
            m.color = agent_colour(i)
            out.markers.append(m)
    for i, dc in enumerate(dcs or ()):
        if dc is None or np.asarray(dc).all():
            out.markers.append(_delete('dc', i, frame, stamp))
            continue
        segments, inward = outline_segments(dc)
        inset = 0.06 + 0.08 * (i % 5)                       # cells; 5 outlines fit one cell
        segments = segments + inset * inward[:, None, :]
        m = _marker('dc', i, Marker.LINE_LIST, frame, stamp)
        m.points = [_point(p, info, 0.02 * r) for p in segments.reshape(-1, 2)]
        m.scale.x = 0.06 * r
        m.color = agent_colour(i, 0.9)
        out.markers.append(m)
    if objects is not None:
        cells = np.argwhere(np.asarray(objects, dtype=bool))
        if len(cells):
            m = _marker('objects', 0, Marker.CUBE_LIST, frame, stamp)
            m.points = [_point(c + 0.5, info, 0.15 * r) for c in cells]
            m.scale.x = m.scale.y = m.scale.z = 0.3 * r
            m.color = _colour(OBJECT_COLOUR)
            out.markers.append(m)
        else:
            out.markers.append(_delete('objects', 0, frame, stamp))
    if collected is not None:
        cells, ages = collected
        if len(cells):
            m = _marker('collected', 0, Marker.SPHERE_LIST, frame, stamp)
            m.points = [_point(c + 0.5, info, 0.5 * r) for c in np.asarray(cells)]
            fade = 1.0 - np.asarray(ages, dtype=np.float64) / max(1, trail_steps)
            m.colors = [_colour(COLLECTED_COLOUR, max(0.1, a)) for a in fade]
            m.scale.x = m.scale.y = m.scale.z = 0.5 * r
            m.color = _colour(COLLECTED_COLOUR)
            out.markers.append(m)
        else:
            out.markers.append(_delete('collected', 0, frame, stamp))
    return out


class StateMarkers:
    """The markers of a stream of states, for a node that publishes them (the `viz` node, or
    the sim itself with `markers:=true`): the collections' trail takes every state, while a
    MarkerArray is built for at most `max_rate_hz` states per wall second (a display needs no
    more; lockstep runs 100+ states/s, and building one costs about 2 ms).
    """

    def __init__(self, trail_steps: int = 10, max_rate_hz: float = 10.0):
        if max_rate_hz < 0:
            raise ValueError(f'max_rate_hz {max_rate_hz}: expected >= 0')
        self.trail_steps = int(trail_steps)
        self.trail = CollectionTrail(trail_steps)
        self.min_period = 1.0 / max_rate_hz if max_rate_hz > 0 else 0.0
        self.last_built = None           # monotonic time of the last MarkerArray
        self.last_objects = None         # (X, Y) bool: the objects of the last state taken

    def clear(self) -> None:
        """Forget the trail and the objects (a new map)."""
        self.trail.clear()
        self.last_objects = None

    def add_state(self, positions: np.ndarray, objects: np.ndarray | None) -> None:
        """Take one state: (N, 2) int agent cells, (X, Y) bool objects (None: not known)."""
        if objects is not None and self.last_objects is not None:
            self.trail.add(collected_cells(self.last_objects, objects, positions))
        if objects is not None:
            self.last_objects = objects

    def due(self, now: float) -> bool:
        """Whether a MarkerArray is due at monotonic time `now` (then it counts as built)."""
        if self.last_built is not None and now - self.last_built < self.min_period:
            return False
        self.last_built = now
        return True

    def build(self, info: MapMetaData, positions: np.ndarray, goals: np.ndarray | None,
              dcs, frame: str, stamp) -> MarkerArray:
        """team_markers of the last state taken (arguments as there)."""
        return team_markers(info, positions, goals, dcs, self.last_objects, self.trail.cells(),
                            self.trail_steps, frame, stamp)
