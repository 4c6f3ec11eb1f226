"""Privileged-teacher imitation: labels, the aggregate, the loss and the DAgger trainer."""
import os
import shlex

import numpy as np
import pytest
import torch

from sfda_ros.core.baselines import make_scripted_policy
from sfda_ros.core.checkpoint import load_checkpoint
from sfda_ros.core.config import ConfigError, GameConfig, load_config
from sfda_ros.core.dc import named_dc
from sfda_ros.core.game import Game
from sfda_ros.core.imitation import (HybridTeacher, imitation_loss, LabelledStates,
                                     make_teacher, pack_labels, teacher_labels, unpack_labels)
from sfda_ros.core.model import N_ACTIONS
from sfda_ros.core.world import load_world, World
from sfda_ros.training.imitate import ImitationTrainer, main, student_quantiles

from core_helpers import box_game, place  # noqa: I100

TINY = 'config/train/tiny.yaml'
QUICK = ['game.agent_channels=self_others', 'learner.shared_params=true',
         'train.n_envs=2', 'train.dc_sampler=rich', 'train.checkpoint_every=2',
         'imitation.rounds=2', 'imitation.updates_per_round=3', 'imitation.batch_size=16',
         'imitation.dataset_capacity=2000']


def test_labels_are_every_shortest_first_move_toward_the_teachers_target():
    game = box_game(1)
    place(game, [(3, 2)], objects=[(5, 3)])
    teacher = make_scripted_policy('greedy')
    best = teacher_labels(teacher, game.walls, game.objects, game.positions, game.dcs,
                          game.adcs)
    # (3, 2) -> (5, 3): up and right are both on a shortest path; down and left are not.
    assert best[0, 0].tolist() == [True, False, False, True]
    game.objects[0] = False                            # nothing to go to: no label
    best = teacher_labels(teacher, game.walls, game.objects, game.positions, game.dcs,
                          game.adcs)
    assert not best.any()


