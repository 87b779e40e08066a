"""When the rig's sample clock restarted -- one rule for every node that follows it. No rclpy import.

Samples are stamped on the rig's period grid. A simulator reset (or a rig process that started
again) begins a new clock: in lockstep the stamps go back to 0, in real time they restart on a
new phase. Every node that follows the clock -- the controller, the reference node, the batches
of the observers -- must agree on when that happened, or one of them keeps using what belongs to
the old clock (the controller then takes the old run's reference for the new run's samples).
"""
from __future__ import annotations

from typing import Optional, Sequence


def clock_restarted(last_stamp: Optional[int], last_values: Optional[Sequence[float]],
                    stamp_ns: int, values: Optional[Sequence[float]], period_ns: int) -> bool:
    """True if the sample (`stamp_ns`, `values`) after (`last_stamp`, `last_values`) begins a new
    clock: a stamp before the last one, off the period grid of the last one, or the same stamp
    with other readings (a re-sent sample repeats its readings exactly). The very first sample
    (`last_stamp` None) begins one too. `values` None: compare stamps only."""
    if last_stamp is None:
        return True
    if stamp_ns < last_stamp or (stamp_ns - last_stamp) % period_ns:
        return True
    return (stamp_ns == last_stamp and values is not None and last_values is not None
            and tuple(values) != tuple(last_values))
