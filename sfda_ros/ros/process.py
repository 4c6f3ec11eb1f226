"""The process side of every node executable: executor, main, teardown, one-shot timers."""

from __future__ import annotations

from typing import Any, Callable

from sfda_ros.launcher import exit_if_stuck
from sfda_ros.ros.parameters import ParameterError


def make_executor(context=None):
    """The executor of every node main (one place to change it). rclpy's experimental
    EventsExecutor delivered no state at all in this setup (Kilted wheels), so it is not used.
    """
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def spin_single_node(factory: Callable[[], Any], logger_name: str, args=None) -> None:
    """The main() of a one-node executable, in the ros2/demos form.

    rclpy.init, build the node, spin; Ctrl-C or an external shutdown end it cleanly (exit 0),
    a ParameterError prints its message and exits with status 2.
    """
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        executor.spin()
    except ParameterError as exc:
        print(f'[{logger_name}] error: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: BLE001 - re-raised unless Ctrl-C caused it
        if not shut_down_by_signal():
            raise
    finally:
        tear_down([] if node is None else [node])
    if code:
        sys.exit(code)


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
