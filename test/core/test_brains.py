"""The policy node's brains (core.brains) without ROS: scripted, model, batched, loaded."""

import numpy as np
import pytest
import torch

from sfda_ros.core.brains import checkpoint_brain, ModelBrain, TeamBatch, untrained_brain
from sfda_ros.core.checkpoint import save_checkpoint
from sfda_ros.core.config import Config, GameConfig
from sfda_ros.core.dc import aggregate_adc, named_dc
from sfda_ros.core.errors import CheckpointError
from sfda_ros.core.game import ACTION_DELTAS, Game
from sfda_ros.core.iqn import greedy_actions
from sfda_ros.core.model import build_model
from sfda_ros.core.world import load_world

WORLD = load_world('central_room')
SHAPE = WORLD.shape


def write_checkpoint(path, kind='sfda7', n_agents=4):
    config = Config.from_dict({'game': {'n_agents': n_agents}, 'model': {'kind': kind}})
    save_checkpoint(path, config, build_model(config, SHAPE, n_agents + 2))
    return path


def test_sfda6_ignores_the_adc_and_sfda7_reads_it(tmp_path):
    objects = np.zeros(SHAPE, bool)
    objects[30:40, 3:20] = True
    positions = WORLD.start_cells[:4].copy()
    dc = named_dc('entire', SHAPE)
    adcs = [np.zeros(SHAPE, np.float32), np.full(SHAPE, 3, np.float32)]
    adcs[1][:, :12] = 0
    for kind in ('sfda6', 'sfda7'):
        brain = checkpoint_brain(str(write_checkpoint(tmp_path / f'{kind}.pt', kind)), 0, SHAPE,
                                 0, 'cpu')
        assert brain.needs_adc == (kind == 'sfda7')
        calls = []
        original = brain.cache

        def spy(local_view, positions_, dc_, adc_, taus, memory=None, walls=None):
            calls.append(adc_)
            return original(local_view, positions_, dc_, adc_, taus, memory, walls)
        brain.cache = spy
        for adc in adcs:
            brain.act(0, WORLD.walls, objects, positions, dc, adc)
        if kind == 'sfda6':
            assert calls == [None, None]
        else:
            assert all(c is not None for c in calls)
            assert not np.array_equal(calls[0], calls[1])


def test_untrained_brain_acts_for_16_agents():
    positions = np.array([[x, y] for y in (13, 11) for x in range(21, 29)])
    brain = untrained_brain('sfda7', 16, SHAPE, 5, 0, 'cpu')
    action = brain.act(5, WORLD.walls, np.zeros(SHAPE, bool), positions,
                       np.ones(SHAPE, bool), np.full(SHAPE, 15, np.float32))
    assert action in range(4)


def test_a_model_brain_asked_by_a_fleet_takes_its_best_move_the_bridge_accepts():
    """With the cells a decision request reserved, a network's first choice onto one of them
    (or onto another robot) gives way to its best open move; with every move taken it keeps
    its first choice (the bridge then holds the robot); the sim's states (None) change
    nothing. The same holds composed (TeamBatch)."""
    positions = np.array([[21, 13], [30, 5]])
    objects = np.zeros(SHAPE, bool)
    dc, adc = np.ones(SHAPE, bool), np.zeros(SHAPE, np.float32)

    def act(reserved, seed=0):
        brain = untrained_brain('sfda7', 2, SHAPE, seed, 0, 'cpu')
        return brain.act(0, WORLD.walls, objects, positions, dc, adc, reserved)

    first = act(None)
    target = positions[0] + ACTION_DELTAS[first]
    second = act([tuple(target)])
    assert second != first
    assert not WORLD.walls[tuple(positions[0] + ACTION_DELTAS[second])]
    around = [tuple(positions[0] + delta) for delta in ACTION_DELTAS]
    assert act(around) == first                              # no open move: unchanged
    brain = untrained_brain('sfda7', 2, SHAPE, 0, 0, 'cpu')
    node = _FakeNode(0, brain)
    batch = TeamBatch([node], start_timer=lambda delay, run: (lambda: None))
    assert batch.submit(node, 1, objects, positions, dc, adc, [tuple(target)])
    assert node.action == second


class _FakeNode:
    """What TeamBatch uses of a PolicyNode."""

    def __init__(self, agent, brain):
        self.agent, self.brain, self.walls, self.action = agent, brain, WORLD.walls, None

    def publish_action(self, stamp, positions, action):
        self.action = action


