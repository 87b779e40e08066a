from setuptools import setup

package_name = "hyd_io_bridge"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hyd-rig maintainers",
    maintainer_email="maintainers@hyd-rig.org",
    description="hyd-rig valve selector and hardware I/O bridge",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "selector = hyd_io_bridge.selector_node:main",
            "virtual_rig = hyd_io_bridge.virtual_rig:main",
            "io_bridge = hyd_io_bridge.bridge_node:main",
        ],
    },
)
