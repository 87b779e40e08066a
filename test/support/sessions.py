"""A session on a graph a test module started: ready to run trajectories (the graph heard, the
rig under the test load in mode 1), and everything stopped after it."""
from __future__ import annotations

from contextlib import contextmanager

from hyd_backstepping.experiments.acceptance import LOAD_PRESSURE
from hyd_backstepping.experiments.session import RigSession
from hyd_msgs_util.launcher import ProcessGroup


@contextmanager
def prepared_session(group: ProcessGroup, name: str):
    """RigSession `name` on the graph `group` runs: waited for, prepared; closed and every
    process of `group` stopped at the end."""
    session = RigSession(name)
    try:
        session.wait_for_graph()
        session.prepare_rig(LOAD_PRESSURE)
        yield session
    finally:
        session.close()
        group.stop_all()
