"""The Python bring-up (what `make demo` runs), the launch file and the ROS parameter file."""

import ast
import functools
import glob
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import types

import pytest
import yaml

from sfda_ros.ros import bringup, manager_node, policy_node, sim_node, viz_node

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

PARAMS_FILE = os.path.join(REPO, 'config', 'ros', 'sfda.yaml')
LAUNCH_FILE = os.path.join(REPO, 'launch', 'sfda.launch.py')


def alive_with(marker: str) -> list[int]:
    """PIDs of live processes whose command line contains `marker`."""
    pids = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f'/proc/{entry}/cmdline', 'rb') as stream:
                cmdline = stream.read().decode(errors='replace')
            with open(f'/proc/{entry}/stat') as stream:
                state = stream.read().rsplit(')', 1)[1].split()[0]
        except OSError:
            continue
        if marker in cmdline and state != 'Z':
            pids.append(int(entry))
    return pids


def bringup_cmd(out, params, *extra):
    return [sys.executable, '-m', 'sfda_ros.ros.bringup', '--out', str(out), '--params-file',
            str(params), '--compose', *extra]


def test_bringup_plays_episodes_writes_heatmaps_and_leaves_nothing_behind(ros, tmp_path):
    params = tmp_path / 'marker_params.yaml'
    shutil.copy(PARAMS_FILE, params)
    out = tmp_path / 'demo'
    done = subprocess.run(bringup_cmd(out, params, '--scenario', 'pattern1', '--episodes', '2',
                                      '--episode-steps', '30', '--policy', 'greedy'),
                          cwd=REPO, env=ros.env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'episode 0: objects' in done.stdout and 'episode 1: objects' in done.stdout
    assert 'objects per episode' in done.stdout
    for i in range(4):
        assert (out / f'heatmap_agent_{i}.png').stat().st_size > 1000
    assert (out / 'heatmaps.png').exists()
    episodes = json.loads((out / 'episodes.json').read_text())
    assert [e['steps'] for e in episodes] == [30, 30]
    assert alive_with(str(params)) == []


def test_bringup_on_a_map_of_its_own_plays_the_map_independent_default(ros, tmp_path):
    """`bringup --map procedural/...` with no policy options: the shipped policy plays the
    paper's map only, so every policy takes the map-independent one, and the team collects."""
    done = subprocess.run([sys.executable, '-m', 'sfda_ros.ros.bringup', '--out',
                           str(tmp_path / 'demo'), '--compose', '--map',
                           'procedural/rooms/36x20/1007', '--scenario', 'three_quadrants',
                           '--episodes', '1', '--episode-steps', '40'],
                          cwd=REPO, env=ros.env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    episodes = json.loads((tmp_path / 'demo' / 'episodes.json').read_text())
    assert [e['steps'] for e in episodes] == [40] and sum(episodes[0]['objects']) > 0, episodes
    logs = ''.join(open(p, encoding='utf-8', errors='replace').read()
                   for p in glob.glob(str(tmp_path / 'demo' / 'logs' / '*.log')))
    assert 'taking the shipped map-independent sfda7_anymap.pt' in logs + done.stdout, \
        done.stdout


@pytest.mark.parametrize('sigint_at_start', ['default', 'ignored'])
def test_bringup_sigint_stops_everything(ros, tmp_path, sigint_at_start):
    params = tmp_path / 'marker_sigint.yaml'
    shutil.copy(PARAMS_FILE, params)
    # 'ignored', as a non-interactive shell's `bringup &` starts it: Python then leaves SIGINT
    # ignored, so bringup must install its own handler (either way, not the runner's)
    preexec = functools.partial(signal.signal, signal.SIGINT,
                                signal.SIG_IGN if sigint_at_start == 'ignored' else signal.SIG_DFL)
    proc = subprocess.Popen(bringup_cmd(tmp_path / 'demo', params, '--episodes', '100',
                                        '--episode-steps', '50'),
                            cwd=REPO, env=ros.env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            preexec_fn=preexec)
    try:
        line = ''
        deadline = time.monotonic() + 60
        while 'episode 0' not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
        assert 'episode 0' in line
        assert len(alive_with(str(params))) >= 3
        os.killpg(proc.pid, signal.SIGINT)
        rest, _ = proc.communicate(timeout=30)
        assert proc.returncode == 130, rest
        assert 'interrupted' in rest
        # what arrived before the interrupt is kept
        kept = json.loads((tmp_path / 'demo' / 'episodes.json').read_text())
        assert len(kept) >= 1 and kept[0]['episode'] == 0
        time.sleep(0.5)
        assert alive_with(str(params)) == []
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


# A child that takes 0.3 s to stop and writes down when it was asked and when it was done.
SLOW_STOPPER = """
import signal, sys, time
def stop(*_):
    with open(sys.argv[1], 'a') as log:
        log.write(sys.argv[2] + ' asked\\n')
    time.sleep(0.3)
    with open(sys.argv[1], 'a') as log:
        log.write(sys.argv[2] + ' done\\n')
    sys.exit(0)
signal.signal(signal.SIGINT, stop)
print('ready', flush=True)
while True:
    time.sleep(0.05)
"""


def test_children_are_stopped_one_after_the_other_the_last_started_first(tmp_path):
    record = tmp_path / 'record.txt'
    children = bringup.Children(str(tmp_path))
    for label in ('sim', 'manager', 'policies'):
        children.start(label, [sys.executable, '-c', SLOW_STOPPER, str(record), label])
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(
            'ready' in (tmp_path / f'{label}.log').read_text()
            for label in ('sim', 'manager', 'policies')):
        time.sleep(0.05)
    assert children.stop() is True
    assert record.read_text().split('\n')[:-1] == [
        'policies asked', 'policies done', 'manager asked', 'manager done', 'sim asked',
        'sim done']
    assert [p.returncode for _label, p in children.procs] == [0, 0, 0]


def test_params_file_matches_the_declared_parameters():
    data = yaml.safe_load(open(PARAMS_FILE))
    for key, module in (('sim', sim_node), ('manager', manager_node),
                        ('/**/policy', policy_node), ('viz', viz_node)):
        values = data[key]['ros__parameters']
        assert set(values) == set(module.PARAMETERS), key
        for name, value in values.items():
            default = module.PARAMETERS[name][0]
            assert type(value) is type(default), (key, name, value, default)
            assert value == default, (key, name)


def test_launch_file_compiles_and_starts_the_same_nodes():
    source = open(LAUNCH_FILE).read()
    tree = ast.parse(source)
    compile(tree, LAUNCH_FILE, 'exec')
    calls = [node for node in ast.walk(tree) if isinstance(node, ast.Call)
             and getattr(node.func, 'id', '') == 'Node']
    executables = {kw.value.value for call in calls for kw in call.keywords
                   if kw.arg == 'executable'}
    assert executables == {'sim', 'manager', 'policy', 'record', 'rviz2'}
    names = {kw.value.value for call in calls for kw in call.keywords if kw.arg == 'name'}
    assert names == {'sim', 'manager', 'policy', 'record', 'rviz2'}
    assert 'namespace=agent_ns(i)' in source
    assert 'generate_launch_description' in source
    from sfda_ros.launcher import module_of
    setup = open(os.path.join(REPO, 'setup.py')).read()
    for exe, module in (('sim', 'sim_node'), ('manager', 'manager_node'),
                        ('policy', 'policy_node'), ('dc', 'dc_cli'), ('bringup', 'bringup'),
                        ('record', 'record_node'), ('replay', 'replay')):
        assert f"'{exe} = sfda_ros.launcher:{exe}'" in setup
        assert module_of(exe) == f'sfda_ros.ros.{module}'


def test_launch_file_and_bringup_start_the_same_team_by_default(monkeypatch):
    """Both read core.team.TEAM: the same agents, map, scenario, case and seed."""
    from sfda_ros.core.team import TEAM
    from sfda_ros.ros.bringup import parse_args
    launch = load_launch_file_with_stub_launch(monkeypatch)
    args = parse_args([])
    defaults = {name: value for name, (value, _help) in launch.ARGUMENTS.items()}
    for field, got in (('n_agents', args.n_agents), ('map', args.map),
                       ('scenario', args.scenario), ('case', args.case), ('seed', args.seed)):
        assert str(got) == defaults[field] == str(getattr(TEAM, field)), field


@pytest.mark.parametrize('module', ['sim_node', 'manager_node', 'policy_node'])
def test_nodes_start_with_the_params_file(ros, module):
    extra = {'policy_node': ['-r', '__ns:=/agent_1']}.get(module, [])
    node = ros.start(module, extra=['--ros-args', '--params-file', PARAMS_FILE, *extra])
    text = {'sim_node': "map 'central_room' 49 x 25, 4 agents, seed 0, lockstep",
            'manager_node': "scenario 'exp2' case '0' for 4 agents",
            'policy_node': 'agent_1: policy checkpoint ('}[module]
    assert node.wait_for_output(text, 20), node.output()
    assert node.stop() == 0, node.output()


def load_launch_file_with_stub_launch(monkeypatch):
    """The launch file's module, on stand-ins of launch / launch_ros (not on PyPI) that record
    what the file builds."""
    import importlib.util
    import sys
    import types

    class Recorded:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]
    names = {'launch': ['LaunchDescription'],
             'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'LogInfo',
                                'OpaqueFunction', 'RegisterEventHandler'],
             'launch.event_handlers': ['OnProcessExit'], 'launch.events': ['Shutdown'],
             'launch_ros.actions': ['Node']}
    for module, classes in names.items():
        stub = types.ModuleType(module)
        for cls in classes:
            setattr(stub, cls, type(cls, (Recorded,), {}))
        monkeypatch.setitem(sys.modules, module, stub)
    substitutions = types.ModuleType('launch.substitutions')
    substitutions.LaunchConfiguration = LaunchConfiguration
    monkeypatch.setitem(sys.modules, 'launch.substitutions', substitutions)
    monkeypatch.setitem(sys.modules, 'launch_ros', types.ModuleType('launch_ros'))
    spec = importlib.util.spec_from_file_location('sfda_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize('episodes, ends', [('3', True), ('0', False)])
def test_launch_ends_when_the_sim_has_played_its_episodes(monkeypatch, episodes, ends):
    module = load_launch_file_with_stub_launch(monkeypatch)
    context = {name: default for name, (default, _text) in module.ARGUMENTS.items()}
    context.update(episodes=episodes, params_file=PARAMS_FILE)
    actions = module._nodes(context)
    sim = next(a for a in actions if a.kwargs.get('executable') == 'sim')
    assert sim.kwargs['parameters'][1]['exit_when_done'] is ends
    handler = next(a for a in actions if type(a).__name__ == 'RegisterEventHandler')
    on_exit = handler.args[0]
    assert on_exit.kwargs['target_action'] is sim
    assert type(on_exit.kwargs['on_exit'][0].kwargs['event']).__name__ == 'Shutdown'


@pytest.mark.parametrize('compose', ['false', 'true'])
def test_launch_ends_when_a_required_node_fails(monkeypatch, compose):
    """nav2's required nodes: the manager and every policy process end the launch (a line and
    a Shutdown) when they exit with an error, and not when they end cleanly or on Ctrl-C."""
    module = load_launch_file_with_stub_launch(monkeypatch)
    context = {name: default for name, (default, _text) in module.ARGUMENTS.items()}
    context.update(params_file=PARAMS_FILE, compose=compose, n_agents='3')
    actions = module._nodes(context)
    watched = {}
    for action in actions:
        if type(action).__name__ == 'RegisterEventHandler':
            on_exit = action.args[0]
            watched[id(on_exit.kwargs['target_action'])] = on_exit.kwargs['on_exit']
    nodes = [a for a in actions if type(a).__name__ == 'Node']
    required = [n for n in nodes if n.kwargs['executable'] in ('manager', 'policy')]
    assert len(required) == (2 if compose == 'true' else 4)
    for node in required:
        on_exit = watched[id(node)]
        assert on_exit(types.SimpleNamespace(returncode=0), None) is None
        assert on_exit(types.SimpleNamespace(returncode=-2), None) is None
        ended = on_exit(types.SimpleNamespace(returncode=3), None)
        assert [type(a).__name__ for a in ended] == ['LogInfo', 'EmitEvent']
        assert 'status 3' in ended[0].kwargs['msg']
        assert type(ended[1].kwargs['event']).__name__ == 'Shutdown'


def test_bringup_ends_with_the_status_of_a_policy_that_cannot_drive_the_team(ros, tmp_path):
    """A 4-agent checkpoint with per-agent channels and --n-agents 6: the policies exit 3 at
    start-up, and bringup stops the team, names the node and its reason, and exits 3."""
    checkpoint = os.path.join(REPO, 'models', 'sfda7_iqn.pt')
    done = subprocess.run(bringup_cmd(tmp_path / 'out', PARAMS_FILE, '--n-agents', '6',
                                      '--episodes', '1', '--policy', 'checkpoint',
                                      '--checkpoint', checkpoint),
                          cwd=REPO, env=ros.env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 3, done.stdout + done.stderr
    assert 'policies exited with status 3, stopping the team' in done.stderr, done.stderr
    assert 'sfda7_iqn.pt' in done.stderr and 'episodes arrived' not in done.stderr
    log = (tmp_path / 'out' / 'logs' / 'policies.log').read_text()
    assert 'Traceback' not in log and 'first state' not in log, log


def test_launch_records_when_asked_and_the_sim_waits_for_the_recorder(monkeypatch):
    module = load_launch_file_with_stub_launch(monkeypatch)
    context = {name: default for name, (default, _text) in module.ARGUMENTS.items()}
    context.update(params_file=PARAMS_FILE, n_agents='3')
    plain = module._nodes(context)
    assert not any(a.kwargs.get('executable') == 'record' for a in plain)
    actions = module._nodes({**context, 'record': '/tmp/run.mcap'})
    recorder = next(a for a in actions if a.kwargs.get('executable') == 'record')
    assert recorder.kwargs['arguments'] == ['/tmp/run.mcap', '--n-agents', '3']
    sim = next(a for a in actions if a.kwargs.get('executable') == 'sim')
    assert sim.kwargs['parameters'][1]['wait_for_recorder'] is True


def test_launch_turns_the_sims_markers_on_and_starts_rviz_when_asked(monkeypatch):
    module = load_launch_file_with_stub_launch(monkeypatch)
    context = {name: default for name, (default, _text) in module.ARGUMENTS.items()}
    context.update(params_file=PARAMS_FILE, n_agents='3')

    def executables(**changes):
        actions = module._nodes({**context, **changes})
        return [a.kwargs.get('executable') or type(a).__name__ for a in actions
                if type(a).__name__ in ('Node', 'LogInfo')]

    def sim_markers(**changes):
        sim = next(a for a in module._nodes({**context, **changes})
                   if a.kwargs.get('executable') == 'sim')
        return sim.kwargs['parameters'][1]['markers']
    assert sim_markers() is False and sim_markers(viz='true') is True
    assert sim_markers(rviz='true') is True
    assert executables(viz='true') == executables()     # no viz process beside the sim
    from ament_index_python.packages import PackageNotFoundError
    real_share = module.get_package_share_directory

    def share(package):
        if package == 'rviz2':
            raise PackageNotFoundError(package)
        return real_share(package)
    monkeypatch.setattr(module, 'get_package_share_directory', share)
    without = executables(rviz='true')            # no rviz2 here: a line
    assert 'LogInfo' in without and 'rviz2' not in without
    monkeypatch.setattr(module, 'get_package_share_directory',
                        lambda package: '/opt/ros/x/share/' + package)
    actions = module._nodes({**context, 'rviz': 'true'})
    rviz = next(a for a in actions if a.kwargs.get('executable') == 'rviz2')
    assert rviz.kwargs['arguments'] == ['-d', '/opt/ros/x/share/sfda_ros/rviz/sfda.rviz']


def test_sim_with_exit_when_done_ends_cleanly_after_its_episodes(ros):
    sim = ros.start('sim_node', params={'n_agents': 1, 'episodes': 1, 'episode_steps': 3,
                                        'action_timeout': 0.2, 'startup_timeout': 0.5,
                                        'exit_when_done': True})
    assert sim.popen.wait(timeout=60) == 0, sim.output()
    assert 'played 1 episodes' in sim.output() and 'Traceback' not in sim.output()


def doc_command(path, executable):
    """The arguments of the first `<executable> ...` line of a doc's code block."""
    for line in open(os.path.join(REPO, path), encoding='utf-8'):
        if line.startswith(executable + ' '):
            return line.split('#')[0].split()[1:]
    raise AssertionError(f'no {executable} command in {path}')


def test_the_watch_it_commands_record_replay_and_animate_as_the_docs_show(ros, tmp_path):
    """README's "Watch it" (docs/ROS.md has the same lines): bringup with --record and --gif,
    then replay of the recording; runs/watch is moved under tmp_path."""
    for doc in ('README.md', 'docs/ROS.md'):
        assert doc_command(doc, 'bringup') == doc_command('README.md', 'bringup'), doc
        assert doc_command(doc, 'replay') == doc_command('README.md', 'replay'), doc
    out = str(tmp_path / 'watch')
    args = [a.replace('runs/watch', out) for a in doc_command('README.md', 'bringup')]
    done = subprocess.run([sys.executable, '-m', 'sfda_ros.ros.bringup', *args,
                           '--policy', 'greedy'], cwd=REPO, env=ros.env, capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    assert ': match' in done.stdout and os.path.getsize(f'{out}/gif/episode_0.gif') > 1000
    replay_args = [a.replace('runs/watch', out) for a in doc_command('README.md', 'replay')]
    again = subprocess.run([sys.executable, '-m', 'sfda_ros.ros.replay', *replay_args],
                           cwd=REPO, env=ros.env, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and 'episode 0: 30 states' in again.stdout, again.stdout
    assert ': match' in again.stdout, again.stdout + again.stderr
