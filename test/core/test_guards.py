"""core.guards: the execution options composed once (loop guard, DC / gap guard, objects)."""
import numpy as np

from sfda_ros.core.game import ACTION_DELTAS
from sfda_ros.core.guards import (Execution, foreign_object_moves, Guards, PAPER_EXECUTION,
                                  wall_moves)
from sfda_ros.core.world import World

from core_helpers import open_world  # noqa: I100

WALLS = open_world().walls                    # 7 x 5 box, free cells x 1..5, y 1..3


def right_half():
    dc = np.zeros(WALLS.shape, dtype=bool)
    dc[4:6, 1:4] = True
    return dc


def test_an_instructed_agent_does_not_step_on_an_object_outside_its_dc():
    positions = np.array([[[2, 2], [2, 2]]])
    dcs = np.stack([right_half(), np.ones(WALLS.shape, bool)])[None]
    objects = np.zeros((1,) + WALLS.shape, dtype=bool)
    objects[0, 3, 2] = True                   # right of both agents, outside agent 0's DC
    foreign = foreign_object_moves(positions, dcs, objects, WALLS)
    assert foreign[0, 0].tolist() == [False, False, False, True]
    assert not foreign[0, 1].any()            # DC entire: every object is its own


def test_the_object_rule_chooses_among_the_moves_the_area_rule_allows():
    """On the way into its DC the object rule never costs a step: where the only closer move
    holds a foreign object, that object is taken (a sideways step would be a detour); where
    another closer move at right angles is free of such objects, that one is taken."""
    guards = Guards(Execution(loop_guard=False, dc_guard=True), 1, 1, WALLS)
    up, down, left, right = range(4)
    dcs = right_half()[None, None]
    objects = np.zeros((1,) + WALLS.shape, dtype=bool)
    objects[0, 3, 2] = True                   # right of the agent at (2, 2), not in its DC
    avoid = guards.avoid(np.array([[[2, 2]]]), dcs, dcs * 0.0, objects)
    assert np.flatnonzero(~avoid[0, 0]).tolist() == [right]
    corner = right_half()
    corner[4:6, 1:3] = False                  # the DC: (4..5, 3), up and right of (3, 2)
    dcs = corner[None, None]
    objects[0, 3, 2], objects[0, 4, 2] = False, True     # right of (3, 2), not in the DC
    avoid = guards.avoid(np.array([[[3, 2]]]), dcs, dcs * 0.0, objects)
    assert np.flatnonzero(~avoid[0, 0]).tolist() == [up]
    avoid = guards.avoid(np.array([[[3, 2]]]), dcs, dcs * 0.0, objects * False)
    assert np.flatnonzero(~avoid[0, 0]).tolist() == [up, right]    # both closer


# A one-cell corridor (y = 2) from the left room to the DC on the right.
CORRIDOR = World.from_ascii(['#########',
                             '#..####.#',
                             '#.......#',
                             '#..####.#',
                             '#########'], [(1, 1)], name='corridor').walls
CORRIDOR_DC = np.zeros(CORRIDOR.shape, dtype=bool)
CORRIDOR_DC[7, 1:4] = True


def test_wall_moves_are_the_moves_into_walls_or_off_the_map():
    walls = np.zeros((3, 3), dtype=bool)
    walls[1, 2] = True
    into = wall_moves(np.array([[1, 1], [0, 0]]), walls)
    assert into.tolist() == [[True, False, False, False], [False, True, True, False]]


def test_taken_moves_are_walls_other_robots_and_reserved_cells():
    from sfda_ros.core.guards import taken_moves
    walls = np.zeros((4, 4), dtype=bool)
    walls[1, 2] = True                                   # above agent 0 at (1, 1)
    positions = np.array([[1, 1], [2, 1], [3, 3]])       # robot 1 to its right
    none = taken_moves(0, positions, walls, np.zeros((0, 2)))
    assert none.tolist() == [True, False, False, True]   # up: wall, right: robot 1
    assert taken_moves(0, positions, walls, [(1, 0), (9, 9)]).tolist() == \
        [True, True, False, True]                        # down reserved; off the map ignored
    assert taken_moves(1, positions, walls, np.zeros((0, 2))).tolist() == \
        [False, False, True, False]                      # robot 0 to its left; itself free
    assert walls.sum() == 1                              # the walls are not written


def test_in_a_corridor_the_object_on_the_only_way_is_taken_and_no_wall_is_pushed():
    """The object rule used to drop the area rule here, and with it the ban on wall pushes:
    the agent pushed the corridor's walls up and down for the rest of the episode. With no
    room beside the object, the rule does not apply, and walls are never an allowed move."""
    guards = Guards(Execution(loop_guard=True, loop_memory=8, dc_guard=True), 1, 1, CORRIDOR)
    right = ACTION_DELTAS.tolist().index([1, 0])
    dcs = CORRIDOR_DC[None, None]
    objects = np.zeros((1,) + CORRIDOR.shape, dtype=bool)
    objects[0, 5, 2] = True                                   # in the corridor, not in the DC
    path = [(3, 2), (4, 2)]
    for cell in path:                                         # walking in from the left
        avoid = guards.avoid(np.array([[cell]]), dcs, dcs * 0.0, objects)
        allowed = np.flatnonzero(~avoid[0, 0]).tolist()
        assert allowed == [right], (cell, allowed)
        guards.record(np.array([[right]]))


