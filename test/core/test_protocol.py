"""core.protocol.Backlog: inputs that came before a node could check them (a DC before /map)."""

from sfda_ros.core.protocol import Backlog


def test_backlog_replays_in_arrival_order_so_the_last_good_one_wins():
    seen, current = [], {}

    def on_dc(agent, dc):
        seen.append((agent, dc))
        if dc != 'bad':               # a bad one is reported and changes nothing
            current[agent] = dc
    backlog = Backlog()
    for agent, dc in ((1, 'upper'), (1, 'bad'), (2, 'lower'), (1, 'left')):
        backlog.add(on_dc, agent, dc)
    assert seen == []                 # nothing is handled before drain
    assert backlog.drain() == 0
    assert seen == [(1, 'upper'), (1, 'bad'), (2, 'lower'), (1, 'left')]
    assert current == {1: 'left', 2: 'lower'}
    assert backlog.drain() == 0 and len(seen) == 4     # drained once


def test_backlog_keeps_the_newest_and_counts_what_it_dropped():
    seen = []
    backlog = Backlog(maxlen=3)
    for k in range(5):
        backlog.add(seen.append, k)
    assert backlog.drain() == 2
    assert seen == [2, 3, 4]
    backlog.add(seen.append, 5)
    assert backlog.drain() == 0 and seen[-1] == 5      # the count starts again
