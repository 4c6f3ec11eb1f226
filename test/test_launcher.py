"""sfda_ros.launcher: the console scripts' entry points (Ctrl-C guard around the imports)."""

import os
import re
import subprocess
import sys

import pytest

from sfda_ros import launcher

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_every_console_script_goes_through_the_launcher():
    with open(os.path.join(ROOT, 'setup.py')) as stream:
        scripts = dict(re.findall(r"'(\w+) = sfda_ros\.launcher:(\w+)'", stream.read()))
    assert set(scripts) == set(launcher.EXECUTABLES)
    assert all(name == attr and callable(getattr(launcher, attr))
               for name, attr in scripts.items())


def test_the_colcon_build_installs_the_same_executables():
    """CMakeLists.txt writes lib/sfda_ros/<exe> wrappers (what `ros2 run` finds)."""
    with open(os.path.join(ROOT, 'CMakeLists.txt')) as stream:
        listed = re.search(r'set\(SFDA_EXECUTABLES([^)]*)\)', stream.read()).group(1).split()
    assert sorted(listed) == sorted(launcher.EXECUTABLES)


def test_module_names_resolve_and_unknown_names_are_refused():
    assert launcher.module_of('sim') == launcher.module_of('sim_node') == 'sfda_ros.ros.sim_node'
    with pytest.raises(KeyError, match='unknown executable'):
        launcher.module_of('simulator')
    out = subprocess.run([sys.executable, '-m', 'sfda_ros.launcher', 'simulator'], cwd=ROOT,
                         capture_output=True, text=True, timeout=60,
                         env={**os.environ, 'PYTHONPATH': ROOT})
    assert out.returncode == 2 and "unknown executable 'simulator'" in out.stderr


def test_runs_the_executable_with_its_arguments():
    out = subprocess.run([sys.executable, '-m', 'sfda_ros.launcher', 'train', '--help'],
                         cwd=ROOT, capture_output=True, text=True, timeout=120,
                         env={**os.environ, 'PYTHONPATH': ROOT})
    assert out.returncode == 0 and out.stdout.startswith('usage: train')


FAKE_RUN = """
import sys
sys.path.insert(0, sys.argv[1])
from sfda_ros import launcher
launcher.EXECUTABLES['fake'] = 'fake_node'
sys.exit(launcher.run('fake'))
"""
# Like rclpy's C-extension import: a KeyboardInterrupt inside it surfaces as an ImportError.
FAKE_NODE = """
import os, signal, time
try:
    if os.environ.get('SEND_SIGNAL'):
        os.kill(os.getpid(), getattr(signal, os.environ['SEND_SIGNAL']))
    time.sleep(0.2)
except KeyboardInterrupt:
    raise ImportError("The C extension 'fake' isn't present on the system")
def main():
    print('main ran')
    return 0
"""


@pytest.mark.parametrize('send, code, ran', [('', 0, True), ('SIGINT', 130, False),
                                             ('SIGTERM', 130, False)])
def test_a_stop_signal_during_the_import_ends_quietly(tmp_path, send, code, ran):
    (tmp_path / 'fake_node.py').write_text(FAKE_NODE)
    out = subprocess.run([sys.executable, '-c', FAKE_RUN, str(tmp_path)], cwd=ROOT,
                         capture_output=True, text=True, timeout=60,
                         env={**os.environ, 'PYTHONPATH': ROOT, 'SEND_SIGNAL': send})
    assert out.returncode == code, out.stderr
    assert ('main ran' in out.stdout) == ran
    assert 'Traceback' not in out.stderr and 'ImportError' not in out.stderr, out.stderr


def test_an_import_error_without_a_signal_still_propagates(tmp_path):
    (tmp_path / 'fake_node.py').write_text('raise ImportError("really missing")\n')
    out = subprocess.run([sys.executable, '-c', FAKE_RUN, str(tmp_path)], cwd=ROOT,
                         capture_output=True, text=True, timeout=60,
                         env={**os.environ, 'PYTHONPATH': ROOT})
    assert out.returncode == 1 and 'ImportError: really missing' in out.stderr


# A node main whose teardown blocks in C *holding the GIL*, as Fast DDS did in rcl's node
# destruction (ctypes.PyDLL keeps the GIL; a Python watchdog thread could never run).
STUCK_NODE = """
import ctypes, sys
from sfda_ros import launcher
def main():
    print('spinning', flush=True)
    sleep, grace = int(sys.argv[2]), float(sys.argv[3])
    with launcher.exit_if_stuck(grace=grace):
        ctypes.PyDLL(None).sleep(sleep)
    print('teardown finished', flush=True)
    return 0
"""


def run_stuck(tmp_path, sleep: int, grace: float):
    (tmp_path / 'fake_node.py').write_text(STUCK_NODE)
    return subprocess.run([sys.executable, '-c', FAKE_RUN, str(tmp_path), str(sleep),
                           str(grace)], cwd=ROOT, capture_output=True, text=True, timeout=30,
                          env={**os.environ, 'PYTHONPATH': ROOT})


def test_a_teardown_that_hangs_holding_the_gil_ends_the_process_with_its_stacks(tmp_path):
    out = run_stuck(tmp_path, 60, 0.5)
    assert out.returncode == launcher.STUCK_EXIT, out.stderr
    assert 'teardown finished' not in out.stdout
    assert 'Timeout (0:00:00.500000)!' in out.stderr, out.stderr
    assert 'in main' in out.stderr, out.stderr          # the stuck thread's stack


def test_a_teardown_in_time_is_left_alone(tmp_path):
    out = run_stuck(tmp_path, 0, 2.0)
    assert out.returncode == 0 and 'teardown finished' in out.stdout, out.stderr
    assert 'Timeout' not in out.stderr


def test_sigusr1_writes_the_stacks_and_the_process_goes_on(tmp_path):
    (tmp_path / 'fake_node.py').write_text(STUCK_NODE)
    proc = subprocess.Popen([sys.executable, '-c', FAKE_RUN, str(tmp_path), '2', '30'],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, 'PYTHONPATH': ROOT})
    try:
        assert proc.stdout.readline().strip() == 'spinning'
        proc.send_signal(launcher.DUMP_STACKS)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0 and 'teardown finished' in out, err
    assert '(most recent call first)' in err and 'in main' in err, err
