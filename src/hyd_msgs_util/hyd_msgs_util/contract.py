"""The topic contract of the hyd-rig graph: names, standard message types, channels, units, QoS.

Every node takes its topic names, types and QoS from here; README.md's topic table mirrors it.
Values are SI (m, s, Pa, V); pressures are absolute. QoS follows REP 2003: sensor data best-effort
keep-last, commands reliable, state that a late joiner must see (valve pattern, load setpoint,
safety state) latched with transient_local.

The per-period budget: rclpy spends of the order of 0.1 ms of a core on every message event (a
publish, a delivery to one subscriber), so on a 2-core rig PC the number of messages per period
decides real time. Only the loop travels at the sample rate (`Topic.loop`): the sample to the
controller and the selector, the controller's command, the selector's actuator command. Everything
else travels at 50 Hz or less, in batches of BATCH_INTERVAL_S as `trajectory_msgs/JointTrajectory`
(a stamped header, then per row a point whose `time_from_start` is the row's stamp minus the
header's): the reference, sent far ahead in chunks (the joint trajectory controller's convention);
the ground truth; and what the recorder and evaluators need of the loop topics, in each loop
topic's `/batch` sibling. The recorder records no loop topic unless asked to.
"""
from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from .sample import X

SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
"""Measured data at the control rate: the newest matters, a late sample is worthless."""

NEWEST_SAMPLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                               reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
"""How a control loop reads the samples: only the newest. After the process stalled it gets one
fresh sample, not a backlog of stale ones (recorders and evaluators keep a deep queue instead)."""

COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
"""Commands: delivered or visibly not (a best-effort command could vanish silently)."""

REPEATED_COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                                  reliability=ReliabilityPolicy.BEST_EFFORT,
                                  durability=DurabilityPolicy.VOLATILE)
"""A command its sender repeats (the manual dead-man's): the newest supersedes a lost one. Not
reliable: a reliable reader hands a message over only once every earlier one is there, so one
lost datagram would hold back all the fresh repeats after it until the writer repairs it (Fast
DDS: on its next heartbeat, 3 s by default, or one piggybacked on later data) -- and the
dead-man would trip on commands that were sent in time."""

LOOP_COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.BEST_EFFORT,
                              durability=DurabilityPolicy.VOLATILE)
"""The loop's commands -- the controller's answer to each sample, and the selector's pump command
to the rig (which a controller remapped onto it may publish, README): the next period's
command supersedes a lost one, and
a reliable reader would hold every fresher answer back behind it until the repair (see
REPEATED_COMMAND_QOS) -- across two machines with 1 % of the datagrams lost, reliable answers
(writers' heartbeat 10 ms) came up to 10 ms late (p99 9.9 ms, poly-10mm-2s 13.5 um, sine-2mm 26.8 um), best-effort ones
p99 1.2-3.1 ms (11.5 / 14.1 um; test_multi_host.py). A silence is still seen: the selector's
watchdog trips on an answer older than 50 ms, the actuator edge's command-age limit on a pump
command older than its limit; the valves and the load (latched, reliable) close on an all-stop."""

LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""State a node that starts later must still see (the last value is kept for it)."""


SERIES_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=250,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
"""Batches at 50 Hz: reliable -- at this rate it costs the publisher nothing worth counting -- so
that an observer that stalls for a moment still gets every row (5 s of them are kept for it)."""

BATCH_INTERVAL_S = 0.02
"""A batch holds this much of a 1 kHz signal (20 rows): 50 messages a second per batch topic."""


@dataclass(frozen=True)
class Topic:
    """One topic of the contract (`type_name` is the ROS interface name, for docs and bags).
    `loop`: it travels at the sample rate, part of the control loop itself (the recorder leaves
    it out unless named). `batch_of`: it carries the rows of that loop topic in batches."""

    name: str
    type_name: str
    qos: QoSProfile
    channels: str
    publisher: str
    loop: bool = False
    batch_of: str = ""


SAMPLE = Topic("/hyd/sample", "sensor_msgs/msg/JointState", SENSOR_QOS,
               "name/position: x_c [m], p_A, p_B (optional), p_L [Pa abs], alpha [m], "
               "end_left, end_right [0/1], x_raw [m]; header.stamp = sampling instant",
               "simulator or I/O bridge", loop=True)
PUMP_VOLTAGE = Topic("/hyd/actuator/pump_voltage", "sensor_msgs/msg/JointState", LOOP_COMMAND_QOS,
                     "name/position: u_pump [V], +-10 V; header.stamp = stamp of the sample it answers",
                     "the mode selector (without one: the controller, remapped)", loop=True)
CONTROL_COMMAND = Topic("/hyd/control/pump_voltage", "sensor_msgs/msg/JointState", LOOP_COMMAND_QOS,
                        "name/position: u_pump [V]; header.stamp = stamp of the sample it answers",
                        "automatic controller", loop=True)


def _batch(of: Topic, what: str, publisher: str) -> Topic:
    return Topic(of.name + "/batch", "trajectory_msgs/msg/JointTrajectory", SERIES_QOS,
                 f"{what}, {round(BATCH_INTERVAL_S * 1000)} ms per message: joint_names = the "
                 f"channels of {of.name}, points[i].positions = their values, header.stamp + "
                 f"points[i].time_from_start = the row's stamp", publisher, batch_of=of.name)


SAMPLE_BATCH = _batch(SAMPLE, "the samples of /hyd/sample", "simulator or I/O bridge")
PUMP_VOLTAGE_BATCH = _batch(PUMP_VOLTAGE, "the actuator commands sent", "the mode selector")
CONTROL_COMMAND_BATCH = _batch(CONTROL_COMMAND, "the controller's commands", "automatic controller")
REFERENCE = Topic("/hyd/reference", "trajectory_msgs/msg/JointTrajectory", SERIES_QOS,
                  "chunks of the reference, 20 ms each, sent lead_periods (200 ms) ahead: "
                  "joint_names = [x_c]; per point positions [x_d m], velocities [v_d m/s], "
                  "accelerations [a_d m/s^2] (analytic), at the sampling instant header.stamp + "
                  "time_from_start; each chunk continues where the last one ended",
                  "reference node")
REFERENCE_STATUS = Topic("/hyd/reference/status", "std_msgs/msg/String", LATCHED_QOS,
                         "data: '<trajectory>:<idle|running|done|stopped>:<start stamp ns>'",
                         "reference node")
VALVES = Topic("/hyd/actuator/valves", "std_msgs/msg/UInt8MultiArray", LATCHED_QOS,
               "data: V0..V6 (0/1), V0 first (seed 000 Table 6)", "mode selector / set-up")
LOAD_PRESSURE = Topic("/hyd/actuator/load_pressure", "sensor_msgs/msg/FluidPressure", LATCHED_QOS,
                      "fluid_pressure: load pressure setpoint p_L,set [Pa abs]", "mode selector / set-up")
GROUND_TRUTH = Topic("/hyd/sim/ground_truth", "trajectory_msgs/msg/JointTrajectory", SERIES_QOS,
                     "the true, noise-free state, 20 ms per message: joint_names = x [m], v [m/s], "
                     "p_A, p_B, p_L [Pa abs], alpha [m], alpha_dot [m/s]; per row the values at the "
                     "stamp of the sample of that instant (header.stamp + time_from_start)",
                     "simulator only")
CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", SENSOR_QOS,
              "clock: simulated time (lockstep mode), every 20 ms of it and at a reset",
              "simulator or I/O bridge (lockstep): the sender of the samples")
DIAGNOSTICS = Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", COMMAND_QOS,
                    "status[]: one entry per node, 1 Hz", "every node")

MANUAL_COMMAND = Topic("/hyd/manual/pump_voltage", "sensor_msgs/msg/JointState", REPEATED_COMMAND_QOS,
                       "name/position: u_pump [V]: the operator's manual pump command, repeated at "
                       "least every safety.manual_timeout_s (dead-man; a panel sends it every 0.1 s)",
                       "operator panel")
MODE_REQUEST = Topic("/hyd/selector/mode_request", "std_msgs/msg/UInt8", COMMAND_QOS,
                     "data: working mode 1..5 (seed 000 Table 6)", "operator panel / experiments")
ALL_STOP_REQUEST = Topic("/hyd/safety/all_stop_request", "std_msgs/msg/String", LATCHED_QOS,
                         "data: the cause; every message is one all-stop request",
                         "anyone (panels, the I/O bridge, supervisors)")
SAFETY_STATE = Topic("/hyd/safety/state", "diagnostic_msgs/msg/DiagnosticStatus", LATCHED_QOS,
                     "level ERROR while an all-stop is latched; message = its cause; values: stopped, "
                     "cause, cause_code (stop_causes.StopCause: match this, not the text), mode, "
                     "manual, returning; sent on every change and once a second", "selector")

IDENTIFICATION_PROGRESS = Topic("/hyd/identification/progress", "std_msgs/msg/String", LATCHED_QOS,
                                "data: 'position i of N (x mm): move|rest|relay, k cycles', "
                                "'done: ...' or 'aborted at position i of N: <reason>'",
                                "relay identification")
IDENTIFICATION_RESULT = Topic("/hyd/identification/result", "std_msgs/msg/String", LATCHED_QOS,
                              "data: the sweep's result as YAML (the same as its result.yaml)",
                              "relay identification")

TOPICS: tuple[Topic, ...] = (SAMPLE, SAMPLE_BATCH, PUMP_VOLTAGE, PUMP_VOLTAGE_BATCH,
                             CONTROL_COMMAND, CONTROL_COMMAND_BATCH, REFERENCE, REFERENCE_STATUS,
                             VALVES, LOAD_PRESSURE, MANUAL_COMMAND, MODE_REQUEST, ALL_STOP_REQUEST,
                             SAFETY_STATE, GROUND_TRUTH, CLOCK, DIAGNOSTICS,
                             IDENTIFICATION_PROGRESS, IDENTIFICATION_RESULT)
BATCH_OF: dict[str, Topic] = {t.batch_of: t for t in TOPICS if t.batch_of}
"""Loop topic name -> the topic that carries its rows in batches."""

SIM_RESET_SERVICE = "/hyd/sim/reset"
"""std_srvs/srv/Trigger: restore the simulator's initial state (time restarts at 0)."""

