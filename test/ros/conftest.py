"""Real nodes in subprocesses over loopback DDS; every test gets its own ROS_DOMAIN_ID.

`ros` fixture: `ros.start(module, name, params=..., ns=...)` starts
`sys.executable -m sfda_ros.ros.<module>` in its own process group with the test's domain;
`ros.node` is an rclpy node of the test (own Context) on the same domain; `ros.spin_until(pred)`
spins it. Teardown sends SIGINT, then SIGTERM, then SIGKILL to every process group, so no test
leaves an orphan.
"""

import ctypes
import glob
import itertools
import os
import signal
import subprocess
import sys
import tempfile
import time

import pytest

from sfda_ros.launcher import DUMP_STACKS

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# The colcon install tree of this distro's build (the Makefile sets it: install/ for Kilted,
# install-jazzy/ for ROS_DISTRO=jazzy).
INSTALL_BASE = os.environ.get('SFDA_INSTALL_BASE') or os.path.join(REPO, 'install')
# The msg/ interfaces (sfda_ros.msg) exist only in the colcon install (`make build`); the
# sources come first, the install supplies the generated module (sfda_ros/__init__.py).
INSTALLED_SITE = sorted(glob.glob(os.path.join(INSTALL_BASE, 'sfda_ros', 'lib', 'python3*',
                                               'site-packages')))[:1]
# Their C typesupport needs install/sfda_ros/lib on the library path (install/setup.bash sets
# it; for a bare `pytest` the child processes get it here and this process preloads them).
INSTALLED_LIB = [os.path.join(INSTALL_BASE, 'sfda_ros', 'lib')] if INSTALLED_SITE else []
_libs = sorted(glob.glob(os.path.join(*INSTALLED_LIB, 'libsfda_ros_*.so'))) if INSTALLED_LIB \
    else []
while _libs:                                # dependency order: retry until nothing loads
    _left = []
    for _lib in _libs:
        try:
            ctypes.CDLL(_lib, mode=ctypes.RTLD_GLOBAL)
        except OSError:
            _left.append(_lib)
    if len(_left) == len(_libs):
        break
    _libs = _left
for _site in INSTALLED_SITE:                # this process too (the probe node reads them)
    if _site not in sys.path:
        sys.path.append(_site)
    if 'sfda_ros' in sys.modules:           # imported before (test/core ran first)
        _generated = os.path.join(_site, 'sfda_ros')
        if _generated not in sys.modules['sfda_ros'].__path__:
            sys.modules['sfda_ros'].__path__.append(_generated)
VENV = os.path.dirname(os.path.dirname(sys.executable))
# Domains 0 (default) and a few popular ones stay free for whoever else runs ROS here.
_DOMAINS = [d for d in range(1, 101) if d not in (0, 1, 2, 7, 10, 42, 100)]
_counter = itertools.count()


_LOCK_DIR = os.path.join(tempfile.gettempdir(), 'sfda_ros_test_domains')


