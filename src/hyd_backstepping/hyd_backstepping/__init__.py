"""hyd_backstepping."""
