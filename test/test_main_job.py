"""README's main job starts from the built workspace and runs the rig (lockstep, so it is quick)."""
import os
import subprocess

from hyd_msgs_util.launcher import find_executable


def test_main_job_runs_the_scripted_rig():
    exe = find_executable("hyd_msgs_util", "main_job")
    run = subprocess.run([str(exe), "--lockstep", "--timeout", "120"], capture_output=True,
                         text=True, timeout=180, env=dict(os.environ))
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    assert "script done after 10.00 s" in out
    assert "main job: done" in out
    # 3 s at 5 V, 2 s at 10 V, 2 s at -5 V: 19.1 + 25.4 - 12.7 mm, less the pump's lag
    moved = float(out.split("moved ")[1].split(" mm")[0])
    assert 30.0 < moved < 33.0, out