def _strip_world(height):
    """A 9-wide walled box of `height` rows (3: a one-cell corridor along y = 1)."""
    rows = ['#' * 9] + ['#' + '.' * 7 + '#'] * (height - 2) + ['#' * 9]
    return World.from_ascii(rows, [(1, height // 2)], name='strip')


@pytest.mark.parametrize('height', [5, 3])
def test_compliant_labels_walk_around_a_foreign_object_where_there_is_room(height):
    world = _strip_world(height)
    walls = np.asarray(world.walls)
    y = height // 2
    objects = np.zeros((1,) + walls.shape, dtype=bool)
    objects[0, 2, y] = True                    # on the way, outside the DC
    objects[0, 6, y] = True                    # the DC's object
    dc = np.zeros(walls.shape, dtype=bool)
    dc[5:8] = True
    entire = np.ones(walls.shape, dtype=bool)
    positions = np.array([[[1, y], [1, y]]])
    dcs = np.stack([dc, entire])[None]         # agent 0 instructed, agent 1 not
    adcs = dcs[:, ::-1].astype(np.float32)
    teacher = make_scripted_policy('greedy')
    plain = teacher_labels(teacher, walls, objects, positions, dcs, adcs)
    compliant = teacher_labels(teacher, walls, objects, positions, dcs, adcs, compliant=True)
    up, down, left, right = range(4)
    assert plain[0, 0].tolist() == [False, False, False, True]   # straight over the object
    assert plain[0, 1].tolist() == compliant[0, 1].tolist()      # uninstructed: unchanged
    if height == 5:
        # Room above and below: the instructed agent is taught the step around it.
        assert compliant[0, 0].tolist() == [True, True, False, False]
    else:
        # A corridor: the only way on is over the object, so it stays the label.
        assert compliant[0, 0].tolist() == [False, False, False, True]
    assert not compliant[0, 0, left]


def test_hybrid_teacher_uses_full_state_moves_in_view_and_explores_elsewhere():
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=1, n_objects=0), n_envs=1, seed=0)
    game.set_dcs(named_dc('upper', world.shape)[None])
    full = make_teacher('greedy')
    hybrid = make_teacher('hybrid_greedy')
    assert isinstance(hybrid, HybridTeacher)

    def labels(teacher):
        return teacher_labels(teacher, game.walls, game.objects, game.positions, game.dcs,
                              game.adcs)[0, 0].tolist()
    place(game, [(10, 14)], objects=[(12, 14), (10, 22)])   # one in view, two cells right
    assert labels(hybrid) == labels(full) == [False, False, False, True]
    # Only an object out of view: the full-state teacher heads for it (up), the hybrid one
    # explores its DC as local_greedy would; from (10, 14) its oldest nearest cell is not
    # straight up, so the labels differ.
    hybrid.reset()
    place(game, [(10, 14)], objects=[(10, 22)])
    assert labels(full) == [True, False, False, False]
    explore = labels(hybrid)
    assert any(explore) and explore != labels(full)
    local = make_scripted_policy('local_greedy', seed=1)
    local.act(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    waypoint = local.waypoint[0, 0]
    assert (hybrid.local.waypoint[0, 0] == waypoint).all()
    with pytest.raises(ValueError, match='teacher'):
        make_teacher('hybrid_random')
    with pytest.raises(ValueError, match='teacher'):
        make_teacher('oracle')


def test_scout_teachers_label_the_scouts_plan():
    """hybrid_adc_scout explores as local_adc_scout (and keeps the full-state moves in view);
    local_adc_scout labels every state with the script alone."""
    world = load_world('central_room')
    game = Game(world, GameConfig(n_agents=1, n_objects=0), n_envs=1, seed=0)
    game.set_dcs(named_dc('upper', world.shape)[None])
    place(game, [(10, 14)], objects=[(10, 22)])             # only an object out of view
    script = make_scripted_policy('local_adc_scout', seed=0)
    cost, sees = script.plan(game.walls, game.objects, game.positions, game.dcs, game.adcs)
    want = (cost == cost.min(axis=-1, keepdims=True))[0, 0].tolist()
    assert not sees.any() and any(want)
    for name in ('hybrid_adc_scout', 'local_adc_scout'):
        teacher = make_teacher(name)
        got = teacher_labels(teacher, game.walls, game.objects, game.positions, game.dcs,
                             game.adcs)[0, 0].tolist()
        assert got == want, name
    full = make_teacher('adc_greedy')
    place(game, [(10, 14)], objects=[(12, 14)])              # in view: the full-state move
    hybrid = make_teacher('hybrid_adc_scout')
    assert teacher_labels(hybrid, game.walls, game.objects, game.positions, game.dcs,
                          game.adcs)[0, 0].tolist() == \
        teacher_labels(full, game.walls, game.objects, game.positions, game.dcs,
                       game.adcs)[0, 0].tolist() == [False, False, False, True]


def test_label_masks_round_trip():
    best = np.array([[True, False, False, True], [False, False, False, False],
                     [False, True, True, True]])
    masks = pack_labels(best)
    assert masks.tolist() == [9, 0, 14]
    assert unpack_labels(torch.as_tensor(masks), 4).numpy().tolist() == best.tolist()


@pytest.mark.parametrize('kind', ['margin', 'ce'])
def test_loss_accepts_any_best_move_and_punishes_the_others(kind):
    q = torch.tensor([[0.0, 5.0, 0.0, 0.0], [0.0, 5.0, 0.0, 0.0]])
    best = torch.tensor([[False, True, True, False], [True, False, False, False]])
    loss = imitation_loss(q, best, kind, margin=0.8)
    assert loss[0] < 0.05 and loss[1] > 4.0
    all_best = imitation_loss(q[:1], torch.ones(1, 4, dtype=torch.bool), kind)
    assert float(all_best) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match='imitation loss'):
        imitation_loss(q, best, 'hinge')


def test_dataset_skips_unlabelled_states_wraps_and_saves_with_the_memory():
    data = LabelledStates(5, 2, 3, memory_shape=(4, 2))
    views = np.arange(4 * 2 * 3 * 3, dtype=np.uint8).reshape(4, 2, 3, 3)
    labels = np.array([1, 0, 2, 4], dtype=np.uint8)
    ages = np.full((4, 4, 2), 7, dtype=np.uint8)
    assert data.add(views, np.ones((4, 2)), np.arange(4), np.arange(4), labels, ages) == 3
    assert len(data) == 3 and data.dc_id[:3].tolist() == [0, 2, 3]
    data.add(views, np.ones((4, 2)), np.arange(4) + 10, np.arange(4), labels, ages)
    assert len(data) == 5 and data.cursor == 1 and data.dc_id[0] == 13
    with pytest.raises(ValueError, match='memory'):
        data.add(views, np.ones((4, 2)), np.arange(4), np.arange(4), labels)
    batch = data.sample(6, np.random.default_rng(0), memory_decay=0.5)
    assert batch['memory'].shape == (1, 6, 4, 2)
    assert torch.allclose(batch['memory'], torch.full((1, 6, 4, 2), 0.5 ** 7))
    copy = LabelledStates(5, 2, 3, memory_shape=(4, 2))
    copy.load_state_dict(data.state_dict())
    assert copy.cursor == data.cursor and (copy.labels == data.labels).all()
    with pytest.raises(ValueError, match='seen memory'):
        LabelledStates(5, 2, 3).load_state_dict(data.state_dict())
    data.oldest_first()                    # the ring unrolled: oldest first, newest last
    assert data.dc_id.tolist() == [2, 3, 10, 12, 13] and data.cursor == 0
    assert (data.labels == copy.labels[[1, 2, 3, 4, 0]]).all()


def test_a_dataset_with_transitions_keeps_every_state_and_its_n_step_returns():
    """Two agents, an episode of three steps: states s_0..s_3 each (s_3 only a successor)."""
    data = LabelledStates(7, 1, 3, transitions=True)
    views = np.zeros((2, 1, 3, 3), np.uint8)
    labels = np.array([1, 0], np.uint8)                     # agent 1 unlabelled: kept too
    for t, reward in enumerate([[1.0, 10.0], [2.0, 20.0], [4.0, 40.0]]):
        assert data.add(views, np.full((2, 2), t), [0, 1], [0, 1], labels, actions=[t, 3 - t],
                        rewards=reward, to_end=3 - t) == 2
    data.add(views, np.full((2, 2), 3), [0, 1], [0, 1], [0, 0], to_end=0)
    assert len(data) == 7 and data.cursor == 1                # 8 states in a ring of 7
    assert data.positions[0].tolist() == [3, 3]               # agent 1's s_3 overwrote slot 0
    # slot 1: agent 1's s_0 (2 steps: 10 + 0.5 * 20, on to slot 5); slot 3: its s_1 (on to
    # s_3 in slot 7 % 7); slot 4: agent 0's s_2 (one step left); slot 6: its s_3 (none)
    successor, returns, discount, valid = data.n_step(np.array([1, 2, 3, 4, 6]), 2, 0.5)
    assert successor.tolist() == [5, 6, 0, 6, 6]
    assert np.allclose(returns, [10 + 0.5 * 20, 2 + 0.5 * 4, 20 + 0.5 * 40, 4, 0])
    assert np.allclose(discount, [0.25, 0.25, 0.25, 0.5, 1.0])
    assert valid.tolist() == [True] * 4 + [False]
    assert data.gather(np.array([3]))['actions'].tolist() == [2]
    copy = LabelledStates(7, 1, 3, transitions=True)
    copy.load_state_dict(data.state_dict())
    assert [a.tolist() for a in copy.n_step(np.array([2, 3]), 3, 0.5)] == \
        [a.tolist() for a in data.n_step(np.array([2, 3]), 3, 0.5)]
    with pytest.raises(ValueError, match='transitions'):
        LabelledStates(7, 1, 3).load_state_dict(data.state_dict())
    with pytest.raises(ValueError, match='transitions'):
        data.add(views, np.zeros((2, 2)), [0, 1], [0, 1], labels)
    with pytest.raises(ValueError, match='no transitions'):
        LabelledStates(7, 1, 3).n_step(np.array([0]), 1, 0.5)


def test_grouped_batches_share_planes_and_cover_the_aggregate():
    data = LabelledStates(1000, 1, 3)
    dc = np.repeat(np.arange(10), 100)                 # ten agent-episodes of 100 states
    data.add(np.zeros((1000, 1, 3, 3)), np.zeros((1000, 2)), dc, dc, np.ones(1000))
    rng = np.random.default_rng(0)
    batch = data.sample(64, rng, group=8, window=100)
    ids = batch['dc_id'][0].numpy()
    assert len(ids) == 64 and len(np.unique(ids)) <= 8
    assert (ids.reshape(8, 8) == ids.reshape(8, 8)[:, :1]).all()   # each group one plane
    seen = set()
    for _ in range(20):
        seen |= set(data.sample(64, rng, group=8, window=100)['dc_id'][0].tolist())
    assert seen == set(range(10))


def test_config_refuses_a_bad_imitation_section():
    with pytest.raises(ConfigError, match='imitation.loss'):
        load_config(TINY, ['imitation.loss=l2'])
    with pytest.raises(ConfigError, match='imitation.team_sizes'):
        load_config(TINY, ['imitation.team_sizes=[2, 4]'])     # per-agent view: one size
    with pytest.raises(ConfigError, match='model.memory'):
        load_config(TINY, ['model.memory=lstm'])


def test_trainer_needs_a_shared_network(tmp_path):
    config = load_config(TINY, ['imitation.rounds=1'])
    from sfda_ros.core.checkpoint import CheckpointError
    with pytest.raises(CheckpointError, match='shared_params'):
        ImitationTrainer(config, str(tmp_path), progress=False)


def _weights(path):
    return load_checkpoint(path)['weights']


@pytest.mark.parametrize('memory, local_planes, td_weight',
                         [('', False, 0.0), ('seen', True, 0.0), ('seen', True, 0.5),
                          ('team', True, 0.0), ('both', True, 0.0)])
def test_resume_equals_uninterrupted(tmp_path, memory, local_planes, td_weight):
    extra = QUICK + [f'model.memory={memory}', f'model.local_planes={local_planes}',
                     'imitation.team_sizes=[2, 3]', 'imitation.beta_decay=0.5',
                     f'imitation.td_weight={td_weight}']
    if memory in ('team', 'both'):  # the team's memory and the teacher that keeps the same one
        extra.append('imitation.teacher=local_adc_team_scout')
    sets = sum((['--set', o] for o in extra), [])
    whole = tmp_path / 'whole'
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(whole)] + sets +
                ['--set', 'imitation.rounds=4']) == 0
    part = tmp_path / 'part'
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(part)] + sets) == 0
    # resumed into another run directory: the aggregate and the progress come along
    moved = tmp_path / 'moved'
    assert main(['--resume', str(part / 'last.pt'), '--no-progress', '--set',
                 'imitation.rounds=4', '--run-dir', str(moved)]) == 0
    assert main(['--resume', str(part / 'last.pt'), '--no-progress', '--set',
                 'imitation.rounds=4']) == 0
    for resumed in (part, moved):
        a, b = _weights(whole / 'last.pt'), _weights(resumed / 'last.pt')
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
        rows = (resumed / 'progress.csv').read_text().strip().splitlines()
        assert [r.split(',')[0] for r in rows[1:]] == ['1', '2', '3', '4']
        # the CPU seconds go on from the resumed checkpoint's, not from 0
        assert rows[0].split(',')[-1] == 'cpu_s'
        cpu = [float(r.split(',')[-1]) for r in rows[1:]]
        assert cpu[0] > 0 and all(x <= y for x, y in zip(cpu, cpu[1:]))
        counters = load_checkpoint(resumed / 'last.pt')['training']['counters']
        assert counters['cpu_s'] == pytest.approx(cpu[-1], abs=0.06) and counters['cpu_s'] > cpu[1]


