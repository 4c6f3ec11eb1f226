"""`policy`: one agent's decision maker (namespace agent_i), a checkpoint or a scripted baseline.

Inputs: latched /map, /objects + /agents/poses (the state, paired by stamp), latched
/agent_i/dc and /agent_i/adc. Output: /agent_i/goal_pose, the centre of the next cell, stamped
with the state's stamp. The observation is built with the core's functions
(sfda_ros.core.observation); the node holds no game rule.

- No DC yet when a state arrives: the node waits up to `dc_wait` seconds after /map arrived for
  the latched DC (and the ADC when its policy reads it), then uses `entire` (ADC zeros) and says so
  once.
- The agent id comes from parameter `agent_id` or the namespace (`agent_3` -> 3); neither ->
  exit 2 with a message. An id outside the team (poses carry N) -> an error log + counter per
  state, no goal, the node stays up.
- `policy:=checkpoint checkpoint:=file.pt`: a missing or incompatible file -> exit 3 naming the
  file and the problem. sfDA6 checkpoints ignore the ADC.
- Composition: `python -m sfda_ros.ros.policy_node --agents 0,1,2,3 [--ros-args ...]` runs
  several policy nodes (namespaces agent_0..) in one process on one executor; with a model
  policy they share one batched forward pass per state (TeamBatch; `--no-batch` to turn off).
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from sfda_ros.core.baselines import make_scripted_policy, SCRIPTED_POLICIES
from sfda_ros.core.config import GameConfig
from sfda_ros.core.errors import CheckpointError
from sfda_ros.core.game import ACTION_DELTAS
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.params import agent_id_from_namespace, check, declare, make_executor
from sfda_ros.ros.params import log_limited, ParameterError, shut_down_by_signal

MODEL_POLICIES = ('checkpoint', 'untrained_sfda7', 'untrained_sfda6')

PARAMETERS = {
    'agent_id': (-1, 'agent this node drives; -1: from the namespace agent_<i>'),
    'policy': ('checkpoint', f'one of {list(SCRIPTED_POLICIES + MODEL_POLICIES)}'),
    'checkpoint': ('', "checkpoint file (.pt) for policy 'checkpoint'; '': the shipped policy "
                       '(models/sfda7_rich.pt, else models/sfda7_iqn.pt)'),
    'n_agents': (0, 'N of untrained models; 0: the default GameConfig N'),
    'seed': (0, 'seed of scripted tie-breaks / IQN tau samples / untrained weights'),
    'device': ('cpu', 'torch device of the model'),
    'threads': (1, 'torch.set_num_threads for the model (1 suits one process per agent)'),
    'dc_wait': (5.0, 'seconds after /map to wait for the latched DC/ADC before using entire'),
    'loop_guard': (True, 'model policies: detected-loop fallback (no repeated blocked move, no '
                   'step back in a 2-cycle, no move onto the last loop_memory cells); false: '
                   "the paper's pure greedy"),
    'loop_memory': (8, 'with loop_guard: cells of the last this many positions not to step on'),
}


# ------------------------------------------------------------------------------ brains

class ScriptedBrain:
    """A core scripted baseline (random, greedy, adc_greedy) deciding for one agent.

    The core policy acts for all N agents from the full state; a policy node knows only its own
    DC and ADC, so it passes them in every slot and keeps its own agent's action. Its random
    stream (seeded like the core's) advances exactly as in a joint core call, so with the same
    seed a team of nodes replays a core rollout.
    """

    def __init__(self, name: str, seed: int):
        self.policy = make_scripted_policy(name, seed)
        self.needs_adc = name == 'adc_greedy'
        self.name = name
        self.n_agents = None

    def act(self, agent: int, walls, objects, positions, dc, adc) -> int:
        n = len(positions)
        dcs = np.broadcast_to(dc, (1, n) + dc.shape)
        adcs = np.broadcast_to(adc, (1, n) + adc.shape)
        actions = self.policy.act(walls, objects[None], positions[None], dcs, adcs)
        return int(actions[0, agent])


class ModelBrain:
    """A single-agent sfDA6-X / sfDA7-X network (G = 1), greedy over the IQN quantile means.

    It acts through the core's ConditionalCache: the conditional module of a frozen network is
    a table lookup (every cell, each DC / ADC plane once), so a decision runs only phi, the
    local encoder and the IQN head.
    """

    def __init__(self, net, config, seed: int, device: str):
        import torch
        from sfda_ros.core.model import ConditionalCache
        self.torch = torch
        self.net = net.to(device).eval()
        self.cache = ConditionalCache(self.net)
        self.config = config
        self.device = device
        self.needs_adc = net.kind == 'sfda7'
        self.team_size = None       # N of the team it plays in (set by fit_team)
        self.adc_factor = 1.0       # ADC multiplier so the net sees its trained input range
        self.n_taus = config.learner.n_action_quantiles
        self.generator = torch.Generator(device=device).manual_seed(seed)
        self.name = net.kind
        self.guard = None           # core.loops.LoopGuard of this agent, when enabled

    def enable_loop_guard(self, memory: int) -> None:
        from sfda_ros.core.loops import LoopGuard
        self.guard = LoopGuard(1, 1, memory)

    def avoid(self, agent: int, positions):
        """(1, 1, A) bool tensor of the moves the loop guard forbids now, or None."""
        if self.guard is None:
            return None
        return self.torch.as_tensor(self.guard.avoid(positions[agent][None, None]))

    def record(self, action: int) -> None:
        if self.guard is not None:
            self.guard.record(np.array([[action]]))

    def fit_team(self, n_agents: int, path: str) -> None:
        """Check that this network can drive a team of n_agents (CheckpointError otherwise)
        and set the ADC factor: an N-independent net reads ADC / (N - 1) of its team."""
        if n_agents == self.team_size:
            return
        from sfda_ros.core.checkpoint import check_team, team_adc_scale
        check_team(self.config, 1, n_agents, path)
        self.adc_factor = self.net.adc_scale / team_adc_scale(self.config, n_agents)
        self.team_size = n_agents

    def inputs(self, agent: int, walls, objects, positions, dc, adc):
        """numpy (local view (1, 1, C, R, R), position (1, 1, 2), DC, ADC (1, 1, X, Y) or None)."""
        if self.needs_adc and self.adc_factor != 1.0:
            adc = adc * np.float32(self.adc_factor)
        from sfda_ros.core.observation import local_views
        game = self.config.game
        view = local_views(walls, objects[None], positions[None], game.view_size,
                           game.agent_channels)[:, agent:agent + 1]          # (1, 1, C, R, R)
        return (view, positions[agent][None, None], dc[None, None],
                adc[None, None] if self.needs_adc else None)

    def taus(self):
        """(1, 1, K) quantile fractions from this agent's own generator."""
        return self.torch.rand((1, 1, self.n_taus), generator=self.generator,
                               device=self.device)

    def act(self, agent: int, walls, objects, positions, dc, adc) -> int:
        from sfda_ros.core.iqn import greedy_actions
        quantiles = self.cache(*self.inputs(agent, walls, objects, positions, dc, adc),
                               self.taus())                                # (1, 1, T, A)
        action = int(greedy_actions(quantiles, self.avoid(agent, positions))[0, 0])
        self.record(action)
        return action


class TeamBatch:
    """Composition with one forward pass: the model brains of the nodes in this process become
    the members of one ensemble network (the core's G axis), run once per state.

    Each agent keeps its own tau generator, so the actions are those of the separate nodes.
    A node that has not answered within `flush_after` s of the first one of a state (waiting for
    its DC, say) is left out of that batch and acts on its own later.
    """

    def __init__(self, nodes, flush_after: float = 0.02):
        self.nodes = nodes
        self.flush_after = flush_after
        self.cache = None           # of the ensemble; members in node order
        self.pending = {}           # agent -> (node, stamp, inputs, positions)
        self.stamp = None
        self.timer = None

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
        net = SfdaNet(first.config, first.n_local_channels, first.view_size, first.grid_shape,
                      len(brains), first.adc_scale, first.n_actions)
        states = [b.net.state_dict() for b in brains]
        net.load_state_dict({k: torch.cat([s[k] for s in states], dim=0) for k in states[0]})
        self.cache = ConditionalCache(net.to(brains[0].device).eval())
        return True

    def submit(self, node, stamp, objects, positions, dc, adc) -> bool:
        """Queue one node's decision; False: the node must act on its own."""
        if not self.ready():
            return False
        if self.stamp is not None and stamp != self.stamp:
            self.run()                          # a new state: finish the previous batch
        self.stamp = stamp
        inputs = node.brain.inputs(node.agent, node.walls, objects, positions, dc, adc)
        avoid = node.brain.avoid(node.agent, positions)
        self.pending[node.agent] = (node, stamp, inputs, positions, avoid)
        if len(self.pending) == len(self.nodes):
            self.run()
        elif self.timer is None:
            self.timer_node = node
            self.timer = node.create_timer(self.flush_after, self.run)
        return True

    def run(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.timer_node.destroy_timer(self.timer)
            self.timer = None
        if not self.pending:
            return
        import torch
        from sfda_ros.core.iqn import greedy_actions
        pending, self.pending, self.stamp = self.pending, {}, None
        template = next(iter(pending.values()))[2]
        stacked = [[] for _ in template]        # view, position, DC, ADC: one row per member
        taus = []
        avoid = torch.zeros(len(self.nodes), 1, len(ACTION_DELTAS), dtype=torch.bool)
        for g, node in enumerate(self.nodes):
            entry = pending.get(node.agent)
            if entry and entry[4] is not None:
                avoid[g] = entry[4][0]
            for column, value, like in zip(stacked, entry[2] if entry else template, template):
                column.append(value if entry or like is None else np.zeros_like(like))
            node_taus = node.brain.taus()       # drawn for absent members too: one per state
            taus.append(node_taus if entry else torch.zeros_like(node_taus))
        view, position, dc, adc = (None if column[0] is None else np.concatenate(column)
                                   for column in stacked)
        quantiles = self.cache(view, position, dc, adc, torch.cat(taus))  # (G, 1, T, A)
        actions = greedy_actions(quantiles, avoid)[:, 0].tolist()
        for g, node in enumerate(self.nodes):
            entry = pending.get(node.agent)
            if entry:
                node.brain.record(actions[g])
                node.publish_action(entry[1], entry[3], actions[g])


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


def checkpoint_brain(path: str, agent: int, grid_shape, seed: int, device: str):
    """The network of a checkpoint for `agent`; CheckpointError names the file and the problem."""
    if not path:
        raise CheckpointError("policy 'checkpoint': no checkpoint:=<file.pt> given and no "
                              'shipped policy in models/')
    if not os.path.isfile(path):
        raise CheckpointError(f'checkpoint {path!r} does not exist')
    try:
        from sfda_ros.core import checkpoint as core_checkpoint
    except ImportError as exc:
        raise CheckpointError(f'checkpoint {path!r}: this build has no checkpoint loader '
                              f'(sfda_ros.core.checkpoint: {exc})') from exc
    try:
        net, config = _load_with_core(core_checkpoint.load_policy, path, agent, device)
    except CheckpointError:
        raise
    except Exception as exc:  # noqa: BLE001 - any loader failure is reported with the file
        raise CheckpointError(f'checkpoint {path!r} cannot be loaded: '
                              f'{type(exc).__name__}: {exc}') from exc
    if grid_shape is not None and tuple(net.grid_shape) != tuple(grid_shape):
        raise CheckpointError(f'checkpoint {path!r} was trained on a {net.grid_shape} map; '
                              f'/map is {tuple(grid_shape)}')
    return ModelBrain(net, config, seed + agent, device)


def _load_with_core(load_policy, path: str, agent: int, device: str):
    """(single-member net, Config) of `agent` through core checkpoint.load_policy."""
    config, nets = load_policy(path, device)
    if config.learner.shared_params:
        return nets[0], config          # one network for every agent, of any team size
    if agent >= len(nets):
        raise CheckpointError(f'checkpoint {path!r} was trained for {len(nets)} agents; there '
                              f'is no network for agent {agent}')
    return nets[agent], config


# ------------------------------------------------------------------------------ node

class PolicyNode(Node):
    """One agent's policy: answers every state with a goal stamped like the state."""

    def __init__(self, subscribe_state: bool = True, **kwargs):
        """subscribe_state False: /objects and /agents/poses come from share_state() (nodes
        composed in one process take each state message once, not once per node)."""
        super().__init__('policy', **kwargs)
        p = declare(self, PARAMETERS)
        agent = p['agent_id']
        if agent < 0:
            agent = agent_id_from_namespace(self.get_namespace())
            if agent is None:
                raise ParameterError(
                    f'cannot tell which agent this node drives: namespace '
                    f'{self.get_namespace()!r} is not agent_<i> and parameter agent_id is unset')
        self.agent = agent
        self.ns = f'agent_{agent}'
        check(p['policy'] in SCRIPTED_POLICIES + MODEL_POLICIES, 'policy', p['policy'],
              f'one of {list(SCRIPTED_POLICIES + MODEL_POLICIES)}')
        check(p['dc_wait'] >= 0, 'dc_wait', p['dc_wait'], '>= 0')
        check(p['loop_memory'] >= 0, 'loop_memory', p['loop_memory'], '>= 0')
        check(p['seed'] >= 0, 'seed', p['seed'], '>= 0')
        check(p['n_agents'] >= 0, 'n_agents', p['n_agents'], '>= 0')
        self.p = p
        self.brain = None
        if p['policy'] in SCRIPTED_POLICIES:
            self.brain = ScriptedBrain(p['policy'], p['seed'])
        else:
            import torch
            if p['threads'] > 0:
                torch.set_num_threads(p['threads'])
            if p['policy'] == 'checkpoint':   # fail fast, before any topic arrives
                if not p['checkpoint']:
                    from sfda_ros.core.checkpoint import shipped_policy
                    p['checkpoint'] = shipped_policy()
                self.brain = self.guarded(checkpoint_brain(p['checkpoint'], agent, None,
                                                           p['seed'], p['device']))
        self.counters = collections.Counter()
        self.info = None
        self.frame = None          # the map's frame: DCs must share it
        self.walls = None
        self.dc = None
        self.adc = None
        self.raw_dc = self.raw_adc = None
        self.objects = None        # (stamp_ns, (X, Y) bool)
        self.poses = None          # (stamp_ns, PoseArray, publisher gid)
        # Last state answered, per publisher of /agents/poses: each publisher is one sim run
        # (a restarted sim is a new one and starts at stamp 0 again), and a foreign message
        # with a far-future stamp only advances its own entry.
        self.last_answered = collections.OrderedDict()
        self.last_goal = None      # (stamp_ns, PoseStamped) of the last answer
        self.batch = None          # TeamBatch when composed with --batch
        self.pending = None        # a state waiting for the DC (stamp_ns, objects, positions)
        self.said = set()
        self.started = time.monotonic()   # reset when /map arrives (the graph is reachable)

        self.pub_goal = self.create_publisher(PoseStamped, f'/{self.ns}/goal_pose', qos.STATE)
        self.create_subscription(OccupancyGrid, '/map', self.on_map, qos.LATCHED)
        qos.subscribe_any_durability(self, OccupancyGrid, f'/{self.ns}/dc',
                                     lambda msg, _gid: self.on_dc(msg))
        self.create_subscription(OccupancyGrid, f'/{self.ns}/adc', self.on_adc, qos.LATCHED)
        if subscribe_state:
            self.create_subscription(OccupancyGrid, '/objects', self.on_objects, qos.STATE)
            self.create_subscription(PoseArray, '/agents/poses', self.on_poses, qos.STATE)
        self.wait_timer = self.create_timer(0.1, self.on_wait_timer)
        self.get_logger().info(f"{self.ns}: policy {p['policy']}"
                               + (f" ({p['checkpoint']})" if p['checkpoint'] else ''))

    def say_once(self, key: str, text: str) -> None:
        if key not in self.said:
            self.said.add(key)
            self.get_logger().warning(text)

    def count(self, key: str, text: str, every: bool = False) -> None:
        """Count a bad input and log it (per-state problems: the first 5, then every 100th;
        `every`: each one)."""
        if not every:
            log_limited(self, key, text)
            return
        self.counters[key] += 1
        self.get_logger().error(f'{text} ({key} #{self.counters[key]})')

    # -- latched inputs --------------------------------------------------------------------

    def on_map(self, msg: OccupancyGrid) -> None:
        try:
            walls = cv.msg_to_walls(msg)
        except cv.ConversionError as exc:
            self.count('bad_map', f'rejected /map: {exc}', every=True)
            return
        if self.info is not None and cv.info_shape(msg.info) != cv.info_shape(self.info):
            self.count('bad_map', 'a /map of another size arrived; keeping the first one',
                       every=True)
            return
        self.info, self.walls = msg.info, walls
        self.frame = msg.header.frame_id or cv.MAP_FRAME
        self.started = time.monotonic()       # dc_wait counts from here (wall time)
        self.get_logger().info(f'/map {msg.info.width} x {msg.info.height} received')
        if self.brain is None:
            self.brain = self.guarded(self.make_model_brain())
        grid = getattr(getattr(self.brain, 'net', None), 'grid_shape', None)
        if grid is not None and tuple(grid) != cv.info_shape(msg.info):
            raise CheckpointError(f"{self.p['checkpoint'] or self.p['policy']}: the model was "
                                  f'built for a {tuple(grid)} map; /map is '
                                  f'{cv.info_shape(msg.info)}')
        for raw, handler in ((self.raw_dc, self.on_dc), (self.raw_adc, self.on_adc)):
            if raw is not None:
                handler(raw)
        self.raw_dc = self.raw_adc = None

    def guarded(self, brain):
        """The model brain with the loop guard of parameters loop_guard / loop_memory."""
        if self.p['loop_guard']:
            brain.enable_loop_guard(self.p['loop_memory'])
        return brain

    def make_model_brain(self):
        p = self.p
        shape = cv.info_shape(self.info)
        try:
            return untrained_brain(p['policy'].split('_')[1],
                                   p['n_agents'] or GameConfig().n_agents, shape, self.agent,
                                   p['seed'], p['device'])
        except Exception as exc:  # noqa: BLE001 - model construction failures end the node
            raise CheckpointError(f"{p['policy']}: cannot build the model: {exc}") from exc

    def on_dc(self, msg: OccupancyGrid) -> None:
        if self.info is None:
            self.raw_dc = msg
            return
        try:
            self.dc = cv.msg_to_dc(msg, self.info, f'DC on /{self.ns}/dc',
                                   frame_id=self.frame)
        except cv.ConversionError as exc:
            self.count('bad_dc', f'rejected {exc}; keeping the last good DC')
            return
        self.flush_pending()

    def on_adc(self, msg: OccupancyGrid) -> None:
        if self.info is None:
            self.raw_adc = msg
            return
        try:
            self.adc = cv.msg_to_adc(msg, self.info, f'ADC on /{self.ns}/adc')
        except cv.ConversionError as exc:
            self.count('bad_adc', f'rejected {exc}; keeping the last good ADC')
            return
        self.flush_pending()

    # -- state -----------------------------------------------------------------------------

    def on_objects(self, msg: OccupancyGrid) -> None:
        if self.info is None:
            return
        try:
            objects = cv.msg_to_objects(msg, self.info)
        except cv.ConversionError as exc:
            self.count('bad_state', f'rejected /objects: {exc}')
            return
        self.objects = (cv.stamp_to_ns(msg.header.stamp), objects)
        self.try_act()

    def on_poses(self, msg: PoseArray, info) -> None:
        """A state's poses; `info` (rclpy MessageInfo) names the publisher: the sim run."""
        gid = bytes(((info or {}).get('publisher_gid') or {}).get('data', b'')) or None
        self.poses = (cv.stamp_to_ns(msg.header.stamp), msg, gid)
        self.try_act()

    def try_act(self) -> None:
        if self.objects is None or self.poses is None or self.info is None:
            return
        stamp = self.objects[0]
        if stamp != self.poses[0]:
            return
        run = self.poses[2]
        last = self.last_answered.get(run, -1)
        if stamp < last:
            self.count('stale_state', f'dropped a state stamped {stamp * 1e-9:.3f} s: this sim '
                       f'run was already answered up to {last * 1e-9:.3f} s')
            return
        if stamp == last:
            # The sim re-published a state it got no goal for: send the same goal again.
            if self.last_goal is not None and self.last_goal[0] == stamp:
                self.counters['goal_resent'] += 1
                self.pub_goal.publish(self.last_goal[1])
            return
        if not self.last_answered:
            self.get_logger().info(f'first state ({stamp * 1e-9:.3f} s) received')
        elif run not in self.last_answered:
            self.get_logger().info(f'states from a new publisher of /agents/poses (a restarted '
                                   f'sim?) from {stamp * 1e-9:.3f} s on: following them')
        self.last_answered[run] = stamp
        self.last_answered.move_to_end(run)
        while len(self.last_answered) > 8:          # forget long-gone runs
            self.last_answered.popitem(last=False)
        try:
            positions = cv.pose_array_to_positions(self.poses[1], self.info)
        except cv.ConversionError as exc:
            self.count('bad_state', f'rejected /agents/poses: {exc}')
            return
        n = len(positions)
        if self.agent >= n:
            self.count('unknown_agent', f'agent {self.agent} is not in the team of {n} '
                       f'(agents 0..{n - 1}): no goal sent')
            return
        if isinstance(self.brain, ModelBrain):
            self.brain.fit_team(n, self.p['checkpoint'] or self.p['policy'])
        self.pending = (stamp, self.objects[1], positions)
        self.flush_pending()

    def waiting_for_inputs(self) -> bool:
        """True while the DC (or a needed ADC) is missing and dc_wait has not passed."""
        missing = self.dc is None or (self.brain.needs_adc and self.adc is None)
        if not missing:
            return False
        waited = time.monotonic() - self.started
        return waited < self.p['dc_wait']

    def on_wait_timer(self) -> None:
        if self.pending is not None:
            self.flush_pending()
        waited = time.monotonic() - self.started
        if waited > self.p['dc_wait'] and self.pending is None:
            self.wait_timer.cancel()

    def flush_pending(self) -> None:
        if self.pending is None or self.waiting_for_inputs():
            return
        stamp, objects, positions = self.pending
        self.pending = None
        shape = cv.info_shape(self.info)
        dc = self.dc
        if dc is None:
            self.say_once('no_dc', f'no DC on /{self.ns}/dc yet: using the entire map')
            dc = np.ones(shape, dtype=bool)
        adc = self.adc
        if adc is None:
            if self.brain.needs_adc:
                self.say_once('no_adc', f'no ADC on /{self.ns}/adc yet: using zeros')
            adc = np.zeros(shape, dtype=np.float32)
        if self.batch is not None and self.batch.submit(self, stamp, objects, positions, dc,
                                                        adc):
            return
        action = self.brain.act(self.agent, self.walls, objects, positions, dc, adc)
        self.publish_action(stamp, positions, action)

    def publish_action(self, stamp: int, positions, action: int) -> None:
        """The goal of `action`: the centre of the next cell, stamped like the state."""
        cell = positions[self.agent] + ACTION_DELTAS[action]
        goal = cv.goal_to_msg(cell, self.info, cv.ns_to_stamp(stamp))
        self.last_goal = (stamp, goal)
        self.pub_goal.publish(goal)


# ------------------------------------------------------------------------------ mains

def share_state(nodes) -> None:
    """One /objects and one /agents/poses subscription (on the first node) feeding every
    composed node: each state is taken and deserialised once per process instead of once per
    node (with 16 agents that was most of a state's CPU: rclpy takes and builds every Pose)."""
    host = nodes[0]

    def on_objects(msg):
        for node in nodes:
            node.on_objects(msg)

    def on_poses(msg, info):
        for node in nodes:
            node.on_poses(msg, info)
    host.create_subscription(OccupancyGrid, '/objects', on_objects, qos.STATE)
    host.create_subscription(PoseArray, '/agents/poses', on_poses, qos.STATE)


def _spin(nodes, executor=None) -> None:
    executor = executor or make_executor()
    for node in nodes:
        executor.add_node(node)
    executor.spin()


def main(args=None):
    """One policy node, or several (`--agents 0,1,2`) composed on one executor."""
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog='policy', add_help=True)
    parser.add_argument('--agents', default='',
                        help='comma-separated agent ids to run in this process (composition)')
    parser.add_argument('--no-batch', action='store_true',
                        help='composed model policies: one forward pass per node instead of '
                             'one batched pass per state')
    try:
        ours, _ = parser.parse_known_args(rclpy.utilities.remove_ros_args(argv)[1:])
    except RuntimeError as exc:      # RCLInvalidROSArgsError: a malformed --ros-args rule
        print(f'[policy] error: {exc}', file=sys.stderr, flush=True)
        return 2
    rclpy.init(args=argv)
    nodes = []
    code = 0
    try:
        if ours.agents:
            ids = [int(a) for a in ours.agents.split(',') if a.strip()]
            for agent in ids:
                nodes.append(PolicyNode(subscribe_state=False, namespace=f'agent_{agent}',
                                        parameter_overrides=[Parameter('agent_id',
                                                                       value=agent)]))
            share_state(nodes)
            if len(nodes) > 1 and not ours.no_batch and \
                    nodes[0].p['policy'] in MODEL_POLICIES:
                batch = TeamBatch(nodes)
                for node in nodes:
                    node.batch = batch
        else:
            nodes.append(PolicyNode())
        _spin(nodes)
    except ParameterError as exc:
        print(f'[policy] error: {exc}', file=sys.stderr, flush=True)
        code = 2
    except CheckpointError as exc:
        print(f'[policy] error: {exc}', file=sys.stderr, flush=True)
        code = 3
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - re-raised unless Ctrl-C caused it
        if not shut_down_by_signal():
            raise
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)


if __name__ == '__main__':
    main()
