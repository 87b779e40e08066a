"""Fixtures of the ROS-free tests."""
import pytest


@pytest.fixture
def server():
    """A Modbus TCP server on loopback (support.modbus_testing.ImageServer: the default input
    image, its step counter counting the accesses) for one test."""
    from support.modbus_testing import ImageServer
    s = ImageServer()
    yield s
    s.close()
