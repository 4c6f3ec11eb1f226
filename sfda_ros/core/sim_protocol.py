"""The simulator's protocol without ROS: when states go out, which goals count, when it steps.

`SimProtocol` owns the core Game (B = 1), the agents' DCs, the goals of the state on the graph
and the deadlines; it composes a `StateHold` (when the next state must wait for DCs or ADCs) and
an `EpisodeStats` (the episode's figures). The `sim` node (sfda_ros.ros.sim_node) only converts
messages: it calls the event methods with the wall time (`now`, monotonic seconds) and turns the
returned outputs into messages and log lines. Every protocol case (late, stale, future and
repeated goals, DC / ADC holds, episode DCs, the episode limit) is a unit test with a fake clock.

Lockstep (reproducible): state k (stamped k * step_period, k counted over episodes) goes out
(`PublishState`, re-sent every `resend_period` while unanswered); the game steps as soon as
every agent's goal stamped k has arrived, or after `action_timeout` s, when every agent without
a goal holds still (core HOLD; counted, logged). After a DC change the next state waits (at
most `adc_settle`) for the manager's matching ADCs. With `episode_dcs` (a manager that draws
new DCs per episode), state 0 of each episode also waits (at most `episode_dc_timeout`) until
every agent's DC has arrived again, so no step is scored with the previous episode's DCs.
Realtime: `on_tick` steps (at `rate_hz`, the node's timer) with the latest goal of each agent.

A goal is a cell adjacent to the agent's cell: that is the move. A goal on the agent's own
cell is an explicit hold (the paper has no "stay" action; policies never send one, a robot
navigator may). Anything else - not adjacent, malformed, a stamp from the past or the future -
is rejected with a counter and a rate-limited log line, and the agent holds still. A repeated
goal for a state already answered (the answer to a re-sent state) is counted and dropped.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from sfda_ros.core import game as core_game
from sfda_ros.core.dc import aggregate_adc
from sfda_ros.core.protocol import agent_ns, limited, Log

HOLD = 'hold'

FIRST_STATE_TIMEOUT = 6.0
"""Wall seconds the very first state waits for goals (at least action_timeout): a policy may
still be waiting for its latched DC."""


@dataclass
class SimSettings:
    """The protocol's settings (the `sim` node's parameters of the same names)."""

    mode: str = 'lockstep'            # 'lockstep' or 'realtime'
    step_period: float = 0.1          # sim seconds per step (/clock advances by this)
    action_timeout: float = 0.5       # lockstep: wall s to wait for goals
    resend_period: float = 0.1        # lockstep: re-send an unanswered state this often
    adc_settle: float = 1.0           # lockstep: wait this long for ADCs after a DC change
    episode_dcs: bool = False         # lockstep: state 0 of each episode waits for new DCs
    episode_dc_timeout: float = 1.0   # ... for at most this many wall seconds
    startup_timeout: float = 10.0     # wall s to wait for every policy and DC before state 0
    max_rate_hz: float = 0.0          # lockstep: at most this many steps per second (0: none)
    episodes: int = 0                 # episodes to play, then stop stepping (0: forever)
    seed: int = 0                     # reported in the summary (the Game holds the seed)
    record_trajectory: bool = False   # add every step's positions and actions to the summary
    record_latency: bool = False      # add every decision latency (ms) to the summary


# -------------------------------------------------------------------------------- outputs

@dataclass(frozen=True)
class PublishState:
    """Publish the game's current state (positions, objects, /clock) stamped `stamp_ns`;
    `resend`: the same state again (a sample lost in discovery)."""

    stamp_ns: int
    resend: bool = False


@dataclass(frozen=True)
class PublishClock:
    """Publish only /clock at `stamp_ns` (after the last episode)."""

    stamp_ns: int


@dataclass(frozen=True)
class EpisodeDone:
    """An episode ended: publish its summary (the dict of /sim/episode)."""

    summary: dict = field(hash=False)


@dataclass(frozen=True)
class Finished:
    """The `episodes` limit was reached: stepping stops."""


def latency_summary(samples_ms) -> dict:
    """{'count', 'p50', 'p99', 'max'} (ms, 3 decimals) of decision latencies; zeros if none."""
    values = np.asarray(samples_ms, dtype=np.float64)
    if values.size == 0:
        return {'count': 0, 'p50': 0.0, 'p99': 0.0, 'max': 0.0}
    p50, p99 = np.percentile(values, [50, 99])
    return {'count': int(values.size), 'p50': round(float(p50), 3),
            'p99': round(float(p99), 3), 'max': round(float(values.max()), 3)}


@dataclass
class EpisodeStats:
    """What one episode of the sim records; arrays are per agent (N,)."""

    reward: np.ndarray
    objects: np.ndarray
    objects_in_dc: np.ndarray
    collisions: np.ndarray
    late: np.ndarray
    """States the agent answered after its action_timeout (it held still)."""
    rejected: np.ndarray
    """Goals refused (stale, future, malformed, not adjacent...)."""
    holds: np.ndarray
    """Steps the agent held still (late or an explicit hold)."""
    dc_changes: np.ndarray
    started: float
    """Wall time of state 0 (the protocol's clock)."""
    collections: list = field(default_factory=list)
    """[agent, x, y, inside its DC] per collection."""
    trajectory: list = field(default_factory=list)
    actions: list = field(default_factory=list)
    latency_ms: list = field(default_factory=list)
    """Per agent, each decision's state-sent -> goal-received time."""
    dc_change_steps: list = field(default_factory=list)
    steps: int = 0
    """Steps counted so far."""

    @classmethod
    def start(cls, n: int, positions: np.ndarray, now: float) -> 'EpisodeStats':
        def zeros(dtype=np.int64):
            return np.zeros(n, dtype)
        return cls(reward=zeros(np.float64), objects=zeros(), objects_in_dc=zeros(),
                   collisions=zeros(), late=zeros(), rejected=zeros(), holds=zeros(),
                   dc_changes=zeros(), started=now, trajectory=[positions.tolist()],
                   latency_ms=[[] for _ in range(n)])

    def record_step(self, result, actions: np.ndarray, hold: np.ndarray,
                    record_trajectory: bool) -> None:
        """Count one game step (core StepResult of B = 1) and the actions (N,) it took."""
        self.holds += hold
        self.reward += result.rewards[0]
        self.objects += result.collected[0]
        self.objects_in_dc += result.collected_in_dc[0]
        self.collisions += result.collided[0]
        self.steps += 1
        for i in np.flatnonzero(result.collected[0]):
            x, y = result.positions[0, i]
            self.collections.append([int(i), int(x), int(y),
                                     bool(result.collected_in_dc[0, i]), self.steps])
        if record_trajectory:
            self.trajectory.append(result.positions[0].tolist())
            self.actions.append(actions.tolist())

    def summary(self, now: float, record_trajectory: bool, record_latency: bool) -> dict:
        """The episode's part of the /sim/episode summary."""
        out = {'objects': self.objects, 'objects_total': int(self.objects.sum()),
               'objects_in_dc': self.objects_in_dc, 'reward': self.reward,
               'reward_total': float(self.reward.sum()), 'collisions': self.collisions,
               'late': self.late, 'rejected': self.rejected, 'holds': self.holds,
               'dc_changes': self.dc_changes, 'dc_change_steps': self.dc_change_steps,
               'collections': self.collections, 'wall_s': round(now - self.started, 4),
               'decision_latency_ms': latency_summary(
                   [v for agent in self.latency_ms for v in agent])}
        if record_trajectory:
            out['trajectory'] = self.trajectory
            out['actions'] = self.actions
        if record_latency:
            out['latency_ms'] = self.latency_ms
        return out


class StateHold:
    """When the next state must wait (a part of SimProtocol): in lockstep, for the manager's
    ADCs after a DC change (at most `adc_settle` s), and with `episode_dcs` at an episode's
    state 0 for every agent's new DC (at most `episode_dc_timeout` s). Never without anyone
    publishing DCs / ADCs (the node asks the graph)."""

    def __init__(self, n_agents: int, settings: SimSettings, counters: collections.Counter,
                 has_dc_publisher: Callable[[], bool], has_adc_publisher: Callable[[], bool]):
        self.n = n_agents
        self.s = settings
        self.counters = counters
        self.has_dc_publisher = has_dc_publisher
        self.has_adc_publisher = has_adc_publisher
        self.held = False                   # a computed state waiting for the ADCs / DCs
        self.adc_seen = [None] * n_agents   # the manager's ADCs, (X, Y) float32
        self.adc_expected = None            # ADCs of the sim's DCs while they are awaited
        self.dc_changed_at = 0.0
        self.awaiting_dcs = set()           # episode_dcs: agents whose new DC has not come

    def await_episode_dcs(self) -> None:
        """A new episode (not the first) starts: its state 0 waits for every agent's DC."""
        if self.s.episode_dcs and self.s.mode == 'lockstep':
            self.awaiting_dcs = set(range(self.n))

    def dc_changed(self, dcs: np.ndarray, now: float) -> None:
        """The DCs (N, X, Y) changed while playing: the next state waits for their ADCs."""
        self.adc_expected = aggregate_adc(dcs)
        self.dc_changed_at = now

    def dc_arrived(self, agent: int) -> bool:
        """Agent's DC came; True when the episode's state 0 was waiting for it."""
        if agent not in self.awaiting_dcs:
            return False
        self.awaiting_dcs.discard(agent)
        return True

    def behind(self, now: float, episode_started: float) -> tuple[bool, list]:
        """(True while the next state must wait for DCs or ADCs, log lines)."""
        dcs_behind, out = self._dcs_behind(now, episode_started)
        if dcs_behind:
            return True, out
        adcs_behind, lines = self._adcs_behind(now)
        return adcs_behind, out + lines

    def _dcs_behind(self, now: float, episode_started: float) -> tuple[bool, list]:
        if not self.awaiting_dcs:
            return False, []
        if not self.has_dc_publisher():
            self.awaiting_dcs = set()          # nobody assigns DCs: nothing to wait for
            return False, []
        if now - episode_started > self.s.episode_dc_timeout:
            self.counters['episode_dc_timeout'] += 1
            missing = ', '.join(agent_ns(i) for i in sorted(self.awaiting_dcs))
            self.awaiting_dcs = set()
            return False, [Log('warning', (
                f'no new DC for {missing} within {self.s.episode_dc_timeout} s of the '
                f"episode's start; going on with the last ones (episode_dc_timeout "
                f"#{self.counters['episode_dc_timeout']})"))]
        return True, []

    def _adcs_behind(self, now: float) -> tuple[bool, list]:
        if self.adc_expected is None or self.s.mode != 'lockstep':
            return False, []
        if not self.has_adc_publisher():
            self.adc_expected = None           # no manager: nothing to wait for
            return False, []
        if all(seen is not None and np.array_equal(seen, want)
               for seen, want in zip(self.adc_seen, self.adc_expected)):
            self.adc_expected = None
            return False, []
        if now - self.dc_changed_at > self.s.adc_settle:
            self.counters['adc_settle_timeout'] += 1
            self.adc_expected = None
            return False, [Log('warning', (
                f'the ADCs did not follow a DC change within {self.s.adc_settle} s; going on '
                f"(adc_settle_timeout #{self.counters['adc_settle_timeout']})"))]
        return True, []


class SimProtocol:
    """The sim's protocol around a core Game (B = 1); see the module docstring.

    game: a core Game with n_envs = 1 (stepped here). has_dc_publisher / has_adc_publisher:
    whether anybody publishes DCs / ADCs (the node asks the ROS graph; without a publisher
    there is nothing to wait for).
    """

    def __init__(self, game: core_game.Game, settings: SimSettings, map_name: str = '',
                 has_dc_publisher: Callable[[], bool] = lambda: True,
                 has_adc_publisher: Callable[[], bool] = lambda: True):
        if settings.mode not in ('lockstep', 'realtime'):
            raise ValueError(f"mode {settings.mode!r}: expected 'lockstep' or 'realtime'")
        self.game = game
        self.s = settings
        self.map_name = map_name
        self.n = game.n_agents
        self.period_ns = int(round(settings.step_period * 1e9))
        self.dcs = np.ones((self.n,) + tuple(game.world.shape), dtype=bool)
        self.dc_received = [False] * self.n
        self.counters = collections.Counter()
        self.hold = StateHold(self.n, settings, self.counters, has_dc_publisher,
                              has_adc_publisher)

        self.global_step = 0          # k of the state on the graph
        self.episodes_done = 0
        self.started = False          # state 0 went out
        self.running = False          # an episode is being played
        self.finished = False         # the episodes limit was reached
        self.goals = [None] * self.n  # action (int) or HOLD per agent for state k
        self.answered = [None] * self.n   # stamp (ns) of each agent's last accepted goal
        self.latest_goal = [None] * self.n  # realtime: (cell, error) of the newest goal
        self.episode_stepping = False       # state 0 of the episode is on the graph
        self.deadline = 0.0                 # lockstep: when late agents hold
        self.state_sent_at = 0.0
        self.stats = None

    # -- start-up --------------------------------------------------------------------------

    def missing_dcs(self) -> list[str]:
        return [f'{agent_ns(i)} DC' for i in range(self.n) if not self.dc_received[i]]

    def try_start(self, now: float, waited: float, missing: list[str]) -> list:
        """State 0 once nothing is `missing` (what the node still waits for on the graph, plus
        the DCs not yet received) or after `startup_timeout` s of waiting (`waited`)."""
        if self.started:
            return []
        missing = list(missing) + self.missing_dcs()
        if missing and waited < self.s.startup_timeout:
            return []
        out = []
        if missing:
            out.append(Log('warning', f'starting after {waited:.1f} s without: '
                                      f'{", ".join(missing)} (missing DCs are entire)'))
        self.started = True
        self.start_episode(now)
        out += self.publish_state(now)
        self.deadline = now + max(FIRST_STATE_TIMEOUT, self.s.action_timeout)
        return out

    # -- episodes --------------------------------------------------------------------------

    def state_stamp_ns(self) -> int:
        return self.global_step * self.period_ns

    def start_episode(self, now: float) -> None:
        self.game.reset(self.dcs[None])
        self.running = True
        n = self.n
        self.stats = EpisodeStats.start(n, self.game.positions[0], now)
        self.episode_stepping = False
        if self.episodes_done > 0:
            self.hold.await_episode_dcs()

    def end_episode(self, now: float) -> list:
        s = self.stats
        summary = {'episode': self.episodes_done, 'steps': int(self.game.t),
                   'seed': self.s.seed, 'map': self.map_name,
                   **s.summary(now, self.s.record_trajectory, self.s.record_latency),
                   'counters': dict(self.counters),
                   'next_episode_stamp_ns': self.state_stamp_ns()}  # state 0 of the next one
        out = [EpisodeDone(summary), Log('info', (
            f"episode {self.episodes_done}: objects {summary['objects_total']} "
            f"{s.objects.tolist()}, reward {summary['reward_total']:.0f}, "
            f'late {int(s.late.sum())}, rejected {int(s.rejected.sum())}'))]
        self.episodes_done += 1
        self.running = False
        if self.s.episodes and self.episodes_done >= self.s.episodes:
            self.finished = True
            out += [Log('info', f'played {self.episodes_done} episodes; stepping stops'),
                    Finished()]
            return out
        self.start_episode(now)
        return out

    # -- state out -------------------------------------------------------------------------

    def publish_state(self, now: float, resend: bool = False) -> list:
        """State k goes out; a fresh one opens its goal round and deadline."""
        self.episode_stepping = True
        if not resend:
            self.goals = [None] * self.n
            self.deadline = now + self.s.action_timeout
            self.state_sent_at = now
        return [PublishState(self.state_stamp_ns(), resend)]

    # -- goals in --------------------------------------------------------------------------

    def reject(self, i: int, kind: str, detail: str) -> list:
        if self.running:
            self.stats.rejected[i] += 1
        return limited(self.counters, f'goal_{kind}', f'rejected goal of {agent_ns(i)}: '
                       f'{detail}; the agent holds still', level='warning')

    def goal_to_action(self, i: int, cell, error: str | None):
        """(action or HOLD or None when rejected, log lines) of a goal cell for agent i."""
        if error is not None:
            return None, self.reject(i, 'malformed', error)
        here = self.game.positions[0, i]
        if tuple(int(v) for v in cell) == tuple(int(v) for v in here):
            self.counters['goal_hold'] += 1
            return HOLD, []
        action = core_game.action_between(here, cell)
        if action is None:
            return None, self.reject(i, 'not_adjacent', (
                f"cell {tuple(int(v) for v in cell)} is not adjacent to the agent's cell "
                f'{tuple(int(v) for v in here)}'))
        return action, []

    def on_goal(self, i: int, stamp_ns: int, cell, error: str | None, now: float) -> list:
        """Agent i's goal stamped `stamp_ns`: a grid cell, or `error` (why it could not be read
        as one). Returns what to publish and log."""
        if not self.running:
            self.counters['goal_while_stopped'] += 1     # before state 0 or after the last
            return []
        current = self.state_stamp_ns()
        if stamp_ns > current:
            return self.reject(i, 'future', f'stamp {stamp_ns * 1e-9:.3f} s is after the '
                               f'current state {current * 1e-9:.3f} s')
        if self.s.mode == 'realtime':
            if stamp_ns < current - self.period_ns:
                return self.reject(i, 'stale', f'stamp {stamp_ns * 1e-9:.3f} s is older than '
                                   f'the last two states ({current * 1e-9:.3f} s)')
            self.latest_goal[i] = (cell, error)
            return []
        if stamp_ns == self.answered[i]:
            self.counters['goal_duplicate'] += 1   # a repeated answer to a re-sent state
            return []
        if stamp_ns < current:
            return self.reject(i, 'stale', f'stamp {stamp_ns * 1e-9:.3f} s is before the '
                               f'current state {current * 1e-9:.3f} s')
        # Decision latency: state k first sent -> its goal received.
        self.stats.latency_ms[i].append(round((now - self.state_sent_at) * 1e3, 3))
        action, out = self.goal_to_action(i, cell, error)
        self.goals[i] = HOLD if action is None else action
        self.answered[i] = stamp_ns
        if self.s.max_rate_hz <= 0 and self.all_goals_in():
            out += self.advance(now)
        return out

    def all_goals_in(self) -> bool:
        return all(g is not None for g in self.goals)

    def on_pace(self, now: float) -> list:
        """max_rate_hz (the node's timer at that rate): step at most once per call, once every
        goal is in."""
        if self.hold.held:
            return self.release_held_state(now)
        if self.running and self.all_goals_in():
            return self.advance(now)
        return []

    def on_timeout(self, now: float) -> list:
        """Lockstep, every min(resend_period, action_timeout) s after the last state went out:
        re-send it, or after the deadline step with the late agents holding still."""
        if not self.running or self.s.mode != 'lockstep':
            return []
        if self.hold.held:
            return self.release_held_state(now)  # adc_settle may have passed
        if self.all_goals_in():
            return []                            # every goal is in; max_rate_hz pacing steps
        if now < self.deadline:
            self.counters['state_resent'] += 1
            return self.publish_state(now, resend=True)
        out = []
        for i, goal in enumerate(self.goals):
            if goal is None:
                self.stats.late[i] += 1
                out += limited(self.counters, 'late', (
                    f'{agent_ns(i)} sent no goal for state {self.state_stamp_ns() * 1e-9:.3f} s '
                    f'within {self.s.action_timeout} s: it holds still'), level='warning')
                self.goals[i] = HOLD
        return out + self.advance(now)

    def on_tick(self, now: float) -> list:
        """Realtime (the node's timer at rate_hz): step with each agent's newest goal."""
        if not self.running:
            return []
        out = []
        for i in range(self.n):
            goal, self.latest_goal[i] = self.latest_goal[i], None
            if goal is None:
                self.counters['late'] += 1
                self.stats.late[i] += 1
                self.goals[i] = HOLD
            else:
                action, lines = self.goal_to_action(i, *goal)
                out += lines
                self.goals[i] = HOLD if action is None else action
        return out + self.advance(now)

    # -- dynamics --------------------------------------------------------------------------

    def advance(self, now: float) -> list:
        """Step the game with the collected goals; the next state goes out (or is held)."""
        hold = np.array([g == HOLD for g in self.goals])
        actions = np.array([core_game.HOLD if g == HOLD else g for g in self.goals],
                           dtype=np.int64)
        self.goals = [None] * self.n
        result = self.game.step(actions[None])
        self.stats.record_step(result, actions, hold, self.s.record_trajectory)
        self.global_step += 1
        out = []
        if result.done:
            out += self.end_episode(now)
            if self.finished:
                return out + [PublishClock(self.state_stamp_ns())]
        behind, lines = self.hold.behind(now, self.stats.started)
        out += lines
        if behind:
            self.hold.held = True   # on_dc / on_adc / on_timeout send it
            return out
        return out + self.publish_state(now)

    # -- DCs and ADCs in -------------------------------------------------------------------

    def release_held_state(self, now: float) -> list:
        if not self.hold.held:
            return []
        behind, out = self.hold.behind(now, self.stats.started)
        if behind:
            return out
        self.hold.held = False
        return out + self.publish_state(now)

    def on_adc(self, i: int, adc: np.ndarray, now: float) -> list:
        """The manager's ADC of agent i, (X, Y) float32."""
        self.hold.adc_seen[i] = adc
        return self.release_held_state(now)

    def on_dc(self, i: int, dc: np.ndarray, now: float) -> list:
        """Agent i's DC, (X, Y) bool: it decides agent i's reward from the next step on."""
        changed = not np.array_equal(self.dcs[i], dc)
        self.dcs[i] = dc
        self.dc_received[i] = True
        self.game.set_dcs(self.dcs[None])
        if changed and self.running:
            self.hold.dc_changed(self.dcs, now)
            if self.episode_stepping:
                self.stats.dc_changes[i] += 1
                self.stats.dc_change_steps.append([i, int(self.game.t)])
        if self.hold.dc_arrived(i):
            return self.release_held_state(now)
        return []
