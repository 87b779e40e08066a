"""A witness of the machine's own stalls, for the real-time tests on this VM: one process per CPU
at SCHED_FIFO 99 that sleeps PERIOD_S and notes every wake-up later than LATE_MS, with the CPU's
steal time (/proc/stat) over the last ~0.1 s.

Why: a loop process that stops for 50 ms trips the selector's watchdog, as it must. On this VM a
CPU is sometimes not there at all -- the hypervisor runs something else (steal): the witness,
above every loop thread, then wakes late too (measured here: up to 22 ms, each with ~20 ms of
steal). test/conftest.py runs it for the whole test run: a failed test's report has a 'machine'
section with what it saw meanwhile, and the real-time tests across two hosts print it beside
their figures -- so that a trip on a stalled machine reads differently from one on a software
fault. It changes no outcome.

Run as a script: `stall_witness.py <cpu> <file>` (the lines: wall time [s], lateness [ms], steal
[ms]; the first line says whether SCHED_FIFO was granted).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

PERIOD_S = 0.005
"""Its sleep [s]: 200 wake-ups a second per CPU (a stall shows as lateness whatever the period)."""
LATE_MS = 5.0
"""A wake-up this much later than asked is noted [ms] (the scheduler's own latency here: < 1 ms)."""
MS_PER_TICK = 1000.0 / os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class Stall:
    t: float        # wall time of the late wake-up [s]
    cpu: int
    late_ms: float  # how much later than asked [ms]
    steal_ms: float  # the CPU's steal time over the ~0.1 s before the wake-up [ms]


class StallWitness:
    """The witnesses on every CPU this process may use, for the time of a `with` block."""

    def __init__(self, directory: Path):
        self.files = {cpu: Path(directory) / f"stall_witness_cpu{cpu}.txt"
                      for cpu in sorted(os.sched_getaffinity(0))}
        self.procs: list[subprocess.Popen] = []
        self.started = 0.0
        """Wall time the witnesses were started [s]."""

    def __enter__(self) -> "StallWitness":
        self.started = time.time()
        for cpu, path in self.files.items():
            self.procs.append(subprocess.Popen([sys.executable, __file__, str(cpu), str(path)]))
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.terminate()
        for p in self.procs:
            try:
                p.wait(5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def stalls(self, t0: float, t1: float) -> list[Stall]:
        out = []
        for cpu, path in self.files.items():
            if not path.exists():
                continue
            for line in path.read_text().splitlines()[1:]:
                t, late, steal = (float(v) for v in line.split())
                if t0 <= t <= t1:
                    out.append(Stall(t, cpu, late, steal))
        return sorted(out, key=lambda s: s.t)

    def granted(self) -> str:
        """'' if every witness runs at SCHED_FIFO, else why not."""
        for path in self.files.values():
            head = path.read_text().splitlines()[:1] if path.exists() else ["not started"]
            if head != ["SCHED_FIFO 99"]:
                return f"{path.name}: {head[0] if head else 'no output'}"
        return ""

    def report(self, t0: float, t1: float) -> str:
        """One line: the worst lateness of a SCHED_FIFO 99 thread from `t0` to `t1` (wall time)."""
        why_not = self.granted()
        if why_not:
            return f"machine: no stall witness ({why_not})"
        stalls = self.stalls(t0, t1)
        if not stalls:
            return (f"machine: no wake-up of a SCHED_FIFO 99 thread more than {LATE_MS:g} ms late "
                    f"in these {t1 - t0:.1f} s")
        worst = max(stalls, key=lambda s: s.late_ms)
        n = f"{len(stalls)} wake-up{'s' if len(stalls) > 1 else ''}"
        return (f"machine: {n} of a SCHED_FIFO 99 thread more than {LATE_MS:g} ms "
                f"late in these {t1 - t0:.1f} s; the worst {worst.late_ms:.1f} ms on CPU {worst.cpu} "
                f"at +{worst.t - t0:.2f} s (steal {worst.steal_ms:.0f} ms)")


def _watch(cpu: int, path: str) -> None:
    with open(path, "w", buffering=1) as out:
        os.sched_setaffinity(0, {cpu})
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
            out.write("SCHED_FIFO 99\n")
        except PermissionError as exc:
            out.write(f"SCHED_FIFO refused ({exc}): not a witness\n")
            return
        field = f"cpu{cpu} "
        def steal() -> int:
            with open("/proc/stat") as f:
                return next(int(line.split()[8]) for line in f if line.startswith(field))
        noted, n = steal(), 0
        while True:
            t0 = time.monotonic()
            time.sleep(PERIOD_S)
            late = (time.monotonic() - t0 - PERIOD_S) * 1e3
            n += 1
            if late > LATE_MS:
                now = steal()
                out.write(f"{time.time():.3f} {late:.1f} {(now - noted) * MS_PER_TICK:.0f}\n")
                noted, n = now, 0
            elif n >= 20:   # the steal of the last ~0.1 s goes with a late wake-up
                noted, n = steal(), 0


if __name__ == "__main__":
    _watch(int(sys.argv[1]), sys.argv[2])
