"""Fault suite, part 5 (issue 7): two graphs on one machine with different ROS_DOMAIN_IDs do not
see each other; every hyd-rig process discovers on localhost unless told otherwise."""
import os
from pathlib import Path

import rclpy
from support.isolation import DOMAIN_ID, node_echo
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hyd_msgs_util import contract, messages
from hyd_msgs_util.launcher import ProcessGroup, param_args
from hyd_msgs_util.node_main import DISCOVERY_ENV, default_discovery_to_localhost

OTHER_DOMAIN = DOMAIN_ID + 101   # support.isolation's ids are 1..100: this one is nobody else's


def test_two_domains_on_one_machine_do_not_see_each_other(probe):
    env = {k: v for k, v in os.environ.items() if k != DISCOVERY_ENV}  # the nodes' own default
    groups = []
    try:
        # graph A in the test's domain with the piston at 250 mm, graph B in another at 100 mm
        for domain, x in ((DOMAIN_ID, 0.25), (OTHER_DOMAIN, 0.10)):
            group = ProcessGroup(env={**env, "ROS_DOMAIN_ID": str(domain)}, echo=node_echo())
            groups.append(group)
            group.start("hyd_plant_sim", "simulator", param_args({"initial.x": x}))
        observe_both_domains(probe)
    finally:
        for group in groups:
            group.stop_all()


def observe_both_domains(probe):
    # an observer in each domain (a second rclpy context in this process for domain B)
    ctx_b = rclpy.Context()
    rclpy.init(context=ctx_b, domain_id=OTHER_DOMAIN)
    node_b = Node("observer_b", context=ctx_b)
    exec_b = SingleThreadedExecutor(context=ctx_b)
    exec_b.add_node(node_b)
    seen_b: list = []
    node_b.create_subscription(JointState, contract.SAMPLE.name, seen_b.append, contract.SAMPLE.qos)
    seen_a = probe.collect(contract.SAMPLE, JointState)
    try:
        for _ in range(1000):
            probe.spin_for(0.005)
            exec_b.spin_once(timeout_sec=0.005)
            if len(seen_a) > 500 and len(seen_b) > 500:
                break
        xa = {round(messages.sample_from_msg(m).x, 3) for m in seen_a}
        xb = {round(messages.sample_from_msg(m).x, 3) for m in seen_b}
        print(f"\n  domain {DOMAIN_ID}: {len(seen_a)} samples at x = {sorted(xa)} m; "
              f"domain {OTHER_DOMAIN}: {len(seen_b)} samples at x = {sorted(xb)} m")
        assert len(seen_a) > 500 and len(seen_b) > 500
        assert xa == {0.25} and xb == {0.1}      # each sees its own rig only
    finally:
        exec_b.remove_node(node_b)
        node_b.destroy_node()
        rclpy.shutdown(context=ctx_b)


