"""hyd_backstepping.identification: relay identification: relay, limit cycle, the sweep, its result; offline analyses."""
