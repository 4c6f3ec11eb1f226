"""core.guards: the execution options composed once (loop guard, DC / gap guard, objects)."""
import numpy as np

from sfda_ros.core.guards import Execution, foreign_object_moves, Guards, PAPER_EXECUTION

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


def test_the_object_rule_walks_around_rather_than_through():
    """On the way into its DC the only closer move holds a foreign object: the agent steps
    sideways (the area rule is dropped for that step) instead of taking it."""
    guards = Guards(Execution(loop_guard=False, dc_guard=True), 1, 1, WALLS)
    positions = np.array([[[2, 2]]])
    dcs = right_half()[None, None]
    objects = np.zeros((1,) + WALLS.shape, dtype=bool)
    objects[0, 3, 2] = True
    avoid = guards.avoid(positions, dcs, dcs * 0.0, objects)
    assert avoid[0, 0].tolist() == [False, False, False, True]     # up, down, left allowed
    avoid = guards.avoid(positions, dcs, dcs * 0.0, objects * False)
    assert avoid[0, 0].tolist() == [True, True, True, False]       # only closer: right


def test_paper_execution_guards_nothing():
    guards = Guards(PAPER_EXECUTION, 1, 1, WALLS)
    assert not guards.active
    assert guards.avoid(np.array([[[2, 2]]])) is None
