"""The topic contract's message helpers, the sample layout and the parameter-file reader."""
import math
from pathlib import Path

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt8MultiArray

from hyd_msgs_util import contract, messages
from hyd_msgs_util.config_files import ConfigError, read_parameter_file
from hyd_msgs_util.sample import SAMPLE_CHANNELS, MeasuredSample
from hyd_msgs_util.valve_modes import ValveModeError, default_mode_table

ROOT = Path(__file__).resolve().parents[2]


def sample(**kw):
    base = dict(stamp_ns=1_500_000_123, x=0.25, p_a=52e5, p_b=2e5, p_l=50e5, alpha=0.003,
                end_left=False, end_right=True, x_raw=0.3734)
    base.update(kw)
    return MeasuredSample(**base)


def test_sample_round_trip_keeps_every_channel_and_stamp():
    s = sample()
    msg = messages.sample_to_msg(s)
    assert list(msg.name) == list(SAMPLE_CHANNELS)
    assert messages.sample_from_msg(msg) == s


def test_sample_without_p_b_round_trips():
    s = sample(p_b=None)
    assert "p_B" not in messages.sample_to_msg(s).name
    assert messages.sample_from_msg(messages.sample_to_msg(s)).p_b is None


@pytest.mark.parametrize("mutate, words", [
    (lambda m: m.position.__setitem__(1, math.nan), "not finite"),
    (lambda m: setattr(m, "position", list(m.position)[:-1]), "values"),
    (lambda m: m.name.__setitem__(0, "x_wrong"), "unknown channel"),
    (lambda m: setattr(m, "position", [v for n, v in zip(m.name, m.position) if n != "p_A"]) or
     setattr(m, "name", [n for n in m.name if n != "p_A"]), "missing"),
    (lambda m: m.position.__setitem__(6, 0.5), "end switch"),
    (lambda m: m.position.__setitem__(1, -5e5), "plausible"),       # p_A 5 bar below vacuum
    (lambda m: m.position.__setitem__(0, 42.0), "plausible"),       # x_c 42 m on a 0.5 m stroke
])
def test_malformed_samples_are_refused_with_reason(mutate, words):
    msg = messages.sample_to_msg(sample())
    msg.name = list(msg.name)
    msg.position = list(msg.position)
    mutate(msg)
    with pytest.raises(messages.MessageError, match=words):
        messages.sample_from_msg(msg)


def test_pump_voltage_message():
    stamp, u = messages.pump_voltage_from_msg(messages.pump_voltage_msg(-3.5, 42))
    assert (stamp, u) == (42, -3.5)
    with pytest.raises(messages.MessageError):
        messages.pump_voltage_from_msg(messages.pump_voltage_msg(math.inf, 0))
    two = JointState(name=["u_pump", "other"], position=[1.0, 2.0])
    with pytest.raises(messages.MessageError, match="exactly"):
        messages.pump_voltage_from_msg(two)


def test_valve_messages_validate_patterns():
    assert messages.valves_from_msg(messages.valves_msg([1, 0, 0, 0, 0, 0, 1])) == (1, 0, 0, 0, 0, 0, 1)
    with pytest.raises(messages.MessageError):
        messages.valves_from_msg(UInt8MultiArray(data=bytes([1, 0])))
    with pytest.raises(messages.MessageError):
        messages.valves_from_msg(UInt8MultiArray(data=bytes([3, 0, 0, 0, 0, 0, 1])))


def test_qos_follows_rep2003():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    assert contract.SAMPLE.qos.reliability == ReliabilityPolicy.BEST_EFFORT
    # the loop's commands: the newest supersedes a lost one (contract.LOOP_COMMAND_QOS); what
    # must arrive -- the valves, the load, an all-stop -- is reliable and latched
    for t in (contract.PUMP_VOLTAGE, contract.CONTROL_COMMAND):
        assert t.qos.reliability == ReliabilityPolicy.BEST_EFFORT and t.qos.depth == 1, t.name
    for t in (contract.VALVES, contract.LOAD_PRESSURE, contract.ALL_STOP_REQUEST):
        assert t.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert t.qos.reliability == ReliabilityPolicy.RELIABLE


def test_readme_topic_table_lists_every_contract_topic():
    readme = (ROOT / "README.md").read_text()
    for t in contract.TOPICS:
        row = next((line for line in readme.splitlines() if line.startswith(f"| `{t.name}`")), None)
        assert row is not None, f"README has no row for {t.name}"
        assert t.type_name in row, f"README row of {t.name} lacks {t.type_name}"


def test_mode_table_matches_the_manual():
    table = default_mode_table()
    manual = {1: "1000001", 2: "0000001", 3: "0001101", 4: "0100001", 5: "0010101"}  # Table 6
    for n, text in manual.items():
        assert "".join(map(str, table.mode(n).pattern)) == text
        assert table.mode_for_pattern(table.mode(n).pattern).number == n
    with pytest.raises(ValveModeError):
        table.mode(6)


