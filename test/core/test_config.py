"""Configs: YAML into frozen dataclasses with clear errors."""
import subprocess
import sys

import pytest

from sfda_ros.core.config import Config, ConfigError, load_config, save_config


def test_defaults_follow_the_paper():
    config = Config()
    assert (config.game.n_agents, config.game.n_objects, config.game.episode_steps) == (4, 80, 200)
    assert config.learner.lr == 1e-3 and config.learner.gamma == 0.9
    assert config.learner.batch_size == 32 and config.learner.eps_decay == 0.998


def test_round_trip_and_overrides(tmp_path):
    path = tmp_path / 'c.yaml'
    save_config(Config(), path)
    loaded = load_config(path, ['train.seed=7', 'model.kind=sfda6'])
    assert loaded.train.seed == 7 and loaded.model.kind == 'sfda6'
    assert load_config(path) == Config()


@pytest.mark.parametrize('text, message', [
    ('game: {n_agents: 0}', 'game.n_agents = 0'),
    ('game: {n_agents: four}', 'expected an integer'),
    ('model: {kind: sfda9}', "model.kind = 'sfda9'"),
    ('learner: {gamma: 1.5}', 'learner.gamma'),
    ('learner: {lrr: 0.1}', "unknown key\\(s\\) \\['lrr'\\]"),
    ('trainer: {}', 'unknown config section'),
    ('game: [1, 2]', 'must be a mapping'),
    ('game: {view_size: 6}', 'odd integer'),
    ('model: {memory: all}', "model.memory = 'all'"),
    ('model: {kind: sfda6, memory: team}', "team's memory reads the ADC"),
    ('model: {kind: sfda6, memory: both}', "team's memory reads the ADC"),
    ('model: {memory: seen, map_stream: true, context_scales: [4]}',
     'distinct odd integers >= 3'),
    ('model: {memory: seen, map_stream: true, context_scales: [3, 3]}',
     'distinct odd integers >= 3'),
    ('model: {map_stream: true, context_scales: [3]}', 'unless model.memory and model.map'),
    ('model: {memory: seen, context_scales: [3]}', 'unless model.memory and model.map'),
    ('{ broken', 'not valid YAML'),
])
def test_broken_configs_name_the_problem(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_bad_overrides():
    with pytest.raises(ConfigError, match='section.key=value'):
        Config().with_overrides(['seed'])
    with pytest.raises(ConfigError, match='unknown key'):
        Config().with_overrides(['train.sed=1'])


def test_missing_file():
    with pytest.raises(ConfigError, match='does not exist'):
        load_config('/no/such/file.yaml')


def test_core_imports_without_rclpy():
    code = ('import sys, pkgutil, importlib; sys.modules["rclpy"] = None\n'
            'import sfda_ros.core as core\n'
            'names = [m.name for m in pkgutil.iter_modules(core.__path__)]\n'
            'for n in names: importlib.import_module("sfda_ros.core." + n)\n'
            'assert not any(k.startswith("rclpy") and sys.modules[k] for k in sys.modules)\n'
            'print(len(names))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) >= 6


def test_config_files_take_numbers_by_the_rule_ros_parameters_use():
    """core.config.coerce_scalar is the one rule (ros/parameters.coerce calls it): a whole float
    for an integer, an integer for a float, a number for a string; nothing else."""
    from sfda_ros.core.config import coerce_scalar, Config, ConfigError
    config = Config().with_overrides(['train.seed=2.0', 'learner.lr=1', 'game.map=7'])
    assert config.train.seed == 2 and isinstance(config.train.seed, int)
    assert config.learner.lr == 1.0 and config.game.map == '7'
    for bad in ('train.seed=1.5', 'train.seed=true', 'learner.lr=.inf', 'game.n_agents=four'):
        with pytest.raises(ConfigError, match=bad.split('=')[0]):
            Config().with_overrides([bad])
    with pytest.raises(ValueError, match="'seed'"):
        coerce_scalar("'seed'", int, 1.5, ValueError)
