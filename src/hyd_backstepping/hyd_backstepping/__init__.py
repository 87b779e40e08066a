"""hyd_backstepping."""

import hyd_msgs_util  # noqa: F401,E402 -- first: one BLAS thread per library (see there)
