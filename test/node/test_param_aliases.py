"""Former parameter names still work (issue 13: the sensor facts moved to config/sensors.yaml as
`sensors.*`): given at start-up they set the new parameter, with a warning that names both; a
`ros2 param set` of a former name sets the new one (the guard that refuses it names the new one);
both names given different values refuse the start with the reason. Over real DDS, on an I/O
bridge started as a user would start it (no Modbus server: it waits for one, its parameter
services answer meanwhile) and on the relay identification."""
from __future__ import annotations

from hyd_msgs_util.launcher import param_args
from hyd_msgs_util.node_main import EXIT_CONFIG

NORMAL = {"realtime.thread_priority": 0, "realtime.lock_memory": False}
PORT = {"io.modbus.port": 1}   # nothing serves it: the bridge keeps reconnecting


def test_former_names_at_start_up_set_the_new_parameters(processes, probe):
    br = processes.start("hyd_io_bridge", "io_bridge", param_args(
        {**NORMAL, **PORT, "encoder_offset": 0.2, "io.gains.pressure_bar_per_unit": 300.0,
         "io.encoder_m_per_count": 1.0e-5}))
    assert br.wait_for_output("I/O bridge up", 20.0), br.output()
    got = probe.get_parameters("io_bridge", ["sensors.encoder_offset", "sensors.pressure_bar_per_unit",
                                             "sensors.encoder_step"])
    assert got == {"sensors.encoder_offset": 0.2, "sensors.pressure_bar_per_unit": 300.0,
                   "sensors.encoder_step": 1.0e-5}, got
    assert "parameter encoder_offset is now sensors.encoder_offset: took encoder_offset = 0.2" \
        in br.output(), br.output()
    assert "encoder offset 200.000 mm" in br.output()   # the I/O cycle took it, not only the name
    # a set under the former name goes to the new parameter and through its guard: refused, with
    # the new name, until the bridge hears an idle selector (issue 12 rule 7), then taken
    r, = probe.set_parameters("io_bridge", {"encoder_offset": 0.3})
    assert not r.successful and r.reason.startswith("sensors.encoder_offset refused"), r.reason
    sel = processes.start("hyd_io_bridge", "selector", param_args(NORMAL))
    assert sel.wait_for_output("selector up", 20.0), sel.output()
    probe.spin_until(lambda: "moving the rig allowed" in br.output(), 20.0, "the bridge hearing mode 2")
    r, = probe.set_parameters("io_bridge", {"encoder_offset": 0.3})
    assert r.successful, r.reason
    assert probe.get_parameters("io_bridge", ["sensors.encoder_offset"]) == {"sensors.encoder_offset": 0.3}
    # a read-only one under its former name: refused as the new name is
    r, = probe.set_parameters("io_bridge", {"io.encoder_m_per_count": 3.0e-5})
    assert not r.successful and "read-only" in r.reason, r.reason


def test_the_identifications_former_encoder_name_sets_its_step_at_start_up(processes, probe):
    ident = processes.start("hyd_backstepping", "identification", param_args(
        {**NORMAL, "io.encoder_m_per_count": 4.0e-5}))
    assert ident.wait_for_output("relay identification up", 20.0), ident.output()
    assert probe.get_parameters("relay_identification", ["sensors.encoder_step"]) == \
        {"sensors.encoder_step": 4.0e-5}


def test_both_names_with_different_values_refuse_the_start(processes):
    br = processes.start("hyd_io_bridge", "io_bridge", param_args(
        {**NORMAL, **PORT, "encoder_offset": 0.2, "sensors.encoder_offset": 0.1}))
    assert br.wait(20.0) == EXIT_CONFIG, br.output()
    assert "sensors.encoder_offset given twice" in br.output() and "encoder_offset = 0.2" in br.output()
