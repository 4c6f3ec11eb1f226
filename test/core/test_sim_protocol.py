"""The sim's protocol (core.sim_protocol) with a fake clock: no rclpy, no DDS, no timeouts."""

import numpy as np
import pytest

from sfda_ros.core.config import GameConfig
from sfda_ros.core.dc import aggregate_adc
from sfda_ros.core.game import ACTION_DELTAS, Game
from sfda_ros.core.protocol import limited, Log, log_due
from sfda_ros.core.sim_protocol import EpisodeDone, Finished, FIRST_STATE_TIMEOUT
from sfda_ros.core.sim_protocol import latency_summary, PublishClock, PublishState
from sfda_ros.core.sim_protocol import SimProtocol, SimSettings
from sfda_ros.core.world import load_world

PERIOD_NS = 100_000_000         # step_period 0.1 s


def make(n_agents=2, episode_steps=10, seed=0, dc_publisher=True, adc_publisher=True,
         **settings):
    world = load_world('tiny')
    game = Game(world, GameConfig(map='tiny', n_agents=n_agents, n_objects=8,
                                  episode_steps=episode_steps), n_envs=1, seed=seed)
    return SimProtocol(game, SimSettings(**settings), 'tiny',
                       has_dc_publisher=lambda: dc_publisher,
                       has_adc_publisher=lambda: adc_publisher)


def started(sim, now=0.0):
    """The protocol after state 0 went out (every DC received as entire)."""
    for i in range(sim.n):
        sim.on_dc(i, np.ones(sim.game.world.shape, bool), now)
    out = sim.try_start(now, 0.0, [])
    assert out == [PublishState(0)]
    return sim


def goal_cell(sim, agent, action=0):
    """The cell agent `agent` reaches with `action` (a free neighbour on the tiny map)."""
    return tuple(int(v) for v in sim.game.positions[0, agent] + ACTION_DELTAS[action])


def free_action(sim, agent):
    walls = sim.game.world.walls
    for action, delta in enumerate(ACTION_DELTAS):
        x, y = sim.game.positions[0, agent] + delta
        if not walls[x, y]:
            return action
    raise AssertionError('no free move')


def answer_all(sim, now):
    """Every agent answers the current state with a free move; returns the outputs."""
    out = []
    stamp = sim.state_stamp_ns()
    for i in range(sim.n):
        out += sim.on_goal(i, stamp, goal_cell(sim, i, free_action(sim, i)), None, now)
    return out


def states(out):
    return [o for o in out if isinstance(o, PublishState)]


def logs(out, level=None):
    return [o.text for o in out if isinstance(o, Log) and level in (None, o.level)]


# -------------------------------------------------------------------------- start-up

def test_state_0_waits_for_the_graph_and_the_dcs_then_times_out_with_a_warning():
    sim = make(startup_timeout=10.0)
    assert sim.try_start(0.0, 1.0, ['agent_0 policy']) == []
    sim.on_dc(0, np.ones(sim.game.world.shape, bool), 1.0)
    assert sim.try_start(2.0, 2.0, []) == []              # agent_1's DC is still missing
    out = sim.try_start(12.0, 12.0, ['agent_0 policy'])
    assert states(out) == [PublishState(0)] and sim.running
    (warning,) = logs(out, 'warning')
    assert 'agent_0 policy' in warning and 'agent_1 DC' in warning
    assert sim.deadline == 12.0 + FIRST_STATE_TIMEOUT     # state 0 waits longer
    assert sim.try_start(13.0, 13.0, []) == []            # once only


def test_goals_before_state_0_are_counted_not_played():
    sim = make()
    assert sim.on_goal(0, 0, (2, 4), None, 0.0) == []
    assert sim.counters['goal_while_stopped'] == 1


# -------------------------------------------------------------------------- lockstep

def test_lockstep_steps_once_every_goal_of_the_state_is_in():
    sim = started(make())
    before = sim.game.positions[0].copy()
    targets = [goal_cell(sim, i, free_action(sim, i)) for i in range(2)]
    assert sim.on_goal(0, 0, targets[0], None, 0.01) == []          # agent 1 still missing
    out = sim.on_goal(1, 0, targets[1], None, 0.03)
    assert out == [PublishState(PERIOD_NS)]
    assert sim.game.positions[0].tolist() == [list(t) for t in targets] != before.tolist()
    assert sim.stats.latency_ms == [[10.0], [30.0]]              # fake-clock milliseconds


def test_an_unanswered_state_is_re_sent_then_late_agents_hold_after_the_deadline():
    sim = started(make(action_timeout=0.5))
    sim.deadline = 0.5                                   # as for any state after the first
    start = sim.game.positions[0, 1].copy()
    sim.on_goal(0, 0, goal_cell(sim, 0, free_action(sim, 0)), None, 0.0)
    assert sim.on_timeout(0.1) == [PublishState(0, resend=True)]
    assert sim.counters['state_resent'] == 1
    out = sim.on_timeout(0.6)
    assert states(out) == [PublishState(PERIOD_NS)]
    assert 'agent_1 sent no goal' in logs(out, 'warning')[0]
    assert sim.stats.late.tolist() == [0, 1] and sim.stats.holds.tolist() == [0, 1]
    assert sim.game.positions[0, 1].tolist() == start.tolist()


