"""The decision makers of a policy node, without ROS: scripted baselines and networks.

- `ScriptedBrain`: a core scripted baseline (random, greedy, adc_greedy) for one agent.
- `ModelBrain`: one sfDA6-X / sfDA7-X network, greedy over the IQN quantile means (with the
  optional loop guard of core.loops).
- `TeamBatch`: the model brains of several agents composed in one process, run as one ensemble
  forward pass per state.
- `checkpoint_brain` / `untrained_brain`: a ModelBrain from a checkpoint or with random weights.

Every brain answers `act(agent, walls, objects, positions, dc, adc, reserved=None) -> action`
with walls, objects, dc: (X, Y) bool, positions: (N, 2) int, adc: (X, Y) float32; reserved:
(K, 2) int, the cells a fleet_bridge's decision request reserved, or None (the sim's states). A
model brain given them does not pick a move the bridge would refuse (core.guards.taken_moves)
while another is open; a scripted one plans around the robots it sees and ignores them.

torch and the model modules are imported where a model brain is built, not at module import:
a policy node with a scripted baseline starts without loading torch.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from sfda_ros.core.baselines import ADC_POLICIES, make_scripted_policy
from sfda_ros.core.errors import CheckpointError
from sfda_ros.core.game import ACTION_DELTAS
from sfda_ros.core.guards import PAPER_EXECUTION


class ScriptedBrain:
    """A core scripted baseline (core.baselines.SCRIPTED_POLICIES) deciding for one agent.

    The core policy acts for all N agents; a policy node knows only its own DC and ADC, so it
    passes them in every slot and keeps its own agent's action. Its random stream (seeded like
    the core's) advances exactly as in a joint core call, so with the same seed a team of nodes
    replays a core rollout. The local scripts keep their memory per slot, and the slot of the
    node's agent sees exactly that agent's history; a new episode (the agent back on its start
    cell, not next to its last one) starts it afresh.
    """

    def __init__(self, name: str, seed: int):
        self.policy = make_scripted_policy(name, seed)
        self.needs_adc = name in ADC_POLICIES
        self.name = name
        self.n_agents = None

    def act(self, agent: int, walls, objects, positions, dc, adc, reserved=None) -> int:
        n = len(positions)
        dcs = np.broadcast_to(dc, (1, n) + dc.shape)
        adcs = np.broadcast_to(adc, (1, n) + adc.shape)
        actions = self.policy.act(walls, objects[None], positions[None], dcs, adcs)
        return int(actions[0, agent])


def on_map(grid: np.ndarray, map_shape: tuple[int, int]) -> np.ndarray:
    """A (W_X, W_Y) working-grid map (model.working_grid) read at the cells of a (X, Y) map:
    each cell takes the value of the working cell holding its centre. Unchanged if equal."""
    if tuple(grid.shape) == tuple(map_shape):
        return grid
    xs = ((2 * np.arange(map_shape[0]) + 1) * grid.shape[0]) // (2 * map_shape[0])
    ys = ((2 * np.arange(map_shape[1]) + 1) * grid.shape[1]) // (2 * map_shape[1])
    return grid[np.ix_(xs, ys)]


class ModelBrain:
    """A single-agent sfDA6-X / sfDA7-X network (G = 1), greedy over the IQN quantile means.

    It acts through the core's ConditionalCache: the conditional module of a frozen network is
    a table lookup (every cell, each DC / ADC plane once), so a decision runs only phi, the
    local encoder and the IQN head.
    """

    def __init__(self, net, config, seed: int, device: str):
        import torch
        self.torch = torch
        self.net = net.to(device).eval()
        self._cache = None
        self.config = config
        self.device = device
        self.needs_adc = net.kind == 'sfda7'
        self.team_size = None       # N of the team it plays in (set by fit_team)
        self.adc_factor = 1.0       # ADC multiplier so the net sees its trained input range
        self.n_taus = config.learner.n_action_quantiles
        self.generator = torch.Generator(device=device).manual_seed(seed)
        self.name = net.kind
        self.execution = PAPER_EXECUTION    # core.guards options (set_execution)
        self.walls = None
        self.guards = None          # core.guards.Guards of this agent, when any is enabled
        self.seen = None            # core.observation.SeenMemory (networks with a memory)
        self.last_inputs = None     # (position, DC, ADC, memory, walls) of the last decision

    @property
    def cache(self):
        """The network's ConditionalCache, built at its first use: composed nodes decide in
        TeamBatch's, and building one (a table of every cell) took 0.12 s a node at start-up."""
        if self._cache is None:
            from sfda_ros.core.model import ConditionalCache
            self._cache = ConditionalCache(self.net)
        return self._cache

    @cache.setter
    def cache(self, cache) -> None:
        self._cache = cache

    def enable_loop_guard(self, memory: int) -> None:
        self.set_execution(dataclasses.replace(self.execution, loop_guard=True,
                                               loop_memory=memory))

    def enable_area_guards(self, walls: np.ndarray, dc_guard: bool = True,
                           gap_guard: bool = False) -> None:
        """Guard this agent's area (core.dc_guard) on the map with these walls (X, Y):
        dc_guard holds an instructed agent to its DC, gap_guard an uninstructed one to the area
        no other DC covers."""
        self.set_execution(dataclasses.replace(self.execution, dc_guard=dc_guard,
                                               gap_guard=gap_guard), walls)

    def set_execution(self, execution, walls: np.ndarray | None = None) -> None:
        """Play with the guards of `execution` (core.guards.Execution) from the next decision
        on; `walls` (X, Y) once the map is known (the area guards need it). The loop guard's
        history starts afresh."""
        from sfda_ros.core.guards import Guards
        if walls is not None:
            self.walls = np.asarray(walls, dtype=bool)
        self.execution = execution.for_network(self.net.has_memory)
        walls = self.walls if self.walls is not None else np.zeros(self.net.grid_shape, bool)
        self.guards = Guards(self.execution, 1, 1, walls)

    def avoid(self, agent: int, positions, dc, adc, objects=None, reserved=None, walls=None):
        """(1, 1, A) bool tensor of the moves the guards forbid now, or None.
        positions (N, 2); dc, adc, objects, walls (X, Y) of this agent; reserved (K, 2) or
        None: a fleet_bridge's request, whose refused moves (core.guards.taken_moves) on these
        walls are avoided."""
        taken = None
        if reserved is not None and walls is not None:
            from sfda_ros.core.guards import taken_moves
            taken = taken_moves(agent, positions, walls, reserved)[None, None]
        if self.guards is None or not self.guards.active:
            return None if taken is None else self.torch.as_tensor(taken)
        here = positions[agent][None, None]                                  # (1, 1, 2)
        mask = self.guards.avoid(here, dc[None, None], None if adc is None else adc[None, None],
                                 None if objects is None else objects[None], taken)
        return None if mask is None else self.torch.as_tensor(mask)

    def record(self, action: int) -> None:
        if self.guards is not None:
            self.guards.record(np.array([[action]]))

    def fit_team(self, n_agents: int, path: str) -> None:
        """Check that this network can drive a team of n_agents (CheckpointError otherwise)
        and set the ADC factor: an N-independent net reads ADC / (N - 1) of its team."""
        if n_agents == self.team_size:
            return
        from sfda_ros.core.checkpoint import check_team, team_adc_scale
        check_team(self.config, 1, n_agents, path)
        self.adc_factor = self.net.adc_scale / team_adc_scale(self.config, n_agents)
        self.team_size = n_agents

    def inputs(self, agent: int, walls, objects, positions, dc, adc, with_view: bool = True):
        """numpy (local view (1, 1, C, R, R), position (1, 1, 2), DC, ADC (1, 1, X, Y) or None,
        seen memory (1, 1, X, Y) or None, walls (1, 1, X, Y) float or None (model.map_stream)).
        Called once per decision: it advances the memory. with_view False: the local view is
        None (TeamBatch builds the views of a state's agents in one call)."""
        if self.needs_adc and self.adc_factor != 1.0:
            adc = adc * np.float32(self.adc_factor)
        view = self.local_view(walls, objects, positions, [agent]) if with_view else None
        memory = None
        if self.net.has_memory and (self.seen is None or
                                    self.seen.shape[2:] != tuple(np.shape(walls))):
            from sfda_ros.core.observation import make_memory
            self.seen = make_memory(self.net.config.memory, 1, 1, np.shape(walls),  # this map
                                    self.config.game.view_size)
        if self.seen is not None:
            self.seen.update(positions[agent][None, None], positions[None], adc[None, None])
            memory = self.seen.planes(self.net.config.memory_decay)
        out = (view, positions[agent][None, None], dc[None, None],
               adc[None, None] if self.needs_adc else None, memory,
               np.asarray(walls, np.float32)[None, None] if self.net.has_map else None)
        self.last_inputs = out[1:]
        return out

    def local_view(self, walls, objects, positions, agents) -> np.ndarray:
        """(1, M, C, R, R) local views of `agents` (M ids) in one state (core.observation)."""
        from sfda_ros.core.observation import local_views
        game = self.config.game
        return local_views(walls, objects[None], positions[None], game.view_size,
                           game.agent_channels, observers=agents)

    def saliency_maps(self) -> dict:
        """{stream: (X, Y) float32 in [0, 1]} for the last decision's inputs: where each
        conditional stream's saliency token attended (core.model.saliency_grid). One extra
        pass of the conditional module; {} before the first decision."""
        if self.last_inputs is None:
            return {}
        from sfda_ros.core.model import saliency_grid
        torch = self.torch

        def tensor(array, dtype):
            return None if array is None else torch.as_tensor(array, device=self.device).to(
                dtype)
        position, dc, adc, memory, walls = self.last_inputs
        with torch.no_grad():
            _, attention = self.net.conditional(
                tensor(position, torch.long), tensor(dc, torch.float32),
                tensor(adc, torch.float32), want_saliency=True,
                memory=tensor(memory, torch.float32), walls=tensor(walls, torch.float32))
        map_shape = tuple(np.shape(dc)[-2:])
        return {name: on_map(saliency_grid(a[0, 0], self.net.grid_shape,
                                           self.net.config.cond_patch), map_shape)
                for name, a in attention.items() if a is not None}

    def taus(self):
        """(1, 1, K) quantile fractions from this agent's own generator."""
        return self.torch.rand((1, 1, self.n_taus), generator=self.generator,
                               device=self.device)

    def act(self, agent: int, walls, objects, positions, dc, adc, reserved=None) -> int:
        from sfda_ros.core.iqn import greedy_actions
        view, position, dc_in, adc_in, memory, wall_plane = self.inputs(
            agent, walls, objects, positions, dc, adc)
        quantiles = self.cache(view, position, dc_in, adc_in, self.taus(),
                               memory, wall_plane)                         # (1, 1, T, A)
        action = int(greedy_actions(quantiles, self.avoid(agent, positions, dc, adc, objects,
                                                          reserved, walls))[0, 0])
        self.record(action)
        return action


