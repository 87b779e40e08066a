"""An open-loop run of the ROS-free simulator recorded as a real bag (the recorder's bag writer,
sample batches as the simulator node sends them): the input of task 5's friction fit."""
from hyd_msgs_util import contract, messages
from hyd_msgs_util.bag_writer import SplitBagWriter
from hyd_msgs_util.valve_modes import default_mode_table
from hyd_plant_sim.rig_params import default_rig_params
from hyd_plant_sim.script_profile import VoltageScript
from hyd_plant_sim.sensors import SensorConfig
from hyd_plant_sim.simulator import InitialConditions, RigSimulator

BATCH = 20   # rows per batch, as the simulator node sends them


def record_open_loop_run(path, durations, voltages, prm=None) -> None:
    """A bag in `path` of the samples of an open-loop run: pump voltage steps `voltages` [V] held
    for `durations` [s], from rest at 0.05 m, 50 bar load, on the plant `prm` (default: the
    model's)."""
    prm, modes = prm or default_rig_params(), default_mode_table()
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
