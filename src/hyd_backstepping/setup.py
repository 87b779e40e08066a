from setuptools import setup

package_name = "hyd_backstepping"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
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
            "controller = hyd_backstepping.controller_node:main",
            "reference = hyd_backstepping.reference_node:main",
            "main_job = hyd_backstepping.main_job:main",
            "composed = hyd_backstepping.composed:main",
            "pid_controller = hyd_backstepping.pid_node:main",
            "identification = hyd_backstepping.identification_node:main",
            "baseline_job = hyd_backstepping.baseline_job:main",
            "graph = hyd_backstepping.graph_launcher:main",
        ],
    },
)