def assert_batched_acts_as_separate(batched, solo, steps):
    """Composed in one TeamBatch, the nodes `batched` act as the brains `solo` acting alone."""
    n = len(solo)
    batch = TeamBatch(batched, start_timer=lambda delay, run: (lambda: None))
    game = Game(WORLD, GameConfig(), 1, 0)
    dc = np.ones(SHAPE, bool)
    adc = np.full(SHAPE, 3, np.float32)
    for step in range(steps):
        objects, positions = game.objects[0].copy(), game.positions[0].copy()
        for node in batched:
            assert batch.submit(node, step, objects, positions, dc, adc)
        want = [solo[i].act(i, WORLD.walls, objects, positions, dc, adc) for i in range(n)]
        assert [node.action for node in batched] == want
        game.step(np.array([want]))


@pytest.mark.parametrize('kind, memory', [('sfda7', None), ('sfda6', None), ('sfda7', 8)])
def test_team_batch_gives_the_actions_of_separate_nodes(kind, memory):
    """Also with the loop guard (memory 8): each member keeps its own guard state."""
    n = 4
    batched = [_FakeNode(i, untrained_brain(kind, n, SHAPE, i, 0, 'cpu')) for i in range(n)]
    solo = [untrained_brain(kind, n, SHAPE, i, 0, 'cpu') for i in range(n)]
    if memory is not None:
        for brain in [node.brain for node in batched] + solo:
            brain.enable_loop_guard(memory)
    assert_batched_acts_as_separate(batched, solo, 20)
    if memory is not None:       # the guard did step in (an untrained net loops at once)
        assert sum(brain.guards.loops.guarded for brain in solo) > 0


def test_model_brain_acts_as_the_network_forward(tmp_path):
    """The node's cached conditional module gives the actions of the plain forward pass."""
    path = str(write_checkpoint(tmp_path / 'sfda7.pt'))
    game = Game(WORLD, GameConfig(), 1, 2)
    brains = [checkpoint_brain(path, i, SHAPE, 0, 'cpu') for i in range(4)]
    twins = [checkpoint_brain(path, i, SHAPE, 0, 'cpu') for i in range(4)]   # same tau seeds
    for _ in range(30):
        obs = game.observe()
        objects, positions = game.objects[0], game.positions[0]
        actions = []
        for i, (brain, twin) in enumerate(zip(brains, twins)):
            got = brain.act(i, WORLD.walls, objects, positions, game.dcs[0, i], game.adcs[0, i])
            with torch.inference_mode():
                quantiles = twin.net(
                    torch.from_numpy(obs.local_view[:, i:i + 1]),
                    torch.from_numpy(obs.positions[:, i:i + 1]),
                    torch.from_numpy(obs.dc[:, i:i + 1].astype(np.float32)),
                    torch.from_numpy(obs.adc[:, i:i + 1].astype(np.float32)), twin.taus())
            assert got == int(greedy_actions(quantiles)[0, 0])
            actions.append(got)
        game.step(np.array([actions]))


def test_team_batch_leaves_a_late_member_out_and_runs_on_its_timer():
    """A member that has not answered within flush_after is left out of the batch; the timer
    runs the others, with the actions the separate brains give."""
    n = 3
    members = [_FakeNode(i, untrained_brain('sfda7', n, SHAPE, i, 0, 'cpu')) for i in range(n)]
    solo = [untrained_brain('sfda7', n, SHAPE, i, 0, 'cpu') for i in range(n)]
    timers = []

    def start_timer(delay, callback):
        timers.append((delay, callback))
        return lambda: timers.remove((delay, callback))
    batch = TeamBatch(members, start_timer, flush_after=0.02)
    game = Game(WORLD, GameConfig(n_agents=n), 1, 0)
    objects, positions = game.objects[0], game.positions[0]
    dc, adc = np.ones(SHAPE, bool), np.zeros(SHAPE, np.float32)
    for node in members[:2]:
        assert batch.submit(node, 0, objects, positions, dc, adc)
    assert [node.action for node in members] == [None, None, None]
    (delay, run), = timers
    assert delay == 0.02
    run()
    want = [solo[i].act(i, WORLD.walls, objects, positions, dc, adc) for i in range(3)]
    assert [node.action for node in members] == want[:2] + [None]
    assert timers == []                        # cancelled once it ran
    # the late member then acts alone, as its separate twin: the batch drew no taus for it
    assert members[2].brain.act(2, WORLD.walls, objects, positions, dc, adc) == want[2]


