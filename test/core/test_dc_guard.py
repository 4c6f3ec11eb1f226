"""The DC guard (core.dc_guard): instructed agents stay in their DC, or head for it."""

import dataclasses

import numpy as np
import torch

from sfda_ros.core.config import load_config
from sfda_ros.core.dc import aggregate_adc, named_dc, rect_dc
from sfda_ros.core.dc_guard import (connected_area, DCGuard, distance_to_dc, guard_areas,
                                    UNREACHABLE)
from sfda_ros.core.game import ACTION_DELTAS, Game
from sfda_ros.core.guards import PAPER_EXECUTION
from sfda_ros.core.loops import layered_avoid
from sfda_ros.core.model import build_model
from sfda_ros.core.world import load_world, World
from sfda_ros.training.evaluate import network_policy

from core_helpers import open_world  # noqa: I100 - test helper beside this file

TINY = load_world('tiny')            # 9 x 7, one pillar at (4, 3)


def test_distance_field_counts_steps_around_walls():
    dc = rect_dc(TINY.shape, 5, 3, 5, 3)                 # the cell right of the pillar
    dist = distance_to_dc(TINY.walls, dc)
    assert dist[5, 3] == 0 and dist[6, 3] == 1
    assert dist[3, 3] == 4                               # around the pillar, not through it
    assert dist[4, 3] == UNREACHABLE and dist[0, 0] == UNREACHABLE     # walls


def test_inside_no_step_out_and_no_wall_push():
    guard = DCGuard(TINY.walls)
    dc = rect_dc(TINY.shape, 1, 1, 3, 5)                 # the left strip x = 1..3
    avoid = guard.avoid(np.array([[3, 1]]), dc[None])[0]
    moves = {tuple(d): bool(a) for d, a in zip(ACTION_DELTAS.tolist(), avoid)}
    assert moves == {(1, 0): True, (-1, 0): False, (0, 1): False, (0, -1): True}


def test_outside_only_moves_that_come_closer():
    guard = DCGuard(TINY.walls)
    dc = rect_dc(TINY.shape, 1, 1, 2, 5)
    avoid = guard.avoid(np.array([[6, 2]]), dc[None])[0]
    allowed = [tuple(d) for d, a in zip(ACTION_DELTAS.tolist(), avoid) if not a]
    assert allowed == [(-1, 0)]


def test_entire_or_unreachable_dcs_constrain_nothing():
    guard = DCGuard(TINY.walls)
    entire = named_dc('entire', TINY.shape)
    walls_only = TINY.walls.copy()                       # a DC made only of wall cells
    avoid = guard.avoid(np.array([[[2, 3], [6, 3]]]), np.stack([entire, walls_only])[None])
    assert avoid.shape == (1, 2, 4) and not avoid.any()


def test_distance_fields_are_cached_per_dc_and_shared_by_the_guards_of_a_map():
    from sfda_ros.core import dc_guard
    guard = DCGuard(TINY.walls)
    guard.cache.clear()
    dc = rect_dc(TINY.shape, 1, 1, 2, 5)
    guard.avoid(np.array([[6, 2], [6, 3]]), np.stack([dc, dc.copy()]))
    assert len(guard.cache) == 1
    other = DCGuard(TINY.walls.copy())                  # another agent's guard, the same map
    assert other.cache is guard.cache
    searched = []
    real = dc_guard.distance_to_dc
    dc_guard.distance_to_dc = lambda *args: searched.append(1) or real(*args)
    try:
        other.avoid(np.array([[6, 2]]), dc[None].copy())
    finally:
        dc_guard.distance_to_dc = real
    assert searched == []                                # the field came from the first guard
    walls = TINY.walls.copy()
    walls[3, 3] = not walls[3, 3]
    assert DCGuard(walls).cache is not guard.cache       # another map: its own fields


# Two rooms joined by a door in the middle of the wall at x = 4; a DC drawn as the bottom row
# of both rooms (y = 1) falls apart into two pieces that connect only through the door.
TWO_ROOMS = World.from_ascii(['#########',
                              '#...#...#',
                              '#.......#',
                              '#...#...#',
                              '#########'], [(1, 1), (7, 1)], name='two_rooms')