REFERENCE_START_SERVICE = "/hyd/reference/start"
"""std_srvs/srv/Trigger: start the selected trajectory at the next sample."""
REFERENCE_STOP_SERVICE = "/hyd/reference/stop"
"""std_srvs/srv/Trigger: stop the trajectory and hold the present reference position."""

SELECTOR_ALL_STOP_SERVICE = "/hyd/selector/all_stop"
"""std_srvs/srv/Trigger: all-stop now (0 V, mode 2, latched)."""
SELECTOR_RESET_SERVICE = "/hyd/selector/reset"
"""std_srvs/srv/Trigger: clear a latched all-stop (refused while its cause persists)."""
SELECTOR_MANUAL_SERVICE = "/hyd/selector/manual"
"""std_srvs/srv/SetBool: manual override on (true) / off (false, bumpless or refused)."""
SELECTOR_MODE_SERVICE = "/hyd/selector/set_mode_{n}"
"""std_srvs/srv/Trigger, one per mode n = 1..5 (the panel's mode buttons)."""
IDENTIFICATION_START_SERVICE = "/hyd/identification/start"
"""std_srvs/srv/Trigger: start the relay identification sweep at the next sample."""
IDENTIFICATION_ABORT_SERVICE = "/hyd/identification/abort"
"""std_srvs/srv/Trigger: abort the sweep (0 V from the next sample on)."""
PID_LOAD_TUNING_SERVICE = "/hyd/pid/load_tuning"
"""std_srvs/srv/Trigger: the PID takes its Ziegler-Nichols gains from its tuning.* parameters."""

SELECTOR_RETURN_SERVICE = "/hyd/selector/return_to_start"
"""std_srvs/srv/Trigger: run the cylinder back with mode 3 and stop at the start position."""
IO_ZERO_ENCODER_SERVICE = "/hyd/io/zero_encoder"
"""std_srvs/srv/Trigger: the I/O bridge takes the present position as x = 0 (stored offset)."""

# Every service is idempotent: asking for the state that holds already succeeds (changing
# nothing), so a request repeated after a lost reply gets the first one's answer.
SERVICES: tuple[str, ...] = (
    SIM_RESET_SERVICE, REFERENCE_START_SERVICE, REFERENCE_STOP_SERVICE, SELECTOR_ALL_STOP_SERVICE,
    SELECTOR_RESET_SERVICE, SELECTOR_MANUAL_SERVICE, *(SELECTOR_MODE_SERVICE.format(n=n) for n in range(1, 6)),
    IDENTIFICATION_START_SERVICE, IDENTIFICATION_ABORT_SERVICE, PID_LOAD_TUNING_SERVICE,
    SELECTOR_RETURN_SERVICE, IO_ZERO_ENCODER_SERVICE)

# Node names: each node names itself from here; sessions, jobs and tests address it by these.
SIMULATOR_NODE = "plant_sim"          # hyd_plant_sim simulator (and the virtual rig behind Modbus)
SCRIPTED_INPUT_NODE = "scripted_input"
SELECTOR_NODE = "selector"
IO_BRIDGE_NODE = "io_bridge"
REFERENCE_NODE = "reference"
BACKSTEPPING_NODE = "backstepping_controller"
PID_NODE = "pid_controller"
IDENTIFICATION_NODE = "relay_identification"
RECORDER_NODE = "recorder"

REFERENCE_CHANNELS = ("x_d", "v_d", "a_d", "j_d")
"""Channels of a reference point, SI: m, m/s, m/s^2, m/s^3 (what a pre-chunk bag's JointState
reference carries; a chunk carries x_d, v_d, a_d as a joint's positions, velocities and
accelerations: the law uses no jerk, eq. 50 differentiates numerically)."""
REFERENCE_JOINT = X
"""The joint a reference chunk names: the working piston, as the sample's position channel."""

PUMP_CHANNEL = "u_pump"
"""Name of the single channel of a pump voltage command."""
