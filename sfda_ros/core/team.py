"""The team a bring-up starts, described once.

`ros2 launch sfda_ros sfda.launch.py` (its launch arguments) and `bringup` (its options) both
take their defaults from TEAM, so the two ways of starting the system start the same one.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Team:
    """What a bring-up starts when nothing is said."""

    n_agents: int = 4
    """N: the sim's agents, one policy node each (namespaces agent_0 ..)."""
    map: str = 'central_room'
    """The sim's map (config/maps/<name>.yaml or a map file)."""
    scenario: str = 'pattern1'
    """The manager's DC scenario (config/scenarios/<name>.yaml)."""
    case: str = '0'
    """The scenario's case (index or name)."""
    seed: int = 0
    """Game seed (sim) and the policies' tie-break / tau seed."""


TEAM = Team()
