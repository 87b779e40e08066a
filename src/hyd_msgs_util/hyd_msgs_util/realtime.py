"""Real-time scheduling for the processes that close the loop, where the OS allows it.

The loop's processes (simulator or I/O bridge and virtual rig, selector, the controller or what
runs in its place) answer every 1 ms sample; on a 2-core machine they share the CPU with the
processes that only watch the loop (recorder, reference, evaluators, panels) and with whatever
else runs there. At the normal (CFS) priority a busy neighbour delays them by milliseconds, and
the 50 ms watchdogs trip. As ros2_control's controller manager does (`thread_priority`,
`lock_memory`), a loop process therefore raises itself to SCHED_FIFO and locks its memory --
but only once it is up: imports, parameter declaration and the first discovery are ordinary
work, and at a real-time priority they would starve the processes still starting beside it.

Every thread of the process is raised (the middleware's receive threads deliver the samples; a
FIFO main thread behind a normal-priority receive thread would gain nothing), and threads
started later inherit the policy -- all but one: Fast DDS's asynchronous writer thread
(`dds.asyn.*`, re-sends and late joiners of reliable writers) stays at the normal priority
(SPINNING_THREADS). When the writer it serves is locked by another thread it retries at once,
in a loop (its flow controller's try_lock), instead of sleeping. At SCHED_FIFO on the loop's
core nothing of the same priority could then run -- not the thread that holds the lock, nor
any other loop process on that core -- and the loop stopped until the holder got the CPU back
(seen: a selector's dds.asyn thread at 100 % of core 1 for minutes, its main thread and the
controller's runnable and never run; the graph's 0.2-0.3 s stalls at start-up). At the normal
priority every FIFO thread preempts it, the holder first. The loop's processes are also pinned to one CPU
(`cpu_affinity`, as ros2_control's): the loop is a chain -- sample, command, actuator command --
with nothing to run in parallel, and at a real-time priority the scheduler otherwise pushes its
threads from core to core at every wake-up (measured here: ~1200 migrations a second per
process, and the graph's CPU ~150 % instead of ~115 % with the three on one core). The other
core stays for everything else. Python's cyclic garbage collector is frozen at the same moment
(`gc.freeze`): what start-up allocated is never scanned again, so a collection stays short.

Where the OS refuses (no CAP_SYS_NICE and an rtprio limit below the priority, or a memlock limit
too small), the reason is returned for the node to say once, and the process runs on at the
normal priority -- a slower loop, never a stopped one. A rig PC grants the rights with
`/etc/security/limits.conf` (`@realtime - rtprio 98`, `@realtime - memlock unlimited`).
No rclpy import.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import errno
import gc
import os
from dataclasses import dataclass
from typing import Optional, Sequence

MCL_CURRENT = 1
MCL_FUTURE = 2
MCL_ONFAULT = 4
MAX_PRIORITY = 99


@dataclass(frozen=True)
class RealtimeReport:
    """What raising the process did: `done` lines (for the log) and `refused` (the OS said no)."""

    done: tuple[str, ...]
    refused: tuple[str, ...]

    def __add__(self, other: "RealtimeReport") -> "RealtimeReport":
        return RealtimeReport(self.done + other.done, self.refused + other.refused)

    def text(self) -> str:
        parts = list(self.done)
        if self.refused:
            parts += [f"REFUSED: {r}" for r in self.refused]
        return "; ".join(parts) if parts else "normal scheduling (realtime.thread_priority 0)"


PENDING = "pending"
"""The realtime diagnostic of a loop process not yet raised (node_main.raise_when_up)."""

_process_state: Optional[str] = None


def set_process_state(text: str) -> None:
    """What this process's scheduling is now: PENDING, or the raise's report (RealtimeReport.text)."""
    global _process_state
    _process_state = text


def diagnostic_values() -> dict[str, str]:
    """{"realtime": state} for the /diagnostics of a loop process -- PENDING until it has been
    raised, then what raising did -- or {} for a process that asks for no real-time scheduling.
    Sessions wait for the loop's processes to leave PENDING before they select a mode: until
    then a loop process runs at the normal priority, and under load it answers late (seen: a
    67 ms watchdog trip at the start of a run begun within the controller's first 0.6 s)."""
    return {} if _process_state is None else {"realtime": _process_state}


def thread_ids(pid: int = 0) -> list[int]:
    """Thread ids of process `pid` (0: this process)."""
    path = f"/proc/{pid or os.getpid()}/task"
    try:
        return sorted(int(t) for t in os.listdir(path))
    except OSError:
        return []


def renice(nice: int, pid: int = 0) -> Optional[str]:
    """Every thread of process `pid` (0: this one) at niceness `nice` (SCHED_OTHER: a larger share
    of a contested CPU, never before a SCHED_FIFO thread); threads created later inherit it from
    their creator. None, or why the OS refused (a negative niceness needs root, CAP_SYS_NICE or a
    nice limit)."""
    for tid in thread_ids(pid):
        try:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        except ProcessLookupError:
            continue   # a thread that ended meanwhile
        except OSError as exc:
            return f"niceness {nice} refused: {exc.strerror} (nice limit {_nice_limit()})"
    return None


def _nice_limit() -> str:
    import resource
    soft, _ = resource.getrlimit(resource.RLIMIT_NICE)
    return "unlimited" if soft == resource.RLIM_INFINITY else str(20 - soft)


def scheduling_of(tid: int) -> tuple[int, int]:
    """(policy, priority) of thread `tid`, e.g. (os.SCHED_FIFO, 50)."""
    return os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority


def _rtprio_limit() -> str:
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
        return "unlimited" if soft == resource.RLIM_INFINITY else str(soft)
    except (ImportError, AttributeError, OSError, ValueError):
        return "unknown"


SPINNING_THREADS = ("dds.asyn.",)
"""Name prefixes of threads that busy-wait and so stay at the normal priority (module docstring)."""


def thread_name(tid: int, pid: int = 0) -> str:
    """The name (comm) of thread `tid` of process `pid` (0: this one); '' if it is gone."""
    try:
        with open(f"/proc/{pid or os.getpid()}/task/{tid}/comm") as f:
            return f.read().strip()
    except OSError:
        return ""


def spins(tid: int, pid: int = 0) -> bool:
    """Whether thread `tid` is one that busy-waits (SPINNING_THREADS): never SCHED_FIFO."""
    return thread_name(tid, pid).startswith(SPINNING_THREADS)


def set_fifo(priority: int, pid: int = 0) -> tuple[int, Optional[str]]:
    """SCHED_FIFO at `priority` for every thread of process `pid` (0: this one) but those that
    spin (SPINNING_THREADS, left as they are). (threads raised, None) or (threads raised before
    the refusal, the reason)."""
    raised = 0
    for tid in thread_ids(pid):
        if spins(tid, pid):
            continue
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            raised += 1
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except PermissionError as exc:
            return raised, (f"SCHED_FIFO priority {priority}: {exc.strerror} (no CAP_SYS_NICE, "
                            f"rtprio limit {_rtprio_limit()}; a rig PC grants it in "
                            f"/etc/security/limits.conf)")
        except OSError as exc:
            return raised, f"SCHED_FIFO priority {priority}: {exc.strerror}"
    return raised, None


def cpus_of(affinity: Sequence[int]) -> list[int]:
    """The CPUs `affinity` names among those this process may use: non-negative entries are CPU
    numbers, negative ones count from the last usable CPU (-1: the last). ValueError for a CPU
    that is not there."""
    usable = sorted(os.sched_getaffinity(0))
    out = set()
    for c in affinity:
        if c < 0:
            if -c > len(usable):
                raise ValueError(f"CPU {c}: this machine has only {len(usable)} usable CPUs")
            out.add(usable[c])
        elif c in usable:
            out.add(c)
        else:
            raise ValueError(f"CPU {c} is not among the usable CPUs {usable}")
    return sorted(out)


def set_affinity(cpus: Sequence[int], pid: int = 0) -> Optional[str]:
    """Pin every thread of process `pid` (0: this one) to `cpus` -- but those that spin
    (SPINNING_THREADS): at the normal priority they go where the OS finds room; None or the
    reason it failed."""
    for tid in thread_ids(pid):
        if spins(tid, pid):
            continue
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:
            continue
        except OSError as exc:
            return f"CPU affinity {list(cpus)}: {exc.strerror}"
    return None


def lock_memory() -> Optional[str]:
    """mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT): no page this process uses is swapped
    out. On fault, not all at once: a process has reserved far more than it touches (every
    thread's 8 MiB stack; prefaulted, a controller locked 1.1 GiB and took ~0.1 s doing it, and
    tearing that down when it was killed held up the loop's core), and what it touches it touches
    at start-up. Kernels before 4.4 lack MCL_ONFAULT: then everything is locked now. None if
    done, else the reason."""
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) == 0:
        return None
    if ctypes.get_errno() == errno.EINVAL and libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
        return None
    err = ctypes.get_errno()
    return (f"mlockall: {os.strerror(err)} (memlock limit "
            f"{_memlock_limit()}; a rig PC grants it in /etc/security/limits.conf)")


