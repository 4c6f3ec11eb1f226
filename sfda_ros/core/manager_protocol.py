"""The manager's rules, rclpy-free: which DC each agent has, when it changes, what survives a
restart. `ros/manager_node.py` is the message side: it turns messages into the events below and
the outputs into messages and log lines (the shape of core.sim_protocol and the sim node).

- `on_map(shape)`: the first /map fixes the grid; the assignment saved by the last run of this
  manager is taken up when it is recent and for the same map, team, scenario and case
  (`AssignmentStore`), else the scenario's case is assigned.
- `on_external_dc(i, dc)`: a DC from anyone else becomes agent i's; it is re-published with every
  ADC.
- `on_clock(stamp_ns)`: a case's scheduled change for state k goes out once state k - 1 is on
  /clock (steps counted from the episode's first stamp).
- `on_episode(summary)`: a random scenario draws again, `cycle_cases` moves to the next case, a
  scheduled case starts over; a `next_episode_stamp_ns` that disagrees with `step_period` is
  reported once.
- `set_scenario(scenario, case)`: a runtime change; a scenario that does not load is refused with
  its reason and the last good assignment stays.
Every assignment is saved before it is published: once anyone saw it, a restart takes it up.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
import os
import tempfile
import time
from typing import Callable

import numpy as np

from sfda_ros.core.dc import aggregate_adc, DCError, load_scenario, Scenario
from sfda_ros.core.protocol import agent_ns, limited, Log


# -------------------------------------------------------------------------------- outputs

@dataclass(frozen=True)
class PublishDC:
    """Publish `dc` (X, Y) bool on /agent_<agent>/dc, latched."""

    agent: int
    dc: np.ndarray = field(compare=False)


@dataclass(frozen=True)
class PublishADC:
    """Publish `adc` (X, Y) counts on /agent_<agent>/adc, latched."""

    agent: int
    adc: np.ndarray = field(compare=False)


@dataclass(frozen=True)
class WatchClock:
    """Subscribe to /clock (`enabled`) or stop: only a case with a schedule needs it."""

    enabled: bool


@dataclass
class ManagerSettings:
    """The protocol's settings (the `manager` node's parameters of the same names)."""

    n_agents: int = 4
    seed: int = 0                     # seed of a random scenario's draws
    cycle_cases: bool = False         # the next case after every episode
    step_period: float = 0.1          # sim seconds per step (scheduled DCs)


# -------------------------------------------------------------------------------- persistence

class AssignmentStore:
    """The last assignment of one manager in a file (npz, written atomically), taken up by a
    restart within `restore_within` seconds; restore_within <= 0 keeps nothing."""

    def __init__(self, path: str, restore_within: float, clock: Callable[[], float] = time.time):
        self.path = path
        self.restore_within = float(restore_within)
        self.clock = clock

    @property
    def enabled(self) -> bool:
        return self.restore_within > 0

    def save(self, dcs: np.ndarray, dc_names: list[str], scenario: str, case: str) -> list:
        """Write the assignment; [] or the warning when the file cannot be written."""
        if not self.enabled:
            return []
        try:
            folder = os.path.dirname(os.path.abspath(self.path))
            os.makedirs(folder, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=folder, suffix='.npz', delete=False) as tmp:
                np.savez(tmp, dcs=dcs, dc_names=np.array(dc_names), saved_at=self.clock(),
                         scenario=scenario, case=case)
            os.replace(tmp.name, self.path)
        except OSError as exc:
            return [Log('warning', f'cannot save the assignment to {self.path!r}: {exc}')]
        return []

    def load(self, n_agents: int, shape: tuple[int, int], scenario: str, case: str):
        """((dcs (N, X, Y) bool, names, age s) or None, logs): the saved assignment when it is
        recent and for this team, map, scenario and case."""
        if not self.enabled or not os.path.exists(self.path):
            return None, []
        try:
            with np.load(self.path) as data:
                dcs, names = data['dcs'].astype(bool), [str(n) for n in data['dc_names']]
                age = self.clock() - float(data['saved_at'])
                saved_for = (str(data['scenario']), str(data['case']))
        except (OSError, ValueError, KeyError) as exc:
            return None, [Log('warning', f'ignored the saved assignment {self.path!r}: {exc}')]
        if dcs.shape != (n_agents,) + tuple(shape) or not 0 <= age <= self.restore_within or \
                saved_for != (scenario, case):
            return None, []           # another map, team or scenario: the scenario wins
        return (dcs, names, age), []


# -------------------------------------------------------------------------------- echoes

class EchoFilter:
    """Tells a manager's own publications coming back on /agent_i/dc from anyone else's, by
    what every middleware delivers: the message's stamp and data. The node stamps each DC it
    publishes with its own clock, so another publisher's message (the `dc` command stamps with
    its wall time, `ros2 topic pub` with zero) never matches one of the last `keep` it sent per
    agent, even with the same cells."""

    def __init__(self, n_agents: int, keep: int = 16):
        self.pending = [collections.deque(maxlen=keep) for _ in range(n_agents)]

    def sent(self, agent: int, stamp_ns: int, data: bytes) -> None:
        self.pending[agent].append((int(stamp_ns), bytes(data)))

    def is_own(self, agent: int, stamp_ns: int, data: bytes) -> bool:
        """True for one of this node's publications (it and any older echo are forgotten)."""
        echoes = self.pending[agent]
        key = (int(stamp_ns), bytes(data))
        if key not in echoes:
            return False
        while echoes.popleft() != key:
            pass
        return True


