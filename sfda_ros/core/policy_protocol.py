"""A policy node's protocol without ROS: which states it answers, with which DC, and when.

`PolicyProtocol` pairs the two halves of a state (objects and poses, by stamp), follows each sim
run (named by the map_load_time the sim puts in /objects) on its own, answers a re-sent state
with the same goal, and holds a state until the agent's DC (and its ADC, when the network reads
one) has arrived or `dc_wait` s have passed since /map, then decides with `entire` (ADC zeros)
and says so once.
A pair is used once: the two halves of a re-sent state give one `Resend`, not two.
A state that a decision request (`on_asked`: fleet_bridge's /fleet/asking) says this agent is
not asked to answer is skipped; states without a request (the sim's) are answered by every
agent. While requests come, a state whose request has not come yet is held until it does (DDS
does not order one topic's messages with another's).
The policy node (sfda_ros.ros.policy_node) converts messages, calls the event methods with the
wall time (`now`, monotonic seconds) and carries out the outputs: `Decide` (run the brain,
publish the goal), `Resend` (publish the last goal again) and `Log` lines. Every case - a
restarted sim whose stamps start again at 0, a foreign far-future stamp, a late DC - is a unit
test with a fake clock.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np

from sfda_ros.core.protocol import limited, Log

MAX_RUNS = 8
"""Sim runs remembered (their last answered stamp); older ones are forgotten."""
MAX_REQUESTS = 16
"""Decision requests remembered (by stamp); a state comes right after its request."""
REQUESTS_FRESH_S = 2.0
"""A state without its request is held for it only while requests came within this many
seconds (fleet_bridge sends one before every state; the sim sends none, so a bridge given way
to a sim does not leave the policies holding every state)."""
MAX_HALVES = 8
"""Unpaired halves of states kept per topic (by stamp): under load an executor may take the
next state's /objects before this one's /agents/poses."""


@dataclass(frozen=True)
class Decide:
    """Decide for the state stamped `stamp_ns` and publish the goal, stamped like the state.

    objects: (X, Y) bool; positions: (N, 2) int; dc: (X, Y) bool; adc: (X, Y) float32;
    reserved: (K, 2) int, the cells the decision request reserved (the driving robots'
    goals), or None for a state no request came with (the sim's).
    """

    stamp_ns: int
    objects: np.ndarray = field(hash=False, compare=False)
    positions: np.ndarray = field(hash=False, compare=False)
    dc: np.ndarray = field(hash=False, compare=False)
    adc: np.ndarray = field(hash=False, compare=False)
    reserved: np.ndarray | None = field(default=None, hash=False, compare=False)


@dataclass(frozen=True)
class Resend:
    """The sim re-sent a state this agent already answered: publish the same goal again."""

    stamp_ns: int


class PolicyProtocol:
    """One agent's side of the lockstep protocol; see the module docstring.

    agent: the agent id. dc_wait: seconds after /map to wait for the DC (and the ADC when
    `needs_adc`) before deciding with `entire`. topic_prefix: '/agent_i' for the log lines.
    """

    def __init__(self, agent: int, dc_wait: float, needs_adc: bool = False,
                 topic_prefix: str | None = None):
        self.agent = int(agent)
        self.dc_wait = float(dc_wait)
        self.needs_adc = needs_adc
        self.prefix = topic_prefix or f'/agent_{self.agent}'
        self.counters = collections.Counter()
        self.shape = None           # (X, Y) of /map, once it arrived
        self.map_at = None          # when /map arrived: dc_wait counts from here
        self.dc = None              # (X, Y) bool
        self.adc = None             # (X, Y) float32
        self.objects = collections.OrderedDict()    # stamp_ns -> ((X, Y) bool, run)
        self.poses = collections.OrderedDict()      # stamp_ns -> (N, 2) int
        # Last state answered, per sim run (the sim's start time): a restarted sim is a
        # new run and starts at stamp 0 again, and a foreign message with a far-future stamp
        # only advances its own entry.
        self.last_answered = collections.OrderedDict()
        self.pending = None         # a state waiting for the DC (stamp_ns, objects, positions,
        #                             reserved)
        self.asked = collections.OrderedDict()   # stamp_ns -> (agents asked, reserved cells)
        self.unrequested = collections.OrderedDict()    # stamp_ns -> a state before its request
        self.request_at = -float('inf')        # when the last decision request came
        self.said = set()

    # -- latched inputs --------------------------------------------------------------------

    def on_map(self, shape, now: float) -> None:
        self.shape = tuple(int(v) for v in shape)
        self.map_at = now

    def on_dc(self, dc: np.ndarray, now: float) -> list:
        self.dc = dc
        return self.decide_if_ready(now)

    def on_adc(self, adc: np.ndarray, now: float) -> list:
        self.adc = adc
        return self.decide_if_ready(now)

    # -- state -----------------------------------------------------------------------------

    def on_objects(self, stamp_ns: int, objects: np.ndarray, run, now: float) -> list:
        """A state's objects (X, Y); `run` names the sim run (conversions.run_of)."""
        return self.on_half(self.objects, stamp_ns, (objects, run), now)

    def on_poses(self, stamp_ns: int, positions: np.ndarray, now: float) -> list:
        """A state's positions (N, 2)."""
        return self.on_half(self.poses, stamp_ns, positions, now)

    def on_half(self, halves: collections.OrderedDict, stamp_ns: int, value,
                now: float) -> list:
        """Keep one half of the state stamped `stamp_ns`; act once both halves are in. The
        halves of older states still unpaired then are dropped (they would be stale)."""
        halves[stamp_ns] = value
        halves.move_to_end(stamp_ns)
        while len(halves) > MAX_HALVES:
            halves.popitem(last=False)
        if stamp_ns not in self.objects or stamp_ns not in self.poses:
            return []                               # the other half of the state is coming
        (objects, run), positions = self.objects.pop(stamp_ns), self.poses.pop(stamp_ns)
        for kept in (self.objects, self.poses):     # each pair is used once
            for older in [s for s in kept if s < stamp_ns]:
                del kept[older]
        return self.try_act(stamp_ns, objects, positions, run, now)

    def on_asked(self, stamp_ns: int, agents, now: float, reserved=None) -> list:
        """A decision request: the agents asked to decide on the state stamped `stamp_ns`, and
        the cells it reserved ((K, 2) int; none when None). A state that came before it (held)
        is taken up now."""
        reserved = np.zeros((0, 2), np.int64) if reserved is None else \
            np.asarray(reserved, dtype=np.int64).reshape(-1, 2)
        self.asked[int(stamp_ns)] = (frozenset(int(a) for a in agents), reserved)
        self.request_at = now
        while len(self.asked) > MAX_REQUESTS:
            self.asked.popitem(last=False)
        held = self.unrequested.pop(int(stamp_ns), None)
        return [] if held is None else self.try_act(int(stamp_ns), *held, now)

    def try_act(self, stamp: int, objects, positions, run, now: float) -> list:
        if self.shape is None:
            return []
        last = self.last_answered.get(run, -1)
        if stamp < last:
            return limited(self.counters, 'stale_state', (
                f'dropped a state stamped {stamp * 1e-9:.3f} s: this sim run was already '
                f'answered up to {last * 1e-9:.3f} s'))
        if stamp == last:
            self.counters['goal_resent'] += 1
            return [Resend(stamp)]
        asked, reserved = self.asked.get(stamp, (None, None))
        if asked is None and now - self.request_at <= REQUESTS_FRESH_S:
            # requests come (fleet_bridge), this one not yet: topics are not ordered with each
            # other, so hold the state until its request says whether this agent is asked
            self.unrequested[stamp] = (objects, positions, run)
            while len(self.unrequested) > MAX_HALVES:
                self.unrequested.popitem(last=False)
            return []
        if asked is not None and self.agent not in asked:
            self.counters['not_asked'] += 1       # the robot is driving: no decision wanted
            return []
        for older in [s for s in self.unrequested if s < stamp]:
            del self.unrequested[older]             # its request would find it stale
        out = []
        if not self.last_answered:
            out.append(Log('info', f'first state ({stamp * 1e-9:.3f} s) received'))
        elif run not in self.last_answered:
            out.append(Log('info', f'states from a new sim run (a restarted sim?) from '
                                   f'{stamp * 1e-9:.3f} s on: following them'))
        self.last_answered[run] = stamp
        self.last_answered.move_to_end(run)
        while len(self.last_answered) > MAX_RUNS:     # forget long-gone runs
            self.last_answered.popitem(last=False)
        n = len(positions)
        if self.agent >= n:
            return out + limited(self.counters, 'unknown_agent', (
                f'agent {self.agent} is not in the team of {n} (agents 0..{n - 1}): no goal '
                'sent'))
        self.pending = (stamp, objects, positions, reserved)
        return out + self.decide_if_ready(now)

    # -- waiting for the DC ----------------------------------------------------------------

    def waiting(self, now: float) -> bool:
        """True while the DC (or a needed ADC) is missing and dc_wait has not passed."""
        missing = self.dc is None or (self.needs_adc and self.adc is None)
        return missing and now - self.map_at < self.dc_wait

    def on_tick(self, now: float) -> list:
        """The node's wait timer: decide a held state once dc_wait has passed."""
        return self.decide_if_ready(now)

    def done_waiting(self, now: float) -> bool:
        """True once nothing can be held any more (the wait timer may stop)."""
        return self.map_at is not None and now - self.map_at > self.dc_wait and \
            self.pending is None

    def decide_if_ready(self, now: float) -> list:
        if self.pending is None or self.waiting(now):
            return []
        stamp, objects, positions, reserved = self.pending
        self.pending = None
        out = []
        dc = self.dc
        if dc is None:
            out += self.say_once('no_dc', f'no DC on {self.prefix}/dc yet: using the entire '
                                          'map')
            dc = np.ones(self.shape, dtype=bool)
        adc = self.adc
        if adc is None:
            if self.needs_adc:
                out += self.say_once('no_adc', f'no ADC on {self.prefix}/adc yet: using zeros')
            adc = np.zeros(self.shape, dtype=np.float32)
        return out + [Decide(stamp, objects, positions, dc, adc, reserved)]

    def say_once(self, key: str, text: str) -> list:
        if key in self.said:
            return []
        self.said.add(key)
        return [Log('warning', text)]