def seen_student(tmp_path, *extra):
    """One round of a 'seen' memory student into tmp_path/seen: (its --set arguments, the
    path of its last.pt)."""
    sets = sum((['--set', o] for o in QUICK + ['model.memory=seen', 'imitation.rounds=1'] +
                list(extra)), [])
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'seen')] +
                sets) == 0
    return sets, str(tmp_path / 'seen' / 'last.pt')


def started_from(sets, source, memory, *extra):
    """--set arguments: `sets`, then a student with `memory` started from checkpoint
    `source`, taught by the team scout (the memory's own teacher), then `extra`."""
    return sets + sum((['--set', o] for o in [f'model.memory={memory}',
                                              f'train.init_from={source}',
                                              'imitation.teacher=local_adc_team_scout'] +
                       list(extra)), [])


def test_a_seen_memory_student_starts_a_team_memory_one_with_its_weights(tmp_path, capsys):
    """model.memory 'seen' and 'team' share their weights: a checkpoint of one starts the
    other (no updates: the weights come through unchanged); no memory at all is refused."""
    sets, source = seen_student(tmp_path)
    team = started_from(sets, source, 'team', 'imitation.updates_per_round=0')
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'team')] +
                team) == 0
    a, b = _weights(source), _weights(tmp_path / 'team' / 'last.pt')
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert load_checkpoint(tmp_path / 'team' / 'last.pt')['config_object'].model.memory == \
        'team'
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'none')] +
                team + ['--set', 'model.memory=']) == 2
    assert 'differs from this config' in capsys.readouterr().err


def test_a_seen_memory_student_starts_one_with_a_new_team_stream(tmp_path, capsys):
    """model.memory 'seen' -> 'both': every weight comes through, the team stream's phi rows
    start at zero (no updates: the checkpoint shows what the start gave). The stream width
    must stay: without model.cond_dim a fifth stream narrows them all, which is refused."""
    sets, source = seen_student(tmp_path, 'model.cond_dim=4')
    both = started_from(sets, source, 'both', 'imitation.updates_per_round=0')
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'both')] +
                both) == 0
    a, b = _weights(source), _weights(tmp_path / 'both' / 'last.pt')
    assert {k for k in b if not k.startswith('streams.team.')} == set(a)
    assert all(torch.equal(a[k], b[k]) for k in a if k != 'phi.weight')
    width = a['phi.weight'].shape[1]
    assert torch.equal(b['phi.weight'][:, :width], a['phi.weight'])
    assert not b['phi.weight'][:, width:].any() and b['phi.weight'].shape[1] > width
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'narrow')] +
                both + ['--set', 'model.cond_dim=0']) == 2
    assert 'the stream width must stay' in capsys.readouterr().err