# -------------------------------------------------------------------------------- the rules

class ManagerProtocol:
    """A scenario's assignments and the DCs adopted from outside (module docstring)."""

    def __init__(self, settings: ManagerSettings, scenario: str, case: str,
                 store: AssignmentStore | None = None,
                 loader: Callable[..., Scenario] = load_scenario):
        if settings.n_agents < 1:
            raise ValueError(f'n_agents {settings.n_agents}: expected >= 1')
        if settings.step_period <= 0:
            raise ValueError(f'step_period {settings.step_period}: expected > 0')
        self.settings = settings
        self.n = settings.n_agents
        self.scenario_name, self.case_name = str(scenario), str(case)
        self.store = store
        self.loader = loader
        self.rng = np.random.default_rng(settings.seed)
        self.period_ns = int(round(settings.step_period * 1e9))
        self.counters = collections.Counter()
        self.shape = None
        self.dcs = None               # (N, X, Y) bool, the current assignment
        self.dc_names = ['?'] * self.n
        self.scenario = None
        self.case_index = 0
        self.episode_start_ns = 0     # stamp of the current episode's state 0 (a fresh sim: 0)
        self.start_from_sim = False   # episode_start_ns came from a /sim/episode summary
        self.schedule_next = 0        # index of the next scheduled change of this episode
        self.watching_clock = False

    # -- events ----------------------------------------------------------------------------

    def on_map(self, shape: tuple[int, int]) -> list:
        """The first map: the saved assignment or the scenario's case. A later map of the same
        size is ignored; one of another size is refused (the manager keeps its grid)."""
        shape = tuple(int(s) for s in shape)
        if self.shape is not None:
            if shape != self.shape:
                return [Log('error', 'a /map of another size arrived; restart the manager to '
                                     'switch maps (keeping the current one)')]
            return []
        self.shape = shape
        restored, out = self._restore()
        if not restored:
            out += self._use_scenario(self.scenario_name, self.case_name)[1]
        return out

    def on_external_dc(self, agent: int, dc: np.ndarray) -> list:
        """A checked DC (X, Y) bool for `agent` from anyone else."""
        if self.dcs is None or np.array_equal(dc, self.dcs[agent]):
            return []
        self.counters['external_dc'] += 1
        self.dcs[agent] = dc
        self.dc_names[agent] = 'external'
        out = self._save()                # before publishing (_assign says why)
        out += [PublishDC(agent, self.dcs[agent].copy())] + self._adcs()
        return out + limited(self.counters, 'external_dc_lines',
                             f'{agent_ns(agent)} re-directed by an external DC '
                             f'({int(dc.sum())} cells); every ADC updated', level='info')

    def on_clock(self, stamp_ns: int) -> list:
        """Scheduled DCs: the change for state k once state k - 1 is on /clock."""
        case = self.current_case()
        if case is None or self.schedule_next >= len(case.schedule):
            return []
        step = (int(stamp_ns) - self.episode_start_ns) // self.period_ns
        out = []
        while self.schedule_next < len(case.schedule) and \
                case.schedule[self.schedule_next].step <= step + 1:
            change = case.schedule[self.schedule_next]
            self.schedule_next += 1
            self.counters['scheduled_dcs'] += 1
            out += self._assign(change.dcs, change.dc_names,
                                f'case {case.name!r} from step {change.step}')
        return out

    def on_episode(self, summary: dict) -> list:
        """An episode ended (the /sim/episode summary)."""
        if self.scenario is None:
            return []
        out = []
        start = summary.get('next_episode_stamp_ns')
        if isinstance(start, int):
            steps = summary.get('steps')
            if self.start_from_sim and isinstance(steps, int) and steps > 0 and \
                    start - self.episode_start_ns != steps * self.period_ns and \
                    'step_period' not in self.counters:
                self.counters['step_period'] += 1
                out.append(Log('error', f'parameter step_period {self.settings.step_period} s '
                                        "does not match the sim's "
                                        f'({(start - self.episode_start_ns) / steps * 1e-9:g} s '
                                        'per step): scheduled DCs come at the wrong steps'))
            self.episode_start_ns, self.start_from_sim = start, True
        if not self.scenario.cases:
            out += self._apply_case()             # random scenario: a new draw per episode
        elif self.settings.cycle_cases:
            self.case_index = (self.case_index + 1) % len(self.scenario.cases)
            out += self._apply_case()
        elif self.current_case().schedule:
            out += self._apply_case()             # back to the case's first assignment
        return out

    def set_scenario(self, scenario: str, case: str) -> tuple[str | None, list]:
        """A runtime change of scenario and / or case: (the reason it was refused or None,
        outputs). A new scenario with the same case starts at its first case."""
        scenario, case = str(scenario), str(case)
        if (scenario, case) == (self.scenario_name, self.case_name):
            return None, []
        if self.shape is None:
            return 'no /map received yet', []
        if scenario != self.scenario_name and case == self.case_name:
            case = '0'
        return self._use_scenario(scenario, case)

    # -- the assignment --------------------------------------------------------------------

    def current_case(self):
        sc = self.scenario
        return sc.cases[self.case_index % len(sc.cases)] if sc and sc.cases else None

    def load(self, scenario: str, case: str):
        """(Scenario, case index); DCError with the reason when either is not there."""
        loaded = self.loader(scenario, self.shape, self.n)
        if not loaded.cases:
            return loaded, 0
        names = [c.name for c in loaded.cases]
        if case in names:
            return loaded, names.index(case)
        try:
            index = int(case)
        except ValueError:
            raise DCError(f'scenario {loaded.name!r} has no case {case!r}; cases: {names}')
        if not 0 <= index < len(names):
            raise DCError(f'scenario {loaded.name!r} has cases 0..{len(names) - 1}, not {index}')
        return loaded, index

    def _use_scenario(self, scenario: str, case: str) -> tuple[str | None, list]:
        try:
            self.scenario, self.case_index = self.load(scenario, case)
        except (DCError, OSError, ValueError) as exc:
            self.counters['bad_scenario'] += 1
            keep = 'keeping the last good assignment' if self.dcs is not None else \
                'every agent gets the entire map meanwhile'
            out = [Log('error', f'scenario {scenario!r} rejected (bad_scenario '
                                f'#{self.counters["bad_scenario"]}): {exc}; {keep}')]
            if self.dcs is None:
                self.dcs = np.ones((self.n,) + self.shape, dtype=bool)
                self.dc_names = ['entire'] * self.n
                out += self._publish_all()
            return str(exc), out
        self.scenario_name, self.case_name = scenario, case
        return None, self._apply_case()

    def _apply_case(self) -> list:
        sc = self.scenario
        case = self.current_case() or sc.draw(self.rng, self.shape, self.n)
        self.schedule_next = 0
        out = self._assign(case.dcs, case.dc_names, f'scenario {sc.name!r} case {case.name!r}')
        if bool(case.schedule) != self.watching_clock:
            self.watching_clock = bool(case.schedule)
            out.append(WatchClock(self.watching_clock))
        return out

    def _assign(self, dcs, dc_names, what: str) -> list:
        self.dcs = np.array(dcs, dtype=bool)
        self.dc_names = list(dc_names)
        # Saved before it is published: a Ctrl-C raises KeyboardInterrupt wherever the node's
        # callback is, and once anyone has seen an assignment a restart must take it up.
        out = self._save() + self._publish_all()
        names = dict(zip(map(agent_ns, range(self.n)), self.dc_names))
        return out + [Log('info', f'{what}: {names}')]

    def _restore(self) -> tuple[bool, list]:
        """(whether the saved assignment was taken up, outputs)."""
        if self.store is None:
            return False, []
        saved, out = self.store.load(self.n, self.shape, self.scenario_name, self.case_name)
        if saved is None:
            return False, out
        try:
            self.scenario, self.case_index = self.load(self.scenario_name, self.case_name)
        except (DCError, OSError, ValueError):
            return False, out         # _use_scenario reports the broken scenario
        dcs, names, age = saved
        return True, out + self._assign(dcs, names, f'restored the assignment saved {age:.0f} s '
                                                    f'ago ({self.store.path})')

    def _save(self) -> list:
        if self.store is None or self.dcs is None:
            return []
        return self.store.save(self.dcs, self.dc_names, self.scenario_name, self.case_name)

    def _publish_all(self) -> list:
        return [PublishDC(i, self.dcs[i].copy()) for i in range(self.n)] + self._adcs()

    def _adcs(self) -> list:
        adcs = aggregate_adc(self.dcs)
        return [PublishADC(i, adcs[i]) for i in range(self.n)]
