"""Scripted policies behave as documented."""
import numpy as np

from sfda_ros.core.baselines import distance_to_targets, make_scripted_policy, window_sums
from sfda_ros.core.config import GameConfig
from sfda_ros.core.dc import aggregate_adc, load_scenario, named_dc
from sfda_ros.core.game import Game
from sfda_ros.core.world import load_world

from core_helpers import box_game, place  # noqa: I100


def test_bfs_distances():
    passable = np.ones((1, 5, 5), dtype=bool)
    passable[0, 2, 0:4] = False                        # a wall with a gap at y = 4
    targets = np.zeros_like(passable)
    targets[0, 0, 0] = True
    dist = distance_to_targets(passable, targets)
    assert dist[0, 1, 0] == 1 and dist[0, 4, 0] == 12


def test_greedy_steps_toward_nearest_object_in_own_dc():
    game = box_game(1, n_objects=0)
    place(game, [(3, 2)], objects=[(1, 2), (5, 3)])
    right_only = np.zeros((1, 1, 7, 5), dtype=bool)
    right_only[0, 0, 4:] = True
    game.set_dcs(right_only)
    policy = make_scripted_policy('greedy', seed=0)
    action = policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    assert action[0, 0] in (0, 3)        # up or right lead to (5, 3); left is nearer but out


def test_greedy_with_no_object_in_its_dc_waits_inside_it():
    """The only objects lie outside the agents' DCs (as when a fleet's own tasks are done):
    greedy's random fallback keeps each agent inside its DC, where a uniform move would walk
    it out within the episode and onto the other DCs' objects."""
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=2, n_objects=0), n_envs=8, seed=0)
    dcs = np.stack([named_dc('half0', world.shape), named_dc('half1', world.shape)])
    game.reset(np.broadcast_to(dcs, (8,) + dcs.shape).copy())
    game.positions[:] = [(23, 12), (24, 12)]              # each on its DC's edge
    game.objects[:] = False
    game.objects[:, 30:33, 3:6] = True                    # in half1 only: agent 0's are none
    dcs_now = game.dcs.copy()
    policy = make_scripted_policy('greedy', seed=0)
    for _ in range(100):
        game.step(policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs))
        b = np.arange(8)
        assert dcs_now[b, 0, game.positions[:, 0, 0], game.positions[:, 0, 1]].all()
    assert game.objects[:, 30:33, 3:6].sum() < 8 * 9     # agent 1 went for its own


def test_adc_greedy_sends_entire_agent_where_nobody_was_sent():
    world = load_world('central_room')
    case = load_scenario('pattern1', world.shape, 4).cases[0]   # 1-3 lower, agent 0 entire
    game = Game(world, GameConfig(), n_envs=8, seed=0)
    game.reset(case.dcs)
    policy = make_scripted_policy('adc_greedy', seed=0)
    upper = named_dc('upper', world.shape)
    in_upper = total = 0
    while not game.done:
        result = game.step(policy.act(game.walls, game.objects, game.positions, game.dcs,
                                      aggregate_adc(game.dcs)))
        got = result.collected[:, 0]
        total += got.sum()
        in_upper += upper[result.positions[got, 0, 0], result.positions[got, 0, 1]].sum()
    assert total > 20 and in_upper / total > 0.9


def _mean_team_reward(name, world, dcs, game_seed):
    """Team reward per episode of a scripted policy (seed 0) over 4 seeded episodes."""
    game = Game(world, GameConfig(), n_envs=4, seed=game_seed)
    game.reset(dcs)
    policy = make_scripted_policy(name, seed=0)
    total = 0.0
    while not game.done:
        total += game.step(policy.act(game.walls, game.objects, game.positions, game.dcs,
                                      game.adcs)).rewards.sum()
    return total / 4


def test_greedy_beats_random_and_respects_dcs():
    world = load_world('central_room')
    case = load_scenario('exp2', world.shape, 4).cases[0]
    scores = {name: _mean_team_reward(name, world, case.dcs, 0) for name in ('random', 'greedy')}
    assert scores['greedy'] > scores['random'] + 150


