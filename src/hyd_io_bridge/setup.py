from setuptools import setup

package_name = "hyd_io_bridge"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name, package_name + ".desk"],
    # the desk's page, script and style, served from the installed package
    package_data={package_name + ".desk": ["static/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="hyd-rig maintainers",
    maintainer_email="maintainers@hyd-rig.org",
    description="hyd-rig valve selector and hardware I/O bridge",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "selector = hyd_io_bridge.selector_node:main",
            "virtual_rig = hyd_io_bridge.virtual_rig:main",
            "io_bridge = hyd_io_bridge.bridge_node:main",
            "control_desk = hyd_io_bridge.desk.desk_node:main",
        ],
    },
)