def test_a_seen_memory_student_starts_one_with_context_channels(tmp_path, capsys):
    """model.context_scales added to a 'seen' student (with the memory going to 'both'):
    every weight comes through, the local embedding gains zero rows for the new channels and
    the updates then move them; another change beside it is refused (exit 2)."""
    # a fast-fading memory: on the 9 x 7 map some cells are to explore now and then
    sets, source = seen_student(tmp_path, 'model.cond_dim=4', 'model.map_stream=true',
                                'model.memory_decay=0.5')
    context = started_from(sets, source, 'both', 'model.context_scales=[3]')
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'start')] +
                context + ['--set', 'imitation.updates_per_round=0']) == 0
    a, b = _weights(source), _weights(tmp_path / 'start' / 'last.pt')
    assert {k for k in b if not k.startswith('streams.team.')} == set(a)
    assert all(torch.equal(a[k], b[k]) for k in a if k not in ('phi.weight',
                                                               'local_embed.weight'))
    rows = a['local_embed.weight'].shape[1]
    assert b['local_embed.weight'].shape[1] == rows + 3          # one scale: 3 channels
    assert torch.equal(b['local_embed.weight'][:, :rows], a['local_embed.weight'])
    assert not b['local_embed.weight'][:, rows:].any()
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'trained')] +
                context + ['--set', 'imitation.trainable=[local_embed]']) == 0
    trained = _weights(tmp_path / 'trained' / 'last.pt')['local_embed.weight']
    assert trained[:, rows:].any()                               # the new rows learn
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'wider')] +
                context + ['--set', 'model.embed_dim=32']) == 2
    assert 'only model.context_scales' in capsys.readouterr().err
    # a resume may add model.frontier_paths: two more zero rows, the aggregate goes on
    resume = ['--resume', str(tmp_path / 'trained' / 'last.pt'), '--no-progress',
              '--set', 'imitation.rounds=3']
    assert main(resume + ['--run-dir', str(tmp_path / 'paths'),
                          '--set', 'model.frontier_paths=true']) == 0
    assert 'new model inputs: the optimizer starts afresh' in capsys.readouterr().err
    paths = _weights(tmp_path / 'paths' / 'last.pt')['local_embed.weight']
    assert paths.shape[1] == rows + 3 + 2 and paths[:, rows + 3:].any()
    rounds = (tmp_path / 'paths' / 'progress.csv').read_text().strip().splitlines()[1:]
    assert [r.split(',')[0] for r in rounds] == ['1', '2', '3']
    # and then model.path_gradients: two more zero rows last; their weights learn
    assert main(['--resume', str(tmp_path / 'paths' / 'last.pt'), '--no-progress',
                 '--set', 'imitation.rounds=4', '--run-dir', str(tmp_path / 'gradients'),
                 '--set', 'model.path_gradients=true']) == 0
    gradients = _weights(tmp_path / 'gradients' / 'last.pt')['local_embed.weight']
    assert gradients.shape[1] == rows + 3 + 2 + 2 and gradients[:, rows + 5:].any()
    # frontier paths cannot come after them (their channels stand before the gradients')
    assert main(resume + ['--run-dir', str(tmp_path / 'gradients_only'),
                          '--set', 'model.path_gradients=true']) == 0
    capsys.readouterr()
    assert main(['--resume', str(tmp_path / 'gradients_only' / 'last.pt'), '--no-progress',
                 '--set', 'imitation.rounds=4', '--run-dir', str(tmp_path / 'late'),
                 '--set', 'model.frontier_paths=true']) == 2
    assert 'model.frontier_paths cannot be added' in capsys.readouterr().err
    # model.object_paths last of all, and nothing of the others after it
    assert main(['--resume', str(tmp_path / 'gradients' / 'last.pt'), '--no-progress',
                 '--set', 'imitation.rounds=5', '--run-dir', str(tmp_path / 'objects'),
                 '--set', 'model.object_paths=true']) == 0
    objects = _weights(tmp_path / 'objects' / 'last.pt')['local_embed.weight']
    assert objects.shape[1] == rows + 3 + 2 + 2 + 2 and objects[:, rows + 7:].any()
    assert main(['--resume', str(tmp_path / 'paths' / 'last.pt'), '--no-progress',
                 '--set', 'imitation.rounds=4', '--run-dir', str(tmp_path / 'objects_only'),
                 '--set', 'model.object_paths=true']) == 0
    capsys.readouterr()
    assert main(['--resume', str(tmp_path / 'objects_only' / 'last.pt'), '--no-progress',
                 '--set', 'imitation.rounds=5', '--run-dir', str(tmp_path / 'late2'),
                 '--set', 'model.path_gradients=true']) == 2
    assert ('model.path_gradients cannot be added to a network that has model.object_paths'
            in capsys.readouterr().err)
    assert main(resume + ['--run-dir', str(tmp_path / 'wider2'),
                          '--set', 'model.embed_dim=32']) == 2
    err = capsys.readouterr().err
    assert "--resume '" in err and 'its model or team size differs' in err


