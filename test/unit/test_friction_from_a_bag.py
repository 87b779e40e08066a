"""Seed 000 task 5 from a real bag: the friction fit (`hyd_bag friction`) on the sample batches of
an open-loop run of the ROS-free simulator, written by the recorder's bag writer and read back by
the bag reader -- no DDS needed for the analysis (the recording over DDS is test_bag_recording's
round trip, the scripted input over DDS test_main_job's)."""
import pytest

from hyd_backstepping.identification.friction import friction_fit
from hyd_msgs_util import contract, messages
from hyd_msgs_util.bag_reader import read
from hyd_msgs_util.bag_writer import SplitBagWriter
from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.script_profile import VoltageScript
from hyd_plant_sim.sensors import SensorConfig
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

BATCH = 20   # rows per batch, as the simulator node sends them


def record_open_loop_run(path, durations, voltages) -> None:
    prm, modes = default_rig_params(), default_mode_table()
    init = InitialConditions(x=0.05, p_l=50e5, p_b=prm.cracking_pressure - 0.05e5,
                             pattern=modes.mode(1).pattern)
    sim = RigSimulator(prm, SensorConfig(), modes, init, 1_000_000)
    script = VoltageScript(durations, voltages)
    writer = SplitBagWriter(path, "friction", {contract.SAMPLE_BATCH.name: contract.SAMPLE_BATCH.type_name})
    rows, s = [], sim.last_sample
    names = s.channel_names()
    for k in range(int(round(sum(durations) / 1e-3))):
        rows.append((s.stamp_ns, s.values()))
        if len(rows) == BATCH:
            writer.write(contract.SAMPLE_BATCH.name, s.stamp_ns, messages.series_bytes(names, rows))
            rows = []
        sim.command_pump(script.voltage(k * 1e-3))
        s = sim.step()
    writer.close()


def test_friction_fit_recovers_the_model_dv_and_fc(tmp_path):
    record_open_loop_run(tmp_path, [0.3, 1.5, 1.5, 1.5, 1.5, 0.3], [0.0, 2.0, 4.0, 6.0, 8.0, 0.0])
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    prm = default_rig_params()
    fit = friction_fit(read(bag))
    print(f"\n  {fit.text()}  (model: Dv {prm.Dv:.5g}, fc {prm.fc:.5g})")
    assert fit.dv == pytest.approx(prm.Dv, rel=0.05)
    assert fit.fc == pytest.approx(prm.fc, rel=0.05)
    assert len(fit.v) == 4
