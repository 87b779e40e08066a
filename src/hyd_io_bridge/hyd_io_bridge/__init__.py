"""hyd_io_bridge."""
