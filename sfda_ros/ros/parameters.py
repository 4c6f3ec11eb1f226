"""Node parameters: declared from a spec of (default, description), read once, checked.

A value given at start-up is converted by the one number rule of the project
(core.config.coerce_scalar); a bad one raises ParameterError naming the parameter, which the
process main reports with exit status 2.
"""

from __future__ import annotations

from typing import Any, Mapping

from rcl_interfaces.msg import ParameterDescriptor

from sfda_ros.core.config import coerce_scalar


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
