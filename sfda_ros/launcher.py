"""Entry points that import their module inside a Ctrl-C guard.

Importing torch and rclpy takes a second or more on a small machine; a SIGINT in that window
would end the process with a KeyboardInterrupt traceback, or, when it lands inside rclpy's
C-extension import, with an ImportError ("The C extension ... isn't present") chained to the
KeyboardInterrupt. Through this module SIGINT and SIGTERM are blocked while the executable's
module is imported; a signal that arrived meanwhile then ends the process quietly with exit
code 130 (128 + SIGINT, as shells report it) before main() runs. Once a node runs, its own
handling applies (exit 0 on Ctrl-C).

A process started through here also writes every thread's Python stack to its stderr (the
node's log) on SIGUSR1: `kill -USR1 <pid>` shows what a node that does not stop is doing, and
bringup and the tests do it before they escalate past SIGINT. exit_if_stuck() bounds a node's
teardown: the middleware can hang in it (Fast DDS, in rcl's node destruction).

    python -m sfda_ros.launcher <executable> [args ...]      # sim, manager, policy, dc, ...
"""

from __future__ import annotations

import contextlib
import faulthandler
import functools
import importlib
import signal
import sys

EXECUTABLES = {
    'sim': 'sfda_ros.ros.sim_node',
    'manager': 'sfda_ros.ros.manager_node',
    'policy': 'sfda_ros.ros.policy_node',
    'dc': 'sfda_ros.ros.dc_cli',
    'fleet_bridge': 'sfda_ros.ros.fleet_bridge_node',
    'standin_robot': 'sfda_ros.ros.standin_robot_node',
    'standin_tasks': 'sfda_ros.ros.standin_tasks_node',
    'viz': 'sfda_ros.ros.viz_node',
    'record': 'sfda_ros.ros.record_node',
    'replay': 'sfda_ros.ros.replay',
    'bringup': 'sfda_ros.ros.bringup',
    'train': 'sfda_ros.training.train',
    'imitate': 'sfda_ros.training.imitate',
    'evaluate': 'sfda_ros.training.evaluate',
    'compare': 'sfda_ros.training.compare',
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


STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
DUMP_STACKS = signal.SIGUSR1
"""The signal on which a process started here writes its threads' Python stacks to stderr."""


TEARDOWN_GRACE = 3.0
"""Seconds a node's teardown may take before exit_if_stuck() ends the process (a clean one
takes well under 0.5 s; bringup waits 5 s after SIGINT, `ros2 launch` 5 s before SIGTERM)."""

STUCK_EXIT = 1
"""The exit status of a process that exit_if_stuck() ended (faulthandler's, fixed)."""


@contextlib.contextmanager
def exit_if_stuck(grace: float = TEARDOWN_GRACE):
    """Run the block; if it has not finished after `grace` s, write every thread's Python stack
    to stderr (headed "Timeout (0:00:03)!") and end the process with status 1.

    For a node's teardown (destroy_node, rclpy shutdown) once it was asked to stop. Fast DDS
    3.2 deadlocked there in about 1 of 150-250 bring-ups here whose nodes all stopped at once
    (gdb: rcl_node_fini -> rmw_destroy_node -> destroy_participant -> DomainParticipant::
    set_listener waits for a discovery callback, on_writer_discovery for a leaving peer's
    writer, which waits on a participant mutex), with the GIL held, so no Python thread could
    act; and rclpy, shut down, takes SIGINT and SIGTERM over, so only SIGKILL would end the
    process. faulthandler's watchdog is a C thread that needs no GIL.
    """
    faulthandler.dump_traceback_later(grace, exit=True)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def import_quietly(module: str):
    """Import `module` with SIGINT / SIGTERM blocked; None if one arrived meanwhile (it is
    then discarded, and the caller exits 130)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    failure = None
    try:
        loaded = importlib.import_module(module)
    except Exception as exc:  # noqa: BLE001 - re-raised below unless a stop signal came
        failure = exc
    pending = STOP_SIGNALS & signal.sigpending()
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in pending}
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)       # delivered, ignored
    for sig, handler in previous.items():
        signal.signal(sig, handler)
    if pending:
        return None
    if failure is not None:
        raise failure
    return loaded


def run(name: str):
    """Import the executable's module and call its main() (it reads sys.argv)."""
    faulthandler.enable()             # a crash (SIGSEGV, SIGABRT, ...) writes its stacks too
    faulthandler.register(DUMP_STACKS, all_threads=True)
    try:
        loaded = import_quietly(module_of(name))
        if loaded is None:
            return INTERRUPTED
        return loaded.main()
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
