"""Finding and reading the project's parameter files (`config/*.yaml`, ROS parameter-file format).

Each node takes its parameter *defaults* from these files, so a value is written once: in config/.
A file maps node names (or the wildcard `/**`) to `ros__parameters`; nested keys flatten to dotted
parameter names (`model: {m: 1}` -> `model.m`), as rcl does. Command-line `--params-file` and `-p`
overrides still win over these defaults, as in any ROS node.

Where the files are found, first hit wins:
  1. the directory in $HYD_RIG_CONFIG_DIR,
  2. `share/hyd_msgs_util/config/` of the installed package (colcon build / native install),
  3. `config/` of the source checkout this module lives in.
No rclpy import.
"""
from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Iterable

import yaml

CONFIG_ENV = "HYD_RIG_CONFIG_DIR"
PACKAGE = "hyd_msgs_util"


class _RosYamlLoader(yaml.SafeLoader):
    """PyYAML reads `1e5` and `3.403e6` as strings (YAML 1.1); rcl's parser reads them as doubles.
    This loader resolves them as rcl does, so both see the same parameter types."""


_RosYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


class ConfigError(ValueError):
    """A missing, unreadable or malformed parameter file; the text names the file and key."""


def config_dir() -> Path:
    """The directory holding the parameter files (see module docstring for the search order)."""
    env = os.environ.get(CONFIG_ENV)
    if env:
        path = Path(env)
        if not path.is_dir():
            raise ConfigError(f"${CONFIG_ENV}={env} is not a directory")
        return path
    here = Path(__file__).resolve()
    # installed: <prefix>/lib/pythonX.Y/site-packages/hyd_msgs_util/config_files.py
    for parent in here.parents:
        candidate = parent / "share" / PACKAGE / "config"
        if candidate.is_dir():
            return candidate
    # source checkout: <repo>/src/hyd_msgs_util/hyd_msgs_util/config_files.py
    for parent in here.parents:
        candidate = parent / "config"
        if (candidate / "rig_model.yaml").is_file():
            return candidate
    raise ConfigError(f"no config directory found (set ${CONFIG_ENV})")


def config_path(name: str) -> Path:
    """Path of parameter file `name` (e.g. 'rig_model.yaml') in the config directory."""
    path = config_dir() / name
    if not path.is_file():
        raise ConfigError(f"parameter file {path} does not exist")
    return path


def flatten(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> {'a.b.c': value}; lists stay values."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def load_yaml(path: Path | str) -> Any:
    """A YAML file's content, numbers read as rcl reads them; ConfigError names the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return yaml.load(text, Loader=_RosYamlLoader)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from None


def read_parameter_file(path: Path | str, node_name: str) -> dict[str, Any]:
    """Flat parameters for `node_name` from one ROS parameter file: `/**` first, then the node's key.

    Raises ConfigError naming the file (and key) if it cannot be read or is not in the ROS format.
    """
    path = Path(path)
    tree = load_yaml(path)
    if tree is None:
        return {}
    if not isinstance(tree, dict):
        raise ConfigError(f"{path}: top level must map node names to ros__parameters")
    bare = node_name.lstrip("/")
    out: dict[str, Any] = {}
    for key in ("/**", bare, "/" + bare):
        if key not in tree:
            continue
        section = tree[key]
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ConfigError(f"{path}: key {key!r} must hold a 'ros__parameters' mapping")
        params = section["ros__parameters"]
        if not isinstance(params, dict):
            raise ConfigError(f"{path}: {key}.ros__parameters must be a mapping")
        out.update(flatten(params))
    return out


def read_defaults(node_name: str, files: Iterable[str]) -> dict[str, Any]:
    """Merged flat parameters for `node_name` from config files (later files win)."""
    return {k: v for k, (v, _) in read_defaults_with_sources(node_name, files).items()}


def read_defaults_with_sources(node_name: str, files: Iterable[str]) -> dict[str, tuple[Any, Path]]:
    """Like read_defaults, with the file each value comes from (for messages naming it)."""
    out: dict[str, tuple[Any, Path]] = {}
    for name in files:
        path = config_path(name)
        out.update({k: (v, path) for k, v in read_parameter_file(path, node_name).items()})
    return out
