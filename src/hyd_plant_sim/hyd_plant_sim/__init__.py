"""hyd-rig plant: the electro-hydraulic rig model (seed 000 eq. 21-22) and its simulator node."""
