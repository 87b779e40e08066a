"""The backstepping controller's configured gains and observer settings, read from
config/controller.yaml (the node's section): for scripts, benchmarks and tests that run the law
without the node. The law itself (backstepping.py) reads no file."""
from __future__ import annotations

from dataclasses import fields, replace

from hyd_msgs_util import contract
from hyd_msgs_util.config_files import read_defaults

from hyd_msgs_util.sensor_params import ENCODER_STEP, SENSORS_CONFIG

from hyd_backstepping.control.adaptation import AdaptationSettings, settings_from_mapping
from hyd_backstepping.control.backstepping import BacksteppingGains, ObserverSettings, gains_from_mapping


def default_settings() -> tuple[BacksteppingGains, ObserverSettings]:
    """Gains and observer settings of config/controller.yaml."""
    v = read_defaults(contract.BACKSTEPPING_NODE, ["controller.yaml"])
    obs = ObserverSettings(**{f.name: v[f"observer.{f.name}"] for f in fields(ObserverSettings)})
    return gains_from_mapping(v), obs


def default_adaptation(enabled: bool | None = None) -> AdaptationSettings:
    """The adaptation settings of config/controller.yaml (`enabled` overrides the file's)."""
    v = read_defaults(contract.BACKSTEPPING_NODE, [SENSORS_CONFIG, "controller.yaml"])
    a = settings_from_mapping(v, v[ENCODER_STEP])
    return a if enabled is None else replace(a, enabled=enabled)