def test_parameter_file_reader(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    a: {b: 1e5, c: [1, 2]}\n"
                 "node:\n  ros__parameters:\n    a: {b: 3.5}\n    d: true\n")
    assert read_parameter_file(f, "other") == {"a.b": 1e5, "a.c": [1, 2]}
    assert read_parameter_file(f, "node") == {"a.b": 3.5, "a.c": [1, 2], "d": True}
    assert isinstance(read_parameter_file(f, "other")["a.b"], float)  # 1e5 is a double, as rcl reads it


@pytest.mark.parametrize("text, words", [
    ("a: [unclosed", "not valid YAML"),
    ("- 1\n- 2\n", "top level"),
    ("node:\n  params: {}\n", "ros__parameters"),
])
def test_malformed_parameter_files_name_the_file(tmp_path, text, words):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=words) as err:
        read_parameter_file(f, "node")
    assert "bad.yaml" in str(err.value)


def test_the_config_defaults_agree_with_the_one_home_of_the_test_load_and_the_rig_limits():
    """A node started alone takes its config default: those that repeat the test load or a
    rig limit must say the same as its home (experiments.acceptance, hyd_msgs_util.rig_limits)."""
    from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
    from hyd_msgs_util import rig_limits
    from hyd_msgs_util.config_files import config_path, load_yaml

    def params(name):
        doc = load_yaml(config_path(name))
        return next(iter(doc.values()))["ros__parameters"]
    assert params("plant_sim.yaml")["initial"]["p_l"] == LOAD_PRESSURE
    assert params("selector.yaml")["load_pressure"] == LOAD_PRESSURE
    assert params("scripted_input.yaml")["load_pressure"] == LOAD_PRESSURE
    assert params("rig_model.yaml")["model"]["u_max"] <= rig_limits.VALVE_VOLTAGE_MAX_V


def test_the_sensor_facts_have_one_home_that_every_node_reading_them_declares():
    """Issue 13: the encoder step and offset, the converter's counts and the input gains live in
    config/sensors.yaml alone; the simulator, the virtual rig, the I/O bridge and the relay
    identification declare the same definitions (sensor_params) from it, and the ROS-free cores'
    defaults (SensorConfig, DetectorSettings) are those values."""
    from hyd_backstepping.identification.limit_cycle import DetectorSettings
    from hyd_backstepping.nodes import identification_node
    from hyd_io_bridge import bridge_params
    from hyd_msgs_util.config_files import config_dir, flatten, load_yaml
    from hyd_msgs_util.sensor_params import SENSOR_PARAMETERS, SENSORS_CONFIG, sensor_param_defs
    from hyd_msgs_util.units import M_PER_MM, PA_PER_BAR
    from hyd_plant_sim import simulator_params
    from hyd_plant_sim.sensors import SensorConfig

    shared = flatten(load_yaml(config_dir() / SENSORS_CONFIG)["/**"]["ros__parameters"])
    assert sorted(shared) == sorted(SENSOR_PARAMETERS)
    for path in sorted(config_dir().glob("*.yaml")):   # no second home in any other file
        if path.name != SENSORS_CONFIG:
            for doc in load_yaml(path).values():
                if not (isinstance(doc, dict) and "ros__parameters" in doc):
                    continue   # not a parameter file (trajectories.yaml)
                keys = flatten(doc["ros__parameters"])
                assert not set(keys) & set(SENSOR_PARAMETERS), path.name
                assert not {"io.encoder_m_per_count", "encoder_offset"} & set(keys), path.name
    defs = set(sensor_param_defs())
    for name, files, declared in (
            ("plant_sim", simulator_params.CONFIG_FILES, simulator_params.param_defs()),
            ("io_bridge", bridge_params.CONFIG_FILES, bridge_params.param_defs()),
            ("relay_identification", identification_node.IdentificationRole.config_files,
             identification_node.PARAM_DEFS)):
        assert SENSORS_CONFIG in files, name
        mine = {d.name: d for d in declared if d.name in SENSOR_PARAMETERS}
        assert mine and set(mine.values()) <= defs, name
    core = SensorConfig()
    assert core.encoder_step == shared["sensors.encoder_step"]
    assert core.adc_counts_per_unit == shared["sensors.adc_counts_per_unit"]
    assert core.pressure_per_unit == shared["sensors.pressure_bar_per_unit"] * PA_PER_BAR
    assert core.alpha_per_unit == shared["sensors.z_act_mm_per_unit"] * M_PER_MM
    assert DetectorSettings().encoder_step == shared["sensors.encoder_step"]