def test_trainable_prefixes_freeze_every_other_weight(tmp_path, capsys):
    """imitation.trainable: the updates change the named weights only (here the new team
    stream and phi, started from a 'seen' student); a prefix that names nothing exits 2."""
    sets, source = seen_student(tmp_path, 'model.cond_dim=4')
    both = started_from(sets, source, 'both')
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'both')] +
                both + ['--set', 'imitation.trainable=[streams.team, phi]']) == 0
    a, b = _weights(source), _weights(tmp_path / 'both' / 'last.pt')
    changed = {k for k in a if not torch.equal(a[k], b[k])}
    assert changed and all(k.startswith('phi.') for k in changed)
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'start')] +
                both + ['--set', 'imitation.updates_per_round=0']) == 0
    start = _weights(tmp_path / 'start' / 'last.pt')          # the same seed: the same start
    moved = {k for k in b if not torch.equal(b[k], start[k])}
    assert any(k.startswith('streams.team.') for k in moved)
    assert all(k.startswith(('streams.team.', 'phi.')) for k in moved)
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path / 'typo')] +
                both + ['--set', 'imitation.trainable=[stream.team]']) == 2
    assert "imitation.trainable 'stream.team' names no parameter" in capsys.readouterr().err
    # a resume may train more weights: the optimizer starts afresh, the rest goes on
    assert main(['--resume', str(tmp_path / 'both' / 'last.pt'), '--no-progress',
                 '--run-dir', str(tmp_path / 'more'), '--set', 'imitation.rounds=3', '--set',
                 'imitation.trainable=[streams.team, phi, adv]']) == 0
    assert 'the optimizer starts afresh' in capsys.readouterr().err
    c = _weights(tmp_path / 'more' / 'last.pt')
    moved = {k for k in b if not torch.equal(b[k], c[k])}
    assert any(k.startswith('adv') for k in moved)
    assert all(k.startswith(('streams.team.', 'phi.', 'adv')) for k in moved)
    rows = (tmp_path / 'more' / 'progress.csv').read_text().strip().splitlines()
    assert [r.split(',')[0] for r in rows[1:]] == ['1', '2', '3']


def test_bad_command_lines_exit_2(tmp_path, capsys):
    assert main(['--config', str(tmp_path / 'none.yaml'), '--run-dir', str(tmp_path)]) == 2
    assert 'does not exist' in capsys.readouterr().err
    assert main(['--config', TINY, '--run-dir', str(tmp_path), '--no-progress']) == 2
    assert 'shared_params' in capsys.readouterr().err


def test_the_student_learns_the_teacher_on_its_own_states(tmp_path):
    """Agreement with the teacher on the states the student visits grows well above what an
    untrained network reaches (tiny map, a few hundred steps)."""
    config = load_config(TINY, QUICK + ['train.n_envs=8', 'imitation.rounds=12',
                                        'imitation.updates_per_round=40',
                                        'imitation.batch_size=64', 'learner.lr=0.002',
                                        'imitation.dataset_capacity=50000'])
    trainer = ImitationTrainer(config, str(tmp_path), progress=False)
    trainer.run()
    rows = (tmp_path / 'progress.csv').read_text().strip().splitlines()[1:]
    agreement = [float(r.split(',')[7]) for r in rows]
    assert np.mean(agreement[-3:]) > np.mean(agreement[:1]) + 0.2, agreement


def test_reward_fine_tuning_fits_the_values_of_the_moves_taken(tmp_path):
    """With the labels off (bc_weight 0) and gamma 0 the TD target is the move's reward
    (a collision -1, an object of the DC +1): the student's mean quantile of the moves taken
    comes to predict it, far better than the untrained network does."""
    config = load_config(TINY, QUICK + [
        'model.memory=seen', 'model.local_planes=true', 'imitation.td_weight=1',
        'imitation.bc_weight=0', 'imitation.td_steps=1', 'learner.gamma=0',
        'imitation.beta_start=0', 'train.n_envs=4', 'imitation.rounds=6',
        'imitation.updates_per_round=40', 'imitation.batch_size=64', 'learner.lr=0.002',
        'imitation.dataset_capacity=50000'])
    trainer = ImitationTrainer(config, str(tmp_path), progress=False)

    def value_error() -> float:
        slot = trainer.slots[0]
        data = slot.dataset
        idx = np.flatnonzero(data.to_end[:len(data)] > 0)
        batch = data.gather(idx, config.model.memory_decay)
        taus = torch.rand(1, len(idx), 8, generator=torch.Generator().manual_seed(0))
        with torch.no_grad():
            q = student_quantiles(trainer.net, batch, slot.dc_table.tensor(),
                                  slot.adc_table.tensor(), taus)[0].mean(dim=1)
        taken = q.gather(1, batch['actions'][:, None])[:, 0].numpy()
        return float(np.mean((taken - data.rewards[idx]) ** 2))

    for _ in range(6):
        trainer._round()
    assert (trainer.slots[0].dataset.rewards != 0).sum() > 20    # collisions and objects
    fitted = value_error()
    trainer.net.load_state_dict(ImitationTrainer(config, str(tmp_path / 'fresh'),
                                                 progress=False).net.state_dict())
    untrained = value_error()
    assert fitted < 0.5 * untrained, (fitted, untrained)
    rows = [r.split(',') for r in (tmp_path / 'progress.csv').read_text().strip().splitlines()]
    column = rows[0].index('td_loss')
    assert all(float(r[column]) > 0 for r in rows[1:]), rows    # the TD loss is logged


def test_centring_the_values_keeps_the_policy_and_the_tempered_loss(tmp_path):
    """Reward fine-tuning starts by putting the head on the returns' scale: the moves ranked
    and the imitation loss at temperature T are those of the head before at temperature 1,
    the moves taken are now worth about mean reward / (1 - gamma) and the gaps between moves
    shrink by T."""
    config = load_config(TINY, QUICK + ['model.memory=seen', 'model.local_planes=true',
                                        'imitation.td_weight=1', 'imitation.td_temperature=0.1',
                                        'imitation.updates_per_round=0', 'learner.gamma=0.5'])
    trainer = ImitationTrainer(config, str(tmp_path), progress=False)
    trainer._round()
    slot = trainer.slots[0]
    data = slot.dataset
    idx = np.flatnonzero(data.to_end[:len(data)] > 0)
    batch = data.gather(idx, config.model.memory_decay)
    labelled = batch['labels'] != 0

    def outputs():
        taus = torch.rand(1, len(idx), 8, generator=torch.Generator().manual_seed(0))
        with torch.no_grad():
            return student_quantiles(trainer.net, batch, slot.dc_table.tensor(),
                                     slot.adc_table.tensor(), taus)[0].mean(dim=1)
    best = unpack_labels(batch['labels'], N_ACTIONS)[labelled]
    before = outputs()
    trainer._centre_values()
    after = outputs()
    assert torch.equal(before.argmax(-1), after.argmax(-1))
    assert torch.allclose(imitation_loss(before[labelled], best, 'ce'),
                          imitation_loss(after[labelled] / 0.1, best, 'ce'), atol=1e-4)
    taken = after.gather(1, batch['actions'][:, None]).mean()
    assert abs(float(taken) - data.rewards[idx].mean() / 0.5) < 0.1
    assert after.std(dim=-1).mean() < before.std(dim=-1).mean() * 0.1 + 1e-6
    assert trainer.state.values_centred


