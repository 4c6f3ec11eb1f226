"""The process side of every node executable: executor, main, teardown, one-shot timers."""

from __future__ import annotations

from typing import Any, Callable

from sfda_ros.launcher import exit_if_stuck
from sfda_ros.ros.parameters import ParameterError


def make_executor(context=None, hot_nodes=None, sweep_s: float = 0.1):
    """The executor of every node main (one place to change it). rclpy's experimental
    EventsExecutor delivered no state at all in this setup (Kilted wheels), so it is not used.

    rclpy's SingleThreadedExecutor builds, in Python, a wait set of every entity of every node
    (each subscription, timer, service) at each wake-up, and under load it wakes up about once
    per message. hot_nodes: wait on these nodes' entities only, and on every node's once every
    sweep_s (then without blocking): a cold node's message, timer or parameter request is up to
    sweep_s late. Composed policies wait on the node that takes the states instead of on 64
    nodes' DC readers and parameter services; fleet_bridge on itself, not on its DC readers'
    node (benchmarks/bench_fleet.py, docs/FLEET.md "Scaling to 64 robots").
    """
    import time

    from rclpy.executors import SingleThreadedExecutor

    class Executor(SingleThreadedExecutor):
        """SingleThreadedExecutor whose __del__ survives an interrupted __init__: a Ctrl-C (or
        the shutdown it causes) while rclpy builds the executor leaves `_sigint_gc` unset, and
        rclpy's own __del__ then prints an AttributeError traceback at exit. With hot_nodes it
        waits on those between sweeps."""

        next_sweep = 0.0                # monotonic time of the next wait on every node

        def __del__(self) -> None:
            if getattr(self, '_sigint_gc', None) is not None:
                super().__del__()

        def _wait_for_ready_callbacks(self, timeout_sec=None, nodes=None,
                                      condition=lambda: False):
            # rclpy's generator of the callbacks one wait set made ready (this signature in
            # Jazzy and Kilted); a new one is made for each wait set
            if hot_nodes and nodes is None:
                now = time.monotonic()
                if now >= self.next_sweep:
                    self.next_sweep = now + sweep_s
                    timeout_sec = 0.0       # take what every node has, without blocking
                elif timeout_sec is None or isinstance(timeout_sec, (int, float)):
                    until_sweep = self.next_sweep - now
                    if timeout_sec is None or timeout_sec < 0 or timeout_sec > until_sweep:
                        timeout_sec = until_sweep
                    nodes = [node for node in hot_nodes if node in self.get_nodes()]
            return super()._wait_for_ready_callbacks(timeout_sec, nodes, condition)

    return Executor(context=context)


def spin_nodes(build: Callable[[list], Any], logger_name: str, args=None,
               exit_codes: dict | None = None) -> None:
    """The main() of a node executable, in the ros2/demos form, for one node or several
    composed on one executor.

    rclpy.init, `build(nodes)` appends the nodes it makes (those made before a failure are torn
    down too) and may return keyword arguments of make_executor (hot_nodes), spin; Ctrl-C or
    an external shutdown end it cleanly (exit 0). An error of a type in `exit_codes`
    (ParameterError: 2, always) prints its message and exits with its code.
    """
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    codes = {ParameterError: 2, **(exit_codes or {})}
    interrupted = note_interrupts()
    rclpy.init(args=args)
    nodes: list = []
    code = 0
    try:
        if interrupted:
            return
        options = build(nodes) or {}
        executor = make_executor(**options)
        for node in nodes:
            executor.add_node(node)
        spin_until_interrupted(executor, interrupted)
    except tuple(codes) as exc:
        print(f'[{logger_name}] error: {exc}', file=sys.stderr, flush=True)
        code = next(c for kind, c in codes.items() if isinstance(exc, kind))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - re-raised unless Ctrl-C caused it
        if not shut_down_by_signal():
            raise
    finally:
        tear_down(nodes)
    if code:
        sys.exit(code)


SIGNAL_CHECK = 0.5
"""Seconds the executor waits at most before main() looks at the signals noted (see
spin_until_interrupted)."""


def spin_until_interrupted(executor, interrupted: list) -> None:
    """executor.spin(), which also ends within SIGNAL_CHECK s of a noted signal.

    rclpy's handler ends spin() by shutting the context down and waking the executor. On Jazzy,
    under load, a policy process once stayed in the executor's wait for more than 5 s after
    SIGINT, with nothing else due to wake it (bringup: "agent_1 did not end within 5 s of
    SIGINT", its stack in `_wait_for_ready_callbacks`). Waking every SIGNAL_CHECK s lets the
    Python handler of note_interrupts run, so a lost wake-up costs at most that long.
    """
    context = executor.context
    while context.ok() and not interrupted:
        executor.spin_once(timeout_sec=SIGNAL_CHECK)


def note_interrupts() -> list:
    """Make SIGINT only shut rclpy down, never raise KeyboardInterrupt; returns the list the
    signals are noted in (empty until one arrives).

    rclpy's own handler (installed by rclpy.init) shuts the context down, wakes the executor and
    then calls the Python handler it found. Python's default raises KeyboardInterrupt at whatever
    bytecode runs, which can be inside an rclpy constructor (an Executor, a Task), whose __del__
    then prints an AttributeError traceback at exit. This handler only notes the signal: a
    signal before rclpy.init ends main() before any node is built; after it the shut-down
    context ends spin() (ExternalShutdownException) or fails the node being built, and the
    noted signal ends spin_until_interrupted should rclpy's wake-up never come.
    """
    import signal

    seen: list = []
    signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    return seen


def spin_single_node(factory: Callable[[], Any], logger_name: str, args=None) -> None:
    """spin_nodes for the one node `factory()` builds."""
    spin_nodes(lambda nodes: nodes.append(factory()), logger_name, args)


def tear_down(nodes: list) -> None:
    """destroy_node() every node, then shut rclpy down; should the middleware hang in it, the
    process writes its stacks and exits with status 1 after TEARDOWN_GRACE s
    (launcher.exit_if_stuck)."""
    import rclpy

    with exit_if_stuck():
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


def one_shot_timer(node, delay: float, callback: Callable[[], Any]) -> Callable[[], None]:
    """Run `callback` once, `delay` s from now, on `node`'s executor. Returns the function that
    cancels it; cancelling again, or after it ran (also from inside `callback`), is a no-op."""
    done = False

    def cancel() -> None:
        nonlocal done
        if not done:
            done = True
            timer.cancel()
            node.destroy_timer(timer)

    def fire() -> None:
        cancel()
        callback()
    timer = node.create_timer(delay, fire)
    return cancel


def shut_down_by_signal() -> bool:
    """True when rclpy's context is gone: a Ctrl-C during start-up shuts it down under a node
    being built, which then fails with RCLError ('the given context is not valid')."""
    import rclpy
    return not rclpy.ok()
