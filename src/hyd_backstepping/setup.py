from setuptools import find_packages, setup

package_name = "hyd_backstepping"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, package_name + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # `ros2 launch hyd_backstepping hyd_rig.launch.py` on a native Jazzy install
        ("share/" + package_name + "/launch", ["launch/hyd_rig.launch.py"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hyd-rig maintainers",
    maintainer_email="maintainers@hyd-rig.org",
    description="hyd-rig controllers, reference trajectories, experiments",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller = hyd_backstepping.nodes.controller_node:main",
            "reference = hyd_backstepping.nodes.reference_node:main",
            "main_job = hyd_backstepping.jobs.main_job:main",
            "composed = hyd_backstepping.graph.composed:main",
            "pid_controller = hyd_backstepping.nodes.pid_node:main",
            "identification = hyd_backstepping.nodes.identification_node:main",
            "baseline_job = hyd_backstepping.jobs.baseline_job:main",
            "graph = hyd_backstepping.graph.launcher:main",
            "robustness_job = hyd_backstepping.jobs.robustness_job:main",
        ],
        # `ros2 run hyd_msgs_util hyd_bag tracking|friction|relay`: hyd_msgs_util finds these
        "hyd_rig.bag_commands": [
            "tracking = hyd_backstepping.experiments.bag_commands:add_tracking",
            "friction = hyd_backstepping.experiments.bag_commands:add_friction",
            "relay = hyd_backstepping.experiments.bag_commands:add_relay",
        ],
    },
)
