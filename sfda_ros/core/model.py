"""sfDA6-X and sfDA7-X networks with an IQN head (paper §III-D, §IV; sizes from ModelConfig).

Structure (paper notation)::

    conditional module, one stream m per conditional plane (positional matrix, DC[, ADC]):
        plane (X, Y) -> zero-pad to a multiple of P_m -> patches x_m (I_m, P_m^2)
        g_{m,0} = [u_m^sal; x_m E_m^cond] + P_m^cond;  g_{m,l} = TEL_m^cond(g_{m,l-1}), l <= L_m
    v^sal = concat_m(g^0_{m,L_m})                         (vector integration)
    h_0 = [phi(v^sal); y E^local] + P^local;  h_l = TEL^local(h_{l-1}), l <= L_L
    Z_tau(s, .) = dueling(h^0_{L_L} * relu(W cos(pi i tau)))   (IQN head)

sfDA7-X is sfDA6-X plus the ADC stream; nothing else differs (phi's input grows with it).
Beyond the paper, model.memory 'seen' adds one more stream of the same kind over the agent's
seen memory (core.observation.SeenMemory), given densely: it changes every step ('both' adds
a 'team' stream over the team's memory beside it, last); and
model.local_planes appends the R x R windows of the DC, ADC and memory planes around the agent
to its local view (the local encoder then sees which cells in view lie in its DC).
model.working_grid makes a network map-independent: the conditional planes of a map of any
size are resampled to a fixed W_X x W_Y grid (to_working_grid) and the agent's cell to the
working cell holding its centre (working_cells), while the local view and local planes keep
the map's own cells; model.map_stream adds a stream over the map's walls.

Ensembles: every parameter carries a leading member axis G, so G independent networks (the
paper's one network per agent) run as one batched computation; G = 1 is a single network.
Inputs are therefore laid out (G, B, ...): member g sees its own B samples.

Stream width: `model.cond_dim`, or if 0, embed_dim // #streams rounded down to a multiple of
n_heads (baseline 64 / 2 = 32 for sfDA6; 64 / 3 = 21 -> 20 for sfDA7, since 21 is not divisible
by 4 heads).

Conditional planes may be given densely, (G, B, X, Y), or as `Planes(table, index)`: a table of
distinct planes (U, X, Y) and each sample's row in it (G, B). Each member's distinct planes are
then encoded once and gathered, which is exact (a batch holds few distinct DC / ADC planes), or
as `EncodedPlanes(vectors, index)` already encoded (for a network whose weights are frozen). The
positional matrix is built inside the model from integer positions; its patch embedding is
computed directly (one non-zero patch), which equals embedding the one-hot plane.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch
from torch import nn
import torch.nn.functional as F

from sfda_ros.core.config import Config, ModelConfig
from sfda_ros.core.iqn import cosine_basis_functions

N_ACTIONS = 4
CONTEXT_CHANNELS = 3
"""Channels per model.context_scales scale: floor, to explore in the DC, in the open area."""
PATH_CHANNELS = 2
"""Channels of model.frontier_paths, of model.path_gradients and of model.object_paths: one
toward the DC, one toward the open area."""
PATH_FEATURES = ('frontier_paths', 'path_gradients', 'object_paths')
"""The model flags that each add PATH_CHANNELS to the local channels, in their order there."""
EXPLORE_BELOW = 0.5
"""model.frontier_paths: a cell is to explore where its memory plane reads below this."""


class Planes(NamedTuple):
    """Conditional planes as a table of distinct planes plus one row index per sample."""

    table: torch.Tensor
    """(U, X, Y) float planes."""
    index: torch.Tensor
    """(G, B) int64 rows of `table`."""


class EncodedPlanes(NamedTuple):
    """Conditional planes already encoded by their stream: vectors per table row + index."""

    vectors: torch.Tensor
    """(G, U, C_m) stream outputs of every table row (see SfdaNet.encode_planes)."""
    index: torch.Tensor
    """(G, B) int64 rows."""


def stream_names(kind: str, memory: str = '', map_stream: bool = False) -> tuple[str, ...]:
    """Conditional streams of a model kind: sfda6 (position, dc), sfda7 (+ adc); a model
    with a memory (model.memory) has a 'memory' stream, then one with model.map_stream a
    'map' stream, then one with memory 'both' a 'team' stream, last (each one added later in
    the project's history comes after the others, so its phi rows are the last ones)."""
    extra = (('memory',) if memory else ()) + (('map',) if map_stream else ()) + \
        (('team',) if memory == 'both' else ())
    if kind == 'sfda6':
        return ('position', 'dc') + extra
    if kind == 'sfda7':
        return ('position', 'dc', 'adc') + extra
    raise ValueError(f'model kind {kind!r}: expected sfda6 or sfda7')


def stream_width(config: ModelConfig) -> int:
    """Width C_m of every conditional stream (see the module docstring)."""
    if config.cond_dim > 0:
        return config.cond_dim
    width = (config.embed_dim // len(stream_names(config.kind, config.memory, config.map_stream))
             ) // config.n_heads
    return max(1, width) * config.n_heads


# ---------------------------------------------------------------- batched (ensemble) layers

class BLinear(nn.Module):
    """G independent linear layers: (G, ..., in) -> (G, ..., out)."""

    def __init__(self, n_members: int, d_in: int, d_out: int):
        super().__init__()
        bound = 1.0 / math.sqrt(d_in)
        self.weight = nn.Parameter(torch.empty(n_members, d_in, d_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(n_members, 1, d_out).uniform_(-bound, bound))
        self.matmul_dtype: torch.dtype | None = None
        """None: float32 matmul; torch.bfloat16: bf16 operands, float32 result (CPU AMX)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        g = x.shape[0]
        assert g == self.weight.shape[0], (x.shape, self.weight.shape)
        flat = x.reshape(g, -1, x.shape[-1])
        if self.matmul_dtype is None:
            out = torch.baddbmm(self.bias, flat, self.weight)
        else:
            out = torch.bmm(flat.to(self.matmul_dtype), self.weight.to(self.matmul_dtype))
            out = out.float() + self.bias
        return out.view(*x.shape[:-1], out.shape[-1])


class BLayerNorm(nn.Module):
    """G independent LayerNorms over the last axis of (G, ..., d)."""

    def __init__(self, n_members: int, dim: int):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(n_members, dim))
        self.bias = nn.Parameter(torch.zeros(n_members, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = (x.shape[0],) + (1,) * (x.dim() - 2) + (x.shape[-1],)
        return F.layer_norm(x, x.shape[-1:]) * self.weight.view(shape) + self.bias.view(shape)


class Block(nn.Module):
    """Pre-norm transformer encoder layer (TEL): x + MHA(LN(x)), then x + MLP(LN(x))."""

    def __init__(self, n_members: int, dim: int, n_heads: int, mlp_ratio: int):
        super().__init__()
        assert dim % n_heads == 0, (dim, n_heads)
        self.n_heads = n_heads
        self.norm1 = BLayerNorm(n_members, dim)
        self.qkv = BLinear(n_members, dim, 3 * dim)
        self.proj = BLinear(n_members, dim, dim)
        self.norm2 = BLayerNorm(n_members, dim)
        self.fc1 = BLinear(n_members, dim, mlp_ratio * dim)
        self.fc2 = BLinear(n_members, mlp_ratio * dim, dim)

    def forward(self, x: torch.Tensor, want_saliency: bool = False):
        """x: (G, B, T, d) -> (G, B, T, d), and (G, B, heads, T) CLS attention or None."""
        g, b, t, d = x.shape
        h, dh = self.n_heads, d // self.n_heads
        qkv = self.qkv(self.norm1(x)).view(g * b, t, 3, h, dh).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]                                  # (G*B, h, T, dh)
        saliency = None
        if want_saliency:
            weights = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(dh), dim=-1)
            attended = weights @ v
            saliency = weights[:, :, 0, :].reshape(g, b, h, t)
        else:
            attended = F.scaled_dot_product_attention(q, k, v)
        attended = attended.transpose(1, 2).reshape(g, b, t, d)
        x = x + self.proj(attended)
        x = x + self.fc2(F.gelu(self.fc1(self.norm2(x))))
        return x, saliency


class Encoder(nn.Module):
    """Saliency (CLS) token + positional embedding + L blocks + final LayerNorm."""

    def __init__(self, n_members: int, n_tokens: int, dim: int, n_layers: int, n_heads: int,
                 mlp_ratio: int, learned_cls: bool = True, init_std: float = 1.0):
        """init_std: std of the saliency token and positional embedding (randn, std 1, as in
        lucidrains' vit-pytorch, which keeps positions distinguishable from the start)."""
        super().__init__()
        if learned_cls:
            self.cls = nn.Parameter(torch.randn(n_members, 1, dim) * init_std)
        self.pos = nn.Parameter(torch.randn(n_members, n_tokens + 1, dim) * init_std)
        self.blocks = nn.ModuleList(Block(n_members, dim, n_heads, mlp_ratio)
                                    for _ in range(n_layers))
        self.norm = BLayerNorm(n_members, dim)

    def forward(self, tokens: torch.Tensor, cls: torch.Tensor | None = None,
                want_saliency: bool = False):
        """tokens (G, B, I, d), cls (G, B, d) or None (learned) -> (G, B, d) and saliency.

        saliency: (G, B, heads, I + 1), the CLS row of the last block's attention, or None.
        """
        g, b, _, d = tokens.shape
        if cls is None:
            cls = self.cls.expand(g, b, d)
        x = torch.cat([cls.reshape(g, b, 1, d), tokens], dim=2) + self.pos.unsqueeze(1)
        saliency = None
        for i, block in enumerate(self.blocks):
            x, s = block(x, want_saliency and i == len(self.blocks) - 1)
            saliency = s if s is not None else saliency
        return self.norm(x[:, :, 0]), saliency


def pad_and_patch(planes: torch.Tensor, patch: int) -> torch.Tensor:
    """Zero-pad (..., X, Y) to multiples of `patch` and cut it into patches.

    Returns:
        (..., I, patch * patch) with I = ceil(X / P) * ceil(Y / P), patch-major order
        (patch (i, j) covers x in [iP, iP + P), y in [jP, jP + P)).
    """
    x_size, y_size = planes.shape[-2:]
    px, py = -(-x_size // patch), -(-y_size // patch)
    padded = F.pad(planes, (0, py * patch - y_size, 0, px * patch - x_size))
    lead = planes.shape[:-2]
    patches = padded.reshape(*lead, px, patch, py, patch).transpose(-3, -2)
    return patches.reshape(*lead, px * py, patch * patch)


def to_working_grid(planes: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """(..., X, Y) planes of any map -> (..., W_X, W_Y) by area averaging (model.working_grid;
    adaptive average pooling, which also upsamples a map smaller than the grid). Unchanged when
    the map already has the grid's shape."""
    if tuple(planes.shape[-2:]) == tuple(grid):
        return planes
    lead = planes.shape[:-2]
    flat = planes.reshape(-1, 1, *planes.shape[-2:]).float()
    return F.adaptive_avg_pool2d(flat, tuple(grid)).reshape(*lead, *grid)


def working_cells(positions: torch.Tensor, map_shape: tuple[int, int],
                  grid: tuple[int, int]) -> torch.Tensor:
    """(..., 2) int cells of a (X, Y) map -> the (W_X, W_Y) grid's cells holding their
    centres: u = floor((x + 1/2) W_X / X). The identity when the shapes are equal."""
    if tuple(map_shape) == tuple(grid):
        return positions
    scale = torch.tensor([grid[0], grid[1]], device=positions.device)
    size = torch.tensor([map_shape[0], map_shape[1]], device=positions.device)
    return torch.div((2 * positions.long() + 1) * scale, 2 * size, rounding_mode='floor')


def saliency_grid(attention: torch.Tensor, grid_shape: tuple[int, int],
                  patch: int) -> np.ndarray:
    """One stream's saliency as a map: the attention of its saliency token over its patches,
    averaged over the heads, each patch's weight given to every cell it covers, scaled so the
    most attended patch is 1.

    attention: (heads, I + 1), the saliency token's row of the last block (index 0: the token
    itself, dropped), patch-major as pad_and_patch orders the patches.
    Returns (X, Y) float32 in [0, 1].
    """
    x_size, y_size = grid_shape
    px, py = -(-x_size // patch), -(-y_size // patch)
    weights = attention[:, 1:].float().mean(0).reshape(px, py)                 # (PX, PY)
    cells = weights.repeat_interleave(patch, 0).repeat_interleave(patch, 1)
    cells = cells[:x_size, :y_size].cpu().numpy().astype(np.float32)
    top = float(cells.max())
    return cells / top if top > 0 else cells


class ConditionalStream(nn.Module):
    """One conditional submodule m: patch embedding E_m, saliency token u_m, L_m blocks."""

    def __init__(self, n_members: int, grid_shape: tuple[int, int], config: ModelConfig,
                 width: int):
        super().__init__()
        self.patch = config.cond_patch
        self.grid_shape = tuple(grid_shape)
        self.patches_x = -(-grid_shape[0] // self.patch)
        self.patches_y = -(-grid_shape[1] // self.patch)
        n_tokens = self.patches_x * self.patches_y
        self.embed = BLinear(n_members, self.patch * self.patch, width)
        self.encoder = Encoder(n_members, n_tokens, width, config.cond_layers, config.n_heads,
                               config.mlp_ratio)

    def forward(self, planes: torch.Tensor, want_saliency: bool = False):
        """planes (G, U, X, Y) float -> (G, U, C_m) saliency vectors (+ attention)."""
        assert planes.shape[2:] == self.grid_shape, (planes.shape, self.grid_shape)
        return self.encoder(self.embed(pad_and_patch(planes, self.patch)),
                            want_saliency=want_saliency)

    def forward_positions(self, positions: torch.Tensor, want_saliency: bool = False):
        """positions (G, B, 2) int -> (G, B, C_m): the stream applied to the positional matrix.

        The one-hot plane has a single non-zero patch, so its embedding is the bias everywhere
        plus the weight row of the agent's offset inside its patch, at its patch: exact.
        """
        g, b, _ = positions.shape
        pos = positions.long()
        x, y = pos[..., 0], pos[..., 1]
        patch_index = (x // self.patch) * self.patches_y + (y // self.patch)   # (G, B)
        offset = (x % self.patch) * self.patch + (y % self.patch)               # (G, B)
        weight, bias = self.embed.weight, self.embed.bias                      # (G, P2, C)
        n_tokens = self.patches_x * self.patches_y
        rows = torch.gather(weight, 1, offset.unsqueeze(-1).expand(g, b, weight.shape[2]))
        onehot = F.one_hot(patch_index, n_tokens).to(weight.dtype)              # (G, B, I)
        tokens = bias.unsqueeze(1) + onehot.unsqueeze(-1) * rows.unsqueeze(2)   # (G, B, I, C)
        return self.encoder(tokens, want_saliency=want_saliency)


def grow_step(reached: torch.Tensor, passable: torch.Tensor) -> torch.Tensor:
    """One breadth-first step on grids: reached (..., X, Y) bool grown to its 4-neighbours,
    kept to passable (broadcast against it)."""
    grown = reached.clone()
    grown[..., 1:, :] |= reached[..., :-1, :]
    grown[..., :-1, :] |= reached[..., 1:, :]
    grown[..., :, 1:] |= reached[..., :, :-1]
    grown[..., :, :-1] |= reached[..., :, 1:]
    return grown & passable


def frontier_closeness(floor: torch.Tensor, targets: torch.Tensor,
                       margin: int) -> torch.Tensor:
    """How near by path the nearest target lies, for the middle cells of square windows.

    A breadth-first search from the targets over the floor (4-neighbourhood, inside the
    window), grown `margin` steps: a middle cell reached after d steps reads 1 - d / (D + 1)
    (D = margin; a target itself 1), one not reached (a wall, no target within D steps) 0.
    The counts are kept for the middle only, and the search ends early once every middle floor
    cell is reached or it grows no more.

    Args:
        floor: (M, W, W) bool, cells a path may use.
        targets: (M, T, W, W) bool; only floor cells count.
        margin: D, with W - 2 D >= 1 middle cells a side.
    Returns:
        (M, T, W - 2 D, W - 2 D) float32 in [0, 1].
    """
    passable = floor.unsqueeze(1)                                              # (M, 1, W, W)
    reached = targets & passable
    w = floor.shape[-1]
    mid = slice(margin, w - margin)
    mid_floor = passable[..., mid, mid]
    total = reached[..., mid, mid].float()
    for step in range(1, margin + 1):
        if bool((reached[..., mid, mid] | ~mid_floor).all()):
            # every middle cell reached: each goes on counting for the steps left
            total += (margin + 1 - step) * reached[..., mid, mid]
            break
        grown = grow_step(reached, passable)
        if torch.equal(grown, reached):
            total += (margin + 1 - step) * reached[..., mid, mid]
            break
        reached = grown
        total += reached[..., mid, mid]
    return total / (margin + 1)


def path_gradient(floor: torch.Tensor, targets: torch.Tensor, positions: torch.Tensor,
                  radius: int) -> torch.Tensor:
    """Which way the nearest target lies by path, from anywhere on the map, in the window of
    `radius` cells around each position (model.path_gradients).

    A breadth-first search from the targets over the whole floor (4-neighbourhood) gives d,
    the path length to the nearest target; a window cell c reads (d(p) - d(c)) / radius
    clipped to [-1, 1], p the position's cell, so the cells a shortest path steps onto read
    above 0. Walls, cells off the map and cells no path from a target reaches read -1; the
    whole window reads 0 where no target reaches p. Each search stops once p is reached and
    `radius` more steps are done (every cell still unreached then lies more than radius
    farther than p: -1 after clipping), or once it grows no more, and leaves the batch.

    Args:
        floor: (M, X, Y) bool, cells a path may use.
        targets: (M, T, X, Y) bool; only floor cells count.
        positions: (M, 2) int cells [x, y] on the floor.
        radius: r, the window is (2 r + 1) x (2 r + 1).
    Returns:
        (M, T, 2 r + 1, 2 r + 1) float32 in [-1, 1].
    """
    m, t, x_size, y_size = targets.shape
    device = floor.device
    w = 2 * radius + 1
    middle = (w * w) // 2                               # the position's cell in the window
    reached = (targets & floor.unsqueeze(1)).reshape(m * t, x_size, y_size)   # (R, X, Y)
    passable = floor.repeat_interleave(t, dim=0)                               # (R, X, Y)
    offsets = torch.arange(w, device=device) - radius
    xs = positions[:, 0].long().repeat_interleave(t)[:, None] + offsets        # (R, W)
    ys = positions[:, 1].long().repeat_interleave(t)[:, None] + offsets
    on_map = (((xs >= 0) & (xs < x_size))[:, :, None] &
              ((ys >= 0) & (ys < y_size))[:, None, :]).flatten(1)              # (R, W*W)
    cells = (xs.clamp(0, x_size - 1)[:, :, None] * y_size +
             ys.clamp(0, y_size - 1)[:, None, :]).flatten(1)                   # (R, W*W)
    unreached = x_size * y_size + radius + 1                                  # above any d
    # d is kept for the window's cells only; a search leaves the batch once it is done
    dist = torch.where(reached.flatten(1).gather(1, cells) & on_map, 0, unreached)
    active = torch.arange(m * t, device=device)
    step = 0
    while active.numel():
        step += 1
        grown = grow_step(reached, passable)
        hit = grown.flatten(1).gather(1, cells) & on_map
        mine = dist[active]
        mine = torch.where(hit & (mine == unreached), step, mine)
        dist[active] = mine
        at_agent = mine[:, middle]
        done = ((at_agent < unreached) & (step - at_agent >= radius)) | \
            ~(grown != reached).flatten(1).any(1)
        reached = grown
        if bool(done.any()):
            keep = ~done
            active, reached, passable = active[keep], reached[keep], passable[keep]
            cells, on_map = cells[keep], on_map[keep]
    at_agent = dist[:, middle:middle + 1]
    out = ((at_agent - dist).float() / radius).clamp(-1.0, 1.0)
    out = torch.where(dist >= unreached, -1.0, out)
    out = torch.where(at_agent >= unreached, 0.0, out)
    return out.view(m, t, w, w)


class SfdaNet(nn.Module):
    """sfDA6-X / sfDA7-X with an IQN head, G ensemble members (one per independent learner)."""

    def __init__(self, config: ModelConfig, n_local_channels: int, view_size: int,
                 grid_shape: tuple[int, int], n_members: int = 1, adc_scale: float = 1.0,
                 n_actions: int = N_ACTIONS):
        super().__init__()
        self.config = config
        self.kind = config.kind
        self.n_members = n_members
        self.grid_shape = tuple(int(s) for s in grid_shape)
        self.n_local_channels = n_local_channels
        self.view_size = view_size
        self.adc_scale = float(adc_scale)
        self.n_actions = n_actions
        self.streams_order = stream_names(config.kind, config.memory, config.map_stream)
        self.has_memory = 'memory' in self.streams_order
        self.has_map = 'map' in self.streams_order
        self.has_team_stream = 'team' in self.streams_order
        self.map_independent = bool(config.working_grid)
        if self.map_independent:
            self.grid_shape = tuple(int(v) for v in config.working_grid)
        # local_planes: the windows of the DC (, ADC, own memory) planes join the local channels
        self.local_plane_names = tuple(n for n in self.streams_order
                                       if n not in ('position', 'map', 'team')) \
            if config.local_planes else ()
        self.context_scales = tuple(int(k) for k in config.context_scales)
        self.frontier_paths = bool(config.frontier_paths)
        self.path_gradients = bool(config.path_gradients)
        self.object_paths = bool(config.object_paths)
        width = stream_width(config)
        self.streams = nn.ModuleDict({name: ConditionalStream(n_members, self.grid_shape,
                                                              config, width)
                                      for name in self.streams_order})
        d = config.embed_dim
        self.phi = BLinear(n_members, width * len(self.streams_order), d)
        p = config.local_patch
        assert view_size % p == 0, (view_size, p)
        self.local_embed = BLinear(n_members, self.n_view_channels * p * p, d)
        self.local = Encoder(n_members, (view_size // p) ** 2, d, config.local_layers,
                             config.n_heads, config.mlp_ratio, learned_cls=False)
        self.tau_embed = BLinear(n_members, config.n_cosines, d)
        self.value1 = BLinear(n_members, d, config.dueling_hidden)
        self.value2 = BLinear(n_members, config.dueling_hidden, 1)
        self.adv1 = BLinear(n_members, d, config.dueling_hidden)
        self.adv2 = BLinear(n_members, config.dueling_hidden, n_actions)

    @property
    def n_view_channels(self) -> int:
        """Channels of the local encoder's input: the local view's, one per local plane and
        CONTEXT_CHANNELS per context scale, then PATH_CHANNELS each for model.frontier_paths,
        model.path_gradients and model.object_paths, in that order."""
        return (self.n_local_channels + len(self.local_plane_names)
                + CONTEXT_CHANNELS * len(self.context_scales)
                + PATH_CHANNELS * sum(getattr(self, name) for name in PATH_FEATURES))

    # -------------------------------------------------------------------------- stages
    def _stream(self, name: str, planes, want_saliency: bool):
        stream = self.streams[name]
        if isinstance(planes, Planes):
            planes = Planes(to_working_grid(planes.table, self.grid_shape), planes.index)
        elif not isinstance(planes, EncodedPlanes):
            planes = to_working_grid(planes, self.grid_shape)
        if isinstance(planes, EncodedPlanes):
            vectors = planes.vectors
            return torch.gather(vectors, 1, planes.index.unsqueeze(-1).expand(
                -1, -1, vectors.shape[-1])), None
        if isinstance(planes, Planes):
            # Encode each member's distinct planes once (padded to the largest count).
            uniques = [torch.unique(row, return_inverse=True) for row in planes.index]
            width = max(len(u) for u, _ in uniques)
            ids = torch.stack([torch.cat([u, u[:1].expand(width - len(u))]) for u, _ in uniques])
            inverse = torch.stack([inv for _, inv in uniques])                 # (G, B)
            vectors, sal = stream(planes.table[ids], want_saliency)            # (G, U, C)
            gathered = torch.gather(vectors, 1, inverse.unsqueeze(-1).expand(
                -1, -1, vectors.shape[-1]))
            if sal is not None:
                sal = torch.gather(sal, 1, inverse.view(*inverse.shape, 1, 1).expand(
                    -1, -1, sal.shape[2], sal.shape[3]))
            return gathered, sal
        return stream(planes, want_saliency)

    def encode_planes(self, name: str, table: torch.Tensor) -> torch.Tensor:
        """Stream `name` ('dc', 'adc' or 'map') applied to every plane of a table (U, X, Y)
        (of any map for a map-independent network: resampled to its working grid).

        Returns (G, U, C_m), to pass as EncodedPlanes(vectors, index) while the weights do
        not change (the learner does this for the target network between syncs).
        """
        if name == 'adc':
            table = table / self.adc_scale
        g = self.n_members
        table = to_working_grid(table, self.grid_shape)
        vectors, _ = self.streams[name](table.unsqueeze(0).expand(g, -1, -1, -1))
        return vectors

    @staticmethod
    def map_shape_of(planes) -> tuple[int, int] | None:
        """(X, Y) of the map dense planes or a Planes table were drawn on; None if encoded."""
        if isinstance(planes, EncodedPlanes) or planes is None:
            return None
        table = planes.table if isinstance(planes, Planes) else planes
        return tuple(int(v) for v in table.shape[-2:])

    def check_map(self, map_shape: tuple[int, int] | None) -> None:
        """ValueError unless this network plays a map of this shape."""
        if map_shape is not None and not self.map_independent and \
                tuple(map_shape) != self.grid_shape:
            raise ValueError(f'this network was built for a {self.grid_shape} map, not '
                             f'{tuple(map_shape)} (model.working_grid makes one that plays '
                             'any map)')

    def conditional(self, positions: torch.Tensor, dc, adc=None, want_saliency: bool = False,
                    memory: torch.Tensor | None = None, walls=None):
        """The conditional module: v^sal (G, B, sum C_m) and per-stream saliency.

        positions are cells of the map the planes were drawn on; a map-independent network
        (model.working_grid) resamples them and the planes to its grid.
        memory: (G, B, X, Y) seen-memory planes, for a model with model.memory only ('both':
            (G, B, 2, X, Y), own then team).
        walls: (G, B, X, Y) or Planes of the map's walls, for a model with model.map_stream.
        """
        vectors = []
        saliency = {}
        map_shape = self.map_shape_of(dc)
        self.check_map(map_shape)
        cells = positions if map_shape is None else working_cells(positions, map_shape,
                                                                  self.grid_shape)
        v, saliency['position'] = self.streams['position'].forward_positions(
            cells, want_saliency)
        vectors.append(v)
        v, saliency['dc'] = self._stream('dc', dc, want_saliency)
        vectors.append(v)
        if self.kind == 'sfda7':
            if adc is None:
                raise ValueError('an sfda7 model needs the ADC planes')
            if isinstance(adc, Planes):
                adc = Planes(adc.table / self.adc_scale, adc.index)
            elif not isinstance(adc, EncodedPlanes):
                adc = adc / self.adc_scale
            v, saliency['adc'] = self._stream('adc', adc, want_saliency)
            vectors.append(v)
        if self.has_memory:
            if memory is None:
                raise ValueError('a model with model.memory needs the memory planes')
            own, team = self.split_memory(memory)
            v, saliency['memory'] = self._stream('memory', own, want_saliency)
            vectors.append(v)
        if self.has_map:
            if walls is None:
                raise ValueError('a model with model.map_stream needs the wall planes')
            v, saliency['map'] = self._stream('map', walls, want_saliency)
            vectors.append(v)
        if self.has_team_stream:
            v, saliency['team'] = self._stream('team', team, want_saliency)
            vectors.append(v)
        return torch.cat(vectors, dim=-1), saliency

    def split_memory(self, memory: torch.Tensor):
        """The memory planes -> (own (G, B, X, Y), team (G, B, X, Y) or None): a 'both'
        model's are (G, B, 2, X, Y); any other's are the own memory alone."""
        if not self.has_team_stream:
            return memory, None
        if memory.dim() != 5 or memory.shape[2] != 2:
            raise ValueError("model.memory 'both' needs (G, B, 2, X, Y) memory planes, not "
                             f'{tuple(memory.shape)}')
        return memory[:, :, 0], memory[:, :, 1]

    def embed_state(self, local_view: torch.Tensor, positions: torch.Tensor, dc, adc=None,
                    want_saliency: bool = False, memory: torch.Tensor | None = None,
                    walls=None):
        """State embedding h^0_{L_L}.

        Args:
            local_view: (G, B, C, R, R) float.
            positions: (G, B, 2) int [x, y].
            dc: (G, B, X, Y) float or Planes.
            adc: same, or None for sfda6 (ignored by sfda6).
            memory: (G, B, X, Y) float seen-memory planes (models with model.memory).
            walls: (G, B, X, Y) float or Planes of the map's walls (model.map_stream).
        Returns:
            (G, B, d) and a saliency dict {stream name: (G, B, heads, I_m + 1),
            'local': (G, B, heads, I_L + 1)} (values None unless want_saliency).
        """
        g, b = local_view.shape[:2]
        assert local_view.shape[2:] == (self.n_local_channels, self.view_size,
                                        self.view_size), local_view.shape
        assert positions.shape == (g, b, 2), positions.shape
        v_sal, saliency = self.conditional(positions, dc, adc, want_saliency, memory, walls)
        local_view = self.with_local_planes(local_view, positions, dc, adc, memory, walls)
        h, saliency['local'] = self.embed_local(local_view, v_sal, want_saliency)
        return h, saliency

    def with_local_planes(self, local_view: torch.Tensor, positions: torch.Tensor, dc, adc=None,
                          memory: torch.Tensor | None = None, walls=None) -> torch.Tensor:
        """The local view (G, B, C, R, R) with the R x R windows of the DC, ADC (/ adc_scale)
        and memory planes around each position appended as channels (model.local_planes),
        then the context windows (model.context_scales, context_windows); cells off the map
        read 0. Unchanged without either.

        dc / adc / walls: dense (G, B, X, Y) or Planes; memory: dense (G, B, X, Y) ('both':
        (G, B, 2, X, Y), whose own memory is the one windowed).
        """
        context = [self.context_windows(positions, dc, adc, memory, walls, local_view)] \
            if self.context_scales else []
        if not self.local_plane_names:
            return torch.cat([local_view] + context, dim=2) if context else local_view
        given = {'dc': dc, 'adc': adc,
                 'memory': None if memory is None else self.split_memory(memory)[0]}
        r = self.view_size
        half = r // 2
        pos = positions.long()
        offsets = torch.arange(r, device=pos.device)
        xs = pos[..., 0, None] + offsets                                        # (G, B, R)
        ys = pos[..., 1, None] + offsets
        map_shape = self.map_shape_of(dc) or self.grid_shape
        width = map_shape[1] + 2 * half
        index = (xs[..., :, None] * width + ys[..., None, :]).flatten(2)         # (G, B, R*R)
        windows = []
        for name in self.local_plane_names:
            planes = given[name]
            if planes is None:
                raise ValueError(f'model.local_planes needs the {name} planes')
            if isinstance(planes, EncodedPlanes):
                raise ValueError('model.local_planes needs the planes themselves, not their '
                                 'encodings')
            if isinstance(planes, Planes):
                padded = F.pad(planes.table.float(), (half, half, half, half))  # (U, X', Y')
                padded = padded[planes.index]                                  # (G, B, X', Y')
            else:
                padded = F.pad(planes.float(), (half, half, half, half))
            if name == 'adc':
                padded = padded / self.adc_scale
            window = torch.gather(padded.flatten(2), 2, index)
            windows.append(window.view(*pos.shape[:2], 1, r, r))
        return torch.cat([local_view] + windows + context, dim=2)

    def context_windows(self, positions: torch.Tensor, dc, adc, memory: torch.Tensor,
                        walls, local_view: torch.Tensor | None = None) -> torch.Tensor:
        """The context channels (model.context_scales): (G, B, 3 S, R, R) for S scales, then
        the PATH_CHANNELS of model.frontier_paths (frontier_closeness over the widest window),
        then those of model.path_gradients (path_gradient over the whole map), then those of
        model.object_paths (path_gradient toward the objects of local_view).

        For scale k, block (i, j) covers the k x k cells starting at (x - (k R - 1) / 2 + i k,
        y - (k R - 1) / 2 + j k) around the agent's cell (x, y), so the middle block is
        centred on it; each block holds the means over its cells of floor (not a wall, 0 off
        the map), floor to explore in the DC and floor to explore in the open area (the ADC at
        its lowest over the floor), to explore = 1 - the memory plane (the team's for 'both').
        Only the cells of the widest window are read (one gather per plane), the narrower
        scales are its middle.

        positions (G, B, 2) int map cells; dc / adc / walls dense (G, B, X, Y) or Planes;
        memory (G, B, X, Y) ('both': (G, B, 2, X, Y)); local_view (G, B, C, R, R), the
        observation's own channels (model.object_paths reads its other agents and objects).
        """
        if walls is None or memory is None or adc is None:
            raise ValueError('model.context_scales needs the wall, memory and ADC planes')
        if self.object_paths and local_view is None:
            raise ValueError('model.object_paths needs the local view')
        if self.has_team_stream:
            memory = self.split_memory(memory)[1]
        g, b = positions.shape[:2]
        x_size, y_size = memory.shape[-2:]
        r = self.view_size
        widest = max(self.context_scales) * r
        offsets = torch.arange(widest, device=positions.device) - widest // 2
        pos = positions.long()
        xs, ys = pos[..., 0, None] + offsets, pos[..., 1, None] + offsets       # (G, B, W)
        inside = (((xs >= 0) & (xs < x_size))[..., :, None] &
                  ((ys >= 0) & (ys < y_size))[..., None, :]).flatten(2)        # (G, B, W*W)
        cells = (xs.clamp(0, x_size - 1)[..., :, None] * y_size +
                 ys.clamp(0, y_size - 1)[..., None, :]).flatten(2)             # (G, B, W*W)

        def window(planes) -> torch.Tensor:
            """The widest window of dense (G, B, X, Y) planes or Planes: (G, B, W*W)."""
            if isinstance(planes, EncodedPlanes):
                raise ValueError('model.context_scales needs the planes themselves, not '
                                 'their encodings')
            if isinstance(planes, Planes):
                table, rows = planes.table, planes.index
            else:
                table = planes.reshape(g * b, x_size, y_size)
                rows = torch.arange(g * b, device=cells.device).view(g, b)
            flat = table.reshape(-1).float()
            return flat[rows.long()[..., None] * (x_size * y_size) + cells]

        def dense(planes) -> torch.Tensor:
            return (planes.table[planes.index] if isinstance(planes, Planes) else planes).float()
        floor_everywhere = dense(walls) < 0.5                                  # (G, B, X, Y)
        adc_everywhere = dense(adc)                                            # (G, B, X, Y)
        lowest = torch.where(floor_everywhere, adc_everywhere, torch.full_like(
            floor_everywhere, math.inf, dtype=torch.float32)).amin(dim=(-2, -1))  # (G, B)
        floor = (1.0 - window(walls)) * inside
        todo = (1.0 - window(memory)) * floor
        in_dc = window(dc) > 0                                                 # bool
        open_area = window(adc) <= lowest[..., None]
        stack = torch.stack([floor, todo * in_dc, todo * open_area], dim=2)   # (G, B, 3, W*W)
        stack = stack.view(g, b, CONTEXT_CHANNELS, widest, widest)
        out = []
        for k in self.context_scales:
            start = (widest - k * r) // 2
            part = stack[..., start:start + k * r, start:start + k * r]
            out.append(part.reshape(g, b, CONTEXT_CHANNELS, r, k, r, k).mean(dim=(-3, -1)))
        if self.frontier_paths:
            stale = todo > 1.0 - EXPLORE_BELOW           # floor whose memory reads below it
            targets = torch.stack([stale & in_dc, stale & open_area], dim=2)
            near = frontier_closeness((floor > 0.5).view(g * b, widest, widest),
                                      targets.view(g * b, PATH_CHANNELS, widest, widest),
                                      (widest - r) // 2)
            out.append(near.view(g, b, PATH_CHANNELS, r, r))
        if self.path_gradients:
            stale = (dense(memory) < EXPLORE_BELOW) & floor_everywhere        # (G, B, X, Y)
            open_everywhere = adc_everywhere <= lowest[..., None, None]
            targets = torch.stack([stale & (dense(dc) > 0), stale & open_everywhere], dim=2)
            toward = path_gradient(floor_everywhere.reshape(g * b, x_size, y_size),
                                   targets.view(g * b, PATH_CHANNELS, x_size, y_size),
                                   pos.reshape(g * b, 2), r // 2)
            out.append(toward.view(g, b, PATH_CHANNELS, r, r))
        if self.object_paths:
            # the view's objects of the DC / open area as targets, its other agents as walls
            start = (widest - r) // 2
            part = slice(start, start + r)
            areas = torch.stack([in_dc, open_area], dim=2).view(
                g, b, PATH_CHANNELS, widest, widest)[..., part, part]           # (G, B, 2, R, R)
            c = self.n_local_channels
            seen = local_view[:, :, c - 1:c] > 0.5                               # objects
            others = local_view[:, :, 1:c - 2].sum(dim=2) > 0.5                  # (G, B, R, R)
            view_cells = cells.view(g, b, widest, widest)[..., part, part].reshape(g * b, -1)
            view_inside = inside.view(g, b, widest, widest)[..., part, part].reshape(g * b, -1)
            # off-map view cells share their clamped index with a map cell: added, not set
            wanted = (seen & areas).reshape(g * b, PATH_CHANNELS, -1) & view_inside[:, None]
            targets = torch.zeros(g * b, PATH_CHANNELS, x_size * y_size,
                                  device=cells.device).scatter_add_(
                2, view_cells[:, None].expand_as(wanted), wanted.float()) > 0
            blocked = torch.zeros(g * b, x_size * y_size, device=cells.device).scatter_add_(
                1, view_cells, (others.reshape(g * b, -1) & view_inside).float()) > 0
            passable = floor_everywhere.reshape(g * b, -1) & ~blocked
            toward = path_gradient(passable.view(g * b, x_size, y_size),
                                   targets.view(g * b, PATH_CHANNELS, x_size, y_size),
                                   pos.reshape(g * b, 2), r // 2)
            out.append(toward.view(g, b, PATH_CHANNELS, r, r))
        return torch.cat(out, dim=2)

    def embed_local(self, local_view: torch.Tensor, v_sal: torch.Tensor,
                    want_saliency: bool = False):
        """phi(v^sal) prepended to the embedded local view, through the local encoder.

        local_view (G, B, C, R, R) float, v_sal (G, B, sum C_m) -> h (G, B, d) and the local
        saliency (G, B, heads, I_L + 1) or None.
        """
        g, b = local_view.shape[:2]
        cls = self.phi(v_sal)                                                  # (G, B, d)
        p = self.config.local_patch
        r = self.view_size
        channels = local_view.shape[2]
        patches = local_view.reshape(g, b, channels, r // p, p, r // p, p)
        patches = patches.permute(0, 1, 3, 5, 2, 4, 6).reshape(g, b, (r // p) ** 2, -1)
        return self.local(self.local_embed(patches), cls, want_saliency)

    def head(self, h: torch.Tensor, taus: torch.Tensor) -> torch.Tensor:
        """IQN dueling head: h (G, B, d), taus (G, B, T) -> quantiles (G, B, T, A)."""
        assert taus.shape[:2] == h.shape[:2], (taus.shape, h.shape)
        phi_tau = F.relu(self.tau_embed(cosine_basis_functions(taus, self.config.n_cosines)))
        x = h.unsqueeze(2) * phi_tau                                           # (G, B, T, d)
        value = self.value2(F.relu(self.value1(x)))                            # (G, B, T, 1)
        adv = self.adv2(F.relu(self.adv1(x)))                                  # (G, B, T, A)
        return value + adv - adv.mean(dim=-1, keepdim=True)

    def forward(self, local_view: torch.Tensor, positions: torch.Tensor, dc, adc,
                taus: torch.Tensor, want_saliency: bool = False,
                memory: torch.Tensor | None = None, walls=None):
        """Quantiles Z_tau(s, a): (G, B, T, A); with want_saliency also the saliency dict."""
        h, saliency = self.embed_state(local_view, positions, dc, adc, want_saliency, memory,
                                       walls)
        quantiles = self.head(h, taus)
        return (quantiles, saliency) if want_saliency else quantiles

    # ------------------------------------------------------------------------ helpers
    def set_matmul_precision(self, precision: str) -> 'SfdaNet':
        """'float32' (exact) or 'bfloat16' (bf16 matmul operands, float32 everything else)."""
        if precision not in ('float32', 'bfloat16'):
            raise ValueError(f'matmul precision {precision!r}: expected float32 or bfloat16')
        dtype = None if precision == 'float32' else torch.bfloat16
        for module in self.modules():
            if isinstance(module, BLinear):
                module.matmul_dtype = dtype
        return self

    def member(self, index: int) -> 'SfdaNet':
        """A single-member (G = 1) copy of member `index` (a policy for one agent)."""
        net = SfdaNet(self.config, self.n_local_channels, self.view_size, self.grid_shape, 1,
                      self.adc_scale, self.n_actions)
        state = {k: v[index:index + 1].clone() for k, v in self.state_dict().items()}
        net.load_state_dict(state)
        return net


class ConditionalCache:
    """Acting with a network whose weights no longer change: v^sal from tables.

    A sample's v^sal depends only on its member, the agent's cell, its DC plane and (sfDA7)
    its ADC plane. So the position stream runs once for every cell of the map, each distinct
    (member, DC) and (member, ADC) plane is encoded once when first seen, and a step runs only
    phi, the local encoder and the IQN head. Equal to the network's forward up to float
    rounding (tested). For acting with fixed weights (the policy nodes), never for a network
    being trained: build a new cache after the weights change.
    """

    def __init__(self, net: SfdaNet, max_planes: int = 512):
        self.net = net
        self.max_planes = max_planes
        self.device = next(net.parameters()).device
        x, y = net.grid_shape
        cells = torch.cartesian_prod(torch.arange(x), torch.arange(y)).to(self.device)
        with torch.inference_mode():
            table, _ = net.streams['position'].forward_positions(
                cells.unsqueeze(0).expand(net.n_members, -1, -1))
        self.position_table = table                                       # (G, X * Y, C_m)
        self.plane_vectors = {}     # (stream, member, plane bytes) -> (C_m,)

    def _plane_vector(self, name: str, member: int, plane) -> torch.Tensor:
        plane = np.ascontiguousarray(plane, dtype=np.float32)
        key = (name, member, plane.tobytes())
        vector = self.plane_vectors.get(key)
        if vector is None:
            if len(self.plane_vectors) >= self.max_planes:
                self.plane_vectors.clear()      # a scenario that keeps drawing new planes
            with torch.inference_mode():
                vectors = self.net.encode_planes(
                    name, torch.tensor(plane, device=self.device).unsqueeze(0))  # (G, 1, C_m)
            vector = self.plane_vectors[key] = vectors[member, 0]
        return vector

    def v_sal(self, positions, dc, adc=None, memory=None, walls=None) -> torch.Tensor:
        """positions (G, B, 2) int, dc (G, B, X, Y), adc like dc or None, memory like dc
        (models with model.memory; it changes every step, so it is encoded, not cached),
        walls like dc (models with model.map_stream) (numpy) -> v^sal (G, B, sum C_m), as
        SfdaNet.conditional computes it."""
        positions = np.array(positions, dtype=np.int64)             # a writable copy
        g, b, _ = positions.shape
        assert g == self.net.n_members, (g, self.net.n_members)
        map_shape = tuple(np.shape(dc)[-2:])
        self.net.check_map(map_shape)
        cells = working_cells(torch.from_numpy(positions), map_shape, self.net.grid_shape)
        cells = (cells[..., 0] * self.net.grid_shape[1] + cells[..., 1]).to(self.device)
        parts = [torch.gather(self.position_table, 1, cells.unsqueeze(-1).expand(
            -1, -1, self.position_table.shape[-1]))]
        names = [('dc', dc)]
        if self.net.kind == 'sfda7':
            if adc is None:
                raise ValueError('an sfda7 model needs the ADC planes')
            names.append(('adc', adc))
        for name, planes in names:
            parts.append(torch.stack([torch.stack([self._plane_vector(name, m, planes[m, k])
                                                   for k in range(b)]) for m in range(g)]))
        if self.net.has_memory:
            if memory is None:
                raise ValueError('a model with model.memory needs the memory planes')
            with torch.inference_mode():
                planes = torch.as_tensor(memory, dtype=torch.float32, device=self.device)
                own, team = self.net.split_memory(planes)
                parts.append(self.net._stream('memory', own, False)[0])
        if self.net.has_map:
            if walls is None:
                raise ValueError('a model with model.map_stream needs the wall planes')
            parts.append(torch.stack([torch.stack([self._plane_vector('map', m, walls[m, k])
                                                   for k in range(b)]) for m in range(g)]))
        if self.net.has_team_stream:
            with torch.inference_mode():
                parts.append(self.net._stream('team', team, False)[0])
        return torch.cat(parts, dim=-1)

    def __call__(self, local_view, positions, dc, adc, taus: torch.Tensor,
                 memory=None, walls=None) -> torch.Tensor:
        """Quantiles (G, B, T, A) of SfdaNet.forward; local_view (G, B, C, R, R) numpy or
        tensor, positions / dc / adc / memory / walls as in v_sal, taus (G, B, T)."""
        with torch.inference_mode():
            view = torch.as_tensor(local_view, dtype=torch.float32, device=self.device)
            if self.net.local_plane_names or self.net.context_scales:
                def dense(planes):
                    return None if planes is None else torch.as_tensor(
                        np.ascontiguousarray(planes, dtype=np.float32), device=self.device)
                view = self.net.with_local_planes(
                    view, torch.as_tensor(np.asarray(positions), device=self.device),
                    dense(dc), dense(adc), dense(memory), dense(walls))
            h, _ = self.net.embed_local(view, self.v_sal(positions, dc, adc, memory, walls))
            return self.net.head(h, taus)


def build_model(config: Config, grid_shape: tuple[int, int], n_local_channels: int,
                n_members: int | None = None) -> SfdaNet:
    """The network a config describes; n_members defaults to N (independent) or 1 (shared)."""
    if n_members is None:
        n_members = 1 if config.learner.shared_params else config.game.n_agents
    adc_scale = config.model.adc_scale or max(1, config.game.n_agents - 1)
    return SfdaNet(config.model, n_local_channels, config.game.view_size, grid_shape,
                   n_members, adc_scale)


def adapt_weights(weights: dict[str, torch.Tensor], source_channels: str, source_n_agents: int,
                  target: SfdaNet, target_channels: str,
                  member: int = 0) -> dict[str, torch.Tensor]:
    """Weights of a trained SfdaNet reshaped to start a network of another layout.

    Two changes are supported, alone or together: independent learners (G = N) to one
    shared network (G = 1), which takes learner `member`'s weights; and the paper's
    'per_agent' local view (C = N + 2: self, each other agent, walls, objects) to the
    N-independent 'self_others' view (C = 4: self, all others, walls, objects), whose
    "others" input weights are the mean of the N - 1 per-agent ones (the patch embedding is
    linear, so this keeps the layer's response to one other agent in any slot).

    Args:
        weights: state dict of the source net; every tensor is (G_src, ...).
        source_channels / target_channels: 'per_agent' or 'self_others'.
        source_n_agents: N of the source, which sets its channel count.
        target: a net of the wanted layout (its shapes are the contract).
    Returns:
        a state dict that target.load_state_dict accepts.
    """
    wanted = target.state_dict()
    out = {}
    for name, want in wanted.items():
        have = weights[name]
        if have.shape[0] != want.shape[0]:
            if want.shape[0] != 1 or not 0 <= member < have.shape[0]:
                raise ValueError(f'{name}: cannot take {tuple(want.shape)} from '
                                 f'{tuple(have.shape)} (member {member})')
            have = have[member:member + 1]
        if name == 'local_embed.weight' and source_channels != target_channels:
            if (source_channels, target_channels) != ('per_agent', 'self_others'):
                raise ValueError(f'cannot adapt a {source_channels!r} view to {target_channels!r}')
            g, _, d = have.shape
            per_channel = have.reshape(g, source_n_agents + 2, -1, d)      # (G, C, p*p, d)
            others = per_channel[:, 1:source_n_agents].mean(dim=1, keepdim=True)
            have = torch.cat([per_channel[:, :1], others, per_channel[:, -2:]], dim=1)
            have = have.reshape(g, -1, d)
        if have.shape != want.shape:
            raise ValueError(f'{name}: {tuple(have.shape)} does not fit {tuple(want.shape)}')
        out[name] = have.clone()
    return out


def map_independent_start(weights: dict[str, torch.Tensor],
                          target: SfdaNet) -> dict[str, torch.Tensor]:
    """Weights of a fixed-map SfdaNet to start a map-independent one (model.working_grid) of
    the same streams, widths and token counts, plus a new map stream (model.map_stream):
    start_with_new_streams for the map stream, if the target has one."""
    return start_with_new_streams(weights, target, ('map',) if target.has_map else ())


def start_with_new_streams(weights: dict[str, torch.Tensor], target: SfdaNet,
                           new_streams: tuple[str, ...],
                           new_view_channels: int = 0) -> dict[str, torch.Tensor]:
    """Weights of an SfdaNet to start `target`, which has the same streams, widths and token
    counts plus the conditional streams `new_streams` (e.g. 'map' for model.map_stream, 'team'
    for a 'seen' memory going to 'both') and `new_view_channels` more channels last in the
    local encoder's input (model.context_scales).

    Every tensor of the source is taken as it is; a new stream keeps the target's fresh
    initialisation and phi's rows for it start at zero, and so do the local embedding's rows
    for the new channels, so the started network first acts as the source does (a new input
    is ignored until it learns).
    Returns a state dict that target.load_state_dict accepts; ValueError if a shape differs.
    """
    width = stream_width(target.config)
    old = [name for name in target.streams_order if name not in new_streams]
    out = {}
    for name, want in target.state_dict().items():
        if any(name.startswith(f'streams.{stream}.') for stream in new_streams):
            out[name] = want.clone()
            continue
        have = weights.get(name)
        if have is None:
            raise ValueError(f'{name}: missing from the source weights')
        if name == 'phi.weight' and new_streams and have.shape[1] == width * len(old):
            rows = []                     # phi's input rows, stream by stream (G, C_m, d)
            for stream in target.streams_order:
                if stream in new_streams:
                    rows.append(torch.zeros(have.shape[0], width, have.shape[2],
                                            dtype=have.dtype))
                else:
                    k = old.index(stream)
                    rows.append(have[:, k * width:(k + 1) * width])
            have = torch.cat(rows, dim=1)
        if name == 'local_embed.weight' and new_view_channels:
            p = target.config.local_patch
            have = torch.cat([have, torch.zeros(have.shape[0], new_view_channels * p * p,
                                                have.shape[2], dtype=have.dtype)], dim=1)
        if have.shape != want.shape:
            raise ValueError(f'{name}: {tuple(have.shape)} does not fit {tuple(want.shape)}')
        out[name] = have.clone()
    return out
