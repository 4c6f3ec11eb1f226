"""Entry points that import their module inside a Ctrl-C guard.

Importing torch and rclpy takes a second or more on a small machine; a SIGINT in that window
would end the process with a KeyboardInterrupt traceback. Through this module it ends quietly
with exit code 130 (128 + SIGINT, as shells report it); once a node runs, its own handling
applies (exit 0 on Ctrl-C).

    python -m sfda_ros.launcher <executable> [args ...]      # sim, manager, policy, dc, ...
"""

from __future__ import annotations

import functools
import importlib
import sys

EXECUTABLES = {
    'sim': 'sfda_ros.ros.sim_node',
    'manager': 'sfda_ros.ros.manager_node',
    'policy': 'sfda_ros.ros.policy_node',
    'dc': 'sfda_ros.ros.dc_cli',
    'bringup': 'sfda_ros.ros.bringup',
    'train': 'sfda_ros.training.train',
    'evaluate': 'sfda_ros.training.evaluate',
    'baselines': 'sfda_ros.training.baselines_table',
    'reproduce': 'sfda_ros.training.reproduce',
}
"""Executable name -> module with a main(); the module's last name works too (sim_node)."""

INTERRUPTED = 130


def module_of(name: str) -> str:
    """The module of an executable or of a module's last name; KeyError names the choices."""
    if name in EXECUTABLES:
        return EXECUTABLES[name]
    for module in EXECUTABLES.values():
        if module.rsplit('.', 1)[1] == name:
            return module
    raise KeyError(f'unknown executable {name!r}; one of {sorted(EXECUTABLES)}')


def run(name: str):
    """Import the executable's module and call its main() (it reads sys.argv)."""
    try:
        main = importlib.import_module(module_of(name)).main
        return main()
    except KeyboardInterrupt:
        return INTERRUPTED


def main() -> int:
    if len(sys.argv) < 2 or sys.argv[1] in ('-h', '--help'):
        print(__doc__.strip().splitlines()[-1].strip(), file=sys.stderr)
        return 0 if len(sys.argv) >= 2 else 2
    name = sys.argv[1]
    try:
        module_of(name)
    except KeyError as exc:
        print(f'sfda_ros.launcher: {exc.args[0]}', file=sys.stderr)
        return 2
    sys.argv = [name] + sys.argv[2:]
    return run(name)


# console_scripts (setup.py): `sim = sfda_ros.launcher:sim`, ...
for _name in EXECUTABLES:
    globals()[_name] = functools.partial(run, _name)

if __name__ == '__main__':
    sys.exit(main())
