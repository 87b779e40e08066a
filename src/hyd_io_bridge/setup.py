import shutil
from pathlib import Path

from setuptools import setup

package_name = "hyd_io_bridge"

# The desk's plotting library, uPlot, comes from npm (package.json, `npm ci` in this directory:
# test/setup_env.sh runs it): copied into the package's static files here, at build time, so
# that the installed desk serves it and nothing is fetched at run time. Without it the desk
# refuses to start and says how to get it.
_here = Path(__file__).resolve().parent
_vendor = _here / package_name / "desk" / "static" / "vendor"
_dist = _here / "node_modules" / "uplot" / "dist"
if (_dist / "uPlot.iife.min.js").is_file():
    _vendor.mkdir(parents=True, exist_ok=True)
    for _name in ("uPlot.iife.min.js", "uPlot.min.css"):
        shutil.copy2(_dist / _name, _vendor / _name)

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name, package_name + ".desk"],
    # the desk's page, script and style, served from the installed package
    package_data={package_name + ".desk": ["static/*.*", "static/vendor/*"]},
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
