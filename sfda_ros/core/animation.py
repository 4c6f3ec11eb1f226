"""Episode animations (GIF) of the game: map, objects, agents, their DCs tinted per agent,
their goals (the cell each moves toward) and the collections of the last steps.

Frames are drawn straight into RGB arrays with numpy (a 200-step episode renders in well under
a second) and written with Pillow. `EpisodeRecorder` records environment 0 of a rollout
(core.rollout.run_episodes' `recorder`); `save_gif` writes what it recorded.
"""

from __future__ import annotations

import os

import numpy as np

from sfda_ros.core.game import ACTION_DELTAS
from sfda_ros.core.scene import AGENT_PALETTE, collected_cells, CollectionTrail

PALETTE = np.array(AGENT_PALETTE, dtype=np.float64)     # (10, 3), as the RViz markers
FLOOR, WALL = np.array([250, 250, 250.0]), np.array([60, 60, 60.0])
OBJECT, COLLECTED = np.array([230, 180, 0.0]), np.array([0, 0, 0.0])
DC_TINT = 0.22             # opacity of one agent's DC colour over the floor


def render_frame(walls: np.ndarray, objects: np.ndarray, positions: np.ndarray,
                 dcs: np.ndarray, goals: np.ndarray | None = None,
                 collected: np.ndarray | None = None, cell_px: int = 8) -> np.ndarray:
    """One frame.

    Args:
        walls: (X, Y) bool; objects: (X, Y) bool.
        positions: (N, 2) int agent cells; goals: (N, 2) int cells each agent moves toward
            (-1: none).
        dcs: (N, X, Y) bool; an entire DC is not tinted (it would tint everything).
        collected: (K, 2) int cells collected in the last steps (drawn as rings).
        cell_px: pixels per cell side.
    Returns:
        (Y * cell_px, X * cell_px, 3) uint8 RGB, row 0 at the top (the map's y grows upward).
    """
    walls = np.asarray(walls, dtype=bool)
    x_size, y_size = walls.shape
    free = ~walls
    colour = np.broadcast_to(FLOOR, (x_size, y_size, 3)).copy()            # (X, Y, 3)
    for i, dc in enumerate(np.asarray(dcs, dtype=bool)):
        if (dc | walls).all():
            continue
        tint = dc & free
        colour[tint] = (1 - DC_TINT) * colour[tint] + DC_TINT * PALETTE[i % len(PALETTE)]
    colour[walls] = WALL
    p = int(cell_px)
    image = np.repeat(np.repeat(colour, p, axis=0), p, axis=1)              # (X*p, Y*p, 3)

    def block(cell, rgb, inset):
        x, y = int(cell[0]), int(cell[1])
        image[x * p + inset:(x + 1) * p - inset, y * p + inset:(y + 1) * p - inset] = rgb

    for cell in np.argwhere(np.asarray(objects, dtype=bool)):
        block(cell, OBJECT, max(1, p // 3))
    for cell in np.asarray(collected if collected is not None else np.zeros((0, 2)), int):
        x, y = cell
        ring = image[x * p:(x + 1) * p, y * p:(y + 1) * p]
        ring[[0, -1], :] = COLLECTED
        ring[:, [0, -1]] = COLLECTED
    positions = np.asarray(positions, dtype=np.int64).reshape(-1, 2)
    for i, cell in enumerate(positions):
        block(cell, np.array([0, 0, 0.0]), max(0, p // 8))                 # outline
        block(cell, PALETTE[i % len(PALETTE)], max(1, p // 8) + 1)
    if goals is not None:
        for i, cell in enumerate(np.asarray(goals, dtype=np.int64).reshape(-1, 2)):
            if cell[0] >= 0 and not (cell == positions[i]).all():
                block(cell, PALETTE[i % len(PALETTE)], max(1, (p * 3) // 8))
    # (X*p, Y*p) -> image rows from the top: y reversed, then x along columns
    return np.ascontiguousarray(image.transpose(1, 0, 2)[::-1]).astype(np.uint8)


class EpisodeRecorder:
    """Records environment 0 of a rollout, one frame per state; `episodes` at most (the
    first ones). `frames()` lists the recorded episodes' frames."""

    def __init__(self, episodes: int = 1, cell_px: int = 8, trail_steps: int = 3):
        self.episodes = int(episodes)
        self.cell_px = int(cell_px)
        self.trail_steps = int(trail_steps)
        self.recorded: list[list[np.ndarray]] = []
        self._frames = None

    @property
    def wants_more(self) -> bool:
        return len(self.recorded) < self.episodes

    def start(self, game) -> None:
        """A batch of episodes starts (after game.reset); env 0's is recorded if wanted."""
        self._frames = [] if self.wants_more else None
        self._trail = CollectionTrail(self.trail_steps)
        self._objects = game.objects[0].copy()

    def step(self, game, actions: np.ndarray, result) -> None:
        """After game.step(actions): the state the actions were chosen on, with their goals,
        is drawn, then the collections join the trail."""
        if self._frames is None:
            return
        goals = self._last_positions + ACTION_DELTAS[np.asarray(actions)[0]]
        self._frames.append(render_frame(game.walls, self._objects, self._last_positions,
                                         game.dcs[0], goals, self._trail.cells()[0],
                                         self.cell_px))
        self._trail.add(collected_cells(self._objects, game.objects[0], result.positions[0]))
        self._objects = game.objects[0].copy()
        self._last_positions = result.positions[0].copy()

    def before_step(self, game) -> None:
        """Before each step: the positions the agents act from."""
        if self._frames is not None:
            self._last_positions = game.positions[0].copy()

    def end(self, game) -> None:
        """The batch ended: its env 0 episode is kept (with its final state)."""
        if self._frames is None:
            return
        self._frames.append(render_frame(game.walls, game.objects[0], game.positions[0],
                                         game.dcs[0], None, self._trail.cells()[0],
                                         self.cell_px))
        self.recorded.append(self._frames)
        self._frames = None


class OutputError(OSError):
    """An output folder or file that cannot be written (a command exits 2 with it)."""


def check_writable_folder(folder: str, what: str) -> None:
    """Create `folder` if needed and make sure a file can be written in it (before any work)."""
    try:
        os.makedirs(folder, exist_ok=True)
        probe = os.path.join(folder, '.write_test')
        with open(probe, 'w', encoding='utf-8'):
            pass
        os.remove(probe)
    except OSError as exc:
        raise OutputError(f'{what} {folder!r} cannot be written: {exc.strerror or exc}') \
            from exc


def save_gif(frames: list[np.ndarray], path: str, fps: float = 10.0) -> str:
    """Write the frames ((H, W, 3) uint8 each) as a looping GIF; returns the path."""
    from PIL import Image
    if not frames:
        raise ValueError(f'no frames to write to {path!r}')
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    # A frame holds far fewer than 256 colours: an adaptive palette per frame keeps them exact.
    images = [Image.fromarray(f).convert('P', palette=Image.Palette.ADAPTIVE, colors=255)
              for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=int(round(1000.0 / fps)), optimize=True)
    return path
