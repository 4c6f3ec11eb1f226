"""Checkpoints: one .pt file, loadable with torch.load(path, weights_only=True).

Contents (a plain dict of tensors, numbers, strings, lists and dicts)::

    format:        'sfda_ros.checkpoint'
    version:       FORMAT_VERSION
    model_kind:    'sfda6' | 'sfda7'
    config:        Config.to_dict() (the full resolved config)
    model:         {'grid_shape': [X, Y], 'n_local_channels': C, 'n_members': G,
                    'adc_scale': float}
    weights:       online network state dict (what a policy needs)
    training:      optional resume state: target weights, optimizer, counters, rng states,
                   DC / ADC plane tables (the replay buffer itself lives in a separate file)

Writes are atomic (temporary file in the same folder + os.replace). Any problem reading one
raises CheckpointError naming the path and the problem.
"""

from __future__ import annotations

import os
import tempfile

import torch

from sfda_ros.core.config import Config, ConfigError
from sfda_ros.core.errors import CheckpointError  # noqa: F401 - re-exported
from sfda_ros.core.model import SfdaNet

FORMAT = 'sfda_ros.checkpoint'
FORMAT_VERSION = 1


def atomic_torch_save(obj, path: str | os.PathLike) -> None:
    """torch.save to a temporary file next to `path`, then os.replace (atomic on POSIX)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix='.' + os.path.basename(path) + '.', suffix='.tmp',
                               dir=folder)
    try:
        with os.fdopen(fd, 'wb') as stream:
            torch.save(obj, stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def make_checkpoint(config: Config, net: SfdaNet, training: dict | None = None) -> dict:
    """The checkpoint dict of a network (and optionally the resume state)."""
    return {
        'format': FORMAT,
        'version': FORMAT_VERSION,
        'model_kind': net.kind,
        'config': config.to_dict(),
        'model': {'grid_shape': list(net.grid_shape), 'n_local_channels': net.n_local_channels,
                  'n_members': net.n_members, 'adc_scale': net.adc_scale},
        'weights': {k: v.detach().cpu() for k, v in net.state_dict().items()},
        'training': training,
    }


def save_checkpoint(path: str | os.PathLike, config: Config, net: SfdaNet,
                    training: dict | None = None) -> None:
    """Write a checkpoint atomically."""
    atomic_torch_save(make_checkpoint(config, net, training), path)


def load_checkpoint(path: str | os.PathLike, device='cpu') -> dict:
    """Read and check a checkpoint; raises CheckpointError with the path and the problem."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise CheckpointError(f'checkpoint {path!r} does not exist')
    if not os.path.isfile(path):
        raise CheckpointError(f'checkpoint {path!r} is not a file')
    try:
        data = torch.load(path, map_location=device, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types on corrupt files
        raise CheckpointError(f'checkpoint {path!r} cannot be read (corrupt, truncated or not '
                              f'a torch file): {type(exc).__name__}: {exc}') from exc
    if not isinstance(data, dict) or data.get('format') != FORMAT:
        found = data.get('format') if isinstance(data, dict) else type(data).__name__
        raise CheckpointError(f'checkpoint {path!r} is not an sfda_ros checkpoint '
                              f'(format {found!r}, expected {FORMAT!r})')
    if data.get('version') != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path!r} has format version {data.get('version')!r}"
                              f'; this code reads version {FORMAT_VERSION}')
    for key in ('model_kind', 'config', 'model', 'weights'):
        if key not in data:
            raise CheckpointError(f'checkpoint {path!r} lacks the entry {key!r}')
    try:
        config = Config.from_dict(data['config'])
    except ConfigError as exc:
        raise CheckpointError(f'checkpoint {path!r} holds an invalid config: {exc}') from exc
    if config.model.kind != data['model_kind']:
        raise CheckpointError(f"checkpoint {path!r}: model_kind {data['model_kind']!r} "
                              f'disagrees with its config ({config.model.kind!r})')
    data['config_object'] = config
    return data


def build_net(data: dict, path: str = '<checkpoint>', device='cpu') -> SfdaNet:
    """Rebuild the online network of a loaded checkpoint dict."""
    config: Config = data['config_object']
    meta = data['model']
    try:
        net = SfdaNet(config.model, int(meta['n_local_channels']), config.game.view_size,
                      tuple(meta['grid_shape']), int(meta['n_members']),
                      float(meta['adc_scale']))
        net.load_state_dict(data['weights'])
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:
        raise CheckpointError(f'checkpoint {path!r}: weights do not fit the model its config '
                              f'describes: {exc}') from exc
    return net.to(device).eval()