def test_team_batch_refuses_mixed_brains():
    nodes = [_FakeNode(0, untrained_brain('sfda7', 2, SHAPE, 0, 0, 'cpu')),
             _FakeNode(1, untrained_brain('sfda6', 2, SHAPE, 1, 0, 'cpu'))]
    batch = TeamBatch(nodes, start_timer=None)
    assert not batch.submit(nodes[0], 0, np.zeros(SHAPE, bool), WORLD.start_cells[:2],
                            np.ones(SHAPE, bool), np.zeros(SHAPE, np.float32))


def test_checkpoint_brain_names_the_file_and_the_problem(tmp_path):
    with pytest.raises(CheckpointError, match='no checkpoint'):
        checkpoint_brain('', 0, SHAPE, 0, 'cpu')
    with pytest.raises(CheckpointError, match='does not exist'):
        checkpoint_brain(str(tmp_path / 'none.pt'), 0, SHAPE, 0, 'cpu')
    garbage = tmp_path / 'garbage.pt'
    garbage.write_bytes(b'not a checkpoint')
    with pytest.raises(CheckpointError, match='garbage.pt'):
        checkpoint_brain(str(garbage), 0, SHAPE, 0, 'cpu')
    path = str(write_checkpoint(tmp_path / 'two.pt', n_agents=2))
    with pytest.raises(CheckpointError, match='no network for agent 3'):
        checkpoint_brain(path, 3, SHAPE, 0, 'cpu')
    with pytest.raises(CheckpointError, match=r'/map is \(9, 7\)'):
        checkpoint_brain(path, 0, (9, 7), 0, 'cpu')
    brain = checkpoint_brain(path, 1, SHAPE, 0, 'cpu')
    assert isinstance(brain, ModelBrain) and brain.needs_adc
    with pytest.raises(CheckpointError, match='2 agents'):
        brain.fit_team(4, path)


def test_model_brain_with_the_dc_guard_keeps_its_agent_in_the_dc():
    """The policy node's dc_guard: an untrained network wanders, the guarded one goes to its
    quadrant and stays (the TeamBatch members take the same mask)."""
    n = 4
    dc = named_dc('quad0', SHAPE)
    brains = [untrained_brain('sfda7', n, SHAPE, i, 0, 'cpu') for i in range(n)]
    brains[0].enable_loop_guard(8)
    brains[0].enable_area_guards(WORLD.walls)
    game = Game(WORLD, GameConfig(), 1, 0)
    inside = []
    for _ in range(80):
        objects, positions = game.objects[0], game.positions[0]
        actions = [brain.act(i, WORLD.walls, objects, positions, dc if i == 0 else
                             np.ones(SHAPE, bool), np.zeros(SHAPE, np.float32))
                   for i, brain in enumerate(brains)]
        game.step(np.array([actions]))
        inside.append(bool(dc[tuple(game.positions[0, 0])]))
    first = inside.index(True)
    assert all(inside[first:]) and brains[0].guards.areas.guarded > 0


def test_model_brain_with_the_gap_guard_sends_the_free_agent_to_the_open_quadrant():
    """The policy node's gap_guard: the free agent (DC entire) of an untrained network goes to
    the quadrant the others' DCs leave open and stays; it reads the ADC to find it."""
    n = 4
    dcs = np.stack([named_dc(name, SHAPE) for name in ('entire', 'quad1', 'quad2', 'quad3')])
    adcs = aggregate_adc(dcs)
    brains = [untrained_brain('sfda7', n, SHAPE, i, 0, 'cpu') for i in range(n)]
    brains[0].enable_loop_guard(8)
    brains[0].enable_area_guards(WORLD.walls, dc_guard=False, gap_guard=True)
    game = Game(WORLD, GameConfig(), 1, 0)
    open_quadrant = named_dc('quad0', SHAPE)
    inside = []
    for _ in range(80):
        objects, positions = game.objects[0], game.positions[0]
        actions = [brain.act(i, WORLD.walls, objects, positions, dcs[i], adcs[i])
                   for i, brain in enumerate(brains)]
        game.step(np.array([actions]))
        inside.append(bool(open_quadrant[tuple(game.positions[0, 0])]))
    first = inside.index(True)
    assert all(inside[first:]) and brains[0].guards.areas.guarded > 0


