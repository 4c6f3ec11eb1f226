"""Per-agent collection heatmaps as PNG (the paper's Figs. 11-15), for the evaluator and bringup.

matplotlib is imported inside the function (Agg backend), so importing this module costs
nothing and needs no display.
"""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np


def heatmaps_from_collections(collections, n_agents: int, shape: tuple[int, int]) -> np.ndarray:
    """(N, X, Y) int64 counts from `[agent, x, y, ...]` rows (the sim's /sim/episode format)."""
    counts = np.zeros((n_agents,) + tuple(shape), dtype=np.int64)
    for row in collections:
        agent, x, y = (int(v) for v in row[:3])
        counts[agent, x, y] += 1
    return counts


def save_heatmaps(counts: np.ndarray, path: str, title: str, walls: np.ndarray | None = None,
                  labels: Sequence[str] | None = None,
                  agent_paths: Sequence[str] | None = None) -> list[str]:
    """Each agent's collection heatmap, x right and y up, one colour scale for all agents.

    Args:
        counts: (N, X, Y) collections per agent and cell.
        path: the PNG with one panel per agent.
        title: the figure's title.
        walls: (X, Y) bool, drawn grey over the counts; None draws none.
        labels: N strings added to the panel titles (e.g. each agent's DC).
        agent_paths: also one PNG per agent at these N paths.
    Returns:
        The paths written (path first).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    n = counts.shape[0]
    if labels is not None and len(labels) != n:
        raise ValueError(f'{len(labels)} labels for {n} agents')
    if agent_paths is not None and len(agent_paths) != n:
        raise ValueError(f'{len(agent_paths)} agent paths for {n} agents')
    vmax = max(1, int(counts.max()))
    wall_layer = None if walls is None else np.ma.masked_where(~walls.T, walls.T)

    def draw(ax, i):
        image = ax.imshow(counts[i].T, origin='lower', cmap='viridis', vmin=0, vmax=vmax)
        if wall_layer is not None:
            ax.imshow(wall_layer, origin='lower', cmap='gray_r', vmin=0, vmax=1.5)
        label = f' ({labels[i]})' if labels is not None else ''
        ax.set_title(f'agent {i}{label}: {int(counts[i].sum())} objects', fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        return image

    written = []
    fig, axes = plt.subplots(1, n, figsize=(3.4 * n, 2.4), squeeze=False)
    for i, ax in enumerate(axes[0]):
        image = draw(ax, i)
    fig.colorbar(image, ax=axes[0].tolist(), shrink=0.8, label='collections')
    fig.suptitle(title, fontsize=10)
    written.append(_save(fig, path))
    for i, agent_path in enumerate(agent_paths or ()):
        fig, ax = plt.subplots(figsize=(6, 3.4))
        fig.colorbar(draw(ax, i), ax=ax, shrink=0.8, label='collections')
        written.append(_save(fig, agent_path))
    return written


def _save(fig, path: str) -> str:
    import matplotlib.pyplot as plt
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return path
