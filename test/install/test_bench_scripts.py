"""Every benchmark script of test/bench runs in its short mode (seconds, not minutes) and prints
its figures: a benchmark that no longer works cannot land unnoticed. The figures themselves are
not judged here (a noisy machine); the scripts print them against their targets."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"

CASES = {
    "bench_plant_sim.py": ([], ["real time", "faster than LSODA", "simulator / bare rclpy p99"]),
    "bench_bags.py": ([], ["k = 1: published", "ratio hyd_bag summary / bare rosbags"]),
    "bench_modbus.py": ([], ["TcpClient -> pymodbus server", "both together"]),
    "bench_control_loop.py": ([], ["recorder on",
                                   "CPU while the runs ran: recorder", "the loop's processes",
                                   "bare loop", "the graph (+ recorder)",
                                   "p99 ratio from stamp"]),
    "relay_vs_linear.py": (["--plot", "{tmp}/relay.png"], ["sweep: 1 positions", "plot:"]),
    "soak.py": (["--out", "{tmp}/soak"], ["0 dropped", "soak: ok"]),
    "soak_adaptation.py": (["--out", "{tmp}/soak_adaptation"], ["hold nominal", "sine Dv, fc +30 %",
                                                                 "soak_adaptation: ok"]),
    "bench_robustness.py": ([], ["speed-up per run", "largest difference", "misses of the acceptance"]),
    "bench_desk.py": ([], ["click -> latched state", "manual 0 V: killed", "desk CPU share",
                           "tracking with the desk open"]),
}


def test_every_bench_script_has_a_case():
    assert sorted(p.name for p in BENCH.glob("*.py") if p.name != "bench_rt.py") == \
        sorted(CASES)


@pytest.mark.parametrize("script", sorted(CASES))
def test_bench_script_runs_in_its_short_mode(script, tmp_path):
    args, expected = CASES[script]
    cmd = [sys.executable, str(BENCH / script), "--short", *(a.format(tmp=tmp_path) for a in args)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=dict(os.environ),
                         cwd=tmp_path)
    print(f"\n{out.stdout[-3000:]}")
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    for text in expected:
        assert text in out.stdout, f"{script}: no '{text}' in its output"
