"""`policy`: one agent's decision maker (namespace agent_i), a checkpoint or a scripted baseline.

Inputs: latched /map, /objects + /agents/poses (the state, paired by stamp), latched
/agent_i/dc and /agent_i/adc. Output: /agent_i/goal_pose, the centre of the next cell, stamped
with the state's stamp. The node converts messages; which states it answers and when (the
pairing by stamp, sim restarts, re-sent states, the DC wait) is sfda_ros.core.policy_protocol,
and the decision makers are sfda_ros.core.brains, both without rclpy. The node holds no game
rule.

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
import functools
import os
import sys
import time

from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from sfda_ros.core.baselines import SCRIPTED_POLICIES
from sfda_ros.core.brains import checkpoint_brain, ModelBrain, ScriptedBrain, TeamBatch
from sfda_ros.core.brains import untrained_brain
from sfda_ros.core.config import GameConfig
from sfda_ros.core.errors import CheckpointError
from sfda_ros.core.game import ACTION_DELTAS
from sfda_ros.core.guards import Execution, LOOP_MEMORY_AUTO, NODE_EXECUTION
from sfda_ros.core.policy_protocol import Decide, MAX_HALVES, MAX_REQUESTS, PolicyProtocol
from sfda_ros.core.policy_protocol import REQUESTS_FRESH_S, Resend
from sfda_ros.core.protocol import agent_ns, Backlog
from sfda_ros.msg import DecisionRequest
from sfda_ros.ros import conversions as cv
from sfda_ros.ros import qos
from sfda_ros.ros.cdr import pose_array_from_cdr, UnknownEncoding
from sfda_ros.ros.conversions import ASKING_TOPIC
from sfda_ros.ros.intake import (accept_dc, agent_id_from_namespace, convert_or_log,
                                 subscribe_any_durability, take_up_backlog)
from sfda_ros.ros.logs import log_limited, log_line
from sfda_ros.ros.parameters import check, coerce, declare, ParameterError
from sfda_ros.ros.process import one_shot_timer, spin_nodes

MODEL_POLICIES = ('checkpoint', 'untrained_sfda7', 'untrained_sfda6')

PARAMETERS = {
    'agent_id': (-1, 'agent this node drives; -1: from the namespace agent_<i>'),
    'policy': ('checkpoint', f'one of {list(SCRIPTED_POLICIES + MODEL_POLICIES)}'),
    'checkpoint': ('', "checkpoint file (.pt) for policy 'checkpoint'; '': the shipped policy "
                       '(models/sfda7_teacher.pt, else sfda7_rich.pt, sfda7_iqn.pt; on another '
                       'map than theirs the map-independent models/sfda7_anymap.pt)'),
    'n_agents': (0, 'N of the team: untrained models are built for it, a checkpoint is checked '
                    'against it at start-up (exit 3 if it cannot drive N agents); 0: the '
                    'default N for untrained models, a checkpoint checked at the first state'),
    'seed': (0, 'seed of scripted tie-breaks / IQN tau samples / untrained weights'),
    'device': ('cpu', 'torch device of the model'),
    'threads': (1, 'torch.set_num_threads for the model (1 suits one process per agent)'),
    'dc_wait': (5.0, 'seconds after /map to wait for the latched DC/ADC before using entire'),
    'loop_guard': (NODE_EXECUTION.loop_guard,
                   'model policies: detected-loop fallback (no repeated blocked move, no step '
                   'back in a 2-cycle, no move onto the last loop_memory cells); false: the '
                   "paper's pure greedy"),
    'loop_memory': (NODE_EXECUTION.loop_memory,
                    'with loop_guard: cells of the last this many positions not to step on; '
                    '-1: 8, and for a network with a seen memory of its own '
                    '(models/sfda7_anymap.pt, sfda7_teacher.pt) only after a detected loop'),
    'dc_guard': (NODE_EXECUTION.dc_guard,
                 'model policies: keep the agent in its DC (no step out of it; from outside, '
                 "only moves that bring it closer), a shield like nav2's keepout filter; "
                 "beyond the paper; false: the network's own choice"),
    'gap_guard': (NODE_EXECUTION.gap_guard,
                  'model policies: hold an uninstructed agent (DC entire) to the area no '
                  "other agent's DC covers, when there is one; beyond the paper"),
    'yield_steps': (NODE_EXECUTION.yield_steps,
                    'model policies, with an area guard on: after a move that did not happen '
                    'though its cell was free (another robot there), the area rule is lifted '
                    'for this many decisions, so two robots head on in a one-cell passage do '
                    'not step back and come again all episode; 0: never lifted'),
    'publish_saliency': (False, 'model policies: publish /agent_i/saliency/<stream> (position, '
                                'dc, adc, memory) after every decision: where each conditional '
                                "stream's saliency token attended, 0-100 (one extra pass of the "
                                'conditional module)'),
}
GUARD_PARAMETERS = ('loop_guard', 'loop_memory', 'dc_guard', 'gap_guard', 'yield_steps')
"""Live: `ros2 param set` switches them from the next decision on (the loop guard's history
starts afresh)."""
LOWEST = {'dc_wait': 0, 'loop_memory': LOOP_MEMORY_AUTO, 'yield_steps': 0, 'seed': 0,
          'n_agents': 0}
"""The numeric parameters' least values, checked at start and (the guards) when set live."""


