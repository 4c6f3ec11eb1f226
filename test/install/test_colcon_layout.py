"""`colcon build` gives the layout `ros2 run` / `ros2 launch` need on a ROS 2 distro."""
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)
from sfda_ros.launcher import EXECUTABLES  # noqa: E402 - the source tree's list


@pytest.fixture(scope='module')
def install_base(tmp_path_factory):
    colcon = shutil.which('colcon') or os.path.join(os.path.dirname(sys.executable), 'colcon')
    if not os.path.exists(colcon):
        pytest.fail('colcon is not installed: run `make test`, which installs it')
    base = tmp_path_factory.mktemp('colcon')
    result = subprocess.run(
        [colcon, 'build', '--base-paths', ROOT, '--build-base', str(base / 'build'),
         '--install-base', str(base / 'install')],
        cwd=str(base), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return base / 'install'


def test_every_executable_is_in_lib_sfda_ros(install_base):
    lib = install_base / 'sfda_ros' / 'lib' / 'sfda_ros'
    for name in EXECUTABLES:
        assert os.access(lib / name, os.X_OK), f'{name} missing from {lib}'


def test_config_launch_and_index_are_installed(install_base):
    share = install_base / 'sfda_ros' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'sfda_ros').exists()
    assert (share / 'ament_index' / 'resource_index' / 'rosidl_interfaces' / 'sfda_ros').exists()
    for name in ('EpisodeSummary', 'AgentEpisode', 'FleetStatus', 'RobotStatus'):
        assert (share / 'sfda_ros' / 'msg' / f'{name}.msg').exists(), name
    assert (share / 'sfda_ros' / 'package.xml').exists()
    assert (share / 'sfda_ros' / 'launch' / 'sfda.launch.py').exists()
    for relative in ('maps/central_room.yaml', 'scenarios/paper_biased.yaml',
                     'scenarios/exp2.yaml', 'train/sfda7_iqn.yaml',
                     'dds/fastdds_many_addresses.xml'):
        assert (share / 'sfda_ros' / 'config' / relative).exists(), relative


def test_installed_package_finds_its_config_outside_the_source_tree(install_base, tmp_path):
    site = next((install_base / 'sfda_ros' / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, PYTHONPATH=str(site),
               AMENT_PREFIX_PATH=os.pathsep.join([str(install_base / 'sfda_ros'),
                                                  os.environ.get('AMENT_PREFIX_PATH', '')]))
    code = ('import sfda_ros.core.data_files as c, sfda_ros.core.world as w; '
            'from sfda_ros.msg import EpisodeSummary, FleetStatus; '
            'print(c.package_share_dir()); print(w.load_world().shape)')
    out = subprocess.run([sys.executable, '-c', code], cwd=str(tmp_path), env=env,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    share_dir, shape = out.stdout.split('\n')[:2]
    assert share_dir.startswith(str(install_base)) and shape == '(49, 25)'


def test_package_xml_is_format_3_ament_cmake_interfaces_with_runtime_depends():
    root = ElementTree.parse(os.path.join(ROOT, 'package.xml')).getroot()
    assert root.get('format') == '3' and root.findtext('name') == 'sfda_ros'
    assert root.find('export/build_type').text == 'ament_cmake'
    assert root.findtext('member_of_group') == 'rosidl_interface_packages'
    depends = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'std_msgs', 'nav_msgs', 'geometry_msgs', 'rosgraph_msgs', 'python3-numpy',
            'python3-yaml', 'python3-torch'} <= depends


# The system keys of package.xml as rosdep names them (ros/rosdistro rosdep/python.yaml,
# read 2026-12-18: each resolves to the Debian / Ubuntu package of the same name; python3-torch
# has none on Ubuntu 18.04 / 20.04). A new system dependency is added here once checked there.
ROSDEP_SYSTEM_KEYS = {'python3-numpy', 'python3-yaml', 'python3-pil', 'python3-torch',
                      'python3-tqdm', 'python3-matplotlib', 'python3-pytest'}


def test_every_system_dependency_is_a_checked_rosdep_key():
    root = ElementTree.parse(os.path.join(ROOT, 'package.xml')).getroot()
    kinds = ('depend', 'build_depend', 'exec_depend', 'test_depend', 'buildtool_depend')
    keys = {e.text for kind in kinds for e in root.findall(kind)}
    system = {k for k in keys if k.startswith('python3-')}
    assert system <= ROSDEP_SYSTEM_KEYS, sorted(system - ROSDEP_SYSTEM_KEYS)
    assert {'python3-numpy', 'python3-yaml', 'python3-torch'} <= system
