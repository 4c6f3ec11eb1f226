"""ament_flake8-style lint of the whole package (99 columns, single quotes, google imports)."""
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_flake8_clean():
    try:
        import flake8  # noqa: F401
    except ImportError:
        pytest.fail('flake8 is not installed: run `make test`, which installs it')
    paths = [p for p in ('sfda_ros', 'test', 'benchmarks', 'launch', 'setup.py')
             if os.path.exists(os.path.join(ROOT, p))]
    result = subprocess.run([sys.executable, '-m', 'flake8', *paths], cwd=ROOT,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
