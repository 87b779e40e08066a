"""README's main job from the built workspace: the closed loop over separate processes (lockstep,
so it is quick), and the open-loop scripted input that drives the simulator alone."""
import os
import re
import subprocess

from support.isolation import node_echo
from hyd_msgs_util.launcher import ProcessGroup, find_executable, param_args


def test_main_job_runs_the_closed_loop_and_reports_figures(tmp_path):
    exe = find_executable("hyd_backstepping", "main_job")
    run = subprocess.run([str(exe), "--lockstep", "--quiet", "--trajectories", "poly-10mm-2s",
                          "--plots", str(tmp_path), "--bags", str(tmp_path / "bags")],
                         capture_output=True, text=True, timeout=300, env=dict(os.environ))
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    row = re.search(r"poly-10mm-2s\s+max \|e\|\s+([\d.]+) um\s+RMS\s+([\d.]+) um\s+max \|u\|\s+([\d.]+) V",
                    out)
    assert row, out
    max_e, rms_e, max_u = map(float, row.groups())
    assert 0 < rms_e <= max_e < 100 and 0 < max_u <= 10.0
    assert (tmp_path / "poly-10mm-2s.png").stat().st_size > 10_000
    assert "main job: done" in out
    # the run was recorded; the bag's tracking analysis finds the run with the same figure
    from hyd_backstepping.experiments.bag_tracking import tracking_segments
    from hyd_msgs_util.bag_reader import read
    bags = [b for b in (tmp_path / "bags").iterdir() if b.is_dir()]
    assert bags and "recorded:" in out
    segs = tracking_segments(read(sorted(bags)[0]))
    assert [g.name for g in segs] == ["poly-10mm-2s"]
    assert segs[0].max_error * 1e6 >= max_e - 0.05   # the segment is the run and its hold


def test_scripted_input_drives_the_simulator_open_loop():
    with ProcessGroup(env=dict(os.environ), echo=node_echo()) as group:
        group.start("hyd_plant_sim", "simulator", param_args({"lockstep": True}))
        driver = group.start("hyd_plant_sim", "scripted_input")
        assert driver.wait(120) == 0, driver.output()
        out = driver.output()
    assert "script done after 10.00 s" in out
    # 3 s at 5 V, 2 s at 10 V, 2 s at -5 V: 19.1 + 25.4 - 12.7 mm, less the pump's lag
    moved = float(out.split("moved ")[1].split(" mm")[0])
    assert 30.0 < moved < 33.0, out