def test_a_head_centred_before_is_not_centred_again(tmp_path):
    """train.init_from a reward-fine-tuned checkpoint (the shipped sfda7_teacher.pt is one):
    its head is on the returns' scale already, so a new fine-tuning starts from its weights as
    they are; a labels-only checkpoint's head is still to be centred."""
    base = QUICK + ['model.memory=seen', 'model.local_planes=true',
                    'imitation.updates_per_round=0', 'imitation.rounds=1']

    def start(name, extra):
        return ImitationTrainer(load_config(TINY, base + extra), str(tmp_path / name),
                                progress=False)

    labels_only = start('labels', [])
    labels_only._round()
    labels_only.save(0.0)
    first = start('first', ['imitation.td_weight=1',
                            'train.init_from=' + str(tmp_path / 'labels' / 'last.pt')])
    assert not first.state.values_centred
    first._round()
    first._centre_values()                  # what its first update does
    first.save(0.0)
    again = start('again', ['imitation.td_weight=1',
                            'train.init_from=' + str(tmp_path / 'first' / 'last.pt')])
    assert again.state.values_centred
    for name, weights in first.net.state_dict().items():
        assert torch.equal(again.net.state_dict()[name], weights), name


def test_the_iqn_trainer_refuses_a_network_with_a_memory(tmp_path, capsys):
    from sfda_ros.training.train import main as train_main
    assert train_main(['--config', TINY, '--set', 'model.memory=seen', '--run-dir',
                       str(tmp_path), '--no-progress']) == 2
    assert 'imitate' in capsys.readouterr().err


def test_the_learning_rate_falls_linearly_to_lr_end(tmp_path):
    config = load_config(TINY, QUICK + ['learner.lr=0.001', 'imitation.lr_end=0.0001',
                                        'imitation.rounds=3'])
    trainer = ImitationTrainer(config, str(tmp_path), progress=False)
    rates = []
    for _ in range(3):
        rates.append(trainer.learning_rate())
        trainer._round()
    assert rates == pytest.approx([0.001, 0.00055, 0.0001])
    assert trainer.optimizer.param_groups[0]['lr'] == pytest.approx(0.0001)


def test_plot_curves_reads_an_imitate_run(tmp_path):
    from sfda_ros.training.evaluate import plot_main, read_curve
    run = tmp_path / 'run'
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(run)] +
                sum((['--set', o] for o in QUICK), [])) == 0
    steps, values, label = read_curve(str(run), 'agreement')
    assert steps.tolist() == [2 * 40, 4 * 40] and len(values) == 2 and 'imitate' in label
    out = tmp_path / 'curves.png'
    assert plot_main([str(run), '--metric', 'agreement', '--metric', 'loss', '--smoothing',
                      '0.5', '--out', str(out)]) == 0
    assert out.stat().st_size > 1000


ANYMAP = ['game.agent_channels=self_others', 'learner.shared_params=true',
          'model.memory=seen', 'model.local_planes=true', 'model.working_grid=[9, 6]',
          'model.map_stream=true', 'game.object_density=0.08',
          'imitation.maps=[tiny, procedural/hall/20x12/1]', 'imitation.procedural_maps=1',
          'imitation.team_sizes=[2, 3]', 'imitation.beta_decay=0.5', 'train.n_envs=3']


def test_a_map_independent_student_learns_on_several_maps_and_resumes_exactly(tmp_path):
    sets = sum((['--set', o] for o in QUICK + ANYMAP), [])
    whole, part = tmp_path / 'whole', tmp_path / 'part'
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(whole)] + sets +
                ['--set', 'imitation.rounds=4']) == 0
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(part)] + sets) == 0
    assert main(['--resume', str(part / 'last.pt'), '--no-progress', '--set',
                 'imitation.rounds=4']) == 0
    a, b = _weights(whole / 'last.pt'), _weights(part / 'last.pt')
    assert all(torch.equal(a[k], b[k]) for k in a)
    config = load_config(TINY, QUICK + ANYMAP)
    trainer = ImitationTrainer(config, str(tmp_path / 'look'), progress=False)
    shapes = [slot.world.shape for slot in trainer.slots]
    assert shapes[:2] == [(9, 7), (20, 12)] and len(shapes) == 3
    assert [[g.n_agents for g, _ in slot.games] for slot in trainer.slots] == [[2], [3], [2]]
    # it plays a map it never saw, of yet another size
    from sfda_ros.training.evaluate import main as evaluate_main
    out = tmp_path / 'eval.json'
    assert evaluate_main(['--checkpoint', str(whole / 'last.pt'), '--map',
                          'procedural/rooms/31x17/1000', '--scenario', 'pattern1',
                          '--episodes', '1', '--json', str(out)]) == 0
    assert out.exists()


def test_several_maps_need_a_map_independent_student():
    with pytest.raises(ConfigError, match='model.working_grid'):
        load_config(TINY, QUICK + [o for o in ANYMAP if 'working_grid' not in o])


ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DOC_QUICK = ['imitation.rounds=1', 'imitation.updates_per_round=2', 'train.n_envs=2',
             'imitation.batch_size=16']
"""One round of two updates on two environments: what a doc's `imitate` line is run with
(later --set win)."""