def load_policy(path: str | os.PathLike, device='cpu') -> tuple[Config, list[SfdaNet]]:
    """(config, nets): one single-member network per agent, rebuilt from the file alone.

    Independent learners give agent i its own network; a shared-parameter checkpoint gives
    every agent the same network object. Use with `model.forward(... (1, B, ...) ...)`.
    """
    data = load_checkpoint(path, device)
    config = data['config_object']
    net = build_net(data, os.fspath(path), device)
    n_agents = config.game.n_agents
    if net.n_members == 1:
        return config, [net] * n_agents
    if net.n_members != n_agents:
        raise CheckpointError(f'checkpoint {os.fspath(path)!r}: {net.n_members} networks for '
                              f'{n_agents} agents')
    return config, [net.member(i).to(device).eval() for i in range(n_agents)]


def team_adc_scale(config: Config, n_agents: int) -> float:
    """What a network of `config` divides the ADC by when it plays in a team of n_agents.

    The paper's per-agent networks keep the scale they were trained with (model.adc_scale,
    default N - 1). An N-independent network ('self_others' view, model.adc_scale 0) reads the
    ADC as the fraction of the *other* agents that cover a cell: ADC / (n_agents - 1) for the
    team it plays in, which is the same input range as in training.
    """
    if config.model.adc_scale:
        return float(config.model.adc_scale)
    if config.game.agent_channels == 'self_others':
        return float(max(1, n_agents - 1))
    return float(max(1, config.game.n_agents - 1))


def check_team(config: Config, n_members: int, n_agents: int, path: str = '<checkpoint>'):
    """Raise CheckpointError (one line, naming the file) unless a checkpoint trained with
    `config` (n_members networks) can drive a team of n_agents."""
    trained = config.game.n_agents
    if config.game.agent_channels == 'per_agent' and n_agents != trained:
        raise CheckpointError(
            f'checkpoint {path!r} was trained for {trained} agents with the per-agent view '
            f'of the paper ({trained} + 2 channels) and cannot drive a team of {n_agents}: use '
            'an N-independent policy (game.agent_channels: self_others, learner.shared_params: '
            'true; models/sfda7_fleet.pt)')
    if n_members not in (1, n_agents):
        raise CheckpointError(f'checkpoint {path!r} holds {n_members} independent networks; '
                              f'a team of {n_agents} needs one shared network')


def fit_team(net: SfdaNet, config: Config, n_agents: int, path: str = '<checkpoint>') -> None:
    """Make `net` (of a checkpoint trained with `config`) play a team of n_agents: check that
    it can (check_team) and set the ADC scale it reads for that team. For acting with a plain
    network (evaluation); the policy node scales its ADC input instead, since its cached and
    batched networks outlive one team size."""
    check_team(config, net.n_members, n_agents, path)
    net.adc_scale = team_adc_scale(config, n_agents)


SHIPPED_POLICIES = ('sfda7_teacher.pt', 'sfda7_rich.pt', 'sfda7_iqn.pt')
"""The shipped models/ files a node or `make demo` takes when no checkpoint is named, in order:
the users' policy (trained by the privileged teacher, any DC shape and team size), the earlier
IQN users' policy, then the faithful sfDA7."""


MAP_INDEPENDENT_POLICY = 'sfda7_anymap.pt'
"""The shipped policy that plays any map (model.working_grid): what a node takes by default
when the map is not the one SHIPPED_POLICIES were trained on."""


def shipped_policy(map_independent: bool = False) -> str:
    """Path of the first of SHIPPED_POLICIES (or, map_independent, of MAP_INDEPENDENT_POLICY)
    in models/ (share/sfda_ros/models when installed), or '' when none is there."""
    from sfda_ros.core.data_files import package_share_dir
    try:
        folder = os.path.join(package_share_dir(), 'models')
    except FileNotFoundError:
        return ''
    for name in (MAP_INDEPENDENT_POLICY,) if map_independent else SHIPPED_POLICIES:
        if os.path.isfile(os.path.join(folder, name)):
            return os.path.join(folder, name)
    return ''


def export_policy(source: str | os.PathLike, destination: str | os.PathLike,
                  note: dict | None = None) -> dict:
    """Copy a checkpoint's policy (config + online weights + counters) without the resume
    state (target, optimizer, RNGs): a small file for models/ and the ROS nodes."""
    data = load_checkpoint(source)
    training = data.get('training') or {}
    counters = dict(training.get('counters', {}))
    if note:
        counters.update(note)
    exported = {k: v for k, v in data.items() if k != 'config_object'}
    exported['training'] = {'counters': counters}
    atomic_torch_save(exported, destination)
    return counters
