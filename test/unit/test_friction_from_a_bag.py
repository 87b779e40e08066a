"""Seed 000 task 5 from a real bag: the friction fit (`hyd_bag friction`) on the sample batches of
an open-loop run of the ROS-free simulator, written by the recorder's bag writer and read back by
the bag reader -- no DDS needed for the analysis (the recording over DDS is test_bag_recording's
round trip, the scripted input over DDS test_main_job's)."""
import pytest
from support.open_loop_bag import record_open_loop_run

from hyd_backstepping.identification.friction import friction_fit
from hyd_msgs_util.bag_reader import read
from hyd_plant_sim.rig_params import default_rig_params

def test_friction_fit_recovers_the_model_dv_and_fc(tmp_path):
    record_open_loop_run(tmp_path, [0.3, 1.5, 1.5, 1.5, 1.5, 0.3], [0.0, 2.0, 4.0, 6.0, 8.0, 0.0])
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    prm = default_rig_params()
    fit = friction_fit(read(bag))
    print(f"\n  {fit.text()}  (model: Dv {prm.Dv:.5g}, fc {prm.fc:.5g})")
    assert fit.dv == pytest.approx(prm.Dv, rel=0.05)
    assert fit.fc == pytest.approx(prm.fc, rel=0.05)
    assert len(fit.v) == 4
