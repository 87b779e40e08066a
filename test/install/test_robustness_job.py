"""`ros2 run hyd_backstepping robustness_job` from the install (issue 15), on slices of the table
(one seed, poly-10mm-2s): the table, its markdown file and heat map, and the acceptance judged
-- exit 0 without a miss, 1 with the miss named (the whole table: README, the job's default run)."""
import subprocess
import sys

from hyd_msgs_util.launcher import find_executable


def job(tmp_path, *args: str) -> subprocess.CompletedProcess:
    out = subprocess.run([sys.executable, str(find_executable("hyd_backstepping", "robustness_job")),
                          "--out", str(tmp_path), "--seeds", "1", "--trajectories", "poly-10mm-2s",
                          *args], capture_output=True, text=True, timeout=300)
    print(out.stdout[-3000:])
    return out


def row(stdout: str, variant: str) -> tuple[float, float]:
    (line,) = [ln for ln in stdout.splitlines() if ln.startswith(f"| {variant} |")]
    off, on = (float(x) for x in line.split("|")[2].split("/"))
    return off, on


def test_robustness_job_prints_the_table_and_writes_the_heat_map(tmp_path):
    out = job(tmp_path, "--variants", "nominal", "Dv -30 %")
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    off, on = row(out.stdout, "Dv -30 %")
    assert off > 50.0 and on < 20.0
    assert (tmp_path / "robustness.md").read_text().startswith("| variant |")
    png = (tmp_path / "robustness.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_robustness_job_names_a_miss_and_exits_1(tmp_path):
    """tanh Coulomb friction learnt from poly-10mm-2s alone: a forward move cannot tell the
    sign-following fc from the lumped f0, so the second run misses 20 um (the test set's
    sessions, both directions, do not: README)."""
    out = job(tmp_path, "--variants", "tanh Coulomb")
    assert out.returncode == 1
    assert row(out.stdout, "tanh Coulomb")[1] > 20.0
    assert "misses: tanh Coulomb / poly-10mm-2s" in out.stdout
    assert "misses: tanh Coulomb / poly-10mm-2s" in (tmp_path / "robustness.md").read_text()


def test_robustness_job_refuses_an_unknown_variant(tmp_path):
    out = subprocess.run(
        [sys.executable, str(find_executable("hyd_backstepping", "robustness_job")),
         "--out", str(tmp_path), "--variants", "Eo +500 %"], capture_output=True, text=True,
        timeout=120)
    assert out.returncode == 2 and "unknown variants" in out.stderr, out.stderr