def test_discovery_defaults_to_localhost_and_an_operator_setting_wins(monkeypatch):
    from hyd_msgs_util.node_main import BUILTIN_TRANSPORTS_ENV, DDS_PROFILES_ENV, STATIC_PEERS_ENV
    # a copy: what the code sets must not outlive the test (monkeypatch undoes only what it set
    # itself -- a profile file left in this process's environment went to every later node)
    monkeypatch.setattr(os, "environ", dict(os.environ))
    for name in (DISCOVERY_ENV, DDS_PROFILES_ENV, STATIC_PEERS_ENV):
        monkeypatch.delenv(name, raising=False)
    # one machine: LOCALHOST kept by the loopback profile, which rmw is told to take as it is
    assert default_discovery_to_localhost() == "LOCALHOST"
    assert os.environ[DISCOVERY_ENV] == "SYSTEM_DEFAULT"
    assert Path(os.environ[DDS_PROFILES_ENV]).name == "fastdds_localhost.xml"
    assert default_discovery_to_localhost() == "LOCALHOST"   # again, or in a child: the same
    assert os.environ[DISCOVERY_ENV] == "SYSTEM_DEFAULT"
    for env in ({DISCOVERY_ENV: "SUBNET"},                              # a rig PC on the lab network
                {DISCOVERY_ENV: "LOCALHOST", STATIC_PEERS_ENV: "10.0.0.2"}):  # or its unicast peers
        monkeypatch.delenv(DDS_PROFILES_ENV, raising=False)
        for k, v in env.items():
            monkeypatch.setenv(k, v)
        monkeypatch.delenv(BUILTIN_TRANSPORTS_ENV, raising=False)
        assert default_discovery_to_localhost() == env[DISCOVERY_ENV]
        assert os.environ[DISCOVERY_ENV] == env[DISCOVERY_ENV]          # rmw's own set-up
        assert Path(os.environ[DDS_PROFILES_ENV]).name == "fastdds_profiles.xml"
        # on the segment Fast DDS's own transports, UDP only (rmw forces shared memory with
        # static peers on LOCALHOST: README, "Discovery")
        assert os.environ.get(BUILTIN_TRANSPORTS_ENV) == (
            "UDPv4" if env[DISCOVERY_ENV] == "SUBNET" else None)
    monkeypatch.setenv(BUILTIN_TRANSPORTS_ENV, "DEFAULT")   # the operator's choice wins
    monkeypatch.setenv(DISCOVERY_ENV, "SUBNET")
    default_discovery_to_localhost()
    assert os.environ[BUILTIN_TRANSPORTS_ENV] == "DEFAULT"


NS = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def _heartbeat(root) -> tuple[int, int]:
    writer = root.find("d:profiles/d:data_writer", NS)
    assert writer.get("is_default_profile") == "true"
    period = writer.find("d:times/d:heartbeatPeriod", NS)
    return int(period.find("d:sec", NS).text), int(period.find("d:nanosec", NS).text)


def test_every_process_takes_the_projects_dds_profile_unless_the_operator_names_another(
        monkeypatch, tmp_path):
    """config/fastdds_profiles.xml and fastdds_localhost.xml: reliable writers' heartbeat every
    50 ms in both (a lost datagram repaired within ~60 ms, not Fast DDS's 3 s --
    test_multi_host.py's lossy link shows why); the localhost one a UDP-only participant on
    127.0.0.1 without multicast (that it maps no shared memory and still talks to a stock
    participant: test_realtime_graph.py)."""
    import xml.etree.ElementTree as ET
    from hyd_msgs_util.node_main import DDS_PROFILES_ENV, default_dds_profiles
    monkeypatch.setattr(os, "environ", dict(os.environ))   # (see the test above)
    config = Path(__file__).resolve().parents[2] / "config"
    roots = {}
    for discovery, name in (("SUBNET", "fastdds_profiles.xml"), ("LOCALHOST", "fastdds_localhost.xml")):
        monkeypatch.delenv(DDS_PROFILES_ENV, raising=False)
        monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
        path = Path(default_dds_profiles(discovery))
        assert os.environ[DDS_PROFILES_ENV] == str(path) and path.name == name and path.is_file()
        assert path.read_text() == (config / name).read_text()
        roots[name] = ET.parse(path).getroot()
        assert _heartbeat(roots[name]) == (0, 50_000_000), name
    rtps = roots["fastdds_localhost.xml"].find("d:profiles/d:participant/d:rtps", NS)
    assert rtps.find("d:useBuiltinTransports", NS).text == "false"
    transport = roots["fastdds_localhost.xml"].find("d:profiles/d:transport_descriptors/d:transport_descriptor", NS)
    assert transport.find("d:type", NS).text == "UDPv4"
    assert [a.text for a in transport.findall("d:interfaceWhiteList/d:address", NS)] == ["127.0.0.1"]
    assert rtps.find("d:builtin/d:metatrafficMulticastLocatorList", NS) is None
    own = tmp_path / "mine.xml"
    monkeypatch.setenv(DDS_PROFILES_ENV, str(own))   # an operator's own profile wins
    assert default_dds_profiles("LOCALHOST") == str(own)