def memory_brain(agent, seed=0, memory='seen'):
    config = Config.from_dict({'game': {'agent_channels': 'self_others'},
                               'model': {'memory': memory}, 'learner': {'shared_params': True}})
    torch.manual_seed(seed)
    return ModelBrain(build_model(config, SHAPE, 4), config, seed + agent, 'cpu')


def test_a_brain_with_a_memory_keeps_it_and_batches_as_separate_nodes():
    """The seen memory advances once per decision, from the agent's own positions; composed
    brains give the actions of separate ones."""
    n = 4
    batched = [_FakeNode(i, memory_brain(i)) for i in range(n)]
    solo = [memory_brain(i) for i in range(n)]
    assert_batched_acts_as_separate(batched, solo, 15)
    x, y = solo[0].seen.last_positions[0, 0]
    assert solo[0].seen.ages[0, 0, x, y] == 0
    assert (solo[0].seen.ages[0, 0] < 255).sum() >= 49
    np.testing.assert_array_equal(solo[2].seen.ages, batched[2].brain.seen.ages)


def test_a_brain_with_the_teams_memory_keeps_what_evaluation_and_training_keep():
    """model.memory 'team': the node's memory of agent 1 (its ADC, every agent's position
    from the state) is core.observation.SeenMemory's with the team (as evaluate and imitate
    keep it), and holds cells that only its teammates saw."""
    from sfda_ros.core.observation import SeenMemory
    brain = memory_brain(1, memory='team')
    game = Game(WORLD, GameConfig(), 1, 0)
    dcs = np.stack([named_dc(n, SHAPE) for n in ('entire', 'half0', 'half1', 'entire')])[None]
    game.set_dcs(dcs)
    reference = SeenMemory(1, 4, SHAPE, team=True)
    own = SeenMemory(1, 4, SHAPE)
    rng = np.random.default_rng(0)
    for _ in range(10):
        positions = game.positions[0].copy()
        brain.act(1, WORLD.walls, game.objects[0].copy(), positions, dcs[0, 1],
                  game.adcs[0, 1])
        reference.update(game.positions, game.positions, game.adcs)
        own.update(game.positions)
        np.testing.assert_array_equal(brain.seen.ages[0, 0], reference.ages[0, 1])
        game.step(rng.integers(4, size=(1, 4)))
    assert (reference.ages[0, 1] < own.ages[0, 1]).sum() > 49


def test_a_brain_with_both_memories_keeps_the_own_and_the_teams():
    """model.memory 'both': the node keeps core.observation.MemoryPair's memory, as evaluate
    and imitate do (own, then the team's)."""
    from sfda_ros.core.observation import MemoryPair
    brain = memory_brain(1, memory='both')
    game = Game(WORLD, GameConfig(), 1, 0)
    dcs = np.stack([named_dc(n, SHAPE) for n in ('entire', 'half0', 'half1', 'entire')])[None]
    game.set_dcs(dcs)
    reference = MemoryPair(1, 4, SHAPE)
    rng = np.random.default_rng(0)
    for _ in range(10):
        positions = game.positions[0].copy()
        action = brain.act(1, WORLD.walls, game.objects[0].copy(), positions, dcs[0, 1],
                           game.adcs[0, 1])
        assert action in range(4)
        reference.update(game.positions, game.positions, game.adcs)
        np.testing.assert_array_equal(brain.seen.ages[0, 0], reference.ages[0, 1])
        game.step(rng.integers(4, size=(1, 4)))
    assert (reference.ages[0, 1, 1] < reference.ages[0, 1, 0]).sum() > 49


def test_an_sfda6_brain_with_only_the_dc_guard_acts_without_an_adc(tmp_path):
    """gap_guard off: a policy node with an sfDA6 network waits for no ADC and passes None."""
    brain = checkpoint_brain(str(write_checkpoint(tmp_path / 'sfda6.pt', 'sfda6')), 0, SHAPE,
                             0, 'cpu')
    brain.enable_loop_guard(8)
    brain.enable_area_guards(WORLD.walls, dc_guard=True, gap_guard=False)
    positions = WORLD.start_cells[:4].copy()
    action = brain.act(0, WORLD.walls, np.zeros(SHAPE, bool), positions,
                       named_dc('lower', SHAPE), None)
    assert action in range(4)