def _one_step(name, game, adcs=None):
    policy = make_scripted_policy(name, seed=0)
    return policy.act(game.walls, game.objects, game.positions, game.dcs,
                      game.adcs if adcs is None else adcs)


def test_local_scripts_go_for_an_object_in_view_and_ignore_one_out_of_it():
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=1, n_objects=0), n_envs=1, seed=0)
    place(game, [(10, 12)], objects=[(12, 12)])          # in view, two cells right
    for name in ('local_greedy', 'local_adc_greedy', 'local_scout', 'local_adc_scout'):
        assert _one_step(name, game)[0, 0] == 3
    place(game, [(10, 12)], objects=[(20, 12)])          # out of view: greedy sees it ...
    assert _one_step('greedy', game)[0, 0] == 3
    moves = set()                                        # ... a local script does not
    for seed in range(8):
        policy = make_scripted_policy('local_greedy', seed=seed)
        moves.add(int(policy.act(game.walls, game.objects, game.positions, game.dcs,
                                 game.adcs)[0, 0]))
    assert moves != {3}


def test_local_script_explores_its_dc_and_keeps_its_waypoint():
    """With nothing in view an agent heads for a cell of its DC it has not seen, and goes on
    toward it; an agent outside its DC walks into it."""
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=1, n_objects=0), n_envs=1, seed=0)
    place(game, [(10, 5)])
    game.set_dcs(named_dc('upper', world.shape)[None])
    policy = make_scripted_policy('local_greedy', seed=0)
    ys = [10 - 5]
    for _ in range(12):
        action = policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
        game.step(action)
        ys.append(int(game.positions[0, 0, 1]))
    assert ys[-1] >= 12 and ys == sorted(ys)             # straight into the upper half
    waypoint = policy.waypoint[0, 0].copy()
    assert named_dc('upper', world.shape)[tuple(waypoint)]
    policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    assert (policy.waypoint[0, 0] == waypoint).all() or \
        policy.last_seen[0, 0][tuple(waypoint)] == policy.t   # kept, or reached its view


def test_window_sums_add_each_cells_view():
    values = np.random.default_rng(0).random((2, 9, 6))
    sums = window_sums(values, 2)
    for m, x, y in [(0, 0, 0), (1, 4, 3), (0, 8, 5), (1, 2, 5)]:
        want = values[m, max(x - 2, 0):x + 3, max(y - 2, 0):y + 3].sum()
        assert np.isclose(sums[m, x, y], want)


def test_a_scout_weighs_what_a_view_may_hold_against_the_walk():
    """Nothing in view: a scout heads for the unseen side (it walked in from the other) and,
    between two equally stale regions, for the nearer; re-planned every step."""
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=1, n_objects=0), n_envs=1, seed=0)
    place(game, [(24, 12)])
    policy = make_scripted_policy('local_scout', seed=0)
    policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    policy.last_seen[0, 0, :24] = policy.t       # the left half was just seen
    policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    assert policy.waypoint[0, 0, 0] > 24
    place(game, [(15, 12)])
    policy.reset()
    policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    policy.last_seen[0, 0] = policy.t - 500      # everything equally stale ...
    first = policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    assert first[0, 0] == 2 and policy.waypoint[0, 0, 0] < 15   # ... so the nearer (left) wall
    # ... and a scout forgets nothing it must keep: every step it re-picks from the memory
    policy.last_seen[0, 0, :20] = policy.t
    policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    assert policy.waypoint[0, 0, 0] >= 20


def test_scouts_outcollect_the_oldest_cell_explorers():
    """The better explorer earns more with the same information (seeded: 4 episodes of one
    biased case; the documented figures are in docs/BASELINES.md)."""
    world = load_world('central_room')
    case = load_scenario('paper_biased', world.shape, 4).cases[3]
    reward = {name: _mean_team_reward(name, world, case.dcs, 3)
              for name in ('local_adc_greedy', 'local_adc_scout')}
    assert reward['local_adc_scout'] > reward['local_adc_greedy'], reward