def test_connected_area_joins_the_pieces_of_a_dc_by_a_shortest_path():
    bottom_row = rect_dc(TWO_ROOMS.shape, 1, 1, 7, 1)        # (4, 1) is the wall below the door
    joined = connected_area(bottom_row, TWO_ROOMS.walls)
    added = {tuple(c) for c in np.argwhere(joined & ~bottom_row)}
    assert len(added) == 3                                    # up, through the door, down
    assert (4, 2) in added
    assert (joined & bottom_row).sum() == 6                   # every free DC cell kept
    one_piece = rect_dc(TWO_ROOMS.shape, 1, 1, 3, 3)
    assert (connected_area(one_piece, TWO_ROOMS.walls) == one_piece).all()


def test_connected_area_keeps_pieces_in_parts_of_the_map_no_path_joins():
    sealed = World.from_ascii(['#########',
                               '#...#...#',
                               '#...#...#',
                               '#...#...#',
                               '#########'], [(1, 1), (7, 1)], name='sealed').walls
    dc = rect_dc(sealed.shape, 1, 1, 7, 1) | rect_dc(sealed.shape, 1, 3, 3, 3)
    joined = connected_area(dc, sealed)
    assert (joined & dc & ~sealed).sum() == (dc & ~sealed).sum()   # all three pieces kept
    added = joined & ~dc
    assert added.sum() == 1 and added[1:4, 2].any()   # the left room's two rows: one step
    assert not added[5:8].any()                       # the right room's row stands alone


def test_the_guard_lets_an_agent_pass_between_the_pieces_of_its_dc():
    """Held to the DC itself an agent in the left piece could never reach the right one."""
    guard = DCGuard(TWO_ROOMS.walls)
    bottom_row = rect_dc(TWO_ROOMS.shape, 1, 1, 7, 1)
    avoid = guard.avoid(np.array([[3, 1]]), bottom_row[None])[0]
    allowed = [tuple(d) for d, a in zip(ACTION_DELTAS.tolist(), avoid) if not a]
    assert (0, 1) in allowed                                  # up, towards the door
    for cell in ((3, 2), (4, 2), (5, 2)):                     # the connecting path: inside
        avoid = guard.avoid(np.array([cell]), bottom_row[None])[0]
        assert not all(avoid), cell
    avoid = guard.avoid(np.array([[3, 2]]), bottom_row[None])[0]
    assert avoid[ACTION_DELTAS.tolist().index([-1, 0])]       # but not off the path: (2, 2)


def test_layered_avoid_drops_a_rule_that_would_leave_no_move():
    first = np.array([[True, False, False, False]])
    second = np.array([[False, True, True, False]])
    third = np.array([[False, False, False, True]])      # would forbid the last move left
    assert layered_avoid(first, second, third).tolist() == [[True, True, True, False]]
    assert layered_avoid(None, second, None).tolist() == second.tolist()
    assert layered_avoid(None, None) is None


def guarded_game(starts, dcs, seed=0, n_objects=6, **guards):
    """A 2-agent box game (9 x 7) of an untrained network (weights from `seed`) under the given
    guards (Execution fields), agents at `starts` with `dcs`; 3 parallel envs, reset."""
    torch.manual_seed(seed)
    config = load_config('config/train/tiny.yaml')
    world = open_world(width=9, height=7, starts=starts)
    config = config.with_overrides(['game.n_agents=2', f'game.n_objects={n_objects}'])
    net = build_model(config, world.shape, 4)
    execution = dataclasses.replace(PAPER_EXECUTION, loop_guard=True, loop_memory=4, **guards)
    act_fn = network_policy(net, config, 0, execution=execution)
    game = Game(world, config.game, n_envs=3, seed=0)
    game.reset(np.broadcast_to(np.stack(dcs), (3, len(dcs)) + world.shape))
    return world, game, act_fn


