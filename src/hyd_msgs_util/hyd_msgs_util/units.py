"""Unit conversions between SI (used everywhere inside hyd-rig, REP 103) and the seed's lab units.

Only code at an edge (config readers that accept the manual's numbers, the I/O bridge, printed
reports) calls these; every value that travels between modules or over a topic is SI:
metres, seconds, pascals, cubic metres per second, newtons, volts.
"""

PA_PER_BAR: float = 1.0e5
"""1 bar in pascals."""

M3S_PER_LPM: float = 1.0e-3 / 60.0
"""1 L/min in cubic metres per second."""

M_PER_MM: float = 1.0e-3
"""1 mm in metres."""

NS_PER_S: int = 1_000_000_000


def bar_to_pa(p_bar: float) -> float:
    """Pressure in bar -> Pa."""
    return p_bar * PA_PER_BAR


def pa_to_bar(p_pa: float) -> float:
    """Pressure in Pa -> bar."""
    return p_pa / PA_PER_BAR


def lpm_to_m3s(q_lpm: float) -> float:
    """Volume flow in L/min -> m^3/s."""
    return q_lpm * M3S_PER_LPM


def m3s_to_lpm(q_m3s: float) -> float:
    """Volume flow in m^3/s -> L/min."""
    return q_m3s / M3S_PER_LPM


def mm_to_m(x_mm: float) -> float:
    """Length in mm -> m."""
    return x_mm * M_PER_MM


def m_to_mm(x_m: float) -> float:
    """Length in m -> mm."""
    return x_m / M_PER_MM


def ns_to_s(t_ns: int) -> float:
    """Integer nanoseconds -> float seconds."""
    return t_ns / NS_PER_S


def s_to_ns(t_s: float) -> int:
    """Float seconds -> integer nanoseconds, rounded to the nearest nanosecond."""
    return int(round(t_s * NS_PER_S))