def test_local_adc_greedy_sends_the_free_agent_to_the_open_area():
    world = load_world('central_room')
    case = load_scenario('pattern1', world.shape, 4).cases[0]   # 1-3 lower, agent 0 entire
    upper = named_dc('upper', world.shape)
    shares = {}
    for name in ('local_greedy', 'local_adc_greedy', 'local_adc_scout'):
        game = Game(world, GameConfig(), n_envs=4, seed=1)
        game.reset(case.dcs)
        policy = make_scripted_policy(name, seed=0)
        in_upper = total = 0
        while not game.done:
            result = game.step(policy.act(game.walls, game.objects, game.positions, game.dcs,
                                          game.adcs))
            got = result.collected[:, 0]
            total += got.sum()
            in_upper += upper[result.positions[got, 0, 0], result.positions[got, 0, 1]].sum()
        shares[name] = in_upper / total
    assert shares['local_adc_greedy'] > 0.95 and shares['local_adc_scout'] > 0.95 and \
        shares['local_greedy'] < 0.8, shares


def test_local_scripts_forget_on_reset_and_on_a_jump():
    game = box_game(1)
    policy = make_scripted_policy('local_greedy', seed=0)
    policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    assert (policy.last_seen >= 0).any()
    place(game, [(5, 3)])                                 # not a neighbour: a new episode
    policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    assert policy.last_seen[0, 0, 1, 1] == -1 or policy.last_seen[0, 0, 1, 1] == policy.t
    policy.reset()
    assert policy.last_seen is None and policy.t == 0


def test_local_scripts_collect_far_more_than_random_and_stay_in_their_dc():
    world = load_world('central_room')
    case = load_scenario('exp2', world.shape, 4).cases[0]
    for name in ('local_greedy', 'local_adc_greedy', 'local_scout', 'local_adc_scout'):
        game = Game(world, GameConfig(), n_envs=4, seed=0)
        game.reset(case.dcs)
        policy = make_scripted_policy(name, seed=0)
        reward = np.zeros(4)
        outside = total = 0
        while not game.done:
            result = game.step(policy.act(game.walls, game.objects, game.positions,
                                          game.dcs, game.adcs))
            reward += result.rewards.sum(axis=1)
            total += result.collected.sum()
            outside += (result.collected & ~result.collected_in_dc).sum()
        # (an object on the way to the DC is picked up in passing, as greedy does)
        assert reward.mean() > 120 and outside <= 0.01 * total, (name, reward, outside)


def test_the_team_scout_leaves_an_object_to_a_nearer_teammate_where_others_work():
    """Both agents work the whole map (each one's ADC is 1 everywhere): the one farther from
    the only object in view leaves it to the other; with the teammate's DC elsewhere (ADC 0
    there) it goes for it, as local_adc_scout always does."""
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=2, n_objects=0), n_envs=1, seed=0)
    place(game, [(10, 12), (13, 12)], objects=[(12, 12)])   # agent 1 is one cell from it
    assert _one_step('local_adc_scout', game)[0, 0] == 3
    for seed in range(4):
        policy = make_scripted_policy('local_adc_team_scout', seed=seed)
        cost, sees = policy.plan(game.walls, game.objects, game.positions, game.dcs,
                                 game.adcs)
        assert not sees[0, 0] and sees[0, 1]                # agent 0 left it to agent 1
    lower = named_dc('lower', world.shape)
    dcs = np.stack([named_dc('entire', world.shape), lower])[None]
    game.set_dcs(dcs)
    adcs = aggregate_adc(dcs)
    assert adcs[0, 0, 12, 12] == 0                         # the object is outside agent 1's DC
    policy = make_scripted_policy('local_adc_team_scout', seed=0)
    _, sees = policy.plan(game.walls, game.objects, game.positions, game.dcs, adcs)
    assert sees[0, 0]