def test_stale_future_repeated_and_negative_stamps_are_each_named():
    sim = started(make())
    answer_all(sim, 0.0)                                 # state 1 is current now
    cell = goal_cell(sim, 0, free_action(sim, 0))
    assert 'after the current state' in logs(sim.on_goal(0, 5 * PERIOD_NS, cell, None, 0.1))[0]
    assert sim.on_goal(0, 0, cell, None, 0.1) == []      # the repeat of its answer to state 0
    assert 'before the current state' in logs(sim.on_goal(1, -1, cell, None, 0.1))[0]
    assert sim.counters['goal_future'] == 1 and sim.counters['goal_duplicate'] == 1
    assert sim.counters['goal_stale'] == 1
    assert sim.stats.rejected.tolist() == [1, 1]
    assert sim.goals == [None, None]                     # nothing counted for state 1


def test_a_negative_stamp_before_any_answer_is_stale_not_a_duplicate():
    sim = started(make())
    sim.on_goal(0, -1, (0, 0), None, 0.0)
    assert sim.counters['goal_stale'] == 1 and sim.counters['goal_duplicate'] == 0


def test_bad_goals_make_the_agent_hold_and_an_own_cell_goal_is_an_explicit_hold():
    sim = started(make())
    here = tuple(int(v) for v in sim.game.positions[0, 0])
    far = (here[0] + 3, here[1])
    out = sim.on_goal(0, 0, far, None, 0.0)
    assert 'not adjacent' in logs(out, 'warning')[0]
    out = sim.on_goal(1, 0, None, 'goal pose has a non-finite field', 0.0)
    assert 'non-finite' in logs(out, 'warning')[0] and states(out) == [PublishState(PERIOD_NS)]
    assert sim.stats.holds.tolist() == [1, 1]
    assert sim.game.positions[0, 0].tolist() == list(here)
    sim.on_goal(0, PERIOD_NS, here, None, 0.1)
    assert sim.counters['goal_hold'] == 1 and sim.stats.rejected.tolist() == [1, 1]


def test_a_flood_of_bad_goals_is_counted_each_time_and_logged_rate_limited():
    sim = started(make())
    lines = []
    for _ in range(1000):
        lines += logs(sim.on_goal(0, 10 ** 18, (1, 1), None, 0.0))
    assert sim.counters['goal_future'] == 1000
    assert len(lines) == 5 + 10                          # 1..5, then 100, 200, ..., 1000
    assert lines[-1].endswith('(goal_future #1000)')
    assert [n for n in range(1, 301) if log_due(n)] == [1, 2, 3, 4, 5, 100, 200, 300]


def test_max_rate_hz_paces_the_steps():
    sim = started(make(max_rate_hz=5.0))
    assert states(answer_all(sim, 0.0)) == []            # every goal in: wait for the pace
    assert sim.on_pace(0.2) == [PublishState(PERIOD_NS)]
    assert sim.on_pace(0.4) == []                        # no goals yet for state 1


def test_a_team_replays_exactly_with_the_same_seed_and_goals():
    def play(seed):
        sim = started(make(seed=seed, episode_steps=6, episodes=1))
        out = []
        for step in range(6):
            out += answer_all(sim, 0.1 * step)
        (done,) = [o for o in out if isinstance(o, EpisodeDone)]
        return done.summary
    first, again = play(3), play(3)
    for key in ('objects', 'reward', 'collisions', 'collections', 'holds'):
        assert np.array_equal(first[key], again[key]), key
    assert first['steps'] == 6 and first['wall_s'] == 0.5
    assert int(first['objects'].sum()) == len(first['collections'])


# -------------------------------------------------------------------------- episodes

def test_the_episodes_limit_ends_stepping_with_a_summary_and_the_final_clock():
    sim = started(make(episode_steps=3, episodes=1))
    out = []
    for step in range(3):
        out += answer_all(sim, 0.1 * step)
    kinds = [type(o) for o in out]
    assert kinds.count(PublishState) == 2                # states 1 and 2; none after the last
    done = out[kinds.index(EpisodeDone)].summary
    assert done['episode'] == 0 and done['steps'] == 3
    assert done['next_episode_stamp_ns'] == 3 * PERIOD_NS
    assert Finished() in out and out[-1] == PublishClock(3 * PERIOD_NS)
    assert sim.finished and not sim.running
    assert sim.on_goal(0, 3 * PERIOD_NS, (0, 0), None, 1.0) == []
    assert sim.counters['goal_while_stopped'] == 1
    assert sim.on_timeout(5.0) == []


def test_episodes_go_on_with_stamps_counted_over_episodes():
    sim = started(make(episode_steps=2))
    out = answer_all(sim, 0.0) + answer_all(sim, 0.1)
    assert isinstance(out[-1], PublishState) and out[-1].stamp_ns == 2 * PERIOD_NS
    assert sim.episodes_done == 1 and sim.running and sim.game.t == 0


