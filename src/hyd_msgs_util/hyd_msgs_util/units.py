"""The unit factors between SI (used everywhere inside hyd-rig, REP 103), the seed's lab units and
integer nanoseconds: the one home of each factor; code multiplies or divides by these, never by
a literal.

Only code at an edge (config readers that accept the manual's numbers, the I/O bridge, printed
reports) converts to lab units; every value that travels between modules or over a topic is SI:
metres, seconds, pascals, cubic metres per second, newtons, volts -- and stamps in integer ns.
"""

PA_PER_BAR: float = 1.0e5
"""1 bar in pascals."""

M3S_PER_LPM: float = 1.0e-3 / 60.0
"""1 L/min in cubic metres per second."""

M_PER_MM: float = 1.0e-3
"""1 mm in metres."""

NS_PER_S: int = 1_000_000_000
"""1 s in nanoseconds: stamps and ROS times are integer nanoseconds (seconds * NS_PER_S)."""

S_PER_NS: float = 1e-9
"""1 ns in seconds (nanoseconds * S_PER_NS): the same value as the literal 1e-9, so a product
with it is bitwise the product with the literal."""
