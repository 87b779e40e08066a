"""The adaptive controller on the lockstep graph over DDS (issue 15): its parameters through the
standard parameter services (live on/off and rates, read-only bounds, a rate the observer cannot
follow refused with the reason), its estimates on /diagnostics, learning a plant with 30 % more
friction than the model within two runs, frozen by an all-stop, and ~/save_estimates writing the
parameter file the controller loads."""
import dataclasses
import os

import pytest
import yaml
from std_srvs.srv import Trigger
from support.isolation import node_echo
from support.rig_testing import Probe
from support.sessions import prepared_session

from hyd_backstepping.control.backstepping import BacksteppingController
from hyd_backstepping.control.defaults import default_settings
from hyd_backstepping.experiments.closed_loop import run
from hyd_backstepping.graph.spec import graph_nodes
from hyd_backstepping.reference.trajectories import load_trajectory_file
from hyd_msgs_util import contract
from hyd_msgs_util.config_files import config_path
from hyd_msgs_util.launcher import ProcessGroup, param_args
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.sensors import SensorConfig

TRAJ = load_trajectory_file(config_path("trajectories.yaml"))["sine-2mm-0.5Hz"]
NODE = contract.BACKSTEPPING_NODE


def test_the_controller_learns_a_mismatched_rig_over_dds(ros, tmp_path):
    prm = default_rig_params()
    plant = dataclasses.replace(prm, Dv=prm.Dv * 1.3, fc=prm.fc * 1.3)
    saved = tmp_path / "estimates.yaml"
    gains, obs = default_settings()   # the figure without adaptation, ROS-free (the same loop)
    first = run(TRAJ, BacksteppingController(prm, gains, 1e-3, obs), prm, SensorConfig(),
                plant_prm=plant).max_error
    group = ProcessGroup(env=dict(os.environ), echo=node_echo())
    for spec in graph_nodes(lockstep=True):
        params = dict(spec.params)
        if spec.executable == "simulator":
            params.update({"model.Dv": plant.Dv, "model.fc": plant.fc})
        if spec.executable == "controller":
            params["adaptation.estimates_file"] = str(saved)
        group.start(spec.package, spec.executable, param_args(params))
    probe = Probe("test_adaptation_probe")
    try:
        with prepared_session(group, "test_adaptation") as session:
            refused = probe.set_parameters(NODE, {"adaptation.rate_f0": 50.0})
            assert not refused[0].successful and "observer" in refused[0].reason
            refused = probe.set_parameters(NODE, {"adaptation.dv_min": 0.0})
            assert not refused[0].successful and "read-only" in refused[0].reason.lower()
            session.spin_until(lambda: "adapt_enabled" in session.rec.controller, 10.0,
                               "the controller's diagnostics")
            assert session.rec.controller["adapt_enabled"] == "False"
            (ok,) = probe.set_parameters(NODE, {"adaptation.enabled": True})
            assert ok.successful, ok.reason
            learning = session.run_trajectory(TRAJ)
            learnt = session.run_trajectory(TRAJ)
            diag = session.rec.controller
            est_dv = float(diag["est_dv"])
            print(f"\n  off (ROS-free) {first * 1e6:.1f} um, learning run "
                  f"{learning.max_error * 1e6:.1f} um, then {learnt.max_error * 1e6:.1f} um; "
                  f"Dv {est_dv:.4g} (plant {plant.Dv:.4g}), f0 {float(diag['est_f0']):.4g} N")
            assert first > 40e-6
            assert learnt.max_error < 20e-6, learnt.line()
            assert est_dv > 1.15 * prm.Dv
            reply = probe.call(Trigger, f"/{NODE}/save_estimates", Trigger.Request())
            assert reply.success, reply.message
            model = yaml.safe_load(saved.read_text())[NODE]["ros__parameters"]["model"]
            assert float(model["Dv"]) == pytest.approx(est_dv, rel=0.02)
            assert model["friction_model"] == "coulomb"
            probe.call(Trigger, contract.SELECTOR_ALL_STOP_SERVICE, Trigger.Request())
            probe.spin_until(lambda: session.rec.controller.get("adapt_frozen") == "all-stop latched"
                             or session.executor.spin_once(timeout_sec=0.05) or False, 10.0,
                             "the adaptation frozen by the all-stop")
    finally:
        probe.close()
