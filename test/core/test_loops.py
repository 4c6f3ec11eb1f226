"""Loops of greedy play: the counter the evaluator reports and the opt-in loop guard."""
import numpy as np
import torch

from sfda_ros.core.iqn import greedy_actions
from sfda_ros.core.loops import LoopCounter, LoopGuard

from core_helpers import box_game, place  # noqa: I100 - test helper beside this file

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def guard_after(cells, actions, memory=0, on_loops=False):
    """A 1 x 1 guard fed `cells` (one per decision) and `actions`; the last avoid mask."""
    guard = LoopGuard(1, 1, memory, on_loops)
    avoid = None
    for cell, action in zip(cells, actions + [None]):
        avoid = guard.avoid(np.array([[cell]]))[0, 0]
        if action is not None:
            guard.record(np.array([[action]]))
    return avoid, guard


def test_guard_forbids_repeating_a_blocked_move_only():
    avoid, _ = guard_after([(1, 1), (1, 1)], [LEFT])            # LEFT did not move it
    assert avoid.tolist() == [False, False, True, False]
    avoid, _ = guard_after([(1, 1), (2, 1)], [RIGHT])           # it moved: nothing forbidden
    assert not avoid.any()


def test_guard_breaks_a_two_cycle_by_forbidding_the_step_back():
    cells = [(2, 2), (3, 2), (2, 2), (3, 2)]
    avoid, guard = guard_after(cells, [RIGHT, LEFT, RIGHT])
    assert avoid.tolist() == [False, False, True, False]         # back LEFT to (2, 2)
    assert guard.guarded == 1
    avoid, _ = guard_after(cells[:3], [RIGHT, LEFT])             # not yet a cycle
    assert not avoid.any()


def test_guard_forgets_after_a_jump_and_memory_forbids_recent_cells():
    avoid, _ = guard_after([(2, 2), (3, 2), (2, 2), (9, 9)], [RIGHT, LEFT, RIGHT])
    assert not avoid.any()                                      # a new episode starts afresh
    square = [(2, 2), (3, 2), (3, 3), (2, 3)]                   # now at (2, 3)
    avoid, _ = guard_after(square, [RIGHT, UP, LEFT], memory=3)
    assert avoid.tolist() == [False, True, False, True]         # (2, 2) and (3, 3) were seen
    avoid, _ = guard_after(square, [RIGHT, UP, LEFT], memory=1)
    assert avoid.tolist() == [False, False, False, True]        # only the last cell, (3, 3)


def test_memory_on_loops_keeps_off_recent_cells_only_after_a_loop():
    """on_loops: the square walk's recent cells stay allowed; after a 2-cycle (or a repeated
    blocked move) they are forbidden for `memory` decisions, then allowed again."""
    square = [(2, 2), (3, 2), (3, 3), (2, 3)]
    avoid, _ = guard_after(square, [RIGHT, UP, LEFT], memory=3, on_loops=True)
    assert not avoid.any()
    cycle = [(2, 2), (3, 2), (2, 2), (3, 2)]                    # then down to (3, 1)
    avoid, guard = guard_after(cycle, [RIGHT, LEFT, RIGHT], memory=3, on_loops=True)
    assert avoid.tolist() == [False, False, True, False]        # the step back; (2, 2) recent
    guard.record(np.array([[DOWN]]))
    after = []
    for cell, action in [((3, 1), RIGHT), ((4, 1), UP), ((4, 2), LEFT), ((3, 2), None)]:
        after.append(guard.avoid(np.array([[cell]]))[0, 0].tolist())
        if action is not None:
            guard.record(np.array([[action]]))
    assert after[0] == [True, False, False, False]             # (3, 2) was just left
    assert after[1] == [False, False, True, False]             # (3, 1), two decisions after
    assert not any(after[3])                                    # 3 decisions on: all allowed
    _, blocked = guard_after([(1, 1), (1, 1)], [LEFT], memory=3, on_loops=True)
    assert blocked.loop_left[0, 0] == 3                         # a blocked move is a loop too


def test_greedy_actions_take_the_best_allowed_and_ignore_a_full_mask():
    quantiles = torch.tensor([[[1.0, 4.0, 3.0, 2.0]]])          # (1, T=1, A=4)
    assert greedy_actions(quantiles).item() == 1
    assert greedy_actions(quantiles, torch.tensor([[False, True, False, False]])).item() == 2
    assert greedy_actions(quantiles, torch.ones(1, 4, dtype=torch.bool)).item() == 1


def test_counter_counts_wall_pushes_and_two_cycles():
    game = box_game(2)                                          # 7 x 5 box, no objects
    place(game, [(1, 1), (3, 3)])
    counter = LoopCounter(game.positions)
    for t in range(10):
        back_and_forth = RIGHT if t % 2 == 0 else LEFT
        result = game.step([[LEFT, back_and_forth]])            # agent 0 pushes the wall
        counter.update(result.positions, result.collided, result.collected)
    assert counter.wall_push_steps[0].tolist() == [9, 0]        # every push after the first
    assert counter.cycle_steps[0].tolist() == [0, 8]            # steps 3..10: p_t = p_{t-2}


def test_guard_frees_an_agent_that_greedy_would_keep_at_the_wall():
    """A fixed preference (LEFT, then DOWN, ...) pushes into the wall forever; the guard
    moves it on."""
    game = box_game(1)
    place(game, [(1, 2)])
    guard = LoopGuard(1, 1)
    preference = torch.tensor([[[4.0, 1.0, 5.0, 0.0]]])         # UP second best
    moved = []
    for _ in range(3):
        avoid = torch.as_tensor(guard.avoid(game.positions))
        action = greedy_actions(preference, avoid[0]).numpy()[None]
        guard.record(action)
        result = game.step(action)
        moved.append(not result.collided[0, 0])
    assert moved == [False, True, False]                       # pushes, goes up, pushes again
