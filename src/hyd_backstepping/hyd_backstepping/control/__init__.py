"""hyd_backstepping.control: the control laws: backstepping, its observers, the PID; the reference buffer."""