# ------------------------------------------------------------------------------ node

class PolicyNode(Node):
    """One agent's policy: a thin adapter around core.policy_protocol.PolicyProtocol and a
    core.brains brain; answers every state with a goal stamped like the state."""

    def __init__(self, subscribe_state: bool = True, warn_events: bool = True, **kwargs):
        """subscribe_state False: /objects and /agents/poses come from share_state() (nodes
        composed in one process take each state message once, not once per node).
        warn_events False: no QoS event handlers on this node's topics (qos.endpoint_events:
        composed nodes after the first)."""
        super().__init__('policy', **kwargs)
        p = declare(self, PARAMETERS, live=GUARD_PARAMETERS)
        agent = p['agent_id']
        if agent < 0:
            agent = agent_id_from_namespace(self.get_namespace())
            if agent is None:
                raise ParameterError(
                    f'cannot tell which agent this node drives: namespace '
                    f'{self.get_namespace()!r} is not agent_<i> and parameter agent_id is unset')
        self.agent = agent
        self.ns = agent_ns(agent)
        check(p['policy'] in SCRIPTED_POLICIES + MODEL_POLICIES, 'policy', p['policy'],
              f'one of {list(SCRIPTED_POLICIES + MODEL_POLICIES)}')
        for name, lowest in LOWEST.items():
            check(p[name] >= lowest, name, p[name], f'>= {lowest}')
        self.p = p
        self.protocol = PolicyProtocol(agent, p['dc_wait'], topic_prefix=f'/{self.ns}')
        self.counters = self.protocol.counters
        self.info = None
        self.frame = None          # the map's frame: DCs must share it
        self.walls = None
        self.brain = None
        if p['policy'] in SCRIPTED_POLICIES:
            self.set_brain(ScriptedBrain(p['policy'], p['seed']))
        else:
            import torch
            if p['threads'] > 0:
                torch.set_num_threads(p['threads'])
            # the shipped default may give way to the map-independent policy on another map
            self.shipped_default = p['policy'] == 'checkpoint' and not p['checkpoint']
            if p['policy'] == 'checkpoint':   # fail fast, before any topic arrives
                if not p['checkpoint']:
                    from sfda_ros.core.checkpoint import shipped_policy
                    p['checkpoint'] = shipped_policy()
                self.set_brain(checkpoint_brain(p['checkpoint'], agent, None, p['seed'],
                                                p['device']))
                if p['n_agents']:         # a team it cannot drive ends the node now
                    self.brain.fit_team(p['n_agents'], p['checkpoint'])
        self.backlog = Backlog()             # DCs / ADCs that came before /map
        self.last_goal = None      # (stamp_ns, PoseStamped) of the last answer
        self.batch = None          # TeamBatch when composed with --batch

        self.pub_goal = self.create_publisher(PoseStamped, f'/{self.ns}/goal_pose', qos.STATE,
                                              event_callbacks=qos.endpoint_events(
                                                  'pub', warn_events))
        self.pub_saliency = {}     # stream -> publisher, made at the first decision
        events = qos.endpoint_events('sub', warn_events)
        self.create_subscription(OccupancyGrid, '/map', self.on_map, qos.LATCHED,
                                 event_callbacks=events)
        subscribe_any_durability(self, OccupancyGrid, f'/{self.ns}/dc', self.on_dc,
                                 warn=warn_events)
        self.create_subscription(OccupancyGrid, f'/{self.ns}/adc', self.on_adc, qos.LATCHED,
                                 event_callbacks=events)
        if subscribe_state:
            # the request first: an executor takes what is ready in the order of creation
            self.create_subscription(DecisionRequest, ASKING_TOPIC, self.on_asked, qos.REQUESTS)
            self.create_subscription(OccupancyGrid, '/objects', self.on_objects, qos.STATE)
            self.create_subscription(PoseArray, '/agents/poses', self.on_poses, qos.STATE)
        self.wait_timer = self.create_timer(0.1, self.on_wait_timer)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.get_logger().info(f"{self.ns}: policy {p['policy']}"
                               + (f" ({p['checkpoint']})" if p['checkpoint'] else ''))

    def set_brain(self, brain) -> None:
        """Use `brain`, with the guards of the parameters."""
        self.brain = brain
        self.apply_guards()

    def apply_guards(self) -> None:
        """Give a model brain the guards of parameters loop_guard, loop_memory, dc_guard,
        gap_guard and yield_steps (the area guards once /map is known); scripted policies have
        none."""
        model = isinstance(self.brain, ModelBrain)
        if model:
            p = self.p
            self.brain.set_execution(Execution(
                loop_guard=p['loop_guard'], loop_memory=p['loop_memory'],
                dc_guard=p['dc_guard'] and self.walls is not None,
                gap_guard=p['gap_guard'] and self.walls is not None,
                yield_steps=p['yield_steps']), self.walls)
        # the gap guard reads the ADC even where the network does not (sfDA6)
        self.protocol.needs_adc = self.brain.needs_adc or (model and self.p['gap_guard'])

    def on_set_parameters(self, params) -> SetParametersResult:
        """The guard parameters, live (every other one is read-only: rclpy refuses it before
        this)."""
        values = {}
        for param in params:
            if param.name in GUARD_PARAMETERS:
                try:
                    values[param.name] = coerce(param.name, param.value,
                                                PARAMETERS[param.name][0])
                except ParameterError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        for name, value in values.items():
            lowest = LOWEST.get(name)
            if lowest is not None and value < lowest:
                return SetParametersResult(successful=False,
                                           reason=f'{name} = {value}: expected >= '
                                                  f'{lowest}')
        if values:
            self.p.update(values)
            if self.brain is not None:
                self.apply_guards()
            model = isinstance(self.brain, ModelBrain)
            effect = ('from the next decision' if model or self.brain is None
                      else f"no effect on policy {self.p['policy']!r}")
            shown = dict(self.p)
            if model:                    # the loop memory as resolved for this network
                shown['loop_memory'] = self.brain.execution.loop_memory
            self.get_logger().info(
                'guards now ' + ', '.join(f'{n} {shown[n]}' for n in GUARD_PARAMETERS)
                + f' ({effect})')
        return SetParametersResult(successful=True)

    def emit(self, outputs) -> None:
        """Carry out what the protocol returned."""
        for item in outputs:
            if isinstance(item, Decide):
                self.decide(item)
            elif isinstance(item, Resend):
                # The sim re-published a state it got no goal for: send the same goal again.
                if self.last_goal is not None and self.last_goal[0] == item.stamp_ns:
                    self.pub_goal.publish(self.last_goal[1])
            else:
                log_line(self, item)

    # -- latched inputs --------------------------------------------------------------------

    def on_map(self, msg: OccupancyGrid) -> None:
        try:
            walls = cv.msg_to_walls(msg)
        except cv.ConversionError as exc:
            log_limited(self, 'bad_map', f'rejected /map: {exc}')
            return
        if self.info is not None and cv.info_shape(msg.info) != cv.info_shape(self.info):
            log_limited(self, 'bad_map', 'a /map of another size arrived; keeping the first one')
            return
        self.info, self.walls = msg.info, walls
        self.frame = msg.header.frame_id or cv.MAP_FRAME
        self.protocol.on_map(walls.shape, time.monotonic())     # dc_wait counts from here
        self.get_logger().info(f'/map {msg.info.width} x {msg.info.height} received')
        if self.brain is None:
            self.set_brain(self.make_model_brain())
        else:
            self.apply_guards()          # the area guards need the walls
        net = getattr(self.brain, 'net', None)
        grid = None if net is None or net.map_independent else net.grid_shape
        if grid is not None and tuple(grid) != cv.info_shape(msg.info) and \
                getattr(self, 'shipped_default', False):
            self.take_map_independent_policy(grid, cv.info_shape(msg.info))
            grid = None
        if grid is not None and tuple(grid) != cv.info_shape(msg.info):
            raise CheckpointError(f"{self.p['checkpoint'] or self.p['policy']}: the model was "
                                  f'built for a {tuple(grid)} map; /map is '
                                  f'{cv.info_shape(msg.info)}')
        take_up_backlog(self, self.backlog, 'DC / ADC')

    def take_map_independent_policy(self, grid, shape) -> None:
        """The shipped default plays the map it was trained on only: on another map, take the
        shipped map-independent policy (core.checkpoint.MAP_INDEPENDENT_POLICY) instead."""
        from sfda_ros.core.checkpoint import shipped_policy
        path = shipped_policy(map_independent=True)
        if not path:
            raise CheckpointError(f"{self.p['checkpoint']}: the model was built for a "
                                  f'{tuple(grid)} map; /map is {shape}, and no shipped '
                                  'map-independent policy is installed')
        self.get_logger().info(
            f"the shipped {os.path.basename(self.p['checkpoint'])} plays the {tuple(grid)} "
            f'map only; /map is {shape}: taking the shipped map-independent '
            f'{os.path.basename(path)}')
        self.p['checkpoint'] = path
        self.set_brain(checkpoint_brain(path, self.agent, None, self.p['seed'],
                                        self.p['device']))
        if self.p['n_agents']:
            self.brain.fit_team(self.p['n_agents'], path)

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
            self.backlog.add(self.on_dc, msg)
            return
        dc = accept_dc(self, self.agent, msg, self.info, self.frame)
        if dc is not None:
            self.emit(self.protocol.on_dc(dc, time.monotonic()))

    def on_adc(self, msg: OccupancyGrid) -> None:
        if self.info is None:
            self.backlog.add(self.on_adc, msg)
            return
        try:
            adc = cv.msg_to_adc(msg, self.info, f'ADC on /{self.ns}/adc')
        except cv.ConversionError as exc:
            log_limited(self, 'bad_adc', f'rejected {exc}; keeping the last good ADC')
            return
        self.emit(self.protocol.on_adc(adc, time.monotonic()))

    # -- state -----------------------------------------------------------------------------

    def on_objects(self, msg: OccupancyGrid) -> None:
        """A state's objects (this node's own subscription)."""
        if self.info is None:
            return
        objects = convert_or_log(self, 'bad_state', '/objects', cv.msg_to_objects, msg,
                                 self.info)
        if objects is not None:
            self.take_objects(cv.stamp_to_ns(msg.header.stamp), objects, cv.run_of(msg.info))

    def take_objects(self, stamp_ns: int, objects, run) -> None:
        """A state's objects (X, Y) bool, converted for this node's grid; `run`: the sim run."""
        self.emit(self.protocol.on_objects(stamp_ns, objects, run, time.monotonic()))

    def on_poses(self, msg: PoseArray) -> None:
        """A state's poses (this node's own subscription)."""
        if self.info is None:
            return
        positions = convert_or_log(self, 'bad_state', '/agents/poses',
                                   cv.pose_array_to_positions, msg, self.info)
        if positions is not None:
            self.take_poses(cv.stamp_to_ns(msg.header.stamp), positions)

    def take_poses(self, stamp_ns: int, positions) -> None:
        """A state's positions (N, 2), converted for this node's grid."""
        self.emit(self.protocol.on_poses(stamp_ns, positions, time.monotonic()))

    def on_asked(self, msg) -> None:
        """fleet_bridge's decision request: which agents the next state asks."""
        request = convert_or_log(self, 'bad_request', cv.ASKING_TOPIC,
                                 cv.msg_to_decision_request, msg)
        if request is not None:
            self.take_request(*request)

    def take_request(self, stamp_ns: int, agents, reserved) -> None:
        """A decision request, converted: the agents asked and the reserved cells (K, 2)."""
        self.emit(self.protocol.on_asked(stamp_ns, agents, time.monotonic(), reserved))

    def on_wait_timer(self) -> None:
        now = time.monotonic()
        self.emit(self.protocol.on_tick(now))
        if self.protocol.done_waiting(now):
            self.wait_timer.cancel()

    def decide(self, state: Decide) -> None:
        if isinstance(self.brain, ModelBrain):
            self.brain.fit_team(len(state.positions), self.p['checkpoint'] or self.p['policy'])
        if self.batch is not None and self.batch.submit(self, state.stamp_ns, state.objects,
                                                        state.positions, state.dc, state.adc,
                                                        state.reserved):
            return
        action = self.brain.act(self.agent, self.walls, state.objects, state.positions,
                                state.dc, state.adc, state.reserved)
        self.publish_action(state.stamp_ns, state.positions, action)

    def publish_action(self, stamp: int, positions, action: int) -> None:
        """The goal of `action`: the centre of the next cell, stamped like the state."""
        cell = positions[self.agent] + ACTION_DELTAS[action]
        goal = cv.goal_to_msg(cell, self.info, cv.ns_to_stamp(stamp))
        self.last_goal = (stamp, goal)
        self.pub_goal.publish(goal)
        if self.p['publish_saliency'] and isinstance(self.brain, ModelBrain):
            self.publish_saliency(goal.header.stamp)

    def publish_saliency(self, stamp) -> None:
        """The last decision's saliency maps, one topic per conditional stream."""
        for stream, grid in self.brain.saliency_maps().items():
            if stream not in self.pub_saliency:
                self.pub_saliency[stream] = self.create_publisher(
                    OccupancyGrid, f'/{self.ns}/saliency/{stream}', qos.STATE)
            self.pub_saliency[stream].publish(cv.saliency_to_msg(grid, self.info, stamp,
                                                                 self.frame))


