"""hyd-rig shared layer: the topic contract, SI units, config loading, recording and analysis."""