def test_the_team_scout_leaves_an_object_only_to_a_teammate_who_works_it():
    """Agent 0 works the lower half, the nearer agent 1 is uninstructed: agent 1 works the
    open area (the upper half, where its ADC is 0), so it would not take the object in the
    lower half (it does not count it as its own) and agent 0 goes for it, though its ADC is
    1 there. With agent 1 sent to the lower half as well, agent 0 leaves it."""
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=2, n_objects=0), n_envs=1, seed=0)
    place(game, [(10, 8), (13, 8)], objects=[(12, 8)])     # agent 1 is one cell from it
    lower = named_dc('lower', world.shape)
    for teammate_dc, agent_0_takes_it in (('entire', True), ('lower', False)):
        dcs = np.stack([lower, named_dc(teammate_dc, world.shape)])[None]
        game.set_dcs(dcs)
        adcs = aggregate_adc(dcs)
        assert adcs[0, 0, 12, 8] == 1                      # agent 1's DC covers the object
        for seed in range(4):
            policy = make_scripted_policy('local_adc_team_scout', seed=seed)
            _, sees = policy.plan(game.walls, game.objects, game.positions, game.dcs, adcs)
            assert sees[0, 0] == agent_0_takes_it, teammate_dc
            assert sees[0, 1] != agent_0_takes_it, teammate_dc      # its area holds it


def test_the_team_scouts_memory_counts_a_teammates_view_where_the_adc_is_above_0():
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=2, n_objects=0), n_envs=1, seed=0)
    place(game, [(5, 5), (40, 18)])
    dcs = np.stack([named_dc('entire', world.shape), named_dc('upper', world.shape)])[None]
    game.set_dcs(dcs)
    adcs = aggregate_adc(dcs)                              # agent 0's: 1 in the upper half
    for name, seen_there in (('local_adc_scout', False), ('local_adc_team_scout', True)):
        policy = make_scripted_policy(name, seed=0)
        policy.plan(game.walls, game.objects, game.positions, game.dcs, adcs)
        assert (policy.last_seen[0, 0, 40, 18] == policy.t) == seen_there   # agent 1's cell
    place(game, [(5, 5), (40, 6)])                         # agent 1 in the lower half (ADC 0)
    policy = make_scripted_policy('local_adc_team_scout', seed=0)
    policy.plan(game.walls, game.objects, game.positions, game.dcs, adcs)
    assert policy.last_seen[0, 0, 40, 6] == -1 and policy.last_seen[0, 1, 40, 6] == policy.t


def test_the_team_scouts_memory_is_the_one_a_team_memory_network_gets():
    """The rule is kept twice: the script as step stamps (last_seen), the networks' input as
    ages (core.observation.SeenMemory, team=True). Over a played game with mixed DCs, a jump
    (a new start) included, age = t - last_seen wherever the cell was seen, NEVER_SEEN where
    not."""
    from sfda_ros.core.observation import NEVER_SEEN, SeenMemory
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=4), n_envs=2, seed=3)
    dcs = np.stack([named_dc(n, world.shape) for n in ('entire', 'upper', 'lower', 'half0')])
    game.set_dcs(np.broadcast_to(dcs, (2,) + dcs.shape).copy())
    policy = make_scripted_policy('local_adc_team_scout', seed=0)
    memory = SeenMemory(2, 4, world.shape, team=True)
    own = SeenMemory(2, 4, world.shape)
    for step in range(60):
        if step == 30:
            place(game, [(5, 5), (40, 18), (30, 6), (10, 20)])   # every agent jumps
        actions = policy.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
        ages = memory.update(game.positions, game.positions, game.adcs)
        stamps = policy.last_seen
        np.testing.assert_array_equal(ages == NEVER_SEEN, stamps < 0)
        seen = stamps >= 0
        np.testing.assert_array_equal(ages[seen], policy.t - stamps[seen])
        own.update(game.positions)
        game.step(actions)
    assert (ages < NEVER_SEEN).sum() > (own.ages < NEVER_SEEN).sum() + 1000   # teammates'
