"""A policy's protocol (core.policy_protocol) with a fake clock: no rclpy, no DDS."""

import numpy as np

from sfda_ros.core.policy_protocol import Decide, MAX_HALVES, MAX_RUNS, PolicyProtocol, Resend
from sfda_ros.core.policy_protocol import REQUESTS_FRESH_S
from sfda_ros.core.protocol import Log

SHAPE = (9, 7)
POSITIONS = np.array([[2, 3], [6, 3]])
OBJECTS = np.zeros(SHAPE, bool)
SIM_A, SIM_B = 1_000, 2_000              # two sim runs (their start times, run_of)


def ready(agent=0, dc_wait=5.0, needs_adc=False):
    """A protocol with /map and a DC (and an ADC when needed) in."""
    policy = PolicyProtocol(agent, dc_wait, needs_adc)
    policy.on_map(SHAPE, 0.0)
    policy.on_dc(np.ones(SHAPE, bool), 0.0)
    if needs_adc:
        policy.on_adc(np.zeros(SHAPE, np.float32), 0.0)
    return policy


def state(policy, stamp, run=SIM_A, now=0.0, positions=POSITIONS):
    """Both halves of a state; returns the outputs of the second."""
    assert policy.on_objects(stamp, OBJECTS, run, now) == []    # poses complete a state
    return policy.on_poses(stamp, positions, now)


def decisions(out):
    return [o.stamp_ns for o in out if isinstance(o, Decide)]


def logs(out):
    return [o.text for o in out if isinstance(o, Log)]


def test_a_state_is_decided_once_both_halves_with_the_same_stamp_are_in():
    policy = ready()
    assert policy.on_poses(100, POSITIONS, 0.0) == []            # objects still missing
    assert policy.on_objects(99, OBJECTS, SIM_A, 0.0) == []      # another state's half
    out = policy.on_objects(100, OBJECTS, SIM_A, 0.0)
    assert decisions(out) == [100]
    assert 'first state' in logs(out)[0]
    decide = [o for o in out if isinstance(o, Decide)][0]
    assert decide.dc.all() and decide.positions is POSITIONS


def test_halves_of_two_states_taken_interleaved_still_pair():
    """Under load an executor takes /objects of the next state before /agents/poses of this
    one: both states are decided, each once, and a late half of an older one is stale."""
    policy = ready()
    assert policy.on_objects(100, OBJECTS, SIM_A, 0.0) == []
    assert policy.on_objects(200, OBJECTS, SIM_A, 0.0) == []
    assert decisions(policy.on_poses(100, POSITIONS, 0.0)) == [100]
    assert decisions(policy.on_poses(200, POSITIONS, 0.0)) == [200]
    assert policy.on_objects(300, OBJECTS, SIM_A, 0.0) == []
    assert policy.on_objects(400, OBJECTS, SIM_A, 0.0) == []
    assert decisions(policy.on_poses(400, POSITIONS, 0.0)) == [400]
    assert policy.on_poses(300, POSITIONS, 0.0) == []     # its objects went with state 400
    assert list(policy.poses) == [300] and not policy.objects
    for stamp in range(1000, 1000 + MAX_HALVES):          # halves never paired age out
        policy.on_poses(stamp, POSITIONS, 0.0)
    assert 300 not in policy.poses and len(policy.poses) == MAX_HALVES


def test_nothing_is_decided_before_the_map():
    policy = PolicyProtocol(0, 5.0)
    policy.on_objects(0, OBJECTS, SIM_A, 0.0)
    assert policy.on_poses(0, POSITIONS, 0.0) == []


def test_a_re_sent_state_is_answered_with_the_same_goal_and_an_old_one_dropped():
    policy = ready()
    state(policy, 0)
    state(policy, 100)
    assert state(policy, 100) == [Resend(100)]
    out = state(policy, 0)
    assert decisions(out) == [] and 'already answered up to 0.000 s' in logs(out)[0]
    assert policy.counters['goal_resent'] == 1 and policy.counters['stale_state'] == 1


def test_a_restarted_sim_is_followed_from_stamp_0():
    policy = ready()
    for stamp in range(0, 5000, 100):
        state(policy, stamp, SIM_A)
    out = state(policy, 0, SIM_B)                  # the new run starts its clock again
    assert decisions(out) == [0] and 'new sim run' in logs(out)[0]
    assert decisions(state(policy, 100, SIM_B)) == [100]
    assert policy.counters['stale_state'] == 0


def test_one_foreign_far_future_state_does_not_wedge_the_team():
    policy = ready()
    state(policy, 0, SIM_A)
    assert decisions(state(policy, 10 ** 18, 3_000)) == [10 ** 18]   # answered once
    assert decisions(state(policy, 100, SIM_A)) == [100]                   # and play goes on
    assert decisions(state(policy, 200, SIM_A)) == [200]


def test_only_the_last_runs_are_remembered():
    policy = ready()
    for run in range(MAX_RUNS + 3):
        state(policy, 0, run)
    assert list(policy.last_answered) == list(range(3, MAX_RUNS + 3))


