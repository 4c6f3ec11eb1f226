"""The manager's rules without rclpy: events in, outputs out, a fake clock for the saved file."""
import numpy as np

from sfda_ros.core.dc import aggregate_adc, named_dc
from sfda_ros.core.manager_protocol import (AssignmentStore, EchoFilter, ManagerProtocol,
                                            ManagerSettings, PublishADC, PublishDC, WatchClock)
from sfda_ros.core.protocol import Log

SHAPE = (49, 25)
EXP2 = ('entire', 'half0', 'half1', 'half2')
PERIOD_NS = 100_000_000


class FakeClock:
    def __init__(self, now=1000.0):
        self.now = now

    def __call__(self):
        return self.now


def published(outputs):
    """({agent: DC}, {agent: ADC}) of the outputs, in order (the last one of each wins)."""
    dcs = {o.agent: o.dc for o in outputs if isinstance(o, PublishDC)}
    adcs = {o.agent: o.adc for o in outputs if isinstance(o, PublishADC)}
    return dcs, adcs


def lines(outputs, level=None):
    return [o.text for o in outputs if isinstance(o, Log) and level in (None, o.level)]


def assert_assignment(outputs, names):
    dcs, adcs = published(outputs)
    expected = np.stack([named_dc(n, SHAPE) for n in names])
    assert sorted(dcs) == sorted(adcs) == list(range(len(names)))
    for i in range(len(names)):
        assert np.array_equal(dcs[i], expected[i])
        assert np.array_equal(adcs[i], aggregate_adc(expected)[i])


def manager(tmp_path=None, scenario='exp2', case='0', clock=None, restore_within=120.0, **kw):
    store = None if tmp_path is None else AssignmentStore(
        str(tmp_path / 'state.npz'), restore_within, clock or FakeClock())
    return ManagerProtocol(ManagerSettings(**kw), scenario, case, store)


def test_the_map_brings_the_scenarios_case_and_every_adc():
    proto = manager()
    assert proto.set_scenario('pattern1', '0') == ('no /map received yet', [])
    out = proto.on_map(SHAPE)
    assert_assignment(out, EXP2)
    assert "scenario 'exp2' case 'exp2'" in lines(out, 'info')[-1]
    assert proto.on_map(SHAPE) == []                        # the same map again: nothing
    assert lines(proto.on_map((20, 10)), 'error')           # another size: refused, kept
    assert proto.shape == SHAPE


def test_an_external_dc_is_adopted_once_with_every_adc_and_a_limited_line():
    proto = manager()
    proto.on_map(SHAPE)
    lower = named_dc('lower', SHAPE)
    out = proto.on_external_dc(1, lower)
    dcs, adcs = published(out)
    assert list(dcs) == [1] and np.array_equal(dcs[1], lower)
    expected = aggregate_adc(np.stack([named_dc(n, SHAPE) for n in
                                       ('entire', 'lower', 'half1', 'half2')]))
    assert sorted(adcs) == [0, 1, 2, 3]
    assert all(np.array_equal(adcs[i], expected[i]) for i in range(4))
    assert proto.dc_names[1] == 'external' and proto.counters['external_dc'] == 1
    assert 're-directed by an external DC' in lines(out, 'info')[0]
    assert proto.on_external_dc(1, lower) == []             # the same DC again: nothing


def test_a_bad_scenario_is_refused_with_its_reason_and_the_assignment_stays():
    proto = manager(scenario='no_such_scenario')
    out = proto.on_map(SHAPE)                               # nothing good yet: entire for all
    assert_assignment(out, ('entire',) * 4)
    assert proto.counters['bad_scenario'] == 1 and 'entire map meanwhile' in lines(out)[0]
    error, out = proto.set_scenario('exp2', '7')
    assert 'cases 0..0, not 7' in error and not published(out)[0]
    assert 'keeping the last good assignment' in lines(out, 'error')[0]
    error, out = proto.set_scenario('pattern1', '0')
    assert error is None and published(out)[0]
    assert (proto.scenario_name, proto.case_name) == ('pattern1', '0')


def test_a_new_scenario_starts_at_its_first_case():
    proto = manager(scenario='paper_biased', case='3')
    proto.on_map(SHAPE)
    assert proto.case_index == 3
    error, _ = proto.set_scenario('pattern2', '3')          # case unchanged: back to 0
    assert error is None and proto.case_index == 0 and proto.case_name == '0'


