"""The controller's model as a ROS parameter file: what an identification (`hyd_bag friction`, seed
000 task 5) or the adaptation (`save_estimates`) found, in the form the controller loads
(`ros2 run hyd_backstepping controller --ros-args --params-file FILE`). SI units.

The file has the controller node's section only, so the simulator (the "true" plant) keeps
rig_model.yaml's constants; it overrides `model.*` (and the adaptation's start `lumped_force`)
that the controller would otherwise take from rig_model.yaml. No rclpy import.
"""
from __future__ import annotations

import math
import os
import tempfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Mapping, Optional

from hyd_msgs_util import contract

from hyd_backstepping.control.adaptation import Estimates

LUMPED_FORCE = "adaptation.lumped_force"
"""The controller parameter that starts the adaptation's lumped force f0 [N] (beyond the model's)."""


class ModelFileError(ValueError):
    """A value that cannot go into the file (non-finite, out of the model's range)."""


def model_file_text(model: Mapping[str, float | str], comment: str,
                    extra: Optional[Mapping[str, float]] = None) -> str:
    """The parameter file: `model` maps model.* names (without the prefix) to values, `extra`
    full parameter names (e.g. LUMPED_FORCE) to values; `comment` says where they come from."""
    lines = [f"# {line}" for line in comment.splitlines()]
    lines.append(f"# written {datetime.now(timezone.utc).isoformat(timespec='seconds')}; load with "
                 f"--ros-args --params-file <this file>")
    lines += [f"{contract.BACKSTEPPING_NODE}:", "  ros__parameters:", "    model:"]
    for name, value in model.items():
        lines.append(f"      {name}: {_yaml_value(name, value)}")
    groups: dict[str, list[str]] = {}
    for full, value in (extra or {}).items():
        group, _, name = full.partition(".")
        groups.setdefault(group, []).append(f"      {name}: {_yaml_value(full, value)}")
    for group, entries in groups.items():
        lines.append(f"    {group}:")
        lines += entries
    return "\n".join(lines) + "\n"


def _yaml_value(name: str, value: float | str) -> str:
    if isinstance(value, str):
        return value
    if not math.isfinite(value):
        raise ModelFileError(f"{name} = {value}: not a finite number")
    # a dot and a signed exponent: a float in YAML 1.1 (ros2 param load) and 1.2 alike
    return f"{value:.7e}"


def estimates_model(estimates: Estimates, kq_model: float) -> tuple[dict, dict]:
    """(model.* values, extra parameters) that start a controller where `estimates` are: the
    sign-following friction as the coulomb model, the lumped force as adaptation.lumped_force,
    K_Q as the model's times kq."""
    model = {"Dv": estimates.dv, "fc": estimates.fc, "friction_model": "coulomb",
             "KQ": kq_model * estimates.kq}
    return model, {LUMPED_FORCE: estimates.f0}


def write_model_file(path: Path | str, text: str) -> Path:
    """Write `text` to `path` atomically (a half-written file is never left for a controller to
    load); returns the absolute path."""
    path = Path(path).expanduser().resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