class TeamBatch:
    """Composition with one forward pass: the model brains of the nodes in this process become
    the members of one ensemble network (the core's G axis), run once per state. Brains with
    the same weights (one shared-parameter checkpoint, the fleet's case) run as one network
    over a batch of just the agents that decide (the B axis): the cost follows the deciding
    agents, not the team size.

    Each agent keeps its own tau generator and draws from it when it decides, so the actions
    are those of the separate nodes.
    A node that has not answered within `flush_after` s of the first one of a state (waiting for
    its DC, say) is left out of that batch and acts on its own later.
    """

    def __init__(self, nodes, start_timer, flush_after: float = 0.02):
        """nodes: the members, each with `.agent`, `.brain`, `.walls` and
        `publish_action(stamp_ns, positions, action)`. start_timer(delay_s, callback): run
        `callback` once after `delay_s`; returns a function that cancels it."""
        self.nodes = nodes
        self.start_timer = start_timer
        self.flush_after = flush_after
        self.cache = None           # of the ensemble; members in node order
        self.shared = False         # one network for every member (the B axis)
        self.pending = {}           # agent -> (node, stamp, inputs, positions, avoid, objects)
        self.stamp = None
        self.cancel_timer = None

    def ready(self) -> bool:
        """Build the ensemble once every node has a model brain of the same kind."""
        if self.cache is not None:
            return True
        brains = [n.brain for n in self.nodes]
        if not all(isinstance(b, ModelBrain) for b in brains):
            return False
        if len({(b.net.kind, b.net.n_local_channels, b.net.grid_shape) for b in brains}) != 1:
            return False
        import torch
        from sfda_ros.core.model import ConditionalCache, SfdaNet
        first = brains[0].net
        states = [b.net.state_dict() for b in brains]
        self.shared = all(b.net is first for b in brains) or all(
            all(torch.equal(s[k], states[0][k]) for k in states[0]) for s in states[1:])
        if self.shared:
            self.cache = ConditionalCache(first)
            return True
        net = SfdaNet(first.config, first.n_local_channels, first.view_size, first.grid_shape,
                      len(brains), first.adc_scale, first.n_actions)
        net.load_state_dict({k: torch.cat([s[k] for s in states], dim=0) for k in states[0]})
        self.cache = ConditionalCache(net.to(brains[0].device).eval())
        return True

    def submit(self, node, stamp, objects, positions, dc, adc, reserved=None) -> bool:
        """Queue one node's decision (reserved as ModelBrain.act); False: the node must act
        on its own."""
        if not self.ready():
            return False
        if self.stamp is not None and stamp != self.stamp:
            self.decide()                       # a new state: finish the previous batch
        self.stamp = stamp
        inputs = node.brain.inputs(node.agent, node.walls, objects, positions, dc, adc,
                                   with_view=False)
        avoid = node.brain.avoid(node.agent, positions, dc, adc, objects, reserved, node.walls)
        self.pending[node.agent] = (node, stamp, inputs, positions, avoid, objects)
        if len(self.pending) == len(self.nodes):
            self.decide()
        elif self.cancel_timer is None:
            self.cancel_timer = self.start_timer(self.flush_after, self.decide)
        return True

    def decide(self) -> None:
        """One ensemble forward pass for the pending members; each publishes its action."""
        if self.cancel_timer is not None:
            self.cancel_timer()
            self.cancel_timer = None
        if not self.pending:
            return
        import torch
        from sfda_ros.core.iqn import greedy_actions
        pending, self.pending, self.stamp = self.pending, {}, None
        views = self.local_views(pending)
        if self.shared:
            self.decide_shared(pending, views)
            return
        template = next(iter(pending.values()))[2]
        stacked = [[] for _ in template]        # view, position, DC, ADC, memory, walls
        taus = []
        avoid = torch.zeros(len(self.nodes), 1, len(ACTION_DELTAS), dtype=torch.bool)
        view_like = next(iter(views.values()))
        for g, node in enumerate(self.nodes):
            entry = pending.get(node.agent)
            if entry and entry[4] is not None:
                avoid[g] = entry[4][0]
            if entry:
                inputs = (views[node.agent],) + entry[2][1:]
            else:                               # zeros in the slots of an absent member
                inputs = tuple(None if like is None else np.zeros_like(like)
                               for like in (view_like,) + template[1:])
            for column, value in zip(stacked, inputs):
                column.append(value)
            # a member that does not decide on this state draws no taus (as a separate node)
            taus.append(node.brain.taus() if entry else torch.zeros(
                1, 1, node.brain.n_taus, device=node.brain.device))
        view, position, dc, adc, memory, walls = (
            None if column[0] is None else np.concatenate(column) for column in stacked)
        quantiles = self.cache(view, position, dc, adc, torch.cat(taus),
                               memory, walls)                              # (G, 1, T, A)
        actions = greedy_actions(quantiles, avoid)[:, 0].tolist()
        for g, node in enumerate(self.nodes):
            entry = pending.get(node.agent)
            if entry:
                node.brain.record(actions[g])
                node.publish_action(entry[1], entry[3], actions[g])

    def local_views(self, pending: dict) -> dict:
        """{agent: (1, 1, C, R, R)} local views of the pending members: one call per state
        the members share (the same walls, objects and positions arrays: share_state converts
        a state once), instead of one per member."""
        groups = {}
        for agent, (node, _stamp, _inputs, positions, _avoid, objects) in pending.items():
            key = (id(node.walls), id(objects), id(positions))
            groups.setdefault(key, []).append(agent)
        views = {}
        for agents in groups.values():
            node, _stamp, _inputs, positions, _avoid, objects = pending[agents[0]]
            block = node.brain.local_view(node.walls, objects, positions, agents)
            for k, agent in enumerate(agents):
                views[agent] = block[:, k:k + 1]
        return views

    def decide_shared(self, pending: dict, views: dict) -> None:
        """One network, the deciding agents as its batch: inputs (1, k, ...) in node order."""
        import torch
        from sfda_ros.core.iqn import greedy_actions
        deciding = [pending[node.agent] for node in self.nodes if node.agent in pending]
        taus = [entry[0].brain.taus() for entry in deciding]   # the deciders' draws only
        view = np.concatenate([views[entry[0].agent] for entry in deciding], axis=1)
        position, dc, adc, memory, walls = (
            None if column[0] is None else np.concatenate(column, axis=1)
            for column in zip(*(entry[2][1:] for entry in deciding)))
        avoid = torch.zeros(1, len(deciding), len(ACTION_DELTAS), dtype=torch.bool)
        for b, entry in enumerate(deciding):
            if entry[4] is not None:
                avoid[0, b] = entry[4][0, 0]
        quantiles = self.cache(view, position, dc, adc, torch.cat(taus, dim=1),
                               memory, walls)                              # (1, k, T, A)
        actions = greedy_actions(quantiles, avoid)[0].tolist()
        for entry, action in zip(deciding, actions):
            node, stamp, positions = entry[0], entry[1], entry[3]
            node.brain.record(action)
            node.publish_action(stamp, positions, action)