def _memlock_limit() -> str:
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
        return "unlimited" if soft == resource.RLIM_INFINITY else f"{soft} bytes"
    except (ImportError, AttributeError, OSError, ValueError):
        return "unknown"


def locked_bytes(pid: int = 0) -> int:
    """VmLck of process `pid` (0: this one) [bytes]."""
    try:
        with open(f"/proc/{pid or os.getpid()}/status") as f:
            for line in f:
                if line.startswith("VmLck:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def raise_to_realtime(priority: int, lock: bool, affinity: Sequence[int] = (),
                      freeze: bool = True) -> RealtimeReport:
    """Raise this process (all its threads) to SCHED_FIFO `priority` on the CPUs of `affinity`
    (cpus_of; empty: any) -- priority 0 leaves the scheduling, and the CPUs, to the OS -- and lock
    its memory if `lock`; freeze the garbage collector's start-up objects if `freeze`
    (freeze_heap). Never raises for what the OS refuses: the report says it."""
    if not 0 <= priority <= MAX_PRIORITY:
        raise ValueError(f"thread priority must be 0..{MAX_PRIORITY}, got {priority}")
    done, refused = [], []
    if affinity and priority:
        try:
            cpus = cpus_of(affinity)
            problem = set_affinity(cpus)
        except ValueError as exc:
            problem = f"CPU affinity {list(affinity)}: {exc}"
        if problem:
            refused.append(problem)
        else:
            done.append(f"on CPU {', '.join(map(str, cpus))}")
    # the memory locked and the heap frozen before the raise, at the normal priority, as
    # node_main does for the nodes: the two take a while, and done at SCHED_FIFO on a pinned CPU
    # they would starve the loop processes pinned there at the same priority meanwhile
    locked = locked_now(lock)
    if freeze and (priority or lock):
        freeze_heap()
    if priority:
        raised, problem = set_fifo(priority)
        if problem:
            refused.append(problem)
            if raised:
                # a half-raised process would be the worst of both: put back what was raised
                for tid in thread_ids():
                    try:
                        os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                    except OSError:
                        pass
        else:
            spared = [thread_name(t) for t in thread_ids() if spins(t)]
            done.append(f"SCHED_FIFO priority {priority} ({raised} threads"
                        + (f"; {', '.join(spared)} at the normal priority)" if spared else ")"))
    return RealtimeReport(tuple(done), tuple(refused)) + locked


def freeze_heap() -> None:
    """One full garbage collection, then every object alive now moved out of the collector's
    reach (gc.freeze): later collections skip the start-up objects (imports, parameters,
    message types) and stay short. The collection itself takes a while in a node process --
    call this before the loop runs, not in the middle of it."""
    gc.collect()
    gc.freeze()


def locked_now(lock: bool) -> RealtimeReport:
    """Lock this process's memory now if `lock` (lock_memory): what it did, or why not."""
    if not lock:
        return RealtimeReport((), ())
    problem = lock_memory()
    if problem:
        return RealtimeReport((), (problem,))
    return RealtimeReport((f"memory locked ({locked_bytes() >> 20} MiB so far, more as used)",), ())
