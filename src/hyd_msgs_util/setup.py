from glob import glob

from setuptools import setup

package_name = "hyd_msgs_util"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # The project's parameter files (config/ at the repository top) install with the shared
        # package, so every node finds its defaults in share/hyd_msgs_util/config/.
        ("share/" + package_name + "/config", sorted(glob("../../config/*.yaml") + glob("../../config/*.xml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hyd-rig maintainers",
    maintainer_email="maintainers@hyd-rig.org",
    description="hyd-rig topic contract, shared helpers, recording and analysis",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "recorder = hyd_msgs_util.recorder_node:main",
        "hyd_bag = hyd_msgs_util.bag_cli:main",
    ]},
)
