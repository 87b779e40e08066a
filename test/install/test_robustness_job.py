"""`ros2 run hyd_backstepping robustness_job` from the install (issue 15), on a slice of the
table: two variants, one seed, one trajectory -- the table, its markdown file and heat map, and
the acceptance judged (the whole table: README, from the job's default run)."""
import subprocess
import sys

from hyd_msgs_util.launcher import find_executable


def test_robustness_job_prints_the_table_and_writes_the_heat_map(tmp_path):
    out = subprocess.run(
        [sys.executable, str(find_executable("hyd_backstepping", "robustness_job")),
         "--out", str(tmp_path), "--seeds", "1", "--variants", "nominal", "tanh Coulomb",
         "--trajectories", "sine-2mm-0.5Hz"], capture_output=True, text=True, timeout=300)
    print(out.stdout[-3000:])
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    rows = {line.split("|")[1].strip(): line for line in out.stdout.splitlines()
            if line.startswith("| nominal") or line.startswith("| tanh")}
    off, on = (float(x) for x in rows["tanh Coulomb"].split("|")[2].split("/"))
    assert off > 50.0 and on < 20.0, rows["tanh Coulomb"]
    assert (tmp_path / "robustness.md").read_text().startswith("| variant |")
    png = (tmp_path / "robustness.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_robustness_job_refuses_an_unknown_variant(tmp_path):
    out = subprocess.run(
        [sys.executable, str(find_executable("hyd_backstepping", "robustness_job")),
         "--out", str(tmp_path), "--variants", "Eo +500 %"], capture_output=True, text=True,
        timeout=120)
    assert out.returncode == 2 and "unknown variants" in out.stderr, out.stderr
