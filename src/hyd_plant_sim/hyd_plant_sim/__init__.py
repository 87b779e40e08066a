"""hyd-rig plant: the electro-hydraulic rig model (seed 000 eq. 21-22) and its simulator node."""

import hyd_msgs_util  # noqa: F401,E402 -- first: one BLAS thread per library (see there)
