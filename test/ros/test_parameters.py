"""Parameters: start-up values converted or refused in one line, and every parameter either
applied live or read-only (set through the parameter service, as `ros2 param set` does)."""

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

from sfda_ros.ros import manager_node, policy_node, sim_node
from sfda_ros.ros.parameters import coerce, ParameterError


@pytest.mark.parametrize('value, default, want', [
    (1, 1.0, 1.0), (2.0, 3, 2), (999, '0', '999'), (0.5, 'x', '0.5'), (True, False, True),
    ('lower', 'x', 'lower')])
def test_coerce_accepts_what_the_user_meant(value, default, want):
    got = coerce('p', value, default)
    assert got == want and type(got) is type(want)


@pytest.mark.parametrize('value, default', [
    (1.5, 0), (1e20, 0), ('four', 0), (True, 0), (float('nan'), 0.0), (float('inf'), 0.0),
    ('fast', 1.0), (1, False), ([1], 'x')])
def test_coerce_refuses_naming_the_parameter(value, default):
    with pytest.raises(ParameterError, match="parameter 'seed'"):
        coerce('seed', value, default)


def random_bytes_file(tmp_path):
    path = tmp_path / 'map.yaml'
    path.write_bytes(bytes(range(256)) * 4)
    return str(path)


@pytest.mark.parametrize('module, raw, name', [
    ('sim_node', 'seed:=1.5', 'seed'), ('sim_node', 'seed:=1e20', 'seed'),
    ('sim_node', 'n_agents:=four', 'n_agents'), ('sim_node', 'origin_x:=nan', 'origin_x'),
    ('sim_node', 'resolution:=-1.0', 'resolution'), ('sim_node', 'seed:=-5', 'seed'),
    ('sim_node', 'n_objects:=-1', 'n_objects'), ('sim_node', 'map:=RANDOM_BYTES', 'map'),
    ('sim_node', 'markers_rate_hz:=-1.0', 'markers_rate_hz'),
    ('manager_node', 'seed:=x', 'seed'), ('policy_node', 'dc_wait:=soon', 'dc_wait'),
    ('policy_node', 'loop_memory:=-2', 'loop_memory'),
    ('policy_node', 'yield_steps:=-1', 'yield_steps')])
def test_bad_start_up_value_ends_in_one_line_naming_it(ros, tmp_path, module, raw, name):
    raw = raw.replace('RANDOM_BYTES', random_bytes_file(tmp_path))
    proc = ros.start(module, ns='/agent_0' if module == 'policy_node' else None,
                     extra=['--ros-args', '-p', raw])
    code = proc.popen.wait(timeout=60)
    out = proc.output()
    assert code == 2, out
    assert f"parameter '{name}'" in out and 'Traceback' not in out, out


@pytest.mark.parametrize('module, raw, line', [
    ('sim_node', 'action_timeout:=1', 'waiting for policies'),
    ('policy_node', 'dc_wait:=5', 'policy greedy'),
    ('manager_node', 'case:=999', "case '999'")])
def test_start_up_value_of_the_neighbouring_type_is_accepted(ros, module, raw, line):
    proc = ros.start(module, ns='/agent_0' if module == 'policy_node' else None,
                     extra=['--ros-args', '-p', raw])
    assert proc.wait_for_output(line, 30), proc.output()
    assert proc.popen.poll() is None and 'Traceback' not in proc.output()


def typed_value(value):
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=not value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value + 1)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value + 1.5)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value + 'x')


def call(ros, node, service, request, proc):
    """One parameter service call; the limits are generous: the CI runs two suites side by
    side on two cores, and under that load a Jazzy run once failed here with 20 s / 10 s."""
    name = {SetParameters: 'set_parameters', GetParameters: 'get_parameters'}[service]
    client = ros.node.create_client(service, f'/{node}/{name}')
    assert client.wait_for_service(timeout_sec=60), proc.output()
    future = client.call_async(request)
    assert ros.spin_until(future.done, 60), proc.output()
    return future.result()


@pytest.mark.parametrize('module, node, spec, live', [
    ('sim_node', 'sim', sim_node.PARAMETERS, ()),
    ('manager_node', 'manager', manager_node.PARAMETERS, ('scenario', 'case')),
    ('policy_node', 'agent_0/policy', policy_node.PARAMETERS, policy_node.GUARD_PARAMETERS)])
def test_every_start_up_parameter_is_read_only(ros, module, node, spec, live):
    ns = '/agent_0' if module == 'policy_node' else None
    proc = ros.start(module, ns=ns, bare=True)
    names = [n for n in spec if n not in live]
    request = SetParameters.Request()
    request.parameters = [ParameterMsg(name=n, value=typed_value(spec[n][0])) for n in names]
    results = call(ros, node, SetParameters, request, proc).results
    refused = {n: r.reason for n, r in zip(names, results) if not r.successful}
    assert set(refused) == set(names), refused
    assert all('read-only' in reason for reason in refused.values()), refused
    get = GetParameters.Request()
    get.names = names
    values = call(ros, node, GetParameters, get, proc).values
    for n, value in zip(names, values):            # unchanged: still the defaults
        default = spec[n][0]
        field = {bool: 'bool_value', int: 'integer_value', float: 'double_value',
                 str: 'string_value'}[type(default)]
        assert getattr(value, field) == default, n
