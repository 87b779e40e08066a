"""hyd_backstepping.nodes: the ROS nodes: thin shells around the cores."""
