#!/usr/bin/env python3
"""Refit a student on its saved DAgger aggregate: does it fit its teacher, on what it saw and
on what it did not?

    scripts/offline_fit.py RUN_DIR [--updates 1500] [--lr 0.0002] [--val-rounds 1] [--seed 0]

Loads RUN_DIR/last.pt (an `imitate` run on one map) and its aggregate RUN_DIR/dataset.pt,
holds out the newest --val-rounds rounds' worth of labelled states (the newest student's own
states) and trains the student further, from last.pt, for --updates Adam steps of
imitation.batch_size on the rest, as `imitate` does. Prints the agreement (the student's move
is one of the teacher's best) on the held-out states and on as many training states, overall
and on the states with no object in the 7 x 7 view (where the student explores), before and
every 500 updates, with the mean training loss. A student that agrees on its training states
far more than on the held-out ones over-fits its aggregate; one that agrees little on both is
short of capacity or of information.
"""

import argparse
import os
import sys
import time

import numpy as np
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from sfda_ros.core.checkpoint import load_checkpoint  # noqa: E402
from sfda_ros.core.imitation import imitation_loss, LabelledStates, unpack_labels  # noqa: E402
from sfda_ros.core.model import build_model, N_ACTIONS  # noqa: E402
from sfda_ros.core.observation import memory_planes_shape, n_local_channels  # noqa: E402
from sfda_ros.core.replay import PlaneTable  # noqa: E402
from sfda_ros.core.world import load_world  # noqa: E402
from sfda_ros.training.imitate import GRAD_CLIP, map_teams, student_quantiles  # noqa: E402

OBJECT_CHANNEL = -1          # the local view's last channel holds the objects (any layout)
EVAL_BATCH = 1024


def agreement(net, dataset: LabelledStates, index: np.ndarray, dc_table, adc_table,
              decay: float, n_quantiles: int) -> tuple[float, float]:
    """(agreement on the samples index, agreement on those with no object in view)."""
    hits = []
    empty = []
    generator = torch.Generator().manual_seed(12345)
    with torch.no_grad():
        for start in range(0, len(index), EVAL_BATCH):
            idx = index[start:start + EVAL_BATCH]
            batch = dataset.gather(idx, decay)
            taus = torch.rand(1, len(idx), n_quantiles, generator=generator)
            quantiles = student_quantiles(net, batch, dc_table, adc_table, taus)
            chosen = quantiles[0].mean(dim=1).argmax(-1)
            best = unpack_labels(batch['labels'], N_ACTIONS)
            hits.append(best.gather(1, chosen[:, None])[:, 0].numpy())
            empty.append(batch['local_view'][0, :, OBJECT_CHANNEL].sum((-1, -2)).numpy() == 0)
    hits, empty = np.concatenate(hits), np.concatenate(empty)
    return float(hits.mean()), float(hits[empty].mean()) if empty.any() else float('nan')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('run_dir')
    parser.add_argument('--updates', type=int, default=1500)
    parser.add_argument('--lr', type=float, default=2e-4)
    parser.add_argument('--val-rounds', type=int, default=1)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    last = os.path.join(args.run_dir, 'last.pt')
    saved = load_checkpoint(last)
    config = saved['config_object']
    if config.imitation.procedural_maps or len(config.imitation.maps) > 1:
        print('offline_fit: runs on one map only', file=sys.stderr)
        return 2
    g, im = config.game, config.imitation
    world = load_world(g.map, g.cell_size)
    net = build_model(config, world.shape, n_local_channels(g.n_agents, g.agent_channels))
    net.load_state_dict(saved['weights'])
    state = saved['training']
    dc_table, adc_table = PlaneTable(world.shape), PlaneTable(world.shape)
    dc_table.load_state_dict(state['dc_table'])
    adc_table.load_state_dict(state['adc_table'])
    aggregate = torch.load(os.path.join(args.run_dir, 'dataset.pt'), weights_only=True)
    if 'rewards' in aggregate['dataset']:
        print(f'offline_fit: {args.run_dir} was fine-tuned on the reward (imitation.td_weight > '
              '0): its aggregate holds unlabelled states too; this script refits labels only',
              file=sys.stderr)
        return 2
    dataset = LabelledStates(int(aggregate['dataset']['size']), net.n_local_channels,
                             g.view_size, memory_planes_shape(net.config.memory, world.shape)
                             if net.has_memory else None)
    dataset.load_state_dict(aggregate['dataset'])
    dataset.oldest_first()
    sizes, per_size = map_teams(config, 1, 0)
    per_round = per_size * sum(sizes) * g.episode_steps          # agent-states a round adds
    size = len(dataset)
    val_index = np.arange(max(0, size - args.val_rounds * per_round), size)
    dataset.size = int(val_index[0])          # batches are drawn below the held-out rounds
    # as many training states, drawn once, show whether the network fits what it learns from
    fit_index = np.sort(np.random.default_rng(args.seed + 1).choice(
        dataset.size, size=min(dataset.size, len(val_index)), replace=False))
    dcs, adcs = dc_table.tensor('cpu'), adc_table.tensor('cpu')
    decay, nq = config.model.memory_decay, config.learner.n_action_quantiles

    def report(label: str) -> None:
        held = agreement(net.eval(), dataset, val_index, dcs, adcs, decay, nq)
        fit = agreement(net, dataset, fit_index, dcs, adcs, decay, nq)
        net.train()
        print(f'{label}: held-out agreement {held[0]:.4f} (no object in view {held[1]:.4f}); '
              f'on training states {fit[0]:.4f} ({fit[1]:.4f})', flush=True)
    print(f'train {dataset.size} / held out {len(val_index)} labelled states')
    report('before')
    optimizer = torch.optim.Adam(net.parameters(), lr=args.lr, eps=config.learner.adam_eps)
    rng = np.random.default_rng(args.seed)
    generator = torch.Generator().manual_seed(args.seed)
    losses = []
    start = time.time()
    net.train()
    for step in range(args.updates):
        batch = dataset.sample(im.batch_size, rng, 'cpu', im.batch_group, per_round, decay)
        taus = torch.rand(1, im.batch_size, config.learner.n_quantiles, generator=generator)
        quantiles = student_quantiles(net, batch, dcs, adcs, taus)
        loss = imitation_loss(quantiles[0].mean(dim=1),
                              unpack_labels(batch['labels'], N_ACTIONS), im.loss,
                              im.margin).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), GRAD_CLIP)
        optimizer.step()
        losses.append(float(loss.detach()))
        if (step + 1) % 500 == 0 or step + 1 == args.updates:
            report(f'update {step + 1} ({time.time() - start:.0f} s), loss '
                   f'{np.mean(losses[-500:]):.4f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