def _domain_for_test():
    """(domain, lock file): a domain no other test run on this machine holds right now.

    Runs of this suite (a CI job next to a developer's run, say) take an flock per domain for
    the length of a test, so two of them never share a domain.
    """
    import fcntl
    os.makedirs(_LOCK_DIR, exist_ok=True)
    start = (os.getpid() * 13 + next(_counter)) % len(_DOMAINS)
    for k in range(len(_DOMAINS)):
        domain = _DOMAINS[(start + k) % len(_DOMAINS)]
        handle = open(os.path.join(_LOCK_DIR, f'{domain}.lock'), 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError(f'every ROS_DOMAIN_ID in {_DOMAINS[0]}..{_DOMAINS[-1]} is in use')


def ros_env(domain: int) -> dict:
    env = dict(os.environ)
    env.setdefault('AMENT_PREFIX_PATH', VENV)
    env['ROS_DOMAIN_ID'] = str(domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'
    env['PYTHONPATH'] = os.pathsep.join([REPO, *INSTALLED_SITE, env.get('PYTHONPATH', '')])
    env['LD_LIBRARY_PATH'] = os.pathsep.join([*INSTALLED_LIB, env.get('LD_LIBRARY_PATH', '')])
    env['OMP_NUM_THREADS'] = '1'
    return env


def ros_args(name=None, ns=None, params=None):
    args = ['--ros-args']
    if name:
        args += ['-r', f'__node:={name}']
    if ns:
        args += ['-r', f'__ns:={ns}']
    for key, value in (params or {}).items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif isinstance(value, str):
            value = f"'{value}'" if value == '' or value[0].isdigit() else value
        args += ['-p', f'{key}:={value}']
    return args


class Proc:
    """A node process and its log."""

    def __init__(self, popen, log_path, label):
        self.popen = popen
        self.log_path = log_path
        self.label = label

    def output(self) -> str:
        with open(self.log_path, encoding='utf-8', errors='replace') as stream:
            return stream.read()

    def wait_for_output(self, text: str, timeout: float = 15.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if self.popen.poll() is not None:
                return text in self.output()
            time.sleep(0.05)
        return False

    def stop(self, sig=signal.SIGINT, timeout=5.0) -> int | None:
        if self.popen.poll() is None:
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                pass
        return self.popen.poll()


class RosHarness:
    def __init__(self, tmp_path):
        self.domain, self._domain_lock = _domain_for_test()
        self.env = ros_env(self.domain)
        # each test its own ROS_HOME: logs and the manager's saved assignment stay apart
        self.env['ROS_HOME'] = os.path.join(tmp_path, 'ros_home')
        self.tmp = tmp_path
        self.procs = []
        self._node = None
        self._context = None

    # -- processes ---------------------------------------------------------------------
    def start(self, module, name=None, ns=None, params=None, extra=(), bare=False, env=None,
              prefix=()):
        """A node process; `env` replaces the run's environment, `prefix` goes before the
        command (`ip netns exec <ns>`)."""
        if module == 'policy_node' and not bare and 'policy' not in (params or {}) and \
                not any('policy:=' in str(a) or a == '--params-file' for a in extra):
            # The protocol tests drive the team with the scripted greedy policy (replayable
            # against the core, no torch start-up); the node's own default, the shipped
            # checkpoint, has tests of its own (bare=True: the node's defaults as they are).
            params = {'policy': 'greedy', **(params or {})}
        label = f'{ns or ""}_{name or module}'.strip('_').replace('/', '_')
        log_path = os.path.join(self.tmp, f'{label}_{len(self.procs)}.log')
        cmd = [*prefix, sys.executable, '-m', 'sfda_ros.launcher', module, *extra,
               *ros_args(name, ns, params)]
        with open(log_path, 'w') as log:
            popen = subprocess.Popen(cmd, cwd=REPO, env=env or self.env, stdout=log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        proc = Proc(popen, log_path, label)
        self.procs.append(proc)
        return proc

    def run(self, module, args, timeout=30.0):
        """Run a command-line module to completion: (returncode, output)."""
        cmd = [sys.executable, '-m', f'sfda_ros.ros.{module}', *args]
        done = subprocess.run(cmd, cwd=REPO, env=self.env, capture_output=True, text=True,
                              timeout=timeout, start_new_session=True)
        return done.returncode, done.stdout + done.stderr

    # -- the test's own node -----------------------------------------------------------
    @property
    def node(self):
        if self._node is None:
            import rclpy
            self._context = rclpy.Context()
            rclpy.init(context=self._context, domain_id=self.domain)
            self._node = rclpy.create_node('test_probe', context=self._context)
            from rclpy.executors import SingleThreadedExecutor
            self._executor = SingleThreadedExecutor(context=self._context)
            self._executor.add_node(self._node)
        return self._node

    def spin_until(self, predicate, timeout=20.0) -> bool:
        node = self.node
        assert node is not None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self._executor.spin_once(timeout_sec=0.05)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self):
        for proc in self.procs:
            proc.stop(signal.SIGINT, 5.0)
        hung = [proc for proc in self.procs if proc.popen.poll() is None]
        for proc in hung:                     # their Python stacks into their logs
            print(f'{proc.label} did not end within 5 s of SIGINT; stacks in {proc.log_path}',
                  file=sys.stderr)
            proc.stop(DUMP_STACKS, 0.5)
        for proc in self.procs:
            if proc.stop(signal.SIGTERM, 3.0) is None:
                proc.stop(signal.SIGKILL, 3.0)
        if self._node is not None:
            import rclpy
            # the nodes' leaving handled first: Fast DDS can deadlock in a participant's
            # destruction during a discovery callback for a peer that leaves (docs/ROS.md)
            time.sleep(0.2)
            self._executor.shutdown()
            self._node.destroy_node()
            rclpy.try_shutdown(context=self._context)
        self._domain_lock.close()             # releases the domain's flock

    def logs(self) -> str:
        return '\n'.join(f'----- {p.label} (rc {p.popen.poll()})\n{p.output()[-4000:]}'
                         for p in self.procs)


@pytest.fixture
def ros(tmp_path, request):
    harness = RosHarness(str(tmp_path))
    yield harness
    failed = getattr(request.node, 'rep_call', None)
    harness.close()
    if failed is not None and failed.failed:
        print(harness.logs())


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, 'rep_' + rep.when, rep)


@pytest.fixture(scope='session')
def scratch():
    with tempfile.TemporaryDirectory() as folder:
        yield folder
