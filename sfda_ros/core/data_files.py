"""Where the package's data files are (config/maps, config/scenarios, models/) and how a data
YAML is read: the source tree, or share/sfda_ros of a colcon or pip install."""

from __future__ import annotations

import os
from typing import Any

import yaml


def package_share_dir() -> str:
    """Folder holding config/ (and models/): the source tree, or share/sfda_ros of a colcon
    install (ament index, AMENT_PREFIX_PATH) or of `pip install .` (sys.prefix)."""
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if os.path.isdir(os.path.join(here, 'config', 'maps')):
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        return get_package_share_directory('sfda_ros')
    except Exception:  # noqa: BLE001 - ament index absent or package not installed
        pass
    import sys
    prefix = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) + [sys.prefix]
    for root in prefix:
        candidate = os.path.join(root, 'share', 'sfda_ros')
        if os.path.isdir(os.path.join(candidate, 'config')):
            return candidate
    raise FileNotFoundError('cannot find the sfda_ros config folder (source tree or '
                            'share/sfda_ros of an installed package)')


def resolve_data_path(name_or_path: str, folder: str, suffix: str = '.yaml') -> str:
    """Resolve `name` to config/<folder>/<name><suffix>, or return an existing path as is."""
    if os.path.sep in name_or_path or name_or_path.endswith(suffix) or os.path.exists(
            name_or_path):
        if not os.path.exists(name_or_path):
            raise FileNotFoundError(f'{name_or_path!r} does not exist')
        return name_or_path
    candidate = os.path.join(package_share_dir(), 'config', folder, name_or_path + suffix)
    if not os.path.exists(candidate):
        available = sorted(f[:-len(suffix)] for f in os.listdir(os.path.dirname(candidate))
                           if f.endswith(suffix)) if os.path.isdir(
            os.path.dirname(candidate)) else []
        raise FileNotFoundError(f'no {folder} named {name_or_path!r} (looked for {candidate}); '
                                f'available: {available}')
    return candidate


def load_data_yaml(name_or_path: str, folder: str, error_type: type[Exception],
                   what: str) -> tuple[str, Any]:
    """Resolve config/<folder>/<name>.yaml (or a path) and parse it.

    Returns (path, data); a missing file or invalid YAML raises `error_type` naming the file.
    """
    try:
        path = resolve_data_path(name_or_path, folder)
    except FileNotFoundError as exc:
        raise error_type(str(exc)) from exc
    try:
        with open(path, encoding='utf-8') as stream:
            return path, yaml.safe_load(stream)
    except yaml.YAMLError as exc:
        raise error_type(f'{what} file {path!r} is not valid YAML: {exc}') from exc
    except (UnicodeDecodeError, OSError) as exc:
        raise error_type(f'{what} file {path!r} cannot be read as text: {exc}') from exc
