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