@pytest.mark.parametrize('memory', [None, 'seen', 'team', 'both'])
def test_shared_weights_run_as_one_network_over_the_deciding_agents(tmp_path, memory):
    """A shared-parameter checkpoint: the batch is one network over the B axis (each agent its
    own DC, ADC, memory and tau stream) and gives the actions of separate nodes; with a late
    member it runs only the agents that decided."""
    model = {'kind': 'sfda7', **({'memory': memory} if memory else {})}
    config = Config.from_dict({'game': {'n_agents': 4, 'agent_channels': 'self_others'},
                               'learner': {'shared_params': True}, 'model': model})
    path = str(tmp_path / 'shared.pt')
    save_checkpoint(path, config, build_model(config, SHAPE, 4, n_members=1))
    batched = [_FakeNode(i, checkpoint_brain(path, i, SHAPE, i, 'cpu')) for i in range(4)]
    solo = [checkpoint_brain(path, i, SHAPE, i, 'cpu') for i in range(4)]
    for brain in [node.brain for node in batched] + solo:
        brain.fit_team(4, path)
    timers = []
    batch = TeamBatch(batched, lambda delay, run: timers.append(run) or (lambda: None))
    dcs = np.stack([named_dc(n, SHAPE) for n in ('entire', 'half0', 'half1', 'half2')])
    adcs = aggregate_adc(dcs)
    game = Game(WORLD, GameConfig(), 1, 0)
    game.set_dcs(dcs)
    for step in range(12):
        objects, positions = game.objects[0].copy(), game.positions[0].copy()
        members = batched if step % 4 else batched[:3]           # agent 3 late every 4th step
        for node in members:
            assert batch.submit(node, step, objects, positions, dcs[node.agent],
                                adcs[node.agent])
        if len(members) < 4:
            assert batch.shared and [n.action for n in batched[3:]] == [batched[3].action]
            timers.pop()()                                        # the flush timer fires
        want = [solo[i].act(i, WORLD.walls, objects, positions, dcs[i], adcs[i])
                for i in range(len(members))]
        assert [node.action for node in members] == want
        if len(members) < 4:        # the late one acts alone, as a separate node would
            late = batched[3]
            late.action = late.brain.act(3, WORLD.walls, objects, positions, dcs[3], adcs[3])
            assert late.action == solo[3].act(3, WORLD.walls, objects, positions, dcs[3],
                                              adcs[3])
            want.append(late.action)
        game.step(np.array([want]))


def test_composed_brains_of_one_file_share_its_network_and_build_no_cache_of_their_own(
        tmp_path):
    """128 composed nodes loaded the file and built a ConditionalCache each (0.16 s a node):
    now the file is read once per process, and a brain's cache is built at its first own use;
    a rewritten file is read again."""
    model = {'kind': 'sfda7'}
    config = Config.from_dict({'game': {'n_agents': 4, 'agent_channels': 'self_others'},
                               'learner': {'shared_params': True}, 'model': model})
    path = str(tmp_path / 'shared.pt')
    save_checkpoint(path, config, build_model(config, SHAPE, 4, n_members=1))
    nodes = [_FakeNode(i, checkpoint_brain(path, i, SHAPE, i, 'cpu')) for i in range(3)]
    assert all(node.brain.net is nodes[0].brain.net for node in nodes)
    batch = TeamBatch(nodes, start_timer=lambda delay, run: (lambda: None))
    game = Game(WORLD, GameConfig(n_agents=3), 1, 0)
    dc, adc = np.ones(SHAPE, bool), np.zeros(SHAPE, np.float32)
    for node in nodes:
        node.brain.fit_team(3, path)
        assert batch.submit(node, 0, game.objects[0], game.positions[0], dc, adc)
    assert batch.shared and all(node.action is not None for node in nodes)
    assert all(node.brain._cache is None for node in nodes)
    save_checkpoint(path, config, build_model(config, SHAPE, 4, n_members=1))
    assert checkpoint_brain(path, 0, SHAPE, 0, 'cpu').net is not nodes[0].brain.net


def test_a_map_independent_checkpoint_serves_any_map_and_a_fixed_one_refuses():
    brain = checkpoint_brain('models/sfda7_anymap.pt', 0, (40, 24), 0, 'cpu')
    assert brain.net.map_independent and brain.net.grid_shape == (50, 25)
    with pytest.raises(CheckpointError, match=r'trained on a \(49, 25\) map; /map is \(40, 24\)'):
        checkpoint_brain('models/sfda7_teacher.pt', 0, (40, 24), 0, 'cpu')