def doc_lines(name):
    """The lines of docs/<name>, shell line continuations joined."""
    with open(os.path.join(ROOT, 'docs', name), encoding='utf-8') as stream:
        return stream.read().replace('\\\n', ' ').splitlines()


def training_doc_command(fragment: str, start: str = 'imitate ') -> str:
    """The first command line of docs/TRAINING.md that starts with `start` and holds
    `fragment`."""
    return next(li.strip() for li in doc_lines('TRAINING.md')
                if li.strip().startswith(start) and fragment in li)


def run_doc_imitate(line, run_dir, extra=(), shipped=None):
    """Run a doc's `imitate ...` line as written, but short (DOC_QUICK + extra) and into
    run_dir; shipped: the models/ file its train.init_from names, found from the repository
    root. Returns the run's config."""
    args = shlex.split(line)[1:]
    args[args.index('--run-dir') + 1] = str(run_dir)
    if shipped:
        init = args.index(f'train.init_from=models/{shipped}')
        args[init] = 'train.init_from=' + os.path.join(ROOT, 'models', shipped)
    quick = DOC_QUICK + list(extra)
    assert main(args + sum((['--set', o] for o in quick), []) + ['--no-progress']) == 0
    return load_checkpoint(str(run_dir / 'last.pt'))['config_object']


def test_the_fleet_doc_training_command_runs(tmp_path):
    """docs/FLEET.md, "Training on your own maps": its `imitate` command as written, with one
    round of two updates on two environments (later --set win) and the run directory moved."""
    line = next(li for li in doc_lines('FLEET.md') if li.startswith('imitate '))
    config = run_doc_imitate(line, tmp_path / 'facility')
    assert config.imitation.maps == ('config/examples/facility.yaml',)
    assert config.train.dc_open_share == 0.15
    assert config.model.context_scales == (3, 9)               # the shipped policy's model
    assert config.model.frontier_paths and config.model.path_gradients
    assert config.model.object_paths


def test_the_training_doc_scout_command_runs(tmp_path):
    """docs/TRAINING.md, "Teachers": the scout fine-tuning command as written (from the
    shipped weights, with the scout's hybrid teacher), one short round."""
    line = training_doc_command('hybrid_adc_scout')
    config = run_doc_imitate(line, tmp_path / 'scout', ['game.episode_steps=40'],
                             shipped='sfda7_teacher.pt')
    assert config.imitation.teacher == 'hybrid_adc_scout'
    assert config.train.init_from.endswith('sfda7_teacher.pt')


def test_the_training_doc_compliant_command_runs(tmp_path):
    """docs/TRAINING.md, "Compliant labels": the fine-tuning command as written (from the
    shipped map-independent weights), one short round on two maps."""
    line = training_doc_command('compliant_labels=true')
    config = run_doc_imitate(line, tmp_path / 'compliant',
                             ['game.episode_steps=40', 'imitation.procedural_maps=1'],
                             shipped='candidates/sfda7_anymap_maps60_r38.pt')
    assert config.imitation.compliant_labels is True
    assert config.imitation.teacher == 'local_adc_scout'


def test_the_training_doc_more_maps_command_runs(tmp_path):
    """docs/TRAINING.md, "More maps": the command as written (from the compliant candidate),
    one short round on two maps."""
    line = training_doc_command('procedural_maps=60')
    config = run_doc_imitate(line, tmp_path / 'maps',
                             ['game.episode_steps=40', 'imitation.procedural_maps=1'],
                             shipped='candidates/sfda7_anymap_compliant_r30.pt')
    assert config.imitation.compliant_labels is True
    assert config.train.init_from.endswith('sfda7_anymap_compliant_r30.pt')


def test_the_training_doc_team_memory_command_runs(tmp_path):
    """docs/TRAINING.md, "A team's memory": the command as written (from the shipped
    map-independent weights, whose memory is 'seen'), one short round on two maps."""
    line = training_doc_command('model.memory=team')
    config = run_doc_imitate(line, tmp_path / 'team',
                             ['game.episode_steps=40', 'imitation.procedural_maps=1'],
                             shipped='candidates/sfda7_anymap_maps60_r38.pt')
    assert config.model.memory == 'team'
    assert config.imitation.teacher == 'local_adc_team_scout'


def test_the_training_doc_two_memories_command_runs(tmp_path):
    """docs/TRAINING.md, "Two memories": the command as written (from the shipped
    map-independent weights, whose memory is 'seen': a new team stream), one short round."""
    line = training_doc_command('model.memory=both')
    config = run_doc_imitate(line, tmp_path / 'both',
                             ['game.episode_steps=40', 'imitation.procedural_maps=1'],
                             shipped='candidates/sfda7_anymap_maps60_r38.pt')
    assert config.model.memory == 'both'
    assert config.imitation.teacher == 'local_adc_team_scout'
    assert config.imitation.trainable == ('streams.team', 'phi')


def test_the_training_doc_context_command_runs(tmp_path):
    """docs/TRAINING.md, "Context windows": the command as written (from the frozen
    two-memories candidate: new context channels), one short round."""
    line = training_doc_command('model.context_scales')
    config = run_doc_imitate(line, tmp_path / 'context',
                             ['game.episode_steps=40', 'imitation.procedural_maps=1'],
                             shipped='candidates/sfda7_anymap_both_r17.pt')
    assert config.model.context_scales == (3, 9) and config.model.memory == 'both'
    assert config.imitation.trainable == ('local_embed', 'local.', 'phi', 'streams.team')


def test_the_training_doc_frontier_paths_command_runs(tmp_path):
    """docs/TRAINING.md, "Frontier paths": the command as written (from the context-windows
    candidate: two new path channels, the head trained too), one short round."""
    line = training_doc_command('model.frontier_paths=true')
    config = run_doc_imitate(line, tmp_path / 'paths',
                             ['game.episode_steps=40', 'imitation.procedural_maps=1'],
                             shipped='candidates/sfda7_anymap_context_r11.pt')
    assert config.model.frontier_paths and config.model.context_scales == (3, 9)
    assert 'adv' in config.imitation.trainable
    rows = load_checkpoint(os.path.join(ROOT, 'models', 'candidates',
                                        'sfda7_anymap_context_r11.pt'))['weights']
    got = _weights(tmp_path / 'paths' / 'last.pt')['local_embed.weight']
    assert got.shape[1] == rows['local_embed.weight'].shape[1] + 2


