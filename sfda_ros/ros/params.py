"""Helpers shared by the nodes: parameters (declare, read once, validate), DC intake, main()."""

from __future__ import annotations

import re
from typing import Any, Callable, Mapping

from rcl_interfaces.msg import ParameterDescriptor

from sfda_ros.core.config import coerce_scalar
from sfda_ros.core.protocol import agent_ns
from sfda_ros.launcher import exit_if_stuck

AGENT_NAMESPACE = re.compile(r'(?:^|/)agent_(\d+)$')


class ParameterError(ValueError):
    """A node parameter has a value outside what the node accepts."""


def coerce(name: str, value: Any, default: Any) -> Any:
    """`value` as the type of `default` (core.config.coerce_scalar, the rule of config files
    too), or ParameterError naming the parameter."""
    if type(default) not in (bool, int, float, str):
        return value
    return coerce_scalar(f'parameter {name!r}', type(default), value, ParameterError)


def declare(node, spec: Mapping[str, tuple[Any, str]], live: tuple = ()) -> dict:
    """Declare every `name: (default, description)` of `spec` and return {name: value}.

    A value given at start-up (`-p name:=value`, a parameter file) is converted to the
    default's type by `coerce` (ParameterError names the parameter otherwise). Parameters not
    in `live` are read-only: the node reads them once, so `ros2 param set` is refused rather
    than answered "successful" with no effect.
    """
    values = {}
    for name, (default, description) in spec.items():
        # Typed declaration refuses an override of another type with a traceback; read the
        # override untyped first, convert it, then declare the parameter typed.
        node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True))
        value = coerce(name, node.get_parameter(name).value, default)
        node.undeclare_parameter(name)
        read_only = name not in live
        text = description + ('' if not read_only else ' (read at start-up; read-only)')
        # A live string parameter takes a number too (`ros2 param set /manager case 1` sends
        # an integer); the node's callback converts it by the same rule.
        dynamic = not read_only and isinstance(default, str)
        node.declare_parameter(name, value, ParameterDescriptor(
            description=text, read_only=read_only, dynamic_typing=dynamic),
            ignore_override=True)
        values[name] = value
    return values


def check(ok: bool, name: str, value: Any, expected: str) -> None:
    """Raise ParameterError naming the parameter unless `ok`."""
    if not ok:
        raise ParameterError(f'parameter {name!r} = {value!r}: expected {expected}')


def agent_id_from_namespace(namespace: str) -> int | None:
    """3 for '/agent_3' (or '/robots/agent_3'), None when the namespace names no agent."""
    match = AGENT_NAMESPACE.search(namespace.rstrip('/'))
    return int(match.group(1)) if match else None


def run_checked(build: Callable[[], Any], logger_name: str):
    """Call `build`; on ParameterError print the message and exit with status 2."""
    import sys
    try:
        return build()
    except ParameterError as exc:
        print(f'[{logger_name}] error: {exc}', file=sys.stderr, flush=True)
        raise SystemExit(2) from exc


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


def take_up_backlog(node, backlog, what: str) -> None:
    """Handle what came before /map (core.protocol.Backlog); log how much had to be dropped."""
    dropped = backlog.drain()
    if dropped:
        log_limited(node, 'early_dropped', f'{dropped} {what} message(s) that came before /map '
                    f'were dropped (the last {backlog.maxlen} are kept)', level='warning')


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


def report_unknown_agents(node, suffix: str, n_agents: int, reported: set) -> None:
    """Log once (error, counter `unknown_agent`) each topic `/agent_<k><suffix>` on the graph
    with k >= n_agents: nothing in the team reads it (`reported` remembers the topics)."""
    for name, _types in node.get_topic_names_and_types():
        if not name.endswith(suffix):
            continue
        match = AGENT_NAMESPACE.search(name[:-len(suffix)])
        if match and int(match.group(1)) >= n_agents and name not in reported:
            reported.add(name)
            node.counters['unknown_agent'] += 1
            node.get_logger().error(
                f'{name}: agent {match.group(1)} is not in the team (agents 0..{n_agents - 1});'
                f' ignored (unknown_agent #{node.counters["unknown_agent"]})')


def log_line(node, line) -> None:
    """Log a core.protocol.Log line at its level."""
    # One call line per severity: rclpy's logger refuses a call site whose severity changes
    # between calls ("Logger severity cannot be changed between calls").
    logger = node.get_logger()
    if line.level == 'info':
        logger.info(line.text)
    elif line.level == 'warning':
        logger.warning(line.text)
    else:
        logger.error(line.text)


def log_limited(node, key: str, text: str, level: str = 'error') -> int:
    """Count `key` in node.counters and log `text` when core.protocol.log_due says so (the
    first 5 times, then every 100th). Returns the count."""
    from sfda_ros.core.protocol import limited
    for line in limited(node.counters, key, text, level):
        log_line(node, line)
    return node.counters[key]


def accept_dc(node, agent: int, msg, info, frame_id: str | None = None):
    """The DC grid (X, Y) bool of a message on /agent_<agent>/dc, or None when it is bad.

    A bad DC is counted in `node.counters['bad_dc']` and logged (rate-limited); the caller
    keeps the agent's last good DC. `frame_id`: the map's frame, which the DC must share.
    """
    from sfda_ros.ros import conversions as cv
    try:
        return cv.msg_to_dc(msg, info, f'DC on /{agent_ns(agent)}/dc', frame_id=frame_id)
    except cv.ConversionError as exc:
        log_limited(node, 'bad_dc', f'rejected {exc}; {agent_ns(agent)} keeps its last good DC')
        return None