def test_a_schedule_watches_the_clock_and_changes_at_its_step():
    proto = manager(scenario='shift')
    out = proto.on_map(SHAPE)
    assert WatchClock(True) in out
    assert_assignment(out, ('entire', 'half2', 'half2', 'half2'))
    assert proto.on_clock(98 * PERIOD_NS) == []             # state 98 shown: not yet
    out = proto.on_clock(99 * PERIOD_NS)                    # state 99: the change for 100
    assert_assignment(out, ('entire', 'half3', 'half3', 'half3'))
    assert proto.on_clock(150 * PERIOD_NS) == []            # each change once
    # The episode ends: the case starts over from the next episode's first stamp.
    out = proto.on_episode({'next_episode_stamp_ns': 200 * PERIOD_NS, 'steps': 200})
    assert_assignment(out, ('entire', 'half2', 'half2', 'half2'))
    assert proto.on_clock(298 * PERIOD_NS) == []
    assert published(proto.on_clock(299 * PERIOD_NS))[0]
    error, out = proto.set_scenario('exp2', '0')             # no schedule: no clock
    assert WatchClock(False) in out


def test_a_step_period_that_disagrees_with_the_sims_is_reported_once():
    proto = manager(scenario='shift', step_period=0.05)
    proto.on_map(SHAPE)
    period = 100_000_000
    out = proto.on_episode({'next_episode_stamp_ns': 200 * period, 'steps': 200})
    assert not lines(out, 'error')                          # the first stamp sets the start
    out = proto.on_episode({'next_episode_stamp_ns': 400 * period, 'steps': 200})
    assert 'does not match' in lines(out, 'error')[0]
    out = proto.on_episode({'next_episode_stamp_ns': 600 * period, 'steps': 200})
    assert not lines(out, 'error')


def test_cycle_cases_and_random_draws_change_per_episode():
    proto = manager(scenario='pattern2', cycle_cases=True)
    proto.on_map(SHAPE)
    n_cases = len(proto.scenario.cases)
    for k in range(1, n_cases + 1):
        proto.on_episode({})
        assert proto.case_index == k % n_cases
    draws = manager(scenario='random', seed=3)
    draws.on_map(SHAPE)
    seen = {tuple(draws.dc_names)}
    for _ in range(10):
        draws.on_episode({})
        seen.add(tuple(draws.dc_names))
    assert len(seen) > 1


def test_a_restart_takes_up_the_saved_assignment_only_when_recent_and_the_same(tmp_path):
    clock = FakeClock()
    first = manager(tmp_path, clock=clock)
    first.on_map(SHAPE)
    first.on_external_dc(2, named_dc('upper', SHAPE))      # saved before it is published
    clock.now += 30
    restarted = manager(tmp_path, clock=clock)
    out = restarted.on_map(SHAPE)
    assert 'restored the assignment saved 30 s ago' in lines(out, 'info')[0]
    assert restarted.dc_names == ['entire', 'half0', 'external', 'half2']
    assert np.array_equal(restarted.dcs[2], named_dc('upper', SHAPE))
    # Another scenario, too old, or nothing kept: the scenario wins.
    for kwargs, later in ((dict(scenario='pattern1'), 0), ({}, 200), (dict(restore_within=0), 0)):
        clock.now += later
        other = manager(tmp_path, clock=clock, **kwargs)
        other.on_map(SHAPE)
        assert 'external' not in other.dc_names, kwargs


def test_a_broken_or_unwritable_state_file_is_a_warning_not_a_stop(tmp_path):
    (tmp_path / 'state.npz').write_bytes(b'not an npz')
    proto = manager(tmp_path)
    out = proto.on_map(SHAPE)
    assert 'ignored the saved assignment' in lines(out, 'warning')[0]
    assert_assignment(out, EXP2)
    blocked = tmp_path / 'file'
    blocked.write_text('')
    store = AssignmentStore(str(blocked / 'state.npz'), 120.0)
    proto = ManagerProtocol(ManagerSettings(), 'exp2', '0', store)
    out = proto.on_map(SHAPE)
    assert 'cannot save the assignment' in lines(out, 'warning')[0]
    assert_assignment(out, EXP2)                            # published all the same


def test_echoes_are_the_nodes_own_stamp_and_data():
    echoes = EchoFilter(2)
    echoes.sent(0, 10, b'a')
    echoes.sent(0, 20, b'b')
    assert not echoes.is_own(0, 0, b'b')                     # the same cells, another stamp
    assert not echoes.is_own(1, 20, b'b')                    # another agent's topic
    assert echoes.is_own(0, 20, b'b')                        # drops it and the older (10, a)
    assert not echoes.is_own(0, 10, b'a')
    assert not echoes.is_own(0, 20, b'b')                    # each echo once