def test_the_training_doc_reward_command_runs(tmp_path):
    """docs/TRAINING.md, "Reward fine-tuning": the command as written (from the shipped
    weights, the TD loss beside the labels), one short round; the aggregate keeps the moves."""
    line = training_doc_command('td_weight=1', 'imitate --config')
    config = run_doc_imitate(line, tmp_path / 'reward', ['game.episode_steps=40'],
                             shipped='sfda7_teacher.pt')
    assert (config.imitation.td_weight, config.imitation.bc_weight) == (1.0, 0.25)
    saved = torch.load(str(tmp_path / 'reward' / 'dataset.pt'), weights_only=True)
    assert int(saved['dataset']['size']) == 2 * 4 * 41            # every state, the last too
    assert saved['dataset']['to_end'].max() == 40


def test_offline_fit_reports_agreement_on_held_out_and_training_states(tmp_path, capsys):
    """scripts/offline_fit.py on a short run with a seen memory: it refits the student and
    prints both agreements before and after."""
    import importlib.util
    import re
    extra = QUICK + ['model.memory=seen', 'model.local_planes=true']
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(tmp_path)] +
                sum((['--set', o] for o in extra), [])) == 0
    spec = importlib.util.spec_from_file_location(
        'offline_fit', os.path.join(ROOT, 'scripts', 'offline_fit.py'))
    offline_fit = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(offline_fit)
    capsys.readouterr()
    assert offline_fit.main([str(tmp_path), '--updates', '3']) == 0
    lines = capsys.readouterr().out.splitlines()
    pattern = (r'held-out agreement ([\d.]+|nan) \(no object in view ([\d.]+|nan)\); on training '
               r'states ([\d.]+|nan) \(([\d.]+|nan)\)')
    assert lines[1].startswith('before: ') and lines[-1].startswith('update 3 ('), lines
    for line in (lines[1], lines[-1]):
        held, _, trained, _ = (float(v) for v in re.search(pattern, line).groups())
        assert 0 <= held <= 1 and 0 <= trained <= 1, line
    # a run fine-tuned on the reward keeps unlabelled states too: refused with a line
    rewarded = tmp_path / 'rewarded'
    assert main(['--config', TINY, '--no-progress', '--run-dir', str(rewarded)] +
                sum((['--set', o] for o in extra + ['imitation.td_weight=1']), [])) == 0
    capsys.readouterr()
    assert offline_fit.main([str(rewarded), '--updates', '3']) == 2
    assert 'refits labels only' in capsys.readouterr().err


def test_the_training_doc_path_gradients_command_runs(tmp_path):
    """docs/TRAINING.md, "Path gradients": the command as written (from the policy shipped
    before them: two new gradient channels), one short round on one mixed map."""
    line = training_doc_command('model.path_gradients=true')
    config = run_doc_imitate(line, tmp_path / 'gradients',
                             ['game.episode_steps=40', 'imitation.procedural_maps=1',
                              'imitation.maps=[procedural/mixed/0]'],
                             shipped='candidates/sfda7_anymap_paths_r17.pt')
    assert config.model.path_gradients and config.model.frontier_paths
    rows = load_checkpoint(os.path.join(ROOT, 'models', 'candidates',
                                        'sfda7_anymap_paths_r17.pt'))['weights']
    got = _weights(tmp_path / 'gradients' / 'last.pt')['local_embed.weight']
    assert got.shape[1] == rows['local_embed.weight'].shape[1] + 2


def test_the_training_doc_object_paths_command_runs(tmp_path, capsys):
    """docs/TRAINING.md, "Object paths": the resume that adds them, as written, onto a short
    run of the doc's path-gradients command (one more round, not the doc's six)."""
    gradients = tmp_path / 'runs' / 'anymap_gradients'
    run_doc_imitate(training_doc_command('model.path_gradients=true'), gradients,
                    ['game.episode_steps=40', 'imitation.procedural_maps=1',
                     'imitation.maps=[procedural/mixed/0]'],
                    shipped='candidates/sfda7_anymap_paths_r17.pt')
    args = shlex.split(training_doc_command('model.object_paths=true'))[1:]
    assert args[args.index('--resume') + 1] == 'runs/anymap_gradients/last.pt'
    args[args.index('--resume') + 1] = str(gradients / 'last.pt')
    args[args.index('--run-dir') + 1] = str(tmp_path / 'runs' / 'anymap_objects')
    assert main(args + ['--set', 'imitation.rounds=2', '--no-progress']) == 0
    assert 'new model inputs' in capsys.readouterr().err
    data = load_checkpoint(str(tmp_path / 'runs' / 'anymap_objects' / 'last.pt'))
    assert data['config_object'].model.object_paths
    before = _weights(gradients / 'last.pt')['local_embed.weight']
    assert data['weights']['local_embed.weight'].shape[1] == before.shape[1] + 2


def test_the_training_doc_team_scout_objects_command_runs(tmp_path):
    """docs/TRAINING.md, "The team scout's object rule": the command as written (from the
    policy shipped before it, every path channel on), one short round on one mixed map."""
    line = training_doc_command('runs/anymap_works')
    config = run_doc_imitate(line, tmp_path / 'works',
                             ['game.episode_steps=40', 'imitation.procedural_maps=1',
                              'imitation.maps=[procedural/mixed/0]'],
                             shipped='candidates/sfda7_anymap_objects_r16.pt')
    assert config.imitation.teacher == 'local_adc_team_scout'
    assert config.model.object_paths and config.model.path_gradients
    source = load_checkpoint(os.path.join(ROOT, 'models', 'candidates',
                                          'sfda7_anymap_objects_r16.pt'))['weights']
    got = _weights(tmp_path / 'works' / 'last.pt')
    assert got['local_embed.weight'].shape == source['local_embed.weight'].shape