def test_a_state_waits_for_the_dc_then_goes_with_entire_after_dc_wait():
    policy = PolicyProtocol(0, dc_wait=2.0)
    policy.on_map(SHAPE, 10.0)
    assert state(policy, 0, now=10.5) == [Log('info', 'first state (0.000 s) received')]
    assert policy.on_tick(11.0) == [] and not policy.done_waiting(11.0)
    out = policy.on_tick(12.5)
    assert decisions(out) == [0] and 'using the entire map' in logs(out)[0]
    decide = [o for o in out if isinstance(o, Decide)][0]
    assert decide.dc.all() and decide.dc.shape == SHAPE
    assert policy.done_waiting(12.5)
    assert 'entire' not in ' '.join(logs(state(policy, 100, now=13.0)))   # said once


def test_a_dc_arriving_within_dc_wait_releases_the_held_state():
    policy = PolicyProtocol(0, dc_wait=5.0)
    policy.on_map(SHAPE, 0.0)
    state(policy, 0, now=0.1)
    lower = np.zeros(SHAPE, bool)
    lower[:, :3] = True
    out = policy.on_dc(lower, 0.2)
    (decide,) = [o for o in out if isinstance(o, Decide)]
    assert decide.dc is lower and not logs(out)


def test_an_adc_reading_policy_also_waits_for_its_adc():
    policy = PolicyProtocol(0, dc_wait=5.0, needs_adc=True)
    policy.on_map(SHAPE, 0.0)
    policy.on_dc(np.ones(SHAPE, bool), 0.0)
    assert decisions(state(policy, 0, now=0.1)) == []
    adc = np.full(SHAPE, 2.0, np.float32)
    out = policy.on_adc(adc, 0.3)
    assert [o.adc for o in out if isinstance(o, Decide)][0] is adc
    late = PolicyProtocol(0, dc_wait=1.0, needs_adc=True)
    late.on_map(SHAPE, 0.0)
    late.on_dc(np.ones(SHAPE, bool), 0.0)
    state(late, 0, now=0.1)
    out = late.on_tick(1.5)
    assert 'no ADC' in logs(out)[0] and not [o for o in out if isinstance(o, Decide)][0].adc.any()


def test_an_agent_outside_the_team_is_reported_rate_limited_and_never_decides():
    policy = ready(agent=5)
    lines = []
    for k in range(120):
        out = state(policy, 100 * k)
        assert decisions(out) == []
        lines += [text for text in logs(out) if 'not in the team' in text]
    assert policy.counters['unknown_agent'] == 120 and len(lines) == 6
    assert 'agents 0..1' in lines[0]


def test_a_state_the_request_does_not_ask_this_agent_for_is_skipped():
    """fleet_bridge's /fleet/asking: agent 1 is asked about state 100, agent 0 is not; a
    state without a request (the sim's: no request ever came) is decided by every agent."""
    assert decisions(state(ready(agent=0), 50)) == [50]      # the sim's states
    zero, one = ready(agent=0), ready(agent=1)
    for policy in (zero, one):
        assert policy.on_asked(100, [1], 0.0) == []
    assert decisions(state(zero, 100)) == []
    assert zero.counters['not_asked'] == 1
    assert decisions(state(one, 100)) == [100]
    zero.on_asked(300, [0, 1], 0.0)
    assert decisions(state(zero, 300)) == [300]


def test_a_decision_carries_the_cells_its_request_reserved():
    """The bridge's request names the driving robots' goals: the decision on its state
    carries them (also for a state held for its request); the sim's states carry None."""
    zero = ready(agent=0)
    [sim] = [o for o in state(zero, 50) if isinstance(o, Decide)]
    assert sim.reserved is None
    zero.on_asked(100, [0], 0.0, [(3, 4), (5, 6)])
    [fleet] = [o for o in state(zero, 100) if isinstance(o, Decide)]
    assert fleet.reserved.tolist() == [[3, 4], [5, 6]]
    assert decisions(state(zero, 200, now=0.1)) == []           # held for its request
    [held] = [o for o in zero.on_asked(200, [0], 0.1, np.zeros((0, 2))) if
              isinstance(o, Decide)]
    assert held.reserved.shape == (0, 2)                         # asked, nothing reserved


def test_once_requests_come_a_state_before_its_request_waits_for_it():
    """Topics are not ordered with each other: the state stamped 200 comes before its
    request. It is held, then decided when the request asks this agent, or dropped when it
    does not."""
    zero = ready(agent=0)
    zero.on_asked(100, [0], 0.0)
    assert decisions(state(zero, 100)) == [100]
    assert decisions(state(zero, 200, now=0.1)) == []         # held: no request yet
    assert decisions(zero.on_asked(200, [0, 1], 0.1)) == [200]
    assert decisions(state(zero, 300, now=0.2)) == []
    assert zero.on_asked(300, [1], 0.2) == [] and zero.counters['not_asked'] == 1
    assert not zero.unrequested
    # the requests stop (a sim in the bridge's place): after REQUESTS_FRESH_S states go on
    assert decisions(state(zero, 400, now=0.2 + REQUESTS_FRESH_S + 0.1)) == [400]
