"""hyd-rig shared layer: the topic contract, SI units, config loading, recording and analysis.

Importing it (every hyd-rig package's __init__ does, first) caps the BLAS libraries numpy and
scipy load at one thread each, unless the environment says otherwise: the nodes use numpy on
small arrays only, and OpenBLAS's worker threads (two per library on 2 cores, with their stacks
and buffers: ~350 MiB of the controller's 1.1 GiB of locked memory) would be raised to
SCHED_FIFO with the rest of a loop process -- where a worker that spins while waiting for work
stalls the loop's core.
"""
import os as _os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