def test_the_wall_rule_holds_when_every_other_rule_is_dropped():
    guards = Guards(Execution(loop_guard=True, loop_memory=8, dc_guard=True), 1, 1, CORRIDOR)
    dcs = CORRIDOR_DC[None, None]
    for step in range(6):                                     # back and forth in the corridor
        cell = (4 + step % 2, 2)
        avoid = guards.avoid(np.array([[cell]]), dcs, dcs * 0.0)
        into = wall_moves(np.array([cell]), CORRIDOR)[0]
        assert (avoid[0, 0] | ~into).all() and avoid[0, 0][into].all()
        move = [-1, 0] if step % 2 else [1, 0]
        guards.record(np.array([[ACTION_DELTAS.tolist().index(move)]]))


def test_paper_execution_guards_nothing():
    guards = Guards(PAPER_EXECUTION, 1, 1, WALLS)
    assert not guards.active
    assert guards.avoid(np.array([[[2, 2]]])) is None


def test_a_move_blocked_on_a_free_cell_lifts_the_area_rule_for_yield_steps_decisions():
    """Two agents meeting head on in a one-cell passage, each held to its shortest path,
    would step back and come again all episode: after a move that did not happen though its
    cell is free (another agent stood there), the network may step aside for yield_steps
    decisions; a move into a free cell that happened, or yield_steps 0, lifts nothing."""
    left, right = (ACTION_DELTAS.tolist().index(m) for m in ([-1, 0], [1, 0]))
    dcs = CORRIDOR_DC[None, None]
    for yield_steps in (0, 2):
        guards = Guards(Execution(loop_guard=False, dc_guard=True, yield_steps=yield_steps),
                        1, 1, CORRIDOR)

        def allowed(cell):
            return np.flatnonzero(~guards.avoid(np.array([[cell]]), dcs, dcs * 0.0)[0, 0])
        assert allowed((3, 2)).tolist() == [right]    # in the corridor, the DC to the right
        guards.record(np.array([[right]]))            # it happened: on at (4, 2)
        assert allowed((4, 2)).tolist() == [right]
        guards.record(np.array([[right]]))            # blocked: still at (4, 2)
        lifted = []
        for _ in range(4):
            lifted.append(left in allowed((4, 2)))
            guards.record(np.array([[right]]))        # blocked again each time
        # each blocked move starts the count again, so it stays lifted while blocked
        assert lifted == [yield_steps > 0] * 4
        guards.reset()
        assert allowed((4, 2)).tolist() == [right]    # a new episode: nothing lifted


def test_the_lifted_area_rule_returns_after_yield_steps_decisions():
    left, right = (ACTION_DELTAS.tolist().index(m) for m in ([-1, 0], [1, 0]))
    dcs = CORRIDOR_DC[None, None]
    guards = Guards(Execution(loop_guard=False, dc_guard=True, yield_steps=3), 1, 1, CORRIDOR)

    def allowed(cell):
        return np.flatnonzero(~guards.avoid(np.array([[cell]]), dcs, dcs * 0.0)[0, 0])
    allowed((4, 2))
    guards.record(np.array([[right]]))                # blocked at (4, 2)
    trail = [(4, 2), (3, 2), (2, 2), (1, 2)]          # it steps aside (back), one per decision
    lifted = []
    for cell in trail[:-1]:
        lifted.append(left in allowed(cell))
        guards.record(np.array([[left]]))             # each of these moves happens
    lifted.append(left in allowed(trail[-1]))
    assert lifted == [True, True, True, False]        # 3 decisions, then the DC rule again


def test_the_default_loop_memory_is_resolved_per_network_and_refused_unresolved():
    """NODE_EXECUTION's loop memory (-1) is 8 cells, for a network with a seen memory of its
    own only after a detected loop; a value set by hand stays; Guards refuses the unresolved
    -1 with the loop guard on (without it the memory is not read)."""
    import pytest
    from sfda_ros.core.guards import LOOP_MEMORY_AUTO, NODE_EXECUTION
    assert NODE_EXECUTION.loop_memory == LOOP_MEMORY_AUTO
    remembering, memoryless = NODE_EXECUTION.for_network(True), NODE_EXECUTION.for_network(False)
    assert (remembering.loop_memory, remembering.memory_on_loops) == (8, True)
    assert (memoryless.loop_memory, memoryless.memory_on_loops) == (8, False)
    assert Execution(loop_memory=3).for_network(True).loop_memory == 3
    assert not Execution(loop_memory=3).for_network(True).memory_on_loops
    assert Guards(remembering, 1, 1, WALLS).loops.on_loops
    with pytest.raises(ValueError, match='for_network'):
        Guards(NODE_EXECUTION, 1, 1, WALLS)
    assert Guards(Execution(loop_guard=False), 1, 1, WALLS).loops is None


def test_a_brain_with_a_seen_memory_keeps_the_loop_memory_for_loops():
    """ModelBrain.set_execution resolves the node's default per network: the policy node's
    brains of models/sfda7_anymap.pt (memory 'both') and of an untrained sfDA7 (none)."""
    from sfda_ros.core.brains import ModelBrain
    from sfda_ros.core.checkpoint import build_net, load_checkpoint
    from sfda_ros.core.config import Config
    from sfda_ros.core.guards import NODE_EXECUTION
    from sfda_ros.core.model import build_model
    import os
    data = load_checkpoint(os.path.join(os.path.dirname(__file__), '..', '..', 'models',
                                        'sfda7_anymap.pt'))
    remembering = ModelBrain(build_net(data, 'anymap'), data['config_object'], 0, 'cpu')
    config = Config.from_dict({'game': {'agent_channels': 'self_others'}})
    memoryless = ModelBrain(build_model(config, (49, 25), 4), config, 0, 'cpu')
    for brain, on_loops in ((remembering, True), (memoryless, False)):
        brain.set_execution(NODE_EXECUTION, WALLS)
        assert brain.execution.loop_memory == 8
        assert brain.guards.loops.on_loops == on_loops
