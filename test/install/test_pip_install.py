"""`pip install .` gives a working ROS-free core and trainer, outside the source tree."""
import os
import shutil
import site
import subprocess
import sys
import sysconfig

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_pip_install_gives_a_core_and_trainer_that_run(tmp_path):
    """A fresh venv whose only extra path is this environment's site-packages (torch, numpy,
    ...: the dependencies setup.py names, not sfda_ros): `pip install --no-deps .` puts the
    package and its data in it; from another folder the core loads its map and `train` and
    `imitate` run a smoke round."""
    venv = tmp_path / 'venv'
    subprocess.run([sys.executable, '-m', 'venv', '--without-pip', str(venv)], check=True)
    python = venv / 'bin' / 'python'
    purelib = subprocess.run([str(python), '-c', 'import sysconfig; print(sysconfig.'
                              "get_paths()['purelib'])"], capture_output=True, text=True,
                             check=True).stdout.strip()
    deps = [p for p in site.getsitepackages() + [sysconfig.get_paths()['purelib']]
            if os.path.isdir(p)]
    with open(os.path.join(purelib, 'deps.pth'), 'w', encoding='utf-8') as stream:
        stream.write('\n'.join(deps) + '\n')
    # From a copy: setuptools builds in <source>/build, which the other distro's suite (run
    # side by side by .ci/run) builds in at the same time.
    source = tmp_path / 'source'
    outputs = ('.git', 'runs', 'build', 'install', 'log')         # and the -jazzy ones

    def skip(folder, names):
        if os.path.abspath(folder) != ROOT:
            return [n for n in names if n == '__pycache__']
        return [n for n in names if n.startswith('.venv') or n.endswith('.egg-info')
                or n in outputs or n.replace('-jazzy', '') in outputs]
    shutil.copytree(ROOT, source, ignore=skip)
    done = subprocess.run([str(python), '-m', 'pip', 'install', '--no-deps',
                           '--no-build-isolation', '--quiet', str(source)],
                          capture_output=True, text=True, cwd=str(tmp_path))
    assert done.returncode == 0, done.stdout + done.stderr
    away = tmp_path / 'elsewhere'
    away.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH')}
    code = ('import sfda_ros.core.game, sfda_ros.core.world as w, sfda_ros.core.data_files as c\n'
            'assert not c.package_share_dir().startswith(%r), c.package_share_dir()\n'
            'assert w.load_world("central_room").shape == (49, 25)\n') % ROOT
    run = subprocess.run([str(python), '-c', code], cwd=str(away), env=env,
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    share = venv / 'share' / 'sfda_ros' / 'config' / 'train' / 'tiny.yaml'
    assert share.exists()
    for exe, extra in (('train', ['--set', 'train.episodes=4']),
                       ('imitate', ['--set', 'imitation.rounds=1', '--set',
                                    'game.agent_channels=self_others', '--set',
                                    'learner.shared_params=true', '--set',
                                    'imitation.updates_per_round=2', '--set',
                                    'imitation.batch_size=8'])):
        run = subprocess.run([str(venv / 'bin' / exe), '--config', str(share), '--no-progress',
                              '--run-dir', str(tmp_path / exe), *extra], cwd=str(away),
                             env=env, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stdout + run.stderr
        assert (tmp_path / exe / 'last.pt').exists()
