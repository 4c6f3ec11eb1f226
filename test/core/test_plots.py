"""Heatmap counting and PNG writing shared by the evaluator and bringup."""

import numpy as np
import pytest

from sfda_ros.core.plots import heatmaps_from_collections, save_heatmaps


def test_counts_from_sim_collections():
    rows = [[0, 1, 2, True], [0, 1, 2, False], [2, 4, 0, True]]
    counts = heatmaps_from_collections(rows, 3, (5, 3))
    assert counts.shape == (3, 5, 3) and counts.sum() == 3
    assert counts[0, 1, 2] == 2 and counts[2, 4, 0] == 1 and counts[1].sum() == 0


def test_save_heatmaps_writes_team_and_agent_pngs(tmp_path):
    counts = np.zeros((2, 6, 4), np.int64)
    counts[1, 3, 2] = 5
    walls = np.zeros((6, 4), bool)
    walls[0] = True
    paths = save_heatmaps(counts, str(tmp_path / 'team.png'), 'title', walls, ['lower', 'upper'],
                          [str(tmp_path / 'a' / f'{i}.png') for i in range(2)])
    agent_pngs = [str(tmp_path / 'a' / f'{i}.png') for i in range(2)]
    assert paths == [str(tmp_path / 'team.png')] + agent_pngs
    for path in paths:
        with open(path, 'rb') as stream:
            assert stream.read(8) == b'\x89PNG\r\n\x1a\n'
    with pytest.raises(ValueError, match='labels'):
        save_heatmaps(counts, str(tmp_path / 'x.png'), 't', labels=['only one'])
