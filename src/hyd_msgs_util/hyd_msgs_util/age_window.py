"""The loop latency as the selector sees it: how old a controller command is when it arrives
(issue 16: the graph across two machines). No rclpy import.

A command carries its sample's stamp (the rig side's clock, at the sample's measurement), so its
arrival time minus that stamp, on the same machine's clock, is the whole loop's latency: the
sample out to the control side, the controller's law, the command back -- across a network, the
two crossings of the link included. `AgeWindow` keeps the newest `size` ages and gives their
median, 99th percentile and maximum for /diagnostics.
"""
from __future__ import annotations

import math

import numpy as np


class AgeWindow:
    """The newest `size` command ages [s] (a ring: old ones overwritten)."""

    def __init__(self, size: int = 10_000):
        if size < 1:
            raise ValueError(f"an age window holds at least one age, got size {size!r}")
        self._ages = np.zeros(size)
        self._next = 0
        self.count = 0
        """Ages added since start (the window holds min(count, size) of them)."""

    def add(self, age_s: float) -> None:
        """One command's age [s]; a non-finite one is not a latency and is left out."""
        if not math.isfinite(age_s):   # math, not numpy: called for every command (1 kHz)
            return
        self._ages[self._next] = age_s
        self._next = (self._next + 1) % self._ages.size
        self.count += 1

    def summary_ms(self) -> dict[str, str]:
        """{'command_age_p50_ms', '..._p99_ms', '..._max_ms'} of the window, 3 decimals; {} while
        empty (nothing to report yet)."""
        n = min(self.count, self._ages.size)
        if n == 0:
            return {}
        ages = self._ages[:n] * 1e3
        p50, p99 = np.percentile(ages, (50.0, 99.0))
        return {"command_age_p50_ms": f"{p50:.3f}", "command_age_p99_ms": f"{p99:.3f}",
                "command_age_max_ms": f"{ages.max():.3f}"}