def assert_goes_there_and_stays(world, game, act_fn, agent, area):
    """Every step takes `agent` one step closer to `area` by shortest path until it is in it,
    and then it never leaves, to the end of the episode."""
    dist = distance_to_dc(world.walls, area)
    previous = dist[tuple(game.positions[:, agent].T)]
    while not game.done:
        game.step(act_fn(game))
        now = dist[tuple(game.positions[:, agent].T)]
        assert ((now == previous - 1) | ((previous == 0) & (now == 0))).all(), (previous, now)
        previous = now
    assert (previous == 0).all()


# In the two rollout tests the other agent is held to an area off the checked agent's path, so
# that it cannot block it: a blocked agent may stay, or (a layered rule dropped so as not to
# wedge the two) even step away, which is the guard's design, not what these tests check. (With
# an unguarded wanderer beside it, 1 of 60 network seeds failed the shortest-path check.)

def test_guarded_network_agent_goes_to_its_dc_by_a_shortest_path_and_stays():
    """An untrained network wanders; with the DC guard an instructed agent goes to its DC by a
    shortest path and stays there. (No objects: one outside the DC on the path would be walked
    around, core.guards, test_guards.py.)"""
    top_right, bottom_left = rect_dc((9, 7), 5, 3, 7, 5), rect_dc((9, 7), 1, 1, 2, 2)
    world, game, act_fn = guarded_game(((1, 5), (1, 1)), (top_right, bottom_left),
                                       n_objects=0, dc_guard=True)
    assert (distance_to_dc(world.walls, top_right)[1, 5] == 4)
    assert_goes_there_and_stays(world, game, act_fn, 0, top_right)
    assert bottom_left[tuple(game.positions[:, 1].T)].all()


def test_guard_areas_hold_instructed_agents_to_their_dc_and_free_ones_to_the_gap():
    left = rect_dc(TINY.shape, 1, 1, 3, 5)
    entire = named_dc('entire', TINY.shape)
    dcs = np.stack([left, entire])
    adcs = aggregate_adc(dcs)                           # agent 1 sees `left` covered
    free = ~TINY.walls
    areas = guard_areas(dcs, adcs, TINY.walls)
    assert (areas[0] == left).all() and areas[1].all()  # the free agent is not held
    areas = guard_areas(dcs, adcs, TINY.walls, gap_guard=True)
    assert (areas[0] == left).all()
    assert (areas[1] == (free & ~left)).all()           # the open area: x = 4..7
    areas = guard_areas(dcs, adcs, TINY.walls, dc_guard=False, gap_guard=True)
    assert areas[0].all() and (areas[1] == (free & ~left)).all()
    # batched (E, N, X, Y), as the evaluator passes them
    batched = guard_areas(np.stack([dcs, dcs]), np.stack([adcs, adcs]), TINY.walls,
                          gap_guard=True)
    assert batched.shape == (2,) + dcs.shape and (batched[1, 1] == areas[1]).all()


def test_gap_guard_ignores_a_gap_too_small_or_the_whole_map():
    entire = named_dc('entire', TINY.shape)
    almost = entire & ~rect_dc(TINY.shape, 7, 5, 7, 5)  # leaves one free cell open
    dcs = np.stack([almost, entire])
    areas = guard_areas(dcs, aggregate_adc(dcs), TINY.walls, gap_guard=True)
    assert areas[1].all()                                # 1 of 34 cells < 5 %: not held
    areas = guard_areas(dcs, aggregate_adc(dcs), TINY.walls, gap_guard=True,
                        min_gap_share=0.01)
    assert areas[1].sum() == 1
    both_free = np.stack([entire, entire])               # nobody instructed: no gap
    assert guard_areas(both_free, aggregate_adc(both_free), TINY.walls, gap_guard=True).all()


def test_gap_guarded_free_agent_goes_to_the_open_area_and_stays():
    """With the gap guard the `entire` agent of an untrained network goes to the cells the
    other agent's DC leaves open by a shortest path and stays there."""
    left = rect_dc((9, 7), 1, 1, 2, 5)
    world, game, act_fn = guarded_game(((1, 5), (1, 1)), (left, named_dc('entire', (9, 7))),
                                       dc_guard=True, gap_guard=True)
    gap = ~world.walls & ~left                                     # x = 3..7
    assert distance_to_dc(world.walls, gap)[1, 1] == 2
    assert_goes_there_and_stays(world, game, act_fn, 1, gap)
