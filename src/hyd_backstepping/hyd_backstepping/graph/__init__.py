"""hyd_backstepping.graph: the graph: which nodes with which parameters, and the launchers."""
