"""Task 5 in the loop (issue 15): a plant whose Dv and fc lie 30 % above the datasheet, an
open-loop run of it recorded as a bag, `hyd_bag friction BAG --write FILE`, and the controller
started with `--params-file FILE` on the lockstep graph over DDS: the tracking error returns to
the nominal one (the controller on the datasheet model, on the same plant, misses it by far)."""
import dataclasses
import os
import subprocess
import sys

import pytest
import yaml
from support.isolation import node_echo
from support.open_loop_bag import record_open_loop_run
from support.rig_testing import Probe
from support.sessions import prepared_session

from hyd_backstepping.control.backstepping import BacksteppingController
from hyd_backstepping.control.defaults import default_settings
from hyd_backstepping.experiments.closed_loop import run
from hyd_backstepping.graph.spec import graph_nodes
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util import contract
from hyd_msgs_util.config_files import config_path
from hyd_msgs_util.launcher import ProcessGroup, find_executable, param_args
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig

TRAJ = load_trajectory_file(config_path("trajectories.yaml"))["sine-2mm-0.5Hz"]


def test_friction_identified_from_a_bag_becomes_the_controllers_model(ros, tmp_path):
    prm = default_rig_params()
    plant = dataclasses.replace(prm, Dv=prm.Dv * 1.3, fc=prm.fc * 1.3)
    record_open_loop_run(tmp_path / "bag", [0.3, 1.5, 1.5, 1.5, 1.5, 0.3],
                         [0.0, 2.0, 4.0, 6.0, 8.0, 0.0], plant)
    (bag,) = [p for p in (tmp_path / "bag").iterdir() if p.is_dir()]
    model_file = tmp_path / "identified.yaml"
    out = subprocess.run([sys.executable, str(find_executable("hyd_msgs_util", "hyd_bag")),
                          "friction", str(bag), "--write", str(model_file)],
                         capture_output=True, text=True, timeout=120)
    print(out.stdout)
    assert out.returncode == 0, out.stdout + out.stderr
    identified = yaml.safe_load(model_file.read_text())[contract.BACKSTEPPING_NODE]["ros__parameters"]["model"]
    assert float(identified["Dv"]) == pytest.approx(plant.Dv, rel=0.03)
    assert float(identified["fc"]) == pytest.approx(plant.fc, rel=0.1)

    # the figures to compare with, ROS-free (the same loop the graph runs)
    gains, obs = default_settings()
    nominal = run(TRAJ, BacksteppingController(prm, gains, 1e-3, obs), prm, SensorConfig()).max_error
    datasheet = run(TRAJ, BacksteppingController(prm, gains, 1e-3, obs), prm, SensorConfig(),
                    plant_prm=plant).max_error
    assert datasheet > 4 * nominal, (datasheet, nominal)

    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    for spec in graph_nodes(lockstep=True):
        params = dict(spec.params)
        extra = []
        if spec.executable == "simulator":      # the "true" plant: 30 % more friction
            params.update({"model.Dv": plant.Dv, "model.fc": plant.fc})
        if spec.executable == "controller":     # the controller: the identified model
            extra = ["--params-file", str(model_file)]
        group.start(spec.package, spec.executable, param_args(params) + extra)
    probe = Probe("test_model_probe")
    try:
        with prepared_session(group, "test_model_file") as session:
            got = probe.get_parameters(contract.BACKSTEPPING_NODE, ["model.Dv", "model.fc"])
            assert got["model.Dv"] == pytest.approx(float(identified["Dv"]))
            assert got["model.fc"] == pytest.approx(float(identified["fc"]))
            r = session.run_trajectory(TRAJ)
    finally:
        probe.close()
    print(f"\n  datasheet model {datasheet * 1e6:.1f} um, identified {r.max_error * 1e6:.1f} um, "
          f"nominal {nominal * 1e6:.1f} um")
    assert r.faults == 0, r.line()
    assert r.max_error < nominal + 2e-6, r.line()