def test_episode_dcs_hold_state_0_until_every_new_dc_arrived():
    sim = started(make(episode_steps=1, episode_dcs=True, episode_dc_timeout=1.0))
    out = answer_all(sim, 0.0)
    assert states(out) == [] and sim.hold.held                 # episode 1's state 0 waits
    half = np.zeros(sim.game.world.shape, bool)
    half[:4] = True
    assert sim.on_dc(0, half, 0.1) == []
    assert sim.on_dc(1, half, 0.2) == []                  # and the ADCs that match them
    expected = aggregate_adc(sim.dcs)
    assert sim.on_adc(0, expected[0], 0.3) == []
    assert sim.on_adc(1, expected[1], 0.4) == [PublishState(PERIOD_NS)]
    assert sim.game.dcs[0, 1].tolist() == half.tolist()


def test_episode_dcs_give_up_after_the_timeout_or_without_a_dc_publisher():
    sim = started(make(episode_steps=1, episode_dcs=True, episode_dc_timeout=1.0))
    answer_all(sim, 0.0)
    assert sim.on_timeout(0.5) == []
    out = sim.on_timeout(1.5)
    assert states(out) == [PublishState(PERIOD_NS)]
    assert 'no new DC for agent_0, agent_1' in logs(out, 'warning')[0]
    assert sim.counters['episode_dc_timeout'] == 1
    lone = started(make(episode_steps=1, episode_dcs=True, dc_publisher=False))
    assert states(answer_all(lone, 0.0)) == [PublishState(PERIOD_NS)]


# -------------------------------------------------------------------------- DCs and ADCs

def test_a_dc_change_holds_the_next_state_until_the_manager_adcs_match():
    sim = started(make())
    lower = np.zeros(sim.game.world.shape, bool)
    lower[:, :3] = True
    sim.on_dc(0, lower, 0.0)
    assert sim.stats.dc_changes.tolist() == [1, 0]
    assert states(answer_all(sim, 0.05)) == [] and sim.hold.held
    expected = aggregate_adc(sim.dcs)
    assert sim.on_adc(0, expected[0], 0.1) == []              # agent 1's ADC is still old
    assert sim.on_adc(1, expected[1], 0.2) == [PublishState(PERIOD_NS)]
    assert sim.game.dcs[0, 0].tolist() == lower.tolist()      # it scores the next step


def test_adcs_that_never_follow_release_the_state_after_adc_settle():
    sim = started(make(adc_settle=1.0))
    lower = np.zeros(sim.game.world.shape, bool)
    lower[:, :3] = True
    sim.on_dc(0, lower, 0.0)
    answer_all(sim, 0.05)
    assert sim.on_timeout(0.5) == []
    out = sim.on_timeout(1.2)
    assert states(out) == [PublishState(PERIOD_NS)] and sim.counters['adc_settle_timeout'] == 1
    lone = started(make(adc_publisher=False))
    lone.on_dc(0, lower, 0.0)
    assert states(answer_all(lone, 0.05)) == [PublishState(PERIOD_NS)]   # no manager


def test_the_same_dc_again_changes_nothing():
    sim = started(make())
    sim.on_dc(0, np.ones(sim.game.world.shape, bool), 0.0)
    assert sim.hold.adc_expected is None and sim.stats.dc_changes.tolist() == [0, 0]
    assert states(answer_all(sim, 0.0)) == [PublishState(PERIOD_NS)]


# -------------------------------------------------------------------------- realtime

def test_realtime_steps_on_every_tick_with_the_newest_goal():
    sim = started(make(mode='realtime'))
    cell = goal_cell(sim, 0, free_action(sim, 0))
    sim.on_goal(0, 0, (0, 0), None, 0.0)                  # superseded before the tick
    sim.on_goal(0, 0, cell, None, 0.01)
    out = sim.on_tick(0.1)
    assert states(out) == [PublishState(PERIOD_NS)]
    assert tuple(sim.game.positions[0, 0]) == cell
    assert sim.stats.late.tolist() == [0, 1]           # agent 1 sent nothing
    sim.on_tick(0.2)
    sim.on_tick(0.3)                                      # state 3 current
    sim.on_goal(1, 0, (0, 0), None, 0.3)
    assert sim.counters['goal_stale'] == 1                # older than the last two states


def test_an_unknown_mode_is_refused():
    with pytest.raises(ValueError, match='realtime'):
        make(mode='fast')


# -------------------------------------------------------------------------- helpers

def test_limited_counts_every_time_and_logs_when_due():
    import collections
    counters = collections.Counter()
    lines = [line for _ in range(200) for line in limited(counters, 'bad', 'x', 'warning')]
    assert counters['bad'] == 200 and len(lines) == 7
    assert lines[0] == Log('warning', 'x (bad #1)') and lines[-1].text == 'x (bad #200)'


def test_decision_latency_summary():
    assert latency_summary([]) == {'count': 0, 'p50': 0.0, 'p99': 0.0, 'max': 0.0}
    summary = latency_summary(list(range(1, 101)))          # 1..100 ms
    assert summary == {'count': 100, 'p50': 50.5, 'p99': 99.01, 'max': 100.0}
