"""Small worlds and games for the core tests."""
import numpy as np

from sfda_ros.core.config import GameConfig
from sfda_ros.core.game import Game
from sfda_ros.core.world import World


def open_world(width=7, height=5, starts=((1, 1), (3, 1), (5, 1), (1, 3))):
    """A walled box with no inner walls; every free cell may hold objects."""
    rows = []
    for y in range(height - 1, -1, -1):
        rows.append(''.join('#' if x in (0, width - 1) or y in (0, height - 1) else '.'
                            for x in range(width)))
    return World.from_ascii(rows, starts, name='box')


def place(game, positions, objects=()):
    """Put agents of env 0 at `positions` and objects exactly at `objects`."""
    game.positions[0] = np.asarray(positions)
    game.objects[0] = False
    for x, y in objects:
        game.objects[0, x, y] = True


def box_game(n_agents, n_objects=0, seed=0, **game_kwargs):
    world = open_world()
    config = GameConfig(n_agents=n_agents, n_objects=n_objects, **game_kwargs)
    return Game(world, config, n_envs=1, seed=seed)