# ------------------------------------------------------------------------------ mains

def grid_key(info):
    """What a state's conversion depends on: the grid's size, resolution and origin."""
    return (info.width, info.height, info.resolution, info.origin.position.x,
            info.origin.position.y)


def share_state(nodes) -> None:
    """One /objects, /agents/poses and /fleet/asking subscription (on the first node) feeding
    every composed node: each state is taken once per process instead of once per node (with
    16 agents that was most of a state's CPU: rclpy takes and builds every Pose), /agents/poses
    read from its bytes (ros/cdr.py: no Python Pose per robot), and converted to arrays once
    for the nodes that share a grid. A state with a decision request goes to the nodes it asks
    only, so it costs the process its deciding agents, not the team; a state without one (the
    sim's: no request came in the last REQUESTS_FRESH_S) goes to every node, and while requests
    come a state that comes before its request is held until it does. Once the nodes have
    taken a state, the team batch decides at once: the nodes still waiting for their DC are not
    waited for."""
    host = nodes[0]
    by_agent = {node.agent: node for node in nodes}
    requests = collections.OrderedDict()        # stamp ns -> the composed nodes it asks
    held = collections.OrderedDict()            # (stamp ns, topic) -> a half before its request
    request_at = [-float('inf')]                # when the last request came (monotonic s)

    def deliver(stamp, what, convert, receivers):
        """convert(info): the half for a node of that grid (ConversionError: one line)."""
        converted = {}
        for node in receivers:
            if node.info is None:
                continue
            key = grid_key(node.info)
            if key not in converted:
                converted[key] = convert_or_log(node, 'bad_state', what, convert, node.info)
            if converted[key] is not None:
                if what == '/objects':
                    node.take_objects(stamp, *converted[key])
                else:
                    node.take_poses(stamp, converted[key])
        if host.batch is not None:
            host.batch.decide()

    def on_half(stamp, what, convert):
        if stamp in requests or time.monotonic() - request_at[0] > REQUESTS_FRESH_S:
            deliver(stamp, what, convert, requests.get(stamp, nodes))   # no request: the sim's
            return
        # the bridge's, before its request (topics are not ordered with each other): held
        held[(stamp, what)] = convert
        while len(held) > 2 * MAX_HALVES:
            held.popitem(last=False)

    def on_objects(msg):
        on_half(cv.stamp_to_ns(msg.header.stamp), '/objects',
                lambda info: (cv.msg_to_objects(msg, info), cv.run_of(msg.info)))

    def on_raw_poses(data):
        try:
            try:
                sec, nanosec, _frame, xy = pose_array_from_cdr(data)
            except UnknownEncoding:
                msg = deserialize_message(data, PoseArray)
                sec, nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
                xy = np.array([(p.position.x, p.position.y) for p in msg.poses],
                              dtype=np.float64).reshape(-1, 2)
        except Exception as exc:  # noqa: BLE001 - unreadable bytes: one line, not a dead node
            log_limited(host, 'bad_state', f'rejected /agents/poses: unreadable ({exc})')
            return
        on_half(sec * 1_000_000_000 + nanosec, '/agents/poses',
                lambda info: cv.points_to_positions(xy, info))

    def on_asked(msg):
        try:
            stamp, agents, reserved = cv.msg_to_decision_request(msg)
        except cv.ConversionError as exc:
            log_limited(host, 'bad_request', f'rejected {ASKING_TOPIC}: {exc}')
            return
        request_at[0] = time.monotonic()
        asked = [by_agent[a] for a in sorted(agents) if a in by_agent]
        requests[stamp] = asked
        while len(requests) > MAX_REQUESTS:
            requests.popitem(last=False)
        for node in asked:
            node.take_request(stamp, agents, reserved)
        for what in ('/objects', '/agents/poses'):
            convert = held.pop((stamp, what), None)
            if convert is not None:
                deliver(stamp, what, convert, asked)
    # the request first: an executor takes what is ready in the order of creation
    host.create_subscription(DecisionRequest, ASKING_TOPIC, on_asked, qos.REQUESTS)
    host.create_subscription(OccupancyGrid, '/objects', on_objects, qos.STATE)
    host.create_subscription(PoseArray, '/agents/poses', on_raw_poses, qos.STATE, raw=True)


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

    def build(nodes: list) -> None:
        if not ours.agents:
            nodes.append(PolicyNode())
            return
        for k, agent in enumerate(int(a) for a in ours.agents.split(',') if a.strip()):
            nodes.append(PolicyNode(subscribe_state=False, warn_events=k == 0,
                                    namespace=agent_ns(agent),
                                    parameter_overrides=[Parameter('agent_id', value=agent)]))
        share_state(nodes)
        if len(nodes) > 1 and not ours.no_batch and nodes[0].p['policy'] in MODEL_POLICIES:
            batch = TeamBatch(nodes, functools.partial(one_shot_timer, nodes[0]))
            for node in nodes:
                node.batch = batch
        return {'hot_nodes': nodes[:1]}
    spin_nodes(build, 'policy', argv, {CheckpointError: 3})


if __name__ == '__main__':
    main()
