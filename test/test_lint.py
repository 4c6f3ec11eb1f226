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


def _imports(path):
    import ast
    tree = ast.parse(open(path, encoding='utf-8').read(), path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module


@pytest.mark.parametrize('folder', ['core', 'training'])
def test_core_and_training_never_import_ros(folder):
    """The layout's one rule: sfda_ros/core and sfda_ros/training import neither rclpy (nor
    any ROS message package) nor the ROS layer, anywhere in a module (functions included)."""
    ros = ('rclpy', 'rcl_interfaces', 'std_msgs', 'nav_msgs', 'geometry_msgs', 'rosgraph_msgs',
           'visualization_msgs', 'sfda_ros.ros', 'sfda_ros.msg', 'launch', 'ament_index_python')
    allowed = {('sfda_ros/core/data_files.py', 'ament_index_python.packages')}  # optional lookup
    offenders = []
    base = os.path.join(ROOT, 'sfda_ros', folder)
    for name in sorted(os.listdir(base)):
        if not name.endswith('.py'):
            continue
        rel = f'sfda_ros/{folder}/{name}'
        for module in _imports(os.path.join(base, name)):
            banned = module.split('.')[0] in ros or module.startswith(ros)
            if banned and (rel, module) not in allowed:
                offenders.append((rel, module))
    assert not offenders, offenders