def untrained_brain(kind: str, n_agents: int, grid_shape, agent: int, seed: int, device: str):
    """An sfDA6/7 network with random weights (timing, smoke tests)."""
    import torch
    from sfda_ros.core.config import Config
    from sfda_ros.core.model import build_model
    from sfda_ros.core.observation import n_local_channels
    config = Config.from_dict({'game': {'n_agents': n_agents}, 'model': {'kind': kind}})
    torch.manual_seed(seed + agent)
    net = build_model(config, grid_shape, n_local_channels(n_agents, config.game.agent_channels),
                      n_members=1)
    return ModelBrain(net, config, seed + agent, device)


LOADED: dict = {}
"""(real path, mtime, size, device) -> load_policy's (config, nets): the brains of one file in a
process (128 composed nodes) share its networks, which a brain only reads."""


def checkpoint_brain(path: str, agent: int, grid_shape, seed: int, device: str):
    """The network of a checkpoint for `agent`; CheckpointError names the file and the problem."""
    if not path:
        raise CheckpointError("policy 'checkpoint': no checkpoint:=<file.pt> given and no "
                              'shipped policy in models/')
    if not os.path.isfile(path):
        raise CheckpointError(f'checkpoint {path!r} does not exist')
    stat = os.stat(path)
    key = (os.path.realpath(path), stat.st_mtime_ns, stat.st_size, device)
    if key not in LOADED:       # composed nodes share one file's networks (read-only)
        from sfda_ros.core.checkpoint import load_policy
        try:
            LOADED[key] = load_policy(path, device)
        except CheckpointError:
            raise
        except Exception as exc:  # noqa: BLE001 - any loader failure is reported with the file
            raise CheckpointError(f'checkpoint {path!r} cannot be loaded: '
                                  f'{type(exc).__name__}: {exc}') from exc
    config, nets = LOADED[key]
    if config.learner.shared_params:
        net = nets[0]                   # one network for every agent, of any team size
    elif agent < len(nets):
        net = nets[agent]
    else:
        raise CheckpointError(f'checkpoint {path!r} was trained for {len(nets)} agents; there '
                              f'is no network for agent {agent}')
    if grid_shape is not None and not net.map_independent and \
            tuple(net.grid_shape) != tuple(grid_shape):
        raise CheckpointError(f'checkpoint {path!r} was trained on a {net.grid_shape} map; '
                              f'/map is {tuple(grid_shape)}')
    return ModelBrain(net, config, seed + agent, device)
