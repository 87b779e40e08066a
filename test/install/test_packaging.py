"""The built workspace has the layout native Jazzy users get: `ros2 run` finds every node."""
import ast
import os
import subprocess
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

from hyd_msgs_util.launcher import MARKER_DIR, find_executable

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("hyd_msgs_util", "hyd_plant_sim", "hyd_backstepping", "hyd_io_bridge")


def console_scripts(pkg: str) -> list[str]:
    """Executable names declared in a package's setup.py (read, not imported)."""
    tree = ast.parse((ROOT / "src" / pkg / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == "console_scripts":
                    return [ast.literal_eval(e).split("=")[0].strip() for e in v.elts]
    return []


def test_top_level_is_the_fixed_layout():
    visible = sorted(p.name for p in ROOT.iterdir() if not p.name.startswith("."))
    built = {"build", "install", "log"}
    assert [p for p in visible if p not in built] == ["README.md", "config", "src", "test"]
    assert sorted(p.name for p in (ROOT / "src").iterdir()) == sorted(PACKAGES)


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_is_valid_format3_ament_python(pkg):
    warnings: list[str] = []
    p = parse_package(str(ROOT / "src" / pkg / "package.xml"), warnings=warnings)
    assert p.package_format == 3 and p.name == pkg
    assert not warnings, warnings
    assert p.get_build_type() == "ament_python"
    assert all(m.email and "@" in m.email for m in p.maintainers)
    for f in ("setup.py", "setup.cfg", f"resource/{pkg}"):
        assert (ROOT / "src" / pkg / f).is_file()
    assert f"$base/lib/{pkg}" in (ROOT / "src" / pkg / "setup.cfg").read_text()


def test_colcon_sees_four_ament_python_packages():
    out = subprocess.run(["colcon", "list", "--base-paths", str(ROOT / "src")], capture_output=True,
                         text=True, check=True).stdout
    kinds = dict((line.split("\t")[0], line.split("\t")[2]) for line in out.strip().splitlines())
    assert kinds == {pkg: "(ros.ament_python)" for pkg in PACKAGES}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_node_is_where_ros2_run_looks(pkg):
    prefixes = os.environ["AMENT_PREFIX_PATH"].split(os.pathsep)
    marked = [p for p in prefixes if (Path(p) / MARKER_DIR / pkg).is_file()]
    assert marked, f"no ament index marker for {pkg} on AMENT_PREFIX_PATH"
    for exe in console_scripts(pkg):
        path = find_executable(pkg, exe)
        assert path.parent == Path(marked[0]) / "lib" / pkg
        assert os.access(path, os.X_OK)


def test_config_files_are_installed_with_the_shared_package():
    from hyd_msgs_util.config_files import config_dir
    installed = config_dir()
    assert installed.parts[-3:] == ("share", "hyd_msgs_util", "config"), installed
    for f in (ROOT / "config").glob("*.yaml"):
        assert (installed / f.name).read_text() == f.read_text(), f"{f.name} not rebuilt"
